"""fenics-hom sweep CELL.toml --out DATA.h5: a bending (or stretch) sweep, resumable, MPI-aware."""
from __future__ import annotations

from ._util import finite, print_json, stdout_to_stderr


def add_args(p):
    p.add_argument("cell", help="cell description (TOML)")
    p.add_argument("--out", required=True, help="HDF5 dataset to write (resumed if present)")
    p.add_argument("--mode", choices=("bending", "stretch"), default="bending")
    p.add_argument("--angles", type=int, help="directions in [0, pi) (bending 25, stretch 20)")
    p.add_argument("--max-curvature", type=finite, default=150.0, help="bending: |k| max, 1/m")
    p.add_argument("--angle-offset", type=finite, default=0.0,
                   help="bending: rays at (i + offset) pi / angles, 0 <= offset < 1 (0.5 keeps "
                   "them off the lattice's symmetry lines)")
    p.add_argument("--extra-angles", type=finite, nargs="+", default=[], metavar="DEG",
                   help="bending: more rays at these directions (degrees in [0, 180)), after "
                   "the regular ones; added to a finished sweep's --out they extend it")
    p.add_argument("--steps", type=int, help="bending: steps per sign (15); stretch: tension "
                   "steps (16; compressions are half)")
    p.add_argument("--strain-step", type=finite, default=0.01, help="stretch: step of s")
    p.add_argument("--free-edge", action="store_true",
                   help="stretch: also uniaxial-stress rays (the lateral stretch relaxed to "
                   "zero lateral force, as at a sheet's free edges), in the uniaxial steps")
    p.add_argument("--fix-macro", action="store_true", help="bending with F = I (baselines)")
    p.add_argument("--xdmf", metavar="DIR", help="write every ray's mapped cells to DIR")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.add_argument("-v", "--verbose", action="store_true", help="Newton residuals on stderr")


def run(args) -> int:
    from pathlib import Path

    from ..config import ConfigError, load
    from ..sweep import bending_plan, run_sweep, stretch_plan

    cfg = load(args.cell)
    if args.mode == "bending" and args.free_edge:
        raise ConfigError("sweep: --free-edge is for stretch sweeps")
    if args.mode != "bending" and args.extra_angles:
        raise ConfigError("sweep: --extra-angles is for bending sweeps (a stretch sweep's rays "
                          "are set by --angles)")
    # the mode's defaults where a flag is not given (an explicit 0 is refused, not defaulted)
    bending = args.mode == "bending"
    angles = (25 if bending else 20) if args.angles is None else args.angles
    n = (15 if bending else 16) if args.steps is None else args.steps
    for flag, value in (("--angles", angles), ("--steps", n)):
        if value < 1:
            raise ConfigError(f"{args.cell}: sweep {flag} = {value}: must be >= 1")
    if bending:
        plan = bending_plan(angles, args.max_curvature, n, args.angle_offset,
                            tuple(args.extra_angles))
    else:
        if not args.strain_step > 0:
            raise ConfigError(f"{args.cell}: sweep --strain-step = {args.strain_step}: must be "
                              "> 0")
        plan = stretch_plan(angles, args.strain_step, n, max(1, n // 2), max(1, angles // 2),
                            free_edge=args.free_edge)
    with stdout_to_stderr(args.json):
        summary = run_sweep(cfg, args.out, plan, fix_macro=args.fix_macro, xdmf_dir=args.xdmf,
                            verbose=args.verbose, config_text=Path(args.cell).read_text())
    if args.json and summary:
        print_json(summary)
    return 0
