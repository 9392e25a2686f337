"""fenics-hom probe CELL.toml --curvature K --angle THETA [--json]: one uniaxial bending test."""
from __future__ import annotations

import sys
import time

from ._util import finite, print_json, stdout_to_stderr


def add_args(p):
    p.add_argument("cell", help="cell description (TOML)")
    p.add_argument("--curvature", type=finite, required=True, help="curvature k in 1/m (k > 0 "
                   "bends the sheet towards -z)")
    p.add_argument("--angle", type=finite, default=0.0, help="bending direction theta in rad "
                   "from the x axis (default 0)")
    p.add_argument("--fix-macro", action="store_true", help="keep the macro F = I instead of "
                   "relaxing it")
    p.add_argument("--xdmf", metavar="DIR", help="write the mapped cell to DIR/probe.xdmf")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("-v", "--verbose", action="store_true", help="Newton residuals on stderr")


def run(args) -> int:
    from ..config import load
    from ..solve import ConvergenceError

    cfg = load(args.cell)
    t0 = time.perf_counter()
    with stdout_to_stderr(args.json):
        from ..probe import Probe

        probe = Probe(cfg, fix_macro=args.fix_macro, verbose=args.verbose)
        err: str | None
        try:
            res = probe.bend(args.curvature, args.angle)
        except ConvergenceError as exc:
            err = str(exc)
        else:
            err = None
            if args.xdmf:
                from pathlib import Path

                from ..io import CellWriter

                w = CellWriter(probe, Path(args.xdmf) / "probe.xdmf")
                w.write(res)
                w.close()
    if err:
        print(f"fenics-hom probe: {err}", file=sys.stderr)
        if args.json:
            print_json({"error": err, "converged": False})
        return 3
    out = res.to_dict()
    out["wall_time_s"] = time.perf_counter() - t0
    out["solve_time_s"] = res.wall_time_s
    out["converged"] = True
    out["mesh"] = probe.cell.stats
    if args.json:
        print_json(out)
    else:
        m = res.moment
        print(f"psi = {res.energy_density:.8e} J/m^2\nm = ({m[0]:.8e}, {m[1]:.8e}, {m[2]:.8e}) N\n"
              f"macro F = {res.macro_F}\nNewton iterations {res.newton_iterations}, residual "
              f"{res.residual_norm:.3e} (relative {res.relative_residual:.2e}), {res.dofs} dofs, "
              f"{out['wall_time_s']:.2f} s")
    return 0
