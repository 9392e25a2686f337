#!/usr/bin/env python3
"""What the C compiler flags of the forms (forms/jit.py: COMPILE_ARGS) cost and buy: the
compile time (cold, a fresh cache directory each) and the assembly time of the residual and
the Jacobian, for the homogenized sheet and the native sample of a compression scene's first
case, with FFCx's default flags, with ours and with ours at -O2.

    docker/run python3 benchmarks/jit_flags.py [--scene S] [--repeat 10]

Writes benchmarks/results/jit_flags.{md,json}; one rank, both flag sets in one process, the
same states (each problem's first guess).  Round-off: the two flag sets' Jacobians are
compared entry by entry (max |difference| over max |entry|)."""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

DEFAULT = ["-O2", "-g0"]      # FFCx's and dolfinx's own default


def _time(f, repeat):
    f()
    best = float("inf")
    for _ in range(repeat):
        tic = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - tic)
    return best


def main(argv=None):
    from mpi4py import MPI

    from dolfinx import fem
    from dolfinx.fem.petsc import assemble_matrix, assemble_vector, create_matrix

    from fenics_hom.experiments.compression import build, load
    from fenics_hom.forms import jit
    from fenics_hom.forms.jit import COMPILE_ARGS
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_structured.toml")
    p.add_argument("--models", nargs="+", default=["moment", "native"])
    p.add_argument("--repeat", type=int, default=10)
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    scene, models, native, cases = load(a.scene)
    from scene_models import refuse_missing_models

    refuse_missing_models(p, a.scene, models, a.models, "--models")
    case = cases[0][1]
    rows = []
    compiled, plain_form = [], jit.form

    def recording_form(f, *args, **kw):      # the UFL forms a problem compiles, in order
        compiled.append(f)
        return plain_form(f, *args, **kw)

    for label in a.models:
        jit.form = recording_form
        prob = build(case, models[label], native, MPI.COMM_WORLD)
        jit.form = plain_form
        prob.update(prob.initial_guess())
        prob._before_hessian()              # a sheet's network tangents at that state
        ufl_forms = compiled[-2:]            # the residual and the Jacobian
        mats = []
        o2 = ["-O2"] + [f for f in COMPILE_ARGS if f != "-O3"]
        for name, args in (("default", DEFAULT), ("ours", COMPILE_ARGS), ("ours at -O2", o2)):
            with tempfile.TemporaryDirectory() as cache:
                tic = time.perf_counter()
                R, J = (fem.form(f, jit_options={"cffi_extra_compile_args": args,
                                                 "cache_dir": cache}) for f in ufl_forms)
                compile_s = time.perf_counter() - tic
            A = create_matrix(J)

            def jac(A=A, J=J):
                A.zeroEntries()
                assemble_matrix(A, J)
                A.assemble()

            def res(R=R):
                assemble_vector(R).destroy()

            row = {"model": label, "flags": name, "compile_args": args,
                   "unknowns": prob.n_unknowns(), "compile_s": compile_s,
                   "residual_s": _time(res, a.repeat), "jacobian_s": _time(jac, a.repeat)}
            jac()
            mats.append(A)
            rows.append(row)
            print(row, flush=True)
        for r, M in zip(rows[-2:], mats[1:]):
            D = mats[0].copy()
            D.axpy(-1.0, M)
            r["jacobian_rel_difference"] = D.norm(3) / mats[0].norm(3)   # max norms
            D.destroy()
        for M in mats:
            M.destroy()
        del prob
    info = machine()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "jit_flags.json").write_text(json.dumps(
        {"machine": info, "scene": a.scene, "rows": rows}, indent=1))
    lines = ["# The forms' compiler flags: compile and assembly time\n",
             f"Scene `{a.scene}` (first case), machine {info}; assembly: best of {a.repeat}, "
             "one rank; compile: cold, residual and Jacobian together.  Written by "
             "`docker/run python3 benchmarks/jit_flags.py`.  Ours: "
             f"`{' '.join(COMPILE_ARGS)}` (forms/jit.py); default: `{' '.join(DEFAULT)}`.\n",
             "| model | unknowns | flags | compile (s) | residual (ms) | Jacobian (ms) | "
             "Jacobian vs default | max entry difference / max entry |",
             "|---|---|---|---|---|---|---|---|"]
    base = {}
    for r in rows:
        b = base.setdefault(r["model"], r)
        diff = r.get("jacobian_rel_difference")
        lines.append(f"| {r['model']} | {r['unknowns']} | {r['flags']} | {r['compile_s']:.1f} | "
                     f"{1e3 * r['residual_s']:.2f} | {1e3 * r['jacobian_s']:.2f} | "
                     f"{r['jacobian_s'] / b['jacobian_s']:.2f} | "
                     f"{'' if diff is None else f'{diff:.1e}'} |")
    (out / "jit_flags.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
