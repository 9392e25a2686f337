"""Why is a homogenized strip's kappa2 off native's (the wide structured strips, the rod
network)?  Two measurements of the membrane side, which the strips' kappa2 depends on most:

1. Sensitivity: the widest strip's homogenized kappa1, kappa2 with the membrane network's
   energy scaled by s (a copy of the model directory with energy_scale * s), against the
   native rows of the scene's compression.json: d ln kappa2 / d ln s, and the s that would
   close the gap.
2. Stiffness: the cell's in-plane stiffness d2psi/dh2 (F = I + [[h0, h1], [h1, h2]]), flat and
   bent (fixed curvature k along x, about the stretch h*(k) the free probe relaxes to), by
   central differences of the probe's energy, against the same differences of the membrane
   network at the Green strains of the same stretches (the homogenized sheet adds the bending
   network, which does not depend on h).

    docker/run python3 benchmarks/kappa2_causes.py [--scene S] [--case=-w75] [--label moment]
        [--cell CELL.toml] [--scales 0.9 1.0 1.1] [--curvatures 0 -15 -29] [--delta 1e-3]

--case is the scene's case suffix ('' for a scene of one strip), --cell defaults to the cell
of the scene's `native` model.  Writes benchmarks/results/kappa2_causes_<scene>.{md,json}.
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np


def scaled_model(src: Path, s: float, dest: Path) -> Path:
    """A copy of the model directory whose energy (and so every derivative) is s times."""
    import torch

    shutil.copytree(src, dest)
    state = torch.load(dest / "model.pt", weights_only=True)
    state["energy_scale"] = state["energy_scale"] * s
    torch.save(state, dest / "model.pt")
    meta = json.loads((dest / "model.json").read_text())
    meta["energy_scale"] = float(meta["energy_scale"]) * s
    (dest / "model.json").write_text(json.dumps(meta))
    return dest


def sensitivity(scene_path, case, label, scales, comm):
    from curvature_runs import run_curvatures

    from fenics_hom.experiments.compression import load

    scene, models, native, cases = load(scene_path)
    sc = dict(cases)[case]
    ref = json.loads(Path(f"docs/{scene.name}/compression.json").read_text())["rows"]
    nat = {round(r["dL"], 9): (r["kappa1"], r["kappa2"]) for r in ref
           if r["model"] == "native" and abs(r["width"] - sc.size[1]) < 1e-9}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in scales:
            mdir = scaled_model(Path(sc.material.membrane_model), s, Path(tmp) / f"m{s}")
            run = replace(sc, material=replace(sc.material, membrane_model=str(mdir)))
            ks, *_ = run_curvatures(run, models[label], native, comm)
            for dL, (k1, k2) in ks.items():
                n1, n2 = nat[dL]
                rows.append({"scale": s, "dL": dL, "kappa1": k1, "kappa2": k2,
                             "native_kappa1": n1, "native_kappa2": n2})
    return rows


def stiffness(cell_path, membrane_model, curvatures, delta):
    from fenics_hom.config import load
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.train import load_model
    from fenics_hom.probe import Probe

    cfg = load(cell_path)
    free, fixed = Probe(cfg), Probe(cfg, fix_macro=True)
    net, _ = load_model(membrane_model)
    stencil = [np.zeros(3)]
    for i in range(3):
        for sgn in (1, -1):
            e = np.zeros(3)
            e[i] = sgn * delta
            stencil.append(e)
    for i, j in ((0, 2), (0, 1), (1, 2)):
        for si, sj in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            e = np.zeros(3)
            e[i], e[j] = si * delta, sj * delta
            stencil.append(e)

    def second_differences(vals):
        A = np.zeros((3, 3))
        for i in range(3):
            A[i, i] = (vals[1 + 2 * i] - 2 * vals[0] + vals[2 + 2 * i]) / delta**2
        for n, (i, j) in enumerate(((0, 2), (0, 1), (1, 2))):
            pp = vals[7 + 4 * n: 11 + 4 * n]
            A[i, j] = A[j, i] = (pp[0] - pp[1] - pp[2] + pp[3]) / (4 * delta**2)
        return A

    def green(h):
        F = np.eye(2) + np.array([[h[0], h[1]], [h[1], h[2]]])
        E = 0.5 * (F.T @ F - np.eye(2))
        return [E[0, 0], E[1, 1], 2 * E[0, 1]]

    out = []
    for k in curvatures:
        if k == 0.0:
            hs, x0 = np.zeros(3), None
        else:
            r = free.bend(k, 0.0)
            F = np.array(r.macro_F)
            hs = np.array([F[0, 0] - 1, 0.5 * (F[0, 1] + F[1, 0]), F[1, 1] - 1])
            x0 = free.state()[: fixed.n_free]
        cell_vals = []
        for e in stencil:
            res = fixed.stretch(hs + e, x0, k=k)
            cell_vals.append(res.energy_density)
        phi, _, _ = evaluate(net, np.array([green(hs + e) for e in stencil]), hessian=False)
        out.append({"curvature": k, "h_star": hs.tolist(),
                    "cell": second_differences(np.array(cell_vals)).tolist(),
                    "network": second_differences(np.asarray(phi).ravel()).tolist()})
        print(f"k = {k:g} 1/m: h* = {np.round(hs, 6)}", flush=True)
    return out


def main(argv=None):
    from mpi4py import MPI

    from fenics_hom.experiments.compression import load, split_model
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_structured.toml")
    p.add_argument("--case", default="-w75")
    p.add_argument("--label", default="moment", help="the [models] label of the sheet")
    p.add_argument("--cell", default=None, help="default: the cell of [models] native")
    p.add_argument("--scales", type=float, nargs="+", default=[0.9, 1.0, 1.1])
    p.add_argument("--curvatures", type=float, nargs="+", default=[0.0, -15.0, -29.0])
    p.add_argument("--delta", type=float, default=1e-3)
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    scene, models, _, cases = load(a.scene)
    from scene_models import refuse_missing_models

    refuse_missing_models(p, a.scene, models, [a.label], "--label")
    if a.case not in dict(cases):
        raise SystemExit(f"{a.scene}: no case {a.case!r} (cases: {[k for k, _ in cases]})")
    if a.label not in models:
        raise SystemExit(f"{a.scene}: no [models] entry {a.label!r}")
    if a.cell is None:
        prefix, a.cell = split_model(str(models.get("native", "")))
        if prefix != "native":
            raise SystemExit(f"{a.scene}: no native:CELL.toml model; give --cell")
    membrane = scene.material.membrane_model
    sens = sensitivity(a.scene, a.case, a.label, a.scales, MPI.COMM_SELF)
    stiff = stiffness(a.cell, membrane, a.curvatures, a.delta)
    res = {"scene": a.scene, "case": a.case, "label": a.label, "cell": a.cell,
           "membrane_model": membrane,
           "delta": a.delta, "machine": machine(), "sensitivity": sens, "stiffness": stiff}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"kappa2_causes_{Path(a.scene).stem}"
    (out / f"{stem}.json").write_text(json.dumps(res, indent=1))
    (out / f"{stem}.md").write_text(report(res))
    print(report(res))


def report(res) -> str:
    sens = res["sensitivity"]
    scales = sorted({r["scale"] for r in sens})
    dLs = sorted({r["dL"] for r in sens})
    lines = ["# What sets the strip's kappa2: the membrane side", "",
             f"Scene `{res['scene']}`, case `{res['case']}`, model "
             f"`{res.get('label', 'moment')}`, cell `{res['cell']}`, membrane network "
             f"`{res['membrane_model']}`; machine {res['machine']}.  Written by "
             "`benchmarks/kappa2_causes.py`.", "",
             "## Sensitivity to the membrane network's scale s", "",
             "Homogenized kappa1 / kappa2 (1/m) with the membrane energy times s, against the "
             "native rows of the scene's compression.json; the slope d ln kappa2 / d ln s "
             "between the smallest and largest s, and the s at which kappa2 would meet native "
             "(log-linear).", "",
             "| dL (mm) | native | " + " | ".join(f"s = {s:g}" for s in scales)
             + " | d ln k2 / d ln s | s closing kappa2 |",
             "|---|---|" + "---|" * len(scales) + "---|---|"]
    for dL in dLs:
        rs = {r["scale"]: r for r in sens if r["dL"] == dL}
        r0 = rs[scales[0]]
        cells = [f"{rs[s]['kappa1']:.3f} / {rs[s]['kappa2']:.3f}" for s in scales]
        lo, hi = rs[scales[0]], rs[scales[-1]]
        slope = (np.log(hi["kappa2"] / lo["kappa2"])
                 / np.log(scales[-1] / scales[0]))
        one = rs.get(1.0, lo)
        s_close = float(np.exp(np.log(r0["native_kappa2"] / one["kappa2"]) / slope))
        lines.append(f"| {dL * 1e3:.1f} | {r0['native_kappa1']:.3f} / {r0['native_kappa2']:.3f}"
                     f" | " + " | ".join(cells) + f" | {slope:.2f} | {s_close:.3f} |")
    lines += ["", "## In-plane stiffness of the cell, flat and bent, and of the network", "",
              f"d2psi/dh_i dh_j (N/m) by central differences (step {res['delta']:g}) about "
              "h*(k), the stretch the free probe relaxes to at curvature k along x; the "
              "network's at the Green strains of the same stretches.", "",
              "| k (1/m) | h* | cell: h0h0, h2h2, h0h2, h1h1 | network: h0h0, h2h2, h0h2, h1h1 "
              "| cell bent / flat - 1 | network / cell - 1 |", "|---|---|---|---|---|---|"]
    flat = np.array(res["stiffness"][0]["cell"])
    for r in res["stiffness"]:
        c, n = np.array(r["cell"]), np.array(r["network"])
        pick = [(0, 0), (2, 2), (0, 2), (1, 1)]
        cv = [c[i, j] for i, j in pick]
        nv = [n[i, j] for i, j in pick]
        bent = [c[i, j] / flat[i, j] - 1 for i, j in pick]
        dev = [n[i, j] / c[i, j] - 1 for i, j in pick]
        lines.append(f"| {r['curvature']:g} | {np.round(r['h_star'], 5).tolist()} | "
                     + ", ".join(f"{x:.2f}" for x in cv) + " | "
                     + ", ".join(f"{x:.2f}" for x in nv) + " | "
                     + ", ".join(f"{100 * x:+.1f} %" for x in bent) + " | "
                     + ", ".join(f"{100 * x:+.1f} %" for x in dev) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
