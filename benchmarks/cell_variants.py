"""Which property of a cell sets a compression scene's gap between its native sample and a
sheet model?  The scene's cell-based models (default: `native` and the `laminate` closed form)
are run for the scene's own cell and for variant cell files that change one property each;
the table gives both models' kappa1, kappa2 at every load step and the sheet's kappa2 error
against native, per cell.  A property the sheet's theory does not see (e.g. a core's
transverse shear moduli, absent from Kirchhoff lamination theory) that moves the gap is a
cause of it.

    docker/run mpirun -n 2 python3 benchmarks/cell_variants.py \
        [--scene scenes/compression_sandwich.toml] [--labels native laminate] \
        [--cells cells/sandwich.toml benchmarks/cells/sandwich_core_linear.toml \
                 benchmarks/cells/sandwich_core_shear10.toml ...shear100.toml] [--resume]

Every label must be a `PREFIX:CELL.toml` model of the scene ([models] native = "native:...",
laminate = "laminate:..."); its cell is replaced by each --cells file.  The tables are
rewritten after every run; --resume keeps the runs already in the JSON.  Writes
benchmarks/results/cell_variants_<scene>.{md,json}.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
from pathlib import Path

DEFAULT_CELLS = ["cells/sandwich.toml", "benchmarks/cells/sandwich_core_linear.toml",
                 "benchmarks/cells/sandwich_core_shear10.toml",
                 "benchmarks/cells/sandwich_core_shear100.toml"]


def main(argv=None):
    from mpi4py import MPI

    from curvature_runs import run_curvatures

    from fenics_hom.experiments.compression import CELL_MODELS, load, split_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_sandwich.toml")
    p.add_argument("--labels", nargs="+", default=["native", "laminate"],
                   help="[models] labels of cell models; the first is the reference")
    p.add_argument("--cells", nargs="+", default=DEFAULT_CELLS)
    p.add_argument("--resume", action="store_true", help="keep the runs already written")
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    scene, models, native, cases = load(a.scene)
    prefixes = {}
    for label in a.labels:
        prefix, _ = split_model(str(models.get(label, "")))
        if label not in models or prefix not in CELL_MODELS:
            raise SystemExit(f"{a.scene}: [models] {label!r} is not a PREFIX:CELL.toml model "
                             f"(prefixes {sorted(CELL_MODELS)})")
        prefixes[label] = prefix
    for cell in a.cells:
        if not Path(cell).exists():
            raise SystemExit(f"--cells {cell}: no such file")
    path = Path(a.out) / f"cell_variants_{Path(a.scene).stem}.json"
    runs = json.loads(path.read_text())["runs"] if a.resume and path.exists() else []
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    for suffix, case in cases:
        for cell in a.cells:
            for label in a.labels:
                if any((r["case"], r["cell"], r["model"]) == (suffix, cell, label)
                       for r in runs):
                    continue
                ks, prob, _, solve = run_curvatures(case, f"{prefixes[label]}:{cell}", native,
                                                    MPI.COMM_WORLD)
                runs.append({"case": suffix, "width": case.size[1], "cell": cell,
                             "model": label, "unknowns": prob.n_unknowns(), "solve_s": solve,
                             "ranks": MPI.COMM_WORLD.size,
                             "load_average": os.getloadavg()[0], "commit": commit,
                             "kappa": {f"{d:.9g}": list(k) for d, k in sorted(ks.items())}})
                if MPI.COMM_WORLD.rank == 0:
                    print({k: v for k, v in runs[-1].items() if k != "kappa"}, flush=True)
                    _write(a, runs)
                del prob


def _write(a, runs) -> None:
    from fenics_hom.io import atomic_write_text, machine

    ref_label, info = a.labels[0], machine()
    lines = [f"# Cell variants in `{a.scene}`\n\nWritten by `benchmarks/cell_variants.py`; "
             f"machine {info}.  kappa1 / kappa2 (1/m) of each model at every load step, for "
             f"each cell file, and each model's kappa2 error against `{ref_label}` of the "
             "same cell (|dk2| / |k2|).  Solve times exclude setup.\n"]
    for case in dict.fromkeys(r["case"] for r in runs):
        for cell in dict.fromkeys(r["cell"] for r in runs if r["case"] == case):
            got = {r["model"]: r for r in runs if (r["case"], r["cell"]) == (case, cell)}
            labels = [m for m in a.labels if m in got]
            lines += [f"## `{cell}`{f' (case {case})' if case else ''}", "",
                      "| dL (mm) | " + " | ".join(labels) + " | "
                      + " | ".join(f"err {m}" for m in labels[1:]) + " |",
                      "|---|" + "---|" * (2 * len(labels) - 1)]
            steps = sorted(set.intersection(*(set(got[m]["kappa"]) for m in labels)),
                           key=float)
            for d in steps:
                ks = [got[m]["kappa"][d] for m in labels]
                errs = ([f"{100 * abs(k[1] - ks[0][1]) / abs(ks[0][1]):.1f} %"
                         for k in ks[1:]] if ref_label in got else [])
                lines.append(f"| {1e3 * float(d):.1f} | "
                             + " | ".join(f"{k[0]:.3f} / {k[1]:.3f}" for k in ks) + " | "
                             + " | ".join(errs) + " |")
            lines += ["", "Solve (s): " + ", ".join(
                f"{m} {got[m]['solve_s']:.1f} ({got[m]['unknowns']} unknowns, "
                f"{got[m]['ranks']} ranks)" for m in labels), ""]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"cell_variants_{Path(a.scene).stem}"
    atomic_write_text(out / f"{stem}.json", json.dumps(
        {"machine": info, "scene": a.scene, "labels": a.labels, "runs": runs}, indent=1))
    atomic_write_text(out / f"{stem}.md", "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
