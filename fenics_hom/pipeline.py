"""One material, end to end: sweep [-> the sweep made consistent with the cell's in-plane
symmetries] -> ParaView files of a few bent cells -> neural energy ->
validation report [-> stretch sweep -> membrane energy] [-> macro experiments (scenes) run with
the networks trained here].  Each stage is a fenics-hom command run as a subprocess (the sweep under
mpirun), so every stage is resumable and can be rerun by hand from the printed command lines."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def sh(*cmd):
    print("+", " ".join(map(str, cmd)), file=sys.stderr, flush=True)
    subprocess.run([str(c) for c in cmd], check=True)


def add_args(p, cell: str, out: str):
    p.add_argument("--cell", default=cell)
    p.add_argument("--out", default=out)
    p.add_argument("--ranks", type=int, default=os.cpu_count() or 1, help="MPI ranks of the sweep")
    p.add_argument("--max-curvature", type=float, default=150.0, help="sweep range, 1/m")
    p.add_argument("--quick", action="store_true", help="a small sweep and short training "
                   "(smoke run, minutes)")


def run(args, xdmf_loads=((1.0, 0.0), (-1.0, 0.0), (1.0, 0.785398)), membrane=False,
        scenes=(), stretch_args=(), sweep_args=(), train_args=(), symmetry=()) -> int:
    """xdmf_loads: (fraction of the maximum curvature, angle) of the cells written for ParaView;
    membrane: also a stretch sweep and a membrane network; scenes: compression scenes run with
    this run's networks (paths, or (path, label) pairs: the [models] label whose model is
    replaced, "moment" by default; membrane_model replaced too with membrane=True);
    stretch_args, sweep_args, train_args: extra flags of the stretch sweep (e.g. a smaller
    --strain-step), of the bending sweep (--angles, --steps) and of the bending training;
    symmetry: the cell's in-plane symmetry operations (fenics_hom.symmetry), under which the
    sweep is symmetrized before training (each orbit on its lowest branch: `fenics-hom
    symmetrize`), so the network takes inputs invariant under them (nn/invariants.py)."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    exe = [sys.executable, "-m", "fenics_hom"]
    data = out / "bending.h5"
    sweep = ["sweep", args.cell, "--out", data, "--max-curvature", args.max_curvature]
    # training runs alone between the sweeps: its LM polish may use the cores (up to 4)
    threads = ["--threads", str(min(os.cpu_count() or 1, 4))]
    fitted = out / "bending_symmetric.h5" if symmetry else data      # what the network sees
    train = ["train", fitted, "--out", out / "model", *threads, *train_args]
    quick_train = ["--epochs", "50", "--polish-iterations", "20"]
    if args.quick:
        sweep += ["--angles", "4"]
        train += quick_train
    else:
        sweep += list(sweep_args)
    mpi = ["mpirun", "-n", str(args.ranks)] if args.ranks > 1 else []
    sh(*mpi, *exe, *sweep)
    if symmetry:
        sh(*exe, "symmetrize", data, "--out", fitted, "--operations", *symmetry)
    for frac, theta in xdmf_loads:
        k = frac * args.max_curvature
        sh(*exe, "probe", args.cell, "--curvature", k, "--angle", theta,
           "--xdmf", out / "paraview" / f"k{k:+.0f}_theta{theta:.2f}")
    sh(*exe, *train)
    sh(*exe, "report", out / "model", fitted, "--out", out / "report")
    done = [f"dataset {data}"] + ([f"symmetrized dataset {fitted}"] if symmetry else []) + [
            f"ParaView files {out / 'paraview'}", f"model {out / 'model'}",
            f"report {out / 'report' / 'report.md'}"]
    if membrane:
        stretch = out / "stretch.h5"
        sh(*mpi, *exe, "sweep", args.cell, "--mode", "stretch", "--out", stretch,
           *stretch_args, *(["--angles", "4"] if args.quick else []))
        sh(*exe, "train", stretch, "--out", out / "membrane", *threads,
           *(quick_train if args.quick else []))
        done.append(f"membrane model {out / 'membrane'}")
    for scene in scenes:
        scene, label = scene if isinstance(scene, tuple) else (scene, "moment")
        dest = out / Path(scene).stem
        sh(*mpi, *exe, "simulate", scene, "--out", dest, "--model", f"{label}={out / 'model'}",
           *(["--membrane-model", out / "membrane"] if membrane else []))
        done.append(f"experiment {dest}")
    print("done: " + ", ".join(done), file=sys.stderr)
    return 0


def main(cell: str, out: str, description: str, argv=None, *, membrane=False,
         scenes=(), stretch_args=(), sweep_args=(), train_args=(),
         max_curvature: float = 150.0, xdmf_loads=None, symmetry=()) -> int:
    """The whole command line of a material's script (scripts/<material>.py)."""
    import argparse

    p = argparse.ArgumentParser(description=description.splitlines()[0])
    add_args(p, cell, out)
    p.set_defaults(max_curvature=max_curvature)
    p.add_argument("--scene", action="append", default=None,
                   help="compression scene(s) to run with the trained networks (default: "
                        f"{', '.join(str(x) for x in scenes) or 'none'})")
    args = p.parse_args(argv)
    extra = {} if xdmf_loads is None else {"xdmf_loads": xdmf_loads}
    return run(args, membrane=membrane, scenes=args.scene if args.scene is not None else scenes,
               stretch_args=stretch_args, sweep_args=sweep_args, train_args=train_args,
               symmetry=symmetry, **extra)
