#!/usr/bin/env python3
"""Is the scaled strips' kappa1 gap in full contact the mid-plane's stretch?  (issues #13
and #14: kappa1 of `scenes/compression_scaled.toml` 7-10 % below native at dL = 1 mm.)

Under a fixed end shortening dL a buckled strip's curvature follows from how much longer its
mid-surface is than the chord: for a half sine, kappa_mid = 2 pi sqrt(delta / L) / L with
delta = dL + (stretch of the mid-surface) L, so a mid-plane that stretches bends more.  The
scales sit on one side of the substrate, so bending moves the mid-plane: the bending sweep
records where it relaxes to (its `green_strain`), and the `coupled` sheet (`[material]
membrane_coupling`) shifts the membrane network by the linear fit C kappa of that strain
(nn/data.py relaxed_strain_map, fitted near rest), the `relaxed` sheet by a fit g(kappa) of
the strain itself (nn/coupling.py).  This study reads

1. the sweep's relaxed strain along the lattice axis on the closing side (the strips bend
   along it) beside C kappa: how far from linear it is once the scales touch;
2. the mean axial stretch of each strip's mid-plane at every load step, from the scene's
   ParaView files (`docs/compression-scaled/*.h5`: the native substrate's z = 0 vertices,
   the sheets' own vertices; per triangle of their Delaunay triangulation |F e1|, area
   weighted);
3. the half sine's prediction of kappa1 / kappa1_native from the stretches alone,
   sqrt(delta_model / delta_native), beside the measured ratio.

    docker/run python3 benchmarks/scaled_midplane.py

writes benchmarks/results/scaled_midplane.{json,md} (seconds; reads files, solves nothing).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
OUT = Path(__file__).parent / "results"
RUN = ROOT / "docs" / "compression-scaled"
DATA = ROOT / "data" / "scaled_bending_axes.h5"
MODELS = ("native", "moment", "coupled", "relaxed")
WIDTHS = ("w20", "w40")


def axis_relaxed_strain() -> list[dict]:
    """The sweep's relaxed strain on the closing side of the lattice-axis ray (theta = 0, an
    extra ray: ray >= 200) and the linear coupling's C kappa there."""
    import h5py

    from fenics_hom.nn.data import relaxed_strain_map

    C = relaxed_strain_map(DATA)
    with h5py.File(DATA, "r") as f:
        g = f["samples"]
        kap, E = g["curvature"][()], g["green_strain"][()]
        k, a, ray = g["curvature_magnitude"][()], g["angle"][()], g["ray"][()]
        pairs = g["contact_pairs"][()]
    sel = np.flatnonzero((np.abs(a) < 1e-12) & (ray >= 200) & (k < 0))
    sel = sel[np.argsort(-k[sel])]
    return [{"k": float(k[i]), "E11": float(E[i, 0]), "E22": float(E[i, 1]),
             "C_kappa_11": float((C @ kap[i])[0]), "contact_pairs": int(pairs[i])}
            for i in sel]


def mean_axial_stretch(path: Path) -> list[tuple[float, float]]:
    """(dL in m, area-weighted mean of |F e1| - 1) at each step of a compression case's
    ParaView file: the native sample's substrate mid-plane (z = 0) or a sheet's vertices."""
    import h5py
    from scipy.spatial import Delaunay

    with h5py.File(path, "r") as f:
        X = f["Mesh/mesh/geometry"][()]
        keys = sorted(f["Function/u"].keys(), key=lambda s: float(s.replace("_", ".", 1)))
        on = np.isclose(X[:, 2], 0.0, atol=1e-9) if X.shape[1] == 3 else np.ones(len(X), bool)
        P = X[on, :2]
        s = Delaunay(P).simplices
        D = np.stack([P[s[:, 1]] - P[s[:, 0]], P[s[:, 2]] - P[s[:, 0]]], axis=2)
        Dinv, area = np.linalg.inv(D), 0.5 * np.abs(np.linalg.det(D))
        out = []
        for key in keys:
            u = f["Function/u/" + key][()][on]
            x = np.hstack([P, np.zeros((len(P), 1))]) + u[:, :3]
            dx = np.stack([x[s[:, 1]] - x[s[:, 0]], x[s[:, 2]] - x[s[:, 0]]], axis=2)
            lam1 = np.linalg.norm((dx @ Dinv)[:, :, 0], axis=1)
            out.append((float(key.replace("_", ".", 1)), float((lam1 * area).sum() / area.sum()
                                                               - 1.0)))
    return out


