#!/usr/bin/env python3
"""How much the Fig. 7 patch's curvature owes to its support (issue: macro experiments, Fig. 7).

The square patches of scenes/compression_structured_patches.toml were first held only over
the middle of each end (`[boundary] pinned_span`, the central tile's width), on the
mid-plane, free to rotate; the scene now clamps the central tile's footprint
(`pinned_depth`).  Two measurements:

- the homogenized patch (first size, the scene's sheet mesh, quadrature degree 2) compressed
  with several spans held on the mid-line, the whole edge included, and with the scene's own
  footprint: kappa1, kappa2 at the first and the last load step, against the native patch's
  rows in docs/<scene>/compression.json (held as the scene holds it);
- which points a native sample held on the mid-line only would hold: its mid-plane dof
  points on each end within the span (the cell's walls and holes decide where the mid-plane
  has material), their number and their extent across the end.

    docker/run python3 benchmarks/patch_support.py [--scene S] [--spans M ...]

writes benchmarks/results/patch_support.{json,md}.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

OUT = Path(__file__).parent / "results"


def native_holds(case, model, native):
    """Per end: the y (m, from the end's midpoint) of the native sample's held points (the
    dof points whose displacement is not an unknown of its solve)."""
    from mpi4py import MPI

    import numpy as np

    from fenics_hom.experiments.compression import build

    prob = build(case, model, native, MPI.COMM_SELF)
    X = prob.X
    fixed = np.ones(X.shape[0] * prob.block, bool)
    fixed[prob.free] = False
    held = fixed.reshape(X.shape[0], prob.block)[:, 0]
    Lx, Ly = case.size
    ends = {"left": np.abs(X[:, 0]) < 1e-9, "right": np.abs(X[:, 0] - Lx) < 1e-9}
    return {name: sorted(float(y) for y in X[held & on, 1] - 0.5 * Ly)
            for name, on in ends.items()}


def main(argv=None):
    from mpi4py import MPI

    from curvature_runs import run_curvatures

    from fenics_hom.experiments.compression import load
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_structured_patches.toml")
    p.add_argument("--spans", nargs="+", type=float, default=[0.006, 0.008, 0.010746, 0.013,
                                                              0.016])
    p.add_argument("--model", default="moment")
    a = p.parse_args(argv)
    scene, models, native, cases = load(a.scene)
    from scene_models import refuse_missing_models

    refuse_missing_models(p, a.scene, models, [a.model], "--model")
    suffix, case = cases[0]
    native_label = next(k for k, v in models.items() if str(v).startswith("native"))
    ref = {}
    recorded = Path("docs") / scene.name / "compression.json"
    if recorded.exists():
        rows = json.loads(recorded.read_text())["rows"]
        ref = {round(r["dL"], 9): r for r in rows if r["model"] == native_label
               and abs(r["width"] - case.size[1]) < 1e-9}
    runs = []
    # held on the mid-line over each span, then the whole edge, then the scene's own support
    # (its footprint, when it clamps one)
    supports = [(span, None) for span in list(a.spans) + [None]]
    if case.pinned_depth is not None:
        supports.append((case.pinned_span, case.pinned_depth))
    for span, depth in supports:
        sc = replace(case, quadrature_degree=2, pinned_span=span, pinned_depth=depth)
        ks, _, _, solve = run_curvatures(sc, models[a.model], native, MPI.COMM_WORLD)
        first, last = min(ks), max(ks)
        runs.append({"span": span, "depth": depth, "first_dL": first, "first": ks[first],
                     "last_dL": last, "last": ks[last], "solve_s": solve})
        print(runs[-1], flush=True)
    holds = native_holds(replace(case, pinned_depth=None), models[native_label], native)
    res = {"machine": machine(), "scene": a.scene, "case": suffix, "scene_span":
           case.pinned_span, "mesh_size": case.mesh_size, "runs": runs, "native_holds": holds,
           "native": {str(k): (r["kappa1"], r["kappa2"]) for k, r in ref.items()}}
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "patch_support.json").write_text(json.dumps(res, indent=1))
    nat = [ref.get(round(runs[0][key], 9)) for key in ("first_dL", "last_dL")]
    lines = ["# The Fig. 7 patch's support", "",
             f"Scene `{a.scene}`, patch {case.size[0] * 1e2:g} cm ({suffix}), homogenized "
             f"`{a.model}` sheet at {case.mesh_size * 1e3:g} mm, quadrature degree 2; the "
             f"scene holds {case.pinned_span * 1e3:g} mm.  Machine {res['machine']}.  Written "
             "by `docker/run python3 benchmarks/patch_support.py`.", "",
             "| held span (mm) | kappa1 / kappa2 at dL = "
             f"{runs[0]['first_dL'] * 1e3:.2f} mm (1/m) | at {runs[0]['last_dL'] * 1e3:.2f} mm "
             "| solve (s) |", "|---|---|---|---|"]
    for r in runs:
        span = "whole edge" if r["span"] is None else f"{r['span'] * 1e3:g}"
        if r["depth"] is not None:
            span += f" x {r['depth'] * 1e3:g} footprint (the scene's)"
        lines.append(f"| {span} | {r['first'][0]:.3f} / {r['first'][1]:.3f} | "
                     f"{r['last'][0]:.3f} / {r['last'][1]:.3f} | {r['solve_s']:.1f} |")
    if all(n is not None for n in nat):
        held = (f"{case.pinned_span * 1e3:g} mm" if case.pinned_depth is None else
                f"{case.pinned_span * 1e3:g} x {case.pinned_depth * 1e3:g} mm footprint")
        lines.append(f"| native (recorded, {held}) | "
                     f"{nat[0]['kappa1']:.3f} / {nat[0]['kappa2']:.3f} | "
                     f"{nat[1]['kappa1']:.3f} / {nat[1]['kappa2']:.3f} | |")
    lines += ["", "The native sample's held points (mid-plane dof points on each end within "
              "the span), y from the end's midpoint:", "",
              "| end | points | y (mm) |", "|---|---|---|"]
    for end, ys in holds.items():
        lines.append(f"| {end} | {len(ys)} | {', '.join(f'{y * 1e3:.2f}' for y in ys)} |")
    (OUT / "patch_support.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
