#!/usr/bin/env python3
"""Where a probe's time goes, and samples per minute, for the default structured cell.

One warm-started ray (15 samples to k = 150 1/m) per linear-solver strategy, in this process:
'lu' factors every Newton step, 'reuse' preconditions GMRES with the last factorization,
'frozen' runs modified Newton (refactoring only when the residual contracts slowly).
Reports the split into residual/energy assembly, Hessian assembly, PtAP, linear solves, line
search and post-processing, the per-sample cost in units of one factorization, and samples/min.

    docker/run python3 benchmarks/profile_probe.py

writes benchmarks/results/profile_probe.{md,json}.
"""
from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from fenics_hom.config import load
from fenics_hom.io import machine
from fenics_hom.probe import Probe

OUT = Path(__file__).parent / "results"
CELL = Path(__file__).parents[1] / "cells" / "structured.toml"


def one_ray(probe, theta=0.3, steps=15, kmax=150.0):
    xs, ks, its = [np.zeros(probe.n_free)], [0.0], 0
    t0 = time.perf_counter()
    for j in range(1, steps + 1):
        k = j * kmax / steps
        x0 = xs[-1] + (xs[-1] - xs[-2]) * (k - ks[-1]) / (ks[-1] - ks[-2]) if len(xs) > 1 \
            else xs[-1]
        r = probe.bend(k, theta, x0)
        xs.append(probe.state())
        ks.append(k)
        its += r.newton_iterations
    return time.perf_counter() - t0, its


def factorization_time(probe, n=5):
    from fenics_hom.solve import LinearSolver

    lu = LinearSolver(prefix="bench_factor_")
    A = probe.hessian()
    b = np.ones(A.getSize()[0])
    times = []
    for _ in range(n):
        A = probe.hessian()
        t = time.perf_counter()
        lu.solve(A, b)
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def main():
    OUT.mkdir(exist_ok=True)
    base = load(CELL)
    rows = {}
    for linear in ("lu", "reuse", "frozen"):
        cfg = base.with_updates(solver=dataclasses.replace(base.solver, linear=linear))
        probe = Probe(cfg)
        wall, its = one_ray(probe)
        t = dict(probe.timers)
        rows[linear] = {"wall_s": wall, "samples": 15, "newton_iterations": its,
                        "factorizations": probe.linear.factorizations,
                        "krylov_iterations": probe.linear.krylov_iterations,
                        "samples_per_minute": 15 * 60.0 / wall,
                        "timers_s": t, "setup_s": probe.setup_time,
                        "dofs": probe.prolongation.P.shape[0],
                        "reduced_dofs": probe.n_free}
        print(linear, rows[linear], file=sys.stderr, flush=True)
    tf = factorization_time(probe)
    info = {"machine": machine(), "cell": str(CELL.name), "factorization_s": tf, "rows": rows}
    (OUT / "profile_probe.json").write_text(json.dumps(info, indent=1))
    keys = ["assemble", "assemble_hessian", "ptap", "solve", "line_search", "postprocess"]
    md = [f"# Probe profile: default structured cell\n\nMachine: {info['machine']}\n",
          f"{rows['lu']['dofs']} dofs ({rows['lu']['reduced_dofs']} reduced); one MUMPS LDL^T "
          f"factorization of the reduced Hessian: {tf * 1e3:.0f} ms.  One ray of 15 "
          "warm-started samples to k = 150 1/m (theta = 0.3).\n",
          "| linear solver | wall (s) | samples/min | Newton its | factorizations | GMRES its | "
          "per sample / factorization | " + " | ".join(k + " (s)" for k in keys) + " |",
          "|---" * (7 + len(keys)) + "|"]
    for name, r in rows.items():
        per = r["wall_s"] / r["samples"] / tf
        md.append(f"| {name} | {r['wall_s']:.2f} | {r['samples_per_minute']:.0f} | "
                  f"{r['newton_iterations']} | {r['factorizations']} | {r['krylov_iterations']} | "
                  f"{per:.1f} | " + " | ".join(f"{r['timers_s'].get(k, 0.0):.2f}" for k in keys)
                  + " |")
    md += ["", "`assemble`: residual and energy assembly and reduction (P^T r); "
           "`assemble_hessian`: Jacobian assembly; `ptap`: P^T K P; `solve`: linear solves "
           "(factorization, triangular solves, GMRES); `line_search`: energy evaluations; "
           "`postprocess`: moments etc.", ""]
    (OUT / "profile_probe.md").write_text("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
