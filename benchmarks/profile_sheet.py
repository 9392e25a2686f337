#!/usr/bin/env python3
"""Where a homogenized sheet's solve goes: one compression case (a scene's first width, one
model) solved under cProfile, its time split into the networks' evaluations at the quadrature
points (energy and moments after each state update; with the Hessians before each Jacobian),
the Jacobian's assembly, the residual's, the linear solves and the rest (Newton's and the load
stepping's own Python, output excluded: the experiment's XDMF writer is not attached here).

    docker/run [mpirun -n N] python3 benchmarks/profile_sheet.py [--scene S] [--model LABEL]
        [--case I] [--out DIR]

Writes benchmarks/results/profile_sheet.{md,json} (profile_sheet_nN.* on N ranks; another scene,
model or case: profile_sheet_<scene>[_<model>][_caseI][_nN].*); run it
alone (the shares are what it measures, and another job on the machine changes them).
"""
from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import time
from pathlib import Path


def cumulative(stats: pstats.Stats, name: str) -> float:
    return sum(v[3] for (f, line, fn), v in stats.stats.items() if fn == name)  # type: ignore


def calls(stats: pstats.Stats, name: str) -> int:
    return sum(v[1] for (f, line, fn), v in stats.stats.items() if fn == name)  # type: ignore


def main(argv=None):
    from mpi4py import MPI

    from scene_models import refuse_missing_models

    from fenics_hom.experiments.compression import build, load
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_structured.toml")
    p.add_argument("--model", default="moment", help="a [models] label of a sheet model")
    p.add_argument("--case", type=int, default=0,
                   help="which of the scene's cases (widths or sizes, from 0)")
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    scene, models, native, cases = load(a.scene)
    if not 0 <= a.case < len(cases):
        p.error(f"--case {a.case}: the scene has cases 0 to {len(cases) - 1}")
    if a.model not in models:
        p.error(f"--model {a.model}: not a [models] label of {a.scene} ({', '.join(models)})")
    # load() checks only cell files (the command line may replace a network entry)
    refuse_missing_models(p, a.scene, models, [a.model])
    comm = MPI.COMM_WORLD
    prob = build(cases[a.case][1], models[a.model], native, comm)
    prof = cProfile.Profile()
    tic = time.perf_counter()
    prof.enable()
    records = prob.solve()
    prof.disable()
    total = time.perf_counter() - tic
    st = pstats.Stats(prof)
    hess = cumulative(st, "forward_derivatives")
    parts = {"network, with Hessians": hess,
             "network, energy and moments": cumulative(st, "update_network") - hess,
             "Jacobian assembly": cumulative(st, "assemble_matrix_mat"),
             "residual assembly": cumulative(st, "assemble_vector"),
             "linear solves (MUMPS)": cumulative(st, "_solve")}
    parts["the rest (Newton, load steps, energies)"] = total - sum(parts.values())
    res = {"machine": machine(), "scene": a.scene, "model": a.model,
           "case": a.case, "width": cases[a.case][1].size[1], "ranks": comm.size,
           "unknowns": prob.n_unknowns(), "solve_s": total,
           "newton_iterations": sum(r["newton_iterations"] for r in records),
           "load_steps": len(records), "parts_s": parts,
           # the networks' passes (each network's evaluations; those with tangents run the
           # forward sweep, the others autograd)
           "network_passes": calls(st, "evaluate"),
           "network_passes_with_hessians": calls(st, "forward_derivatives")}
    if comm.rank:        # the shares are rank 0's (the ranks hold equal parts of the sheet)
        return
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    default = p.get_default("scene")
    # the default scene's files keep their names; another scene's, model's or case's are named
    # by them
    stem = ("profile_sheet" + ("" if a.scene == default else f"_{Path(a.scene).stem}")
            + ("" if a.model == p.get_default("model") else f"_{a.model}")
            + (f"_case{a.case}" if a.case else "") + (f"_n{comm.size}" if comm.size > 1 else ""))
    (out / f"{stem}.json").write_text(json.dumps(res, indent=1))
    lines = ["# Where the homogenized sheet's solve goes", "",
             f"Scene `{a.scene}`, case {a.case} (width {res['width'] * 1e3:.1f} mm), model "
             f"`{a.model}`: {res['unknowns']} unknowns, {res['load_steps']} load steps, "
             f"{res['newton_iterations']} Newton iterations, {res['network_passes']} network "
             f"passes ({res['network_passes_with_hessians']} with Hessians), {total:.2f} s "
             "under cProfile, "
             f"{comm.size} rank(s) (rank 0's profile); machine {res['machine']}.  Written by "
             f"`docker/run {'mpirun -n %d ' % comm.size if comm.size > 1 else ''}python3 "
             f"benchmarks/profile_sheet.py{'' if a.scene == default else ' --scene ' + a.scene}"
             f"{'' if a.model == p.get_default('model') else ' --model ' + a.model}"
             f"{' --case %d' % a.case if a.case else ''}`.", "",
             "| part | s | share |", "|---|---|---|"]
    for k, v in parts.items():
        lines.append(f"| {k} | {v:.2f} | {v / total:.0%} |")
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
