#!/usr/bin/env python3
"""Where the Fig. 7 patch's homogenized sheet leaves its network's range, on which sheet mesh
(issue: macro experiments, Fig. 7).

scenes/compression_structured_patches.toml clamps a square footprint (the central tile) at
the middle of each end.  The sheet outside it has two re-entrant 270-degree corners per end,
clamped edge against clamped edge, where Kirchhoff plate theory puts a singularity: moments
grow as r^(lambda - 1) with the distance r from the corner, lambda = 0.5445 the smallest root
of sin(lambda alpha) = lambda sin(alpha) at alpha = 3 pi / 2 (Williams, J. Appl. Mech. 19,
1952: clamped-clamped bending and free-free extension share the equation), so on a mesh of
size h the corner's curvature would grow as h^-0.456 without bound, past any network's range.
The in-plane state has such corners too (a clamped re-entrant corner in plane elasticity),
where the membrane network's strain range can run out first.  This measures which of them,
or something else, takes the sheet out of its networks' data.

For each sheet mesh size the first patch's homogenized case is solved as the scene sets it
(quadrature degree included).  At every converged load step: the midpoint curvatures
compression.md reports, the largest principal curvature at the network's quadrature points,
where it is (its cell's midpoint) and how far from the nearest footprint corner, and the
largest one farther than --far from every corner, and the membrane network's largest principal
Green strain and its distance from a corner.  A case whose Newton fails is recorded up to
its last converged step, with the error.

    docker/run python3 benchmarks/patch_corner.py [--scene S] [--mesh-sizes M ...] [--far R]

writes benchmarks/results/patch_corner.{json,md}.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

OUT = Path(__file__).parent / "results"


def footprint_corners(case):
    """The footprints' inner corners (x, y), m: two per pinned end."""
    Lx, Ly = case.size
    half, depth = 0.5 * case.pinned_span, case.pinned_depth
    xs = {"left": depth, "right": Lx - depth}
    return [(xs[e], 0.5 * Ly + s * half) for e in case.pinned if e in xs for s in (-1, 1)]


def run_case(case, model, native, comm, far):
    import numpy as np
    from dolfinx.mesh import compute_midpoints

    from fenics_hom.experiments.compression import build, fit_curvatures
    from fenics_hom.nn.data import principal_curvatures_max
    from fenics_hom.solve import ConvergenceError

    prob = build(case, model, native, comm)
    net, membrane = prob.model.network, prob.model.membrane
    mesh = net.mesh
    ncell = mesh.topology.index_map(2).size_local
    mid = compute_midpoints(mesh, 2, np.arange(ncell, dtype=np.int32))[:, :2]
    corners = np.array(footprint_corners(case))
    to_corner = np.min(np.linalg.norm(mid[:, None, :] - corners[None], axis=2), axis=1)
    steps = []

    def on_step(rec):
        q = net._evaluated[0]          # the inputs of the last evaluation: the converged state
        k = principal_curvatures_max(q).reshape(ncell, -1).max(axis=1)
        i = int(np.argmax(k))
        away = to_corner > far
        dL = rec["load_factor"] * case.compression
        fit = fit_curvatures(prob.mid_surface(), case.size, dL)
        row = {"dL": dL, "kappa1": fit["kappa1"], "kappa2": fit["kappa2"],
               "max_curvature": float(k[i]), "at": mid[i].tolist(),
               "to_corner": float(to_corner[i]),
               "max_curvature_far": float(k[away].max()) if away.any() else None}
        if membrane is not None:       # its largest principal Green strain, and where
            e = principal_curvatures_max(membrane._evaluated[0]).reshape(ncell, -1).max(axis=1)
            j = int(np.argmax(e))
            row.update(max_strain=float(e[j]), strain_at=mid[j].tolist(),
                       strain_to_corner=float(to_corner[j]))
        steps.append(row)

    tic = time.perf_counter()
    error = None
    try:
        prob.solve(on_step=on_step, log=lambda m: None)
    except ConvergenceError as exc:
        error = str(exc).split("; residual history")[0]
    return {"mesh_size": case.mesh_size, "unknowns": prob.n_unknowns(), "steps": steps,
            "error": error, "trained_range": net.trained_range,
            "strain_range": None if membrane is None else membrane.trained_range,
            "solve_s": time.perf_counter() - tic}


def native_rows(scene_path, name, label, model, suffix, case):
    """{dL: (kappa1, kappa2)} of the native case `fenics-hom simulate` cached for this scene
    (docs/NAME/cases/LABELSUFFIX.json), if its stamp is the current one; else {}."""
    from fenics_hom.experiments.cache import case_stamp

    path = Path("docs") / name / "cases" / f"{label}{suffix}.json"
    if not path.exists():
        return {}
    old = json.loads(path.read_text())
    if old.get("stamp") != case_stamp(scene_path, model, case.material.membrane_model,
                                      case.size[1]):
        return {}
    return {round(r["dL"], 9): (r["kappa1"], r["kappa2"]) for r in old["rows"]}


