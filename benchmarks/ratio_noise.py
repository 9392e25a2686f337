#!/usr/bin/env python3
"""How much a Table 2 ratio moves between repeats on this machine: one compression case's
native sample and homogenized sheet solved alternately, several times, in one process (the
same code, the same ranks), each solve timed as the compression experiment times it (the
load steps, without the setup), less the experiment's per-step measuring and XDMF output (a
few per cent of a case's solve: benchmarks/table2_overhead.py).

    docker/run [mpirun -n 2] python3 benchmarks/ratio_noise.py [--scene S] [--case I]
        [--models native moment] [--repeat 3]

Writes benchmarks/results/ratio_noise[_<scene>][_caseI][_<REFERENCE>_vs_<MODEL>][_nN].{md,json}
(another scene, case or models than the default: named by them; N: the number of ranks when
> 1)."""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def main(argv=None):
    from mpi4py import MPI

    from scene_models import refuse_missing_models

    from fenics_hom.experiments.compression import build, load
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_structured.toml")
    p.add_argument("--case", type=int, default=0)
    p.add_argument("--models", nargs=2, default=["native", "moment"],
                   metavar=("REFERENCE", "MODEL"))
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    scene, models, native, cases = load(a.scene)
    refuse_missing_models(p, a.scene, models, a.models, "--models")
    suffix, case = cases[a.case]
    runs = []
    for i in range(a.repeat):
        run = {"repeat": i}
        for label in a.models:
            prob = build(case, models[label], native, comm)
            prob.log = lambda msg: None
            comm.barrier()
            tic = time.perf_counter()
            records = prob.solve()
            run[label] = {"solve_s": comm.allreduce(time.perf_counter() - tic, op=MPI.MAX),
                          "newton_iterations": sum(r["newton_iterations"] for r in records)}
            del prob
        run["ratio"] = run[a.models[0]]["solve_s"] / run[a.models[1]]["solve_s"]
        runs.append(run)
        if comm.rank == 0:
            print(run, flush=True)
    if comm.rank:
        return
    info = machine()
    # the default scene's, case's and models' files keep their names; another's are named by
    # them
    tag = (("" if a.scene == p.get_default("scene") else f"_{Path(a.scene).stem}")
           + (f"_case{a.case}" if a.case else "")
           + ("" if a.models == p.get_default("models") else "_" + "_vs_".join(a.models))
           + (f"_n{comm.size}" if comm.size > 1 else ""))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"ratio_noise{tag}.json").write_text(json.dumps(
        {"machine": info, "scene": a.scene, "case": suffix or a.case, "ranks": comm.size,
         "runs": runs}, indent=1))
    ref, mod = a.models
    lines = ["# Repeats of one Table 2 ratio\n",
             f"Scene `{a.scene}`, case {suffix or a.case}, {comm.size} rank(s), machine {info}; "
             f"'{ref}' and '{mod}' solved alternately, each solve's load steps timed (slowest "
             "rank).  Written by `docker/run "
             f"{'mpirun -n %d ' % comm.size if comm.size > 1 else ''}python3 "
             f"benchmarks/ratio_noise.py --scene {a.scene} --case {a.case} --models "
             f"{' '.join(a.models)} --repeat {a.repeat}`.\n",
             f"| repeat | {ref} (s) | Newton | {mod} (s) | Newton | ratio |",
             "|---|---|---|---|---|---|"]
    for r in runs:
        lines.append(f"| {r['repeat']} | {r[ref]['solve_s']:.2f} | {r[ref]['newton_iterations']} "
                     f"| {r[mod]['solve_s']:.3f} | {r[mod]['newton_iterations']} | "
                     f"{r['ratio']:.1f}x |")
    ratios = [r["ratio"] for r in runs]
    lines.append(f"\nRatio from {min(ratios):.1f}x to {max(ratios):.1f}x "
                 f"({(max(ratios) / min(ratios) - 1):.0%} apart).")
    (out / f"ratio_noise{tag}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
