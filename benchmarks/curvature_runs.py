"""Shared by the macro benchmarks: one homogenized compression case solved with each load
step's midpoint curvatures recorded (the fit compression.md reports)."""
from __future__ import annotations

import time


def run_curvatures(scene, model, native, comm):
    """(kappa by dL: {dL: (kappa1, kappa2)}, the problem, build seconds, solve seconds)."""
    from fenics_hom.experiments.compression import build, fit_curvatures

    tic = time.perf_counter()
    prob = build(scene, model, native, comm)
    built = time.perf_counter() - tic
    ks = {}

    def on_step(rec):
        dL = rec["load_factor"] * scene.compression
        f = fit_curvatures(prob.mid_surface(), scene.size, dL)
        ks[round(dL, 9)] = (f["kappa1"], f["kappa2"])

    tic = time.perf_counter()
    prob.solve(on_step=on_step, log=lambda m: None)
    return ks, prob, built, time.perf_counter() - tic