def main(argv=None):
    from mpi4py import MPI

    from fenics_hom.experiments.compression import load
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_structured_patches.toml")
    p.add_argument("--mesh-sizes", nargs="+", type=float, default=[0.008, 0.006, 0.004])
    p.add_argument("--model", default="moment")
    p.add_argument("--far", type=float, default=0.015,
                   help="m: the 'far' column's distance from every footprint corner")
    a = p.parse_args(argv)
    scene, models, native, cases = load(a.scene)
    from scene_models import refuse_missing_models

    refuse_missing_models(p, a.scene, models, [a.model], "--model")
    suffix, case = cases[0]
    if case.pinned_span is None or case.pinned_depth is None:
        raise SystemExit(f"{a.scene}: [boundary] holds no footprint (pinned_span and "
                         "pinned_depth): no corners to study")
    native_label = next(k for k, v in models.items() if str(v).startswith("native"))
    ref = native_rows(a.scene, scene.name, native_label, models[native_label], suffix, case)
    runs = []
    for h in a.mesh_sizes:
        runs.append(run_case(replace(case, mesh_size=h), models[a.model], native,
                             MPI.COMM_WORLD, a.far))
        last = runs[-1]["steps"][-1] if runs[-1]["steps"] else {}
        print(f"h = {h * 1e3:g} mm: {len(runs[-1]['steps'])} steps, last max curvature "
              f"{last.get('max_curvature', float('nan')):.1f} 1/m, {runs[-1]['error'] or 'ok'}",
              flush=True)
    res = {"machine": machine(), "scene": a.scene, "case": suffix, "far_m": a.far,
           "corners_m": footprint_corners(case), "runs": runs,
           "native": {str(k): v for k, v in ref.items()}}
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "patch_corner.json").write_text(json.dumps(res, indent=1))

    status = "current" if ref else "not run under the current code and scene"
    lines = ["# The Fig. 7 patch's footprint corners", "",
             f"Scene `{a.scene}`, patch {case.size[0] * 1e2:g} cm ({suffix}), homogenized "
             f"`{a.model}` sheet (quadrature degree {case.quadrature_degree}), footprint "
             f"{case.pinned_span * 1e3:g} x {case.pinned_depth * 1e3:g} mm at each end; the "
             f"network is trained to {runs[0]['trained_range']:g} 1/m.  Machine "
             f"{res['machine']}, one rank.  Written by `docker/run python3 "
             "benchmarks/patch_corner.py`.  The native column: the scene's native patch, "
             f"from docs/{scene.name}/cases/ ({status}).", "",
             "Per sheet mesh size: the last converged load step, the largest principal "
             "curvature there and its distance from the nearest footprint corner, the largest "
             f"one farther than {a.far * 1e3:g} mm from every corner, and how the run ended.",
             "", "| mesh (mm) | unknowns | last dL (mm) | kappa1 / kappa2 (1/m) | max curvature "
             "(1/m) | its distance to a corner (mm) | max farther away (1/m) | solve (s) | "
             "ended |", "|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        s = r["steps"][-1]
        far = "-" if s["max_curvature_far"] is None else f"{s['max_curvature_far']:.1f}"
        lines.append(f"| {r['mesh_size'] * 1e3:g} | {r['unknowns']} | {s['dL'] * 1e3:.2f} | "
                     f"{s['kappa1']:.2f} / {s['kappa2']:.2f} | {s['max_curvature']:.1f} | "
                     f"{s['to_corner'] * 1e3:.1f} | {far} | {r['solve_s']:.1f} | "
                     f"{'Newton failed: ' + r['error'] if r['error'] else 'load 1 reached'} |")
    for r in runs:
        lines += ["", f"Sheet mesh {r['mesh_size'] * 1e3:g} mm, every converged step:", "",
                  "| dL (mm) | kappa1 / kappa2 (1/m) | max curvature (1/m) | at x, y (mm) | "
                  "to a corner (mm) | max farther away (1/m) | max membrane strain (its range "
                  f"{r['strain_range'] or 0:.3g}) | to a corner (mm) | native kappa1 / kappa2 "
                  "(1/m) |", "|---|---|---|---|---|---|---|---|---|"]
        for s in r["steps"]:
            far = "-" if s["max_curvature_far"] is None else f"{s['max_curvature_far']:.1f}"
            nat = ref.get(round(s["dL"], 9))
            nat = "-" if nat is None else f"{nat[0]:.2f} / {nat[1]:.2f}"
            lines.append(f"| {s['dL'] * 1e3:.2f} | {s['kappa1']:.2f} / {s['kappa2']:.2f} | "
                         f"{s['max_curvature']:.1f} | {s['at'][0] * 1e3:.1f}, "
                         f"{s['at'][1] * 1e3:.1f} | {s['to_corner'] * 1e3:.1f} | {far} | "
                         f"{s.get('max_strain', float('nan')):.3f} | "
                         f"{s.get('strain_to_corner', float('nan')) * 1e3:.1f} | {nat} |")
    (OUT / "patch_corner.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
