#!/usr/bin/env python3
"""The thick structured sheet, end to end: sweep -> dataset plots -> ParaView files -> neural
energy -> validation report.  Run from the repo root:  docker/run python3 scripts/structured.py

Every stage is resumable (the sweep picks up where it stopped) and writes under --out.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path


def sh(*cmd):
    print("+", " ".join(map(str, cmd)), file=sys.stderr, flush=True)
    subprocess.run([str(c) for c in cmd], check=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cell", default="cells/structured.toml")
    p.add_argument("--out", default="out/structured")
    p.add_argument("--ranks", type=int, default=os.cpu_count() or 1, help="MPI ranks of the sweep")
    p.add_argument("--quick", action="store_true", help="a small sweep and short training "
                   "(smoke run, minutes)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    exe = [sys.executable, "-m", "fenics_hom"]
    data = out / "bending.h5"
    sweep = ["sweep", args.cell, "--out", data]
    train = ["train", data, "--out", out / "model"]
    if args.quick:
        sweep += ["--angles", "4"]
        train += ["--epochs", "150", "--epochs-fine", "50"]
    mpi = ["mpirun", "-n", str(args.ranks)] if args.ranks > 1 else []
    sh(*mpi, *exe, *sweep)
    for k, theta in ((150, 0.0), (-150, 0.0), (150, 0.785398)):
        sh(*exe, "probe", args.cell, "--curvature", k, "--angle", theta,
           "--xdmf", out / "paraview" / f"k{k:+d}_theta{theta:.2f}")
    sh(*exe, *train)
    sh(*exe, "report", out / "model", data, "--out", out / "report")
    print(f"done: dataset {data}, ParaView files {out / 'paraview'}, model {out / 'model'}, "
          f"report {out / 'report' / 'report.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
