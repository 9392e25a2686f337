"""Compression experiment (paper Eq. 16, Figs. 6, 8, 9) from a scene file: a sheet scene
(fenics_hom/macro/scene.py; effects membrane + bending, left/right pinned, [load] compression,
steps, imperfection) plus a [models] table (label -> "closed-form", "native-tets" (the plate as
a 3D solid of 10-node tets, macro/native.py) or a bending model dir), and [scene] experiment =
"compression".  Wall time and unknowns per model go to compression.json (Table 2).

After every load step the deformed mid-surface is fitted, by linear least squares on all dof
points, with z = A cos(pi x/L') + B y^2 cos(pi x/L') + D (x, y from the sheet's centre,
L' = Lx - dL the current length); at the midpoint kappa1 = -A (pi/L')^2 (along the
compression), kappa2 = 2 B, Gaussian curvature kappa1 kappa2.  Writes DIR/compression.csv,
DIR/compression.json and DIR/compression.png (kappa1, kappa2 against dL per model).
"""
from __future__ import annotations

import csv
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..config import ConfigError


def fit_curvatures(P: np.ndarray, size, dL: float):
    Lx, Ly = size
    Lc = Lx - dL
    x, y, z = P[:, 0] - 0.5 * Lx, P[:, 1] - 0.5 * Ly, P[:, 2]
    c = np.cos(np.pi * x / Lc)
    M = np.stack([c, y**2 * c, np.ones_like(x)], axis=1)
    (A, B, D), *_ = np.linalg.lstsq(M, z, rcond=None)
    k1, k2 = -A * (np.pi / Lc) ** 2, 2 * B
    return {"A": float(A), "B": float(B), "D": float(D), "kappa1": float(k1),
            "kappa2": float(k2), "gaussian": float(k1 * k2),
            "fit_rms": float(np.sqrt(np.mean((M @ [A, B, D] - z) ** 2)))}


def load(path):
    from ..macro.scene import parse, read_toml

    path = Path(path)
    d = read_toml(path)
    models = d.pop("models", None)
    if not isinstance(models, dict) or not models:
        raise ConfigError(f"{path}: [models] is required (label = 'closed-form' or a model dir)")
    d["scene"] = {k: v for k, v in d.get("scene", {}).items() if k != "experiment"}
    scene = parse(d, str(path))
    if scene.compression <= 0:
        raise ConfigError(f"{path}: [load] compression must be > 0 (m)")
    return scene, models


def run(scene_path, out, log=None):
    from ..macro.sheet import Sheet

    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    scene, models = load(scene_path)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows, timing = [], {}
    for label, model in models.items():
        sc = scene if model in ("closed-form", "native-tets") else replace(
            scene, material=replace(scene.material, bending_model=model))
        tic = time.perf_counter()
        if model == "native-tets":    # the plate as a 3D solid: the native-scale sample
            from ..macro.native import NativePlate

            m = scene.material
            sheet = NativePlate(sc, youngs_modulus=m.youngs_modulus,
                                poisson_ratio=m.poisson_ratio, thickness=m.thickness)
        else:
            sheet = Sheet(sc)
        records = []

        def on_step(rec, sheet=sheet, label=label):
            dL = rec["load_factor"] * sc.compression
            fit = fit_curvatures(sheet.mid_surface(), sc.size, dL)
            row = {"model": label, "dL": dL, **fit,
                   "newton_iterations": rec["newton_iterations"]}
            rows.append(row)
            log(f"{label:>12s} dL = {dL * 1e3:6.2f} mm  kappa1 = {fit['kappa1']:8.3f}  "
                f"kappa2 = {fit['kappa2']:8.3f} 1/m  ({rec['newton_iterations']} Newton)")

        records = sheet.solve(on_step=on_step)
        timing[label] = {"wall_time_s": time.perf_counter() - tic,
                         "setup_time_s": sheet.setup_time, "dofs": int(len(sheet.free)),
                         "steps": len(records)}
    with open(out / "compression.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=["model", "dL", "kappa1", "kappa2", "gaussian",
                                            "fit_rms", "newton_iterations"],
                            extrasaction="ignore")
        wr.writeheader()
        wr.writerows(rows)
    (out / "compression.json").write_text(json.dumps({"rows": rows, "timing": timing},
                                                     indent=1))
    plot(rows, models, out / "compression.png")
    return rows, timing


def plot(rows, models, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for label in models:
        sel = [r for r in rows if r["model"] == label]
        for a, key in zip(ax, ("kappa1", "kappa2")):
            a.plot([r["dL"] * 1e3 for r in sel], [r[key] for r in sel], "o-", ms=3, label=label)
    for a, key in zip(ax, ("kappa1 (along the compression)", "kappa2 (across)")):
        a.set(xlabel="dL (mm)", ylabel=f"{key}, 1/m")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
