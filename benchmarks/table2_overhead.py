#!/usr/bin/env python3
"""What a Table 2 solve time holds besides the load steps' Newton solves.

A compression scene's cases are run by the experiment's own code
(`fenics_hom.experiments.compression.run`, into a scratch directory, so nothing is reused),
with three parts of each case's solve time (wall minus setup, what Table 2 compares) timed
apart by wrapping them, not by copying them:

- the load steps' converged Newton solves (each step record's own `wall_time_s`);
- the per-step callback: the curvature fit on the mid-surface, the range and contact reports,
  the XDMF step;
- the XDMF writer's construction (its function spaces and the mesh) and its close.

The rest is the stepping's own work around the solves (the residual scale and the energy at
every step, the predictor) and any failed attempts that were cut.  The ratio on the load
steps alone says how much of a Table 2 ratio is measuring and output rather than solving.

    docker/run [mpirun -n 2] python3 benchmarks/table2_overhead.py [--scene S] [--only L ...]

Writes benchmarks/results/table2_overhead_<scene name>[_nN].{md,json} (N: ranks when > 1)."""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def main(argv=None):
    from mpi4py import MPI

    from fenics_hom.config import ConfigError
    from fenics_hom.experiments import compression
    from fenics_hom.experiments.compression_output import reference_label, solve_time
    from fenics_hom.io import machine
    from fenics_hom.macro import output, problem

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_structured.toml")
    p.add_argument("--only", nargs="+", metavar="LABEL", help="[models] labels to run")
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    try:
        scene, models, _, _ = compression.load(a.scene)
    except ConfigError as e:
        p.error(str(e))

    parts: list[dict] = []        # one per case, in the order the cases run

    def timed(fn, key):
        def wrapper(*args, **kw):
            tic = time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                parts[-1][key] += time.perf_counter() - tic
        return wrapper

    writer_init, writer_close = output.StepWriter.__init__, output.StepWriter.close

    def init(self, *args, **kw):                 # a case's writer opens before its solve
        parts.append({"steps_s": 0.0, "callback_s": 0.0, "writer_s": 0.0})
        timed(writer_init, "writer_s")(self, *args, **kw)

    step_loads = problem.step_loads

    def stepping(prob, x0=None, log=None, on_step=None):
        records = step_loads(prob, x0, log=log,
                             on_step=on_step and timed(on_step, "callback_s"))
        parts[-1]["steps_s"] += sum(r["wall_time_s"] for r in records)
        return records

    output.StepWriter.__init__ = init
    output.StepWriter.close = timed(writer_close, "writer_s")
    problem.step_loads = stepping
    try:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = comm.bcast(tmp, root=0)
            try:
                _, timing = compression.run(a.scene, Path(tmp) / "run", only=a.only)
            except ConfigError as e:
                p.error(str(e))
    finally:
        output.StepWriter.__init__, output.StepWriter.close = writer_init, writer_close
        problem.step_loads = step_loads
    # the slowest rank's part, as a case's wall time is the slowest rank's to finish
    parts = [{k: comm.allreduce(v, op=MPI.MAX) for k, v in d.items()} for d in parts]
    if comm.rank:
        return
    cases = []
    for (key, t), d in zip(timing.items(), parts):
        solve = solve_time(t)
        cases.append({"case": key, "model": t["model"], "width": t["width"],
                      "ranks": t["ranks"], "solve_s": solve, **d,
                      "rest_s": solve - d["steps_s"] - d["callback_s"] - d["writer_s"]})
    ref = reference_label(models)
    for c in cases:
        base = next((r for r in cases if r["model"] == ref and r["width"] == c["width"]), None)
        c["ratio"] = c["ratio_steps"] = None
        if base is not None and c is not base:
            c["ratio"] = base["solve_s"] / c["solve_s"]
            c["ratio_steps"] = base["steps_s"] / c["steps_s"]
    write(a, comm.size, scene.name, machine(), cases)


def write(a, ranks: int, name: str, info: dict, cases: list[dict]) -> None:
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    tag = f"_n{ranks}" if ranks > 1 else ""
    stem = out / f"table2_overhead_{name.removeprefix('compression-')}{tag}"
    stem.with_suffix(".json").write_text(json.dumps(
        {"machine": info, "scene": a.scene, "ranks": ranks, "cases": cases}, indent=1))

    def x(v):
        return "-" if v is None else f"{v:.1f}x"

    lines = ["# What a Table 2 solve time holds besides the load steps\n",
             f"Scene `{a.scene}`, {ranks} rank(s), machine {info}.  Written by `docker/run "
             f"{'mpirun -n %d ' % ranks if ranks > 1 else ''}python3 "
             "benchmarks/table2_overhead.py --scene "
             f"{a.scene}{' --only ' + ' '.join(a.only) if a.only else ''}`.  solve: wall minus "
             "setup, what Table 2 compares; load steps: the converged Newton solves; callback: "
             "the per-step curvature fit, reports and XDMF step; writer: the XDMF file's "
             "construction and close; rest: the stepping's residual scales and energies and "
             "any failed attempts.  Times in seconds, the slowest rank's.\n",
             "| case | solve | load steps | callback | writer | rest | load steps / solve "
             "| ratio (Table 2) | ratio on the load steps |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c in cases:
        lines.append(f"| {c['case']} | {c['solve_s']:.2f} | {c['steps_s']:.2f} | "
                     f"{c['callback_s']:.2f} | {c['writer_s']:.2f} | {c['rest_s']:.2f} | "
                     f"{100 * c['steps_s'] / c['solve_s']:.0f} % | {x(c['ratio'])} | "
                     f"{x(c['ratio_steps'])} |")
    stem.with_suffix(".md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
