"""fenics-hom command line: one module per subcommand, each with add_args(parser) and run(args)."""
from __future__ import annotations

import argparse
import importlib
import os
import sys

# Parallelism is by MPI ranks (one cell, or one share of a distributed mesh, per rank).  BLAS
# and MUMPS threads on top of that oversubscribe the cores as soon as two jobs share a machine
# (measured on two cores: a structured sweep beside another sweep ran at 43 samples/min with the
# libraries' default of a thread per core, 225 with one).  Set before numpy and PETSc load;
# an OMP_NUM_THREADS of the user's wins.  The trainer sets its own threads (--threads).
os.environ.setdefault("OMP_NUM_THREADS", "1")

SUBCOMMANDS = {
    "probe": "one periodic bending test of a unit cell",
    "sweep": "a bending (or stretch) sweep of a unit cell into an HDF5 dataset",
    "symmetrize": "a bending sweep made consistent with the cell's in-plane symmetries",
    "train": "fit a neural energy density to a sweep dataset",
    "energy": "evaluate a trained energy density, its moments and Hessian",
    "report": "validation errors and plots of a trained model against a dataset",
    "synthetic": "write a synthetic sweep dataset from a closed-form energy",
    "simulate": "run a macro-scale scene (TOML) and write its steps and XDMF",
    "info": "the environment (versions, MUMPS, BLAS, MPI), for bug reports",
}


def main(argv=None) -> int:
    from .info import _version

    parser = argparse.ArgumentParser(prog="fenics-hom", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"fenics-hom {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, help_text in SUBCOMMANDS.items():
        mod = importlib.import_module(f"fenics_hom.cli.{name}")
        p = sub.add_parser(name, help=help_text, description=help_text)
        mod.add_args(p)
        p.set_defaults(_module=mod)
    args = parser.parse_args(argv)
    from ..config import ConfigError
    from ..solve import ConvergenceError

    try:
        return int(args._module.run(args) or 0)
    except ConfigError as exc:
        print(f"fenics-hom {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ConvergenceError as exc:      # anywhere, also inside experiments: exit 3
        print(f"fenics-hom {args.command}: {exc}", file=sys.stderr)
        if getattr(args, "json", False):
            from ._util import print_json

            print_json({"error": str(exc), "converged": False})
        return 3


if __name__ == "__main__":
    sys.exit(main())