def main() -> int:
    result = json.loads((RUN / "compression.json").read_text())
    length = {r["width"]: r["length"] for r in result["rows"]}
    kappa = {(r["model"], round(r["width"], 6), round(r["dL"], 9)): r["kappa1"]
             for r in result["rows"]}
    strips = {}
    for w in WIDTHS:
        cases = {m: mean_axial_stretch(RUN / f"{m}-{w}.h5") for m in MODELS}
        width = int(w[1:]) / 1000
        L = length[width]
        rows = []
        for j, (dL, s_nat) in enumerate(cases["native"]):
            row = {"dL": dL, "stretch": {m: cases[m][j][1] for m in MODELS}}
            d_nat = dL + s_nat * L
            k_nat = kappa.get(("native", round(width, 6), round(dL, 9)))
            for m in MODELS[1:]:
                k_m = kappa.get((m, round(width, 6), round(dL, 9)))
                row[f"{m}_predicted_ratio"] = float(np.sqrt((dL + cases[m][j][1] * L) / d_nat))
                row[f"{m}_measured_ratio"] = (k_m / k_nat) if k_m and k_nat else None
            rows.append(row)
        strips[w] = {"length": L, "rows": rows}
    axis = axis_relaxed_strain()
    out = {"axis": axis, "strips": strips}
    OUT.mkdir(exist_ok=True)
    (OUT / "scaled_midplane.json").write_text(json.dumps(out, indent=1))

    lines = ["# The scaled strips' mid-plane stretch", "",
             "Written by `docker/run python3 benchmarks/scaled_midplane.py` from "
             "`data/scaled_bending_axes.h5` and `docs/compression-scaled/` (reads files only).",
             "", "## The bending sweep's relaxed strain along the lattice axis, closing side", "",
             "E11 where the probe's free macro stretch relaxes (the mid-plane of the "
             "substrate), beside the linear coupling C kappa of the `coupled` sheet.", "",
             "| k (1/m) | contact pairs | E11 | C kappa (11) | E11 / C kappa |",
             "|---|---|---|---|---|"]
    for r in axis:
        if abs(r["k"]) % 2.5 < 1e-9 or r["k"] <= -16.875:
            lines.append(f"| {r['k']:g} | {r['contact_pairs']} | {r['E11']:.3e} | "
                         f"{r['C_kappa_11']:.3e} | {r['E11'] / r['C_kappa_11']:.2f} |")
    for w, st in strips.items():
        lines += ["", f"## Strip {w[1:]} mm wide ({st['length'] * 1e3:.0f} mm long)", "",
                  "Mean axial stretch of the mid-plane minus one (per cent), and kappa1 over "
                  "native's: predicted by the half sine from the stretches alone, measured.", "",
                  "| dL (mm) | " + " | ".join(MODELS) + " | "
                  + " | ".join(f"{m}: predicted / measured" for m in MODELS[1:]) + " |",
                  "|---" * (2 * len(MODELS)) + "|"]
        for r in st["rows"]:
            def ratio(m):
                meas = r[f"{m}_measured_ratio"]
                return (f"{r[f'{m}_predicted_ratio']:.3f} / "
                        + (f"{meas:.3f}" if meas is not None else "-"))
            lines.append(f"| {r['dL'] * 1e3:.3f} | " + " | ".join(
                f"{100 * r['stretch'][m]:+.3f}" for m in MODELS) + " | "
                + " | ".join(ratio(m) for m in MODELS[1:]) + " |")
    (OUT / "scaled_midplane.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
