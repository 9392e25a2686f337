#!/usr/bin/env python3
"""Can a small smooth map carry the scaled sheet's relaxed mid-plane strain?  (issue #13: the
coupling the full-contact kappa1 gap points to, benchmarks/results/scaled_midplane.md.)

The `coupled` sheet evaluates its membrane network at eps - C kappa, C the tangent at rest of
the bending sweep's relaxed strain eps*(kappa) (nn/data.py relaxed_strain_map).  Along the
closing axis eps* is 0.44 C kappa before contact and 5.6 C kappa at -25 1/m: a coupling
through eps* itself needs a map that follows its saturation and its rise at contact onset.
This study fits tanh networks kappa -> eps* (two hidden layers of WIDTHS units, inputs and
outputs scaled by their largest magnitudes, eps*(0) = 0 by subtracting the value at rest,
L-BFGS on the mean squared error, float64, seed 0) to every sample of the sweep and reports
their errors beside the linear map's, over all samples and along the closing axis: the
accuracy such a coupling would start from, and what it costs to fit.

    docker/run python3 benchmarks/scaled_relaxed_strain.py

writes benchmarks/results/scaled_relaxed_strain.{json,md}.
"""
from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
OUT = Path(__file__).parent / "results"
DATA = ROOT / "data" / "scaled_bending_axes.h5"
WIDTHS = (8, 16, 32)
ITERATIONS = 3000


def fit(K: np.ndarray, E: np.ndarray, width: int):
    """A 3-width-width-3 tanh network fitted to E(K); returns its predictions and fit time."""
    import torch

    torch.manual_seed(0)
    ks, es = np.abs(K).max(), np.abs(E).max()
    X, Y = torch.tensor(K / ks), torch.tensor(E / es)
    net = torch.nn.Sequential(torch.nn.Linear(3, width), torch.nn.Tanh(),
                              torch.nn.Linear(width, width), torch.nn.Tanh(),
                              torch.nn.Linear(width, 3)).double()
    zero = torch.zeros(1, 3, dtype=torch.float64)

    def g(x):
        return net(x) - net(zero)

    opt = torch.optim.LBFGS(net.parameters(), max_iter=ITERATIONS, tolerance_grad=1e-12,
                            tolerance_change=1e-15, history_size=50,
                            line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = ((g(X) - Y) ** 2).mean()
        loss.backward()
        return loss

    tic = time.perf_counter()
    opt.step(closure)
    with torch.no_grad():
        return g(X).numpy() * es, time.perf_counter() - tic


def errors(P: np.ndarray, E: np.ndarray) -> dict:
    d = P - E
    return {"max": np.abs(d).max(axis=0).tolist(),
            "rms": np.sqrt((d ** 2).mean(axis=0)).tolist()}


def main() -> int:
    import h5py

    from fenics_hom.nn.data import relaxed_strain_map

    tic = time.perf_counter()
    with h5py.File(DATA, "r") as f:
        g = f["samples"]
        K, E = g["curvature"][()], g["green_strain"][()]
        k, a, ray = g["curvature_magnitude"][()], g["angle"][()], g["ray"][()]
    axis = np.flatnonzero((np.abs(a) < 1e-12) & (ray >= 200) & (k < 0))
    axis = axis[np.argsort(-k[axis])]
    C = relaxed_strain_map(DATA)
    fits = {"linear C kappa": {"pred": K @ C.T, "time_s": 0.0}}
    for w in WIDTHS:
        P, t = fit(K, E, w)
        fits[f"tanh {w}x{w}"] = {"pred": P, "time_s": t}
        print(f"width {w}: {t:.0f} s", file=sys.stderr, flush=True)
    rows = {name: {"all": errors(f["pred"], E), "axis": errors(f["pred"][axis], E[axis]),
                   "fit_time_s": f["time_s"]} for name, f in fits.items()}
    axis_table = [{"k": float(k[i]), "E11": float(E[i, 0]),
                   **{name: float(f["pred"][i, 0]) for name, f in fits.items()}}
                  for i in axis]
    result = {"rows": rows, "axis": axis_table, "samples": int(len(K)),
              "largest_strain": np.abs(E).max(axis=0).tolist(),
              "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
              "wall_time_s": time.perf_counter() - tic}
    OUT.mkdir(exist_ok=True)
    (OUT / "scaled_relaxed_strain.json").write_text(json.dumps(result, indent=1))

    def trio(v):
        return " / ".join(f"{x:.2e}" for x in v)

    lines = ["# The scaled sheet's relaxed strain: how well small maps carry it", "",
             f"Written by `docker/run python3 benchmarks/scaled_relaxed_strain.py` "
             f"({result['machine']}, {result['wall_time_s']:.0f} s).  `{DATA.name}`, "
             f"{len(K):,} samples; largest |E11| / |E22| / |2 E12| "
             f"{trio(result['largest_strain'])}.  Errors of each map kappa -> eps* against "
             "the sweep's `green_strain` (E11 / E22 / 2 E12): over all samples and on the "
             "closing side of the lattice axis (the compressed strips' direction).", "",
             "| map | fit (s) | all: max | all: rms | axis: max | axis: rms |",
             "|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['fit_time_s']:.0f} | {trio(r['all']['max'])} | "
                     f"{trio(r['all']['rms'])} | {trio(r['axis']['max'])} | "
                     f"{trio(r['axis']['rms'])} |")
    lines += ["", "E11 along the closing axis (every fourth sample):", "",
              "| k (1/m) | sweep | " + " | ".join(fits) + " |",
              "|---|---|" + "---|" * len(fits)]
    for r in axis_table[::4]:
        lines.append(f"| {r['k']:g} | {r['E11']:.3e} | "
                     + " | ".join(f"{r[name]:.3e}" for name in fits) + " |")
    (OUT / "scaled_relaxed_strain.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
