#!/usr/bin/env python3
"""Is each converged load step of a compression case a minimum?  One case of a scene solved
through its load steps as `fenics-hom simulate` does (fenics_hom.macro.problem.step_loads,
the minimizing Newton), and at every converged state the Hessian of the free unknowns factored
once more by MUMPS's LDL^T, whose negative pivots count the negative eigenvalues (Sylvester's
law of inertia): 0 at a stable equilibrium, > 0 at a saddle.  The minimizing Newton shifts an
indefinite Hessian while it iterates, but once its shifted steps stall plain Newton finishes,
and plain Newton can converge to a saddle; this measures whether a case's states are minima.

    docker/run [mpirun -n N] python3 benchmarks/step_inertia.py --scene S --model LABEL
        [--case I] [--until LOAD_FACTOR] [--out DIR]

Writes benchmarks/results/step_inertia_<scene>_<model>_<case>[_nN].{json,md}: per converged
load step dL, kappa1 and kappa2 (the experiment's fit, compression.fit_curvatures), Newton
iterations and the negative pivots (the json adds each step's elapsed time, which nothing
compares).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


class Stop(Exception):
    """Raised from the step callback once the requested load factor is reached."""


def main(argv=None):
    from mpi4py import MPI

    from fenics_hom.experiments.compression import build, fit_curvatures, load
    from fenics_hom.io import atomic_write_text, machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", required=True)
    p.add_argument("--model", required=True, help="a [models] label of the scene")
    p.add_argument("--case", type=int, default=0, help="which of the scene's cases, from 0")
    p.add_argument("--until", type=float, default=1.0,
                   help="stop after the load step that reaches this load factor (0-1]")
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    if not 0.0 < a.until <= 1.0:
        p.error(f"--until {a.until}: a load factor in (0, 1]")
    scene, models, native, cases = load(a.scene)
    from scene_models import refuse_missing_models

    refuse_missing_models(p, a.scene, models, [a.model], "--model")
    if a.model not in models:
        p.error(f"--model {a.model}: the scene's [models] are {sorted(models)}")
    if not 0 <= a.case < len(cases):
        p.error(f"--case {a.case}: the scene has cases 0 to {len(cases) - 1}")
    comm = MPI.COMM_WORLD
    sc = cases[a.case][1]
    prob = build(sc, models[a.model], native, comm)
    rows: list[dict] = []
    tic = time.perf_counter()

    def on_step(rec):
        A = prob.hessian()         # at the converged state step_loads left the problem in
        prob.lu.factor(A)
        neg = prob.lu.negative_pivots()
        dL = rec["load_factor"] * sc.compression
        fit = fit_curvatures(prob.mid_surface(), sc.size, dL)
        rows.append({"load_factor": rec["load_factor"], "dL": dL,
                     "kappa1": fit["kappa1"], "kappa2": fit["kappa2"],
                     "newton_iterations": rec["newton_iterations"],
                     "negative_pivots": None if neg is None else int(neg),
                     "elapsed_s": time.perf_counter() - tic})
        if comm.rank == 0:
            print(f"dL = {dL * 1e3:6.2f} mm  kappa1 = {fit['kappa1']:8.3f}  kappa2 = "
                  f"{fit['kappa2']:7.3f} 1/m  {rec['newton_iterations']} Newton  negative "
                  f"pivots {neg}", flush=True)
        if rec["load_factor"] >= a.until - 1e-12:
            raise Stop

    try:
        prob.solve(on_step=on_step)
    except Stop:
        pass
    if comm.rank:
        return
    res = {"machine": machine(), "scene": a.scene, "model": a.model, "case": a.case,
           "case_label": cases[a.case][0], "ranks": comm.size, "rows": rows}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = (f"step_inertia_{Path(a.scene).stem}_{a.model}_{a.case}"
            + (f"_n{comm.size}" if comm.size > 1 else ""))
    atomic_write_text(out / f"{stem}.json", json.dumps(res, indent=1))
    lines = [f"# Negative pivots at each converged load step: `{a.scene}`, `{a.model}`, case "
             f"{a.case} ({cases[a.case][0]})", "",
             f"Written by `docker/run {'mpirun -n %d ' % comm.size if comm.size > 1 else ''}"
             f"python3 benchmarks/step_inertia.py --scene {a.scene} --model {a.model} --case "
             f"{a.case}{' --until %g' % a.until if a.until < 1 else ''}`; {comm.size} rank(s), "
             f"machine {res['machine']}.  0 negative pivots: a minimum; more: a saddle.", "",
             "| dL (mm) | kappa1 (1/m) | kappa2 (1/m) | Newton iterations | negative pivots |",
             "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['dL'] * 1e3:.2f} | {r['kappa1']:.3f} | {r['kappa2']:.3f} | "
                     f"{r['newton_iterations']} | {r['negative_pivots']} |")
    atomic_write_text(out / f"{stem}.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
