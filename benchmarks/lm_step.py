#!/usr/bin/env python3
"""Where one Levenberg-Marquardt step of the default training spends its time (issue #11:
750 samples in <= 5 min on 2 cores).

The polish (fenics_hom/nn/lm.py) takes 300 Jacobians at the default (240 least-squares, then
3 Lawson rounds of 20), so its step is the training's cost.  For the first network of the
default training (built, not trained: the step's cost does not depend on the weights) on
each shipped 750-sample sweep and the scaled sheet's 8,320, this times, in one process,
best of REPEATS each:

- the Jacobian, both ways: reverse mode vmapped over the rows (torch.func, the general path
  and the baseline) and jacobian.py's rows (one Taylor-mode forward pass, one reverse pass,
  outer products), with the check that both agree;
- the Gram matrix J J^T (dsyrk, two threads), its Cholesky factorization (two threads) and
  one residual evaluation, the step's other parts.

    docker/run python3 benchmarks/lm_step.py

writes benchmarks/results/lm_step.{json,md}.  Run it with nothing else on the machine.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results"
REPEATS = 5
DATASETS = {"structured": "data/structured_bending.h5", "sandwich": "data/sandwich_bending.h5",
            "plate": "data/plate_bending.h5",
            # the scaled sheet's committed network's sweep: more rows than parameters, so
            # the polish's Gram matrix is J^T J
            "scaled (8,320 samples)": "data/scaled_bending_axes.h5"}


def best(f, repeats: int = REPEATS) -> tuple[float, object]:
    out, times = None, []
    for _ in range(repeats):
        t = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t)
    return min(times), out


def one(path: str) -> dict:
    import numpy as np
    import torch

    from fenics_hom.nn import train
    from fenics_hom.nn.data import load_bending, split
    from fenics_hom.nn.lm import _damped_solve, _gram
    from fenics_hom.nn.model import blas_threads

    torch.manual_seed(0)
    data = load_bending(ROOT / path)
    s = train.preset("default")
    tr, _ = split(len(data), s.validation, s.seed)
    model = train.build_model(data, s)
    objective = train._Objective(model, data, s)
    w = torch.ones(len(tr), 1 + train.objective_moment_rows(objective), dtype=torch.float64)
    row = {"samples": len(data), "training_samples": len(tr)}
    J = {}
    for fast in (False, True):
        residual, jacobian, flat, _ = train.lm_problem(model, objective, tr, s,
                                                 torch.Generator().manual_seed(1), 2, w,
                                                 fast_rows=fast)
        jacobian(flat)                          # first call: allocations, dispatch caches
        key = "jacobian_rows_s" if fast else "jacobian_vmap_s"
        row[key], J[fast] = best(lambda: jacobian(flat))
    row["rows_equal_vmap_rel"] = float((J[True] - J[False]).abs().max()
                                       / J[False].abs().max())
    Jt = J[True]
    row["jacobian_shape"] = list(Jt.shape)
    blas_threads(2)
    dual = Jt.shape[0] < Jt.shape[1]
    # into arrays kept from step to step, as the polish does (lm.levenberg_marquardt)
    n = min(Jt.shape)
    gram, work = np.zeros((n, n), order="F"), np.zeros((n, n), order="F")
    row["gram_s"], G = best(lambda: _gram(Jt, dual, gram))
    r = residual(flat).detach()
    rhs = (r if dual else Jt.T @ r).numpy()
    shift = 1e-3 * float(np.diagonal(G).mean())
    row["cholesky_solve_s"], _ = best(lambda: _damped_solve(G, shift, rhs, work))
    row["residual_s"], _ = best(lambda: residual(flat))
    blas_threads(1)
    # what first touching memory costs: filling an array of J's size freshly allocated,
    # against filling one already touched (the reason the polish keeps its arrays)
    row["fill_fresh_s"], _ = best(lambda: np.empty(tuple(Jt.shape)).fill(1.0))
    touched = np.ones(tuple(Jt.shape))
    row["fill_touched_s"], _ = best(lambda: touched.fill(1.0))
    row["jacobian_speedup"] = row["jacobian_vmap_s"] / row["jacobian_rows_s"]
    before = row["jacobian_vmap_s"] + row["gram_s"] + row["cholesky_solve_s"] + row["residual_s"]
    after = before - row["jacobian_vmap_s"] + row["jacobian_rows_s"]
    row["step_vmap_s"], row["step_rows_s"] = before, after
    row["step_speedup"] = before / after
    return row


def main(argv=None) -> int:
    import torch

    from fenics_hom.io import machine

    torch.set_num_threads(1)
    rows = {}
    for name, path in DATASETS.items():
        print(f"{name} ...", flush=True)
        rows[name] = one(path)
    OUT.mkdir(exist_ok=True)
    result = {"machine": machine(), "torch": torch.__version__, "repeats": REPEATS,
              "rows": rows}
    (OUT / "lm_step.json").write_text(json.dumps(result, indent=1))
    md = ["# One LM step of the default training, by part\n",
          "Written by `docker/run python3 benchmarks/lm_step.py`, alone on "
          f"{result['machine'].get('cpu')} ({result['machine'].get('cores')} cores), "
          f"{result['machine'].get('date')}, torch {result['torch']}.  Best of {REPEATS}, in "
          "seconds.  The Jacobian two ways in the same process (the vmapped reverse mode, the "
          "baseline, and jacobian.py's rows, into the array the polish keeps from step to "
          "step), then the step's other parts (Gram J J^T, Cholesky and solve, into kept "
          "arrays too, one residual); a step = Jacobian + Gram + Cholesky + residual (a "
          "rejected step adds a solve and a residual).  The host's speed varies by 10-20 % "
          "from one run to the next: compare within a row.  Last two columns: filling an "
          "array of J's size freshly allocated against one already touched (the page "
          "faults the kept arrays avoid).\n",
          "| dataset | J rows x params | J vmap | J rows | speed-up | rows = vmap (max rel) "
          "| Gram | Cholesky | residual | step before | step now | step speed-up | fill fresh "
          "| fill touched |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        md.append(f"| {name} | {r['jacobian_shape'][0]} x {r['jacobian_shape'][1]} | "
                  f"{r['jacobian_vmap_s']:.3f} | {r['jacobian_rows_s']:.3f} | "
                  f"{r['jacobian_speedup']:.1f}x | {r['rows_equal_vmap_rel']:.1e} | "
                  f"{r['gram_s']:.3f} | {r['cholesky_solve_s']:.3f} | {r['residual_s']:.3f} | "
                  f"{r['step_vmap_s']:.3f} | {r['step_rows_s']:.3f} | "
                  f"{r['step_speedup']:.2f}x | {r['fill_fresh_s']:.3f} | "
                  f"{r['fill_touched_s']:.3f} |")
    (OUT / "lm_step.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
