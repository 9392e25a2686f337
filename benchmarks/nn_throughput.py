#!/usr/bin/env python3
"""Batched evaluation of a trained energy (Phi, dPhi/dkappa, Hessian) at many points: the export
path for the macro simulator.  Points per second for several batch sizes, torch threads = 1,
autograd against the forward sweep in the same process.

    docker/run python3 benchmarks/nn_throughput.py [MODEL_DIR]

writes benchmarks/results/nn_throughput.{md,json}.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from fenics_hom.io import machine
from fenics_hom.nn.model import EnergyMLP, evaluate
from fenics_hom.nn.train import load_model

OUT = Path(__file__).parent / "results"


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    torch.set_num_threads(1)
    if argv:
        model, _ = load_model(argv[0])
    else:
        torch.manual_seed(0)
        model = EnergyMLP(32, 4, 1.5, 0.03)
    rows = []
    rng = np.random.default_rng(0)
    methods = ["autograd"] + (["forward"] if not model.convex else [])
    for n in (1_000, 10_000, 100_000):
        kap = rng.uniform(-150, 150, size=(n, 3))
        for hess in (False, True):
            base = None
            for method in methods:
                evaluate(model, kap[:100], hessian=hess, method=method)
                times = []
                for _ in range(5):          # the median of five: other jobs may share the cores
                    t = time.perf_counter()
                    evaluate(model, kap, hessian=hess, method=method)
                    times.append(time.perf_counter() - t)
                dt = float(np.median(times))
                base = base or dt
                rows.append({"points": n, "hessian": hess, "method": method, "seconds": dt,
                             "points_per_s": n / dt, "speedup_vs_autograd": base / dt})
                print(rows[-1], file=sys.stderr)
    OUT.mkdir(exist_ok=True)
    info = {"machine": machine(), "rows": rows}
    (OUT / "nn_throughput.json").write_text(json.dumps(info, indent=1))
    md = [f"# Batched network evaluation\n\nMachine: {info['machine']}, torch threads 1; "
          "model: " + (argv[0] if argv else "a random 32 x 4 network") + ".  method: autograd "
          "(reverse passes, one per Hessian column) or forward (nn/model.py "
          "forward_derivatives: one forward and one backward sweep, the Hessian from the "
          "layers' Jacobians); `evaluate`'s default takes forward for Hessians, autograd for "
          "gradients.  Median of five runs.\n",
          "| points | with Hessian | method | time (s) | points/s | speed-up vs autograd |",
          "|---|---|---|---|---|---|"]
    md += [f"| {r['points']} | {r['hessian']} | {r['method']} | {r['seconds']:.4f} | "
           f"{r['points_per_s']:.3g} | {r['speedup_vs_autograd']:.2f}x |" for r in rows]
    (OUT / "nn_throughput.md").write_text("\n".join(md) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
