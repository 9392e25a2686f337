"""Linear solvers for native-scale samples: MUMPS (Cholesky) against GMRES/CG + GAMG with the
rigid-body near-nullspace, one Hessian of a tiled structured sheet (10-node tets).

    docker/run python3 benchmarks/native_solver.py [--periods 3] [--size 0.0015] [--layers 2]

The same Hessian (the stiffness at rest, symmetric positive definite) and a random right-hand
side are solved by both; times are ratios against MUMPS in the same process.  Writes
benchmarks/results/native_solver.{md,json}.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main(argv=None):
    from mpi4py import MPI

    from fenics_hom.config import load
    from fenics_hom.io import machine
    from fenics_hom.macro.native import native_cell_sample
    from fenics_hom.macro.scene import parse
    from fenics_hom.solve import LinearSolver

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--periods", type=int, default=3)
    p.add_argument("--size", type=float, default=0.0015)
    p.add_argument("--layers", type=int, default=2)
    p.add_argument("--out", default="benchmarks/results/native_solver")
    p.add_argument("--gmres", action="store_true", help="also GMRES + GAMG (minutes more)")
    a = p.parse_args(argv)
    sc = parse({"scene": {"effects": ["membrane", "bending"]},
                "geometry": {"size": [0.09306, a.periods * 0.010746], "mesh_size": 0.005},
                "material": {"thickness": 0.004, "youngs_modulus": 1e6},
                "boundary": {"pinned": ["left", "right"]}}, "benchmark")
    cell = load("cells/structured.toml")
    rows = []
    cases = [("mumps", None), ("gamg-cg", "cg")] + ([("gamg-gmres", "gmres")] if a.gmres else [])
    for name, ksp in cases:
        solver = "mumps" if ksp is None else "gamg"
        s = native_cell_sample(sc, cell, mesh_size=a.size, layers=a.layers, solver=solver)
        if ksp is not None:
            from fenics_hom.macro.native import SOLVERS

            s.lu = LinearSolver(prefix=f"bench_{name}_",
                                options={**SOLVERS["gamg"], "ksp_type": ksp}, comm=s.comm)
        s.update(np.zeros(len(s.free)))
        b = np.random.default_rng(0).standard_normal(len(s.free))
        A = s.hessian()
        tic = time.perf_counter()
        try:
            x = s.lu.solve(A, b)
            ok = True
        except RuntimeError:
            x, ok = None, False
        t = time.perf_counter() - tic
        its = s.lu.ksp.getIterationNumber()
        res = float(np.linalg.norm(_matvec(A, x) - b) / np.linalg.norm(b)) if ok else float("nan")
        rows.append({**s.stats, "solver": name, "converged": ok, "time_s": t,
                     "iterations": its, "relative_residual": res})
        print(rows[-1], flush=True)
    base = rows[0]["time_s"]
    for r in rows:
        r["time_vs_mumps"] = r["time_s"] / base
    info = machine()
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps({"machine": info, "rows": rows}, indent=1))
    lines = [f"# Native-sample linear solvers\n\nMachine: {info}. Structured sheet, "
             f"{a.periods} periods wide, {a.size * 1e3:g} mm, {a.layers} layers, "
             f"{rows[0]['unknowns']} unknowns, {MPI.COMM_WORLD.size} rank(s); ksp_rtol 1e-6 "
             "for the Krylov solvers (3000 iterations at most; PETSc's default test, on the "
             "preconditioned residual); 'residual' is the true |A x - b| / |b|.\n",
             "| solver | converged | iterations | time (s) | time / MUMPS | residual |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {r['solver']} | {r['converged']} | {r['iterations']} | {r['time_s']:.2f} | "
              f"{r['time_vs_mumps']:.1f} | {r['relative_residual']:.1e} |" for r in rows]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")


def _matvec(A, x):
    y, v = A.createVecs()
    v.array[:] = x
    A.mult(v, y)
    return y.array.copy()


if __name__ == "__main__":
    main()
