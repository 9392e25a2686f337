#!/usr/bin/env python3
"""Where the homogenized sheet's Jacobian assembly goes: its cell integrals (the networks'
tangents at the quadrature points, membrane and bending) against its interior-facet integrals
(the C0 interior penalty's rotation jump and averaged moment), compiled and assembled apart,
on a compression scene's first case at several mesh sizes.

    docker/run python3 benchmarks/sheet_assembly.py [--scene S] [--model LABEL]
        [--sizes 0.008 0.004] [--repeat 5]

Writes benchmarks/results/sheet_assembly.{md,json}.  Times per assembly (mean of --repeat),
one rank, the state: the scene's first guess with the networks' tangents evaluated there.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path


def main(argv=None):
    from mpi4py import MPI

    import ufl
    from dolfinx.fem.petsc import assemble_matrix, create_matrix

    from fenics_hom.experiments.compression import build, load
    from fenics_hom.forms import jit
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_structured.toml")
    p.add_argument("--model", default="moment", help="a [models] label of a sheet model")
    p.add_argument("--sizes", nargs="+", type=float, default=[0.008, 0.004])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    scene, models, native, cases = load(a.scene)
    from scene_models import refuse_missing_models

    refuse_missing_models(p, a.scene, models, [a.model], "--model")
    case = cases[0][1]
    rows = []
    for h in a.sizes:
        prob = build(replace(case, mesh_size=h), models[a.model], native, MPI.COMM_WORLD)
        prob.update(prob.initial_guess())
        prob.model.update_network(hessian=True)
        row = {"mesh_size": h, "unknowns": prob.n_unknowns(),
               "cells": prob.mesh.topology.index_map(2).size_local,
               "facets": prob.mesh.topology.index_map(1).size_local}
        for kind in ("cell", "interior_facet"):
            form = jit.form(ufl.Form(prob.model.J.integrals_by_type(kind)))
            A = create_matrix(form)
            tic = time.perf_counter()
            for _ in range(a.repeat):
                A.zeroEntries()
                assemble_matrix(A, form)
                A.assemble()
            row[f"{kind}_s"] = (time.perf_counter() - tic) / a.repeat
            A.destroy()
        rows.append(row)
        print(row, flush=True)
    info = machine()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sheet_assembly.json").write_text(json.dumps(
        {"machine": info, "scene": a.scene, "model": a.model, "rows": rows}, indent=1))
    lines = [f"# The homogenized sheet's Jacobian: cell vs interior-facet integrals\n\n"
             f"Scene `{a.scene}` (first case), model `{a.model}`, machine {info}; seconds per "
             f"assembly (mean of {a.repeat}), one rank.  Written by "
             "`docker/run python3 benchmarks/sheet_assembly.py`.\n",
             "| mesh size (mm) | unknowns | cells | edges | cell integrals (s) | "
             "interior facets (s) | facet share |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        tot = r["cell_s"] + r["interior_facet_s"]
        lines.append(f"| {r['mesh_size'] * 1e3:g} | {r['unknowns']} | {r['cells']} | "
                     f"{r['facets']} | {r['cell_s']:.4f} | {r['interior_facet_s']:.4f} | "
                     f"{r['interior_facet_s'] / tot:.2f} |")
    (out / "sheet_assembly.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
