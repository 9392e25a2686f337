#!/usr/bin/env python3
"""What accuracy costs in time, for the trainer: samples, epochs, network width.

Synthetic data from an isotropic plate (E = 1 MPa, nu = 0.4, h = 4 mm; psi = 1/2 kappa.D kappa),
so the double-curvature truth is known.  One factor at a time around a base setting; for each:
training time, validation errors (max relative, energy and moment) and the max relative energy
error at biaxial states (principal curvatures up to 150 1/m, several directions) plus the
error in D12 (mean Hessian there).

    docker/run python3 benchmarks/nn_accuracy_vs_time.py [--quick]

writes benchmarks/results/nn_accuracy_vs_time.{md,json,png}.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from fenics_hom.io import machine
from fenics_hom.nn.data import load_bending
from fenics_hom.nn.model import evaluate
from fenics_hom.nn.synthetic import isotropic_D, make_dataset
from fenics_hom.nn.train import TrainSettings, train

OUT = Path(__file__).parent / "results"


def biaxial_points(kmax=150.0):
    pts = []
    for t in np.linspace(0, math.pi, 6, endpoint=False):
        c, s = math.cos(t), math.sin(t)
        for x1, x2 in ((1, 1), (0.8, -0.4), (-0.5, 0.9), (0.4, 0.2), (-0.7, -0.7)):
            x1, x2 = x1 * kmax, x2 * kmax
            pts.append([x1 * c * c + x2 * s * s, x1 * s * s + x2 * c * c, 2 * (x1 - x2) * c * s])
    return np.array(pts)


def one(D, angles, steps, epochs, width, tmp):
    path = Path(tmp) / f"syn_{angles}_{steps}.h5"
    if not path.exists():
        make_dataset(path, D, angles=angles, steps=steps)
    data = load_bending(path)
    s = TrainSettings(epochs=epochs, epochs_fine=epochs // 2, width=width, log_every=10**9)
    t0 = time.perf_counter()
    model, _, summary = train(data, s, log=lambda m: None)
    t = time.perf_counter() - t0
    kap = biaxial_points()
    phi, _, H = evaluate(model, kap)
    truth = 0.5 * np.einsum("ni,ij,nj->n", kap, D, kap)
    return {"samples": len(data), "epochs": epochs + epochs // 2, "width": width,
            "train_s": t, "val_energy_max": summary["validation"]["energy_max"],
            "val_moment_max": summary["validation"]["moment_max"],
            "biaxial_energy_max": float(np.max(np.abs(phi - truth) / truth)),
            "D12_error": float(abs(H[:, 0, 1].mean() - D[0, 1]) / D[0, 1])}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    OUT.mkdir(exist_ok=True)
    D = isotropic_D(1e6, 0.4, 4e-3)
    base = dict(angles=25, steps=15, epochs=400, width=32)
    grid = [base,
            {**base, "angles": 10, "steps": 6}, {**base, "angles": 15, "steps": 10},
            {**base, "epochs": 100}, {**base, "epochs": 1000},
            {**base, "width": 16}, {**base, "width": 64}]
    if args.quick:
        grid = [{**g, "epochs": max(20, g["epochs"] // 10)} for g in grid[:4]]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for g in grid:
            rows.append(one(D, g["angles"], g["steps"], g["epochs"], g["width"], tmp))
            print(rows[-1], file=sys.stderr, flush=True)
    info = {"machine": machine(), "rows": rows, "D": D.tolist()}
    (OUT / "nn_accuracy_vs_time.json").write_text(json.dumps(info, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for key, a, lab in (("val_moment_max", ax[0], "validation: max rel. moment error"),
                        ("biaxial_energy_max", ax[1], "biaxial: max rel. energy error")):
        for r in rows:
            a.loglog(r["train_s"], r[key], "o")
            a.annotate(f"n={r['samples']}, ep={r['epochs']}, w={r['width']}",
                       (r["train_s"], r[key]), fontsize=6)
        a.set(xlabel="training time (s)", ylabel=lab)
        a.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(OUT / "nn_accuracy_vs_time.png", dpi=120)
    md = [f"# Trainer accuracy vs time (moment variant, synthetic isotropic plate)\n\n"
          f"Machine: {info['machine']}\n",
          "| samples | epochs | width | train (s) | val energy max | val moment max | "
          "biaxial energy max | D12 error |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['samples']} | {r['epochs']} | {r['width']} | {r['train_s']:.0f} | "
                  f"{r['val_energy_max']:.2e} | {r['val_moment_max']:.2e} | "
                  f"{r['biaxial_energy_max']:.2e} | {r['D12_error']:.2e} |")
    md += ["", "![nn accuracy vs time](nn_accuracy_vs_time.png)", ""]
    (OUT / "nn_accuracy_vs_time.md").write_text("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
