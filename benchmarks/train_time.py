#!/usr/bin/env python3
"""What the default training costs, alone on this machine's two cores (issue #11: 750 samples
in <= 5 min on 2 cores; the paper's Sec. 4.2: about 15 min on a laptop).

Each shipped 750-sample bending sweep is trained once, one after another, with the command a
user runs (`fenics-hom train DATA --out DIR`, no flags: on this two-core machine its
polish takes both cores, as `--threads 2`, given explicitly here), into a scratch
directory: the committed models are not touched.  Beside each time: the validation maxima of
this run and of the committed model (trained earlier, often two at a time on one thread each,
docs/table1.md), so a reader sees that the time was not bought with fit.

    docker/run python3 benchmarks/train_time.py [--only NAME ...]

writes benchmarks/results/train_time.{json,md} after every training (a killed run keeps the
finished rows and resumes with the rest).  Run it with nothing else on the machine.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results"
BUDGET_S = 300.0

# name -> (dataset, the committed model trained from it with the default)
RUNS = {
    "structured": ("data/structured_bending.h5", "models/structured-moment"),
    "sandwich": ("data/sandwich_bending.h5", "models/sandwich-moment"),
    "bimaterial": ("data/bimaterial_bending.h5", "models/bimaterial-moment"),
    "rods": ("data/rods_bending.h5", "models/rods-moment"),
    "plate": ("data/plate_bending.h5", "models/plate-moment"),
}


def train_once(data: str, out: Path) -> dict:
    cmd = [sys.executable, "-m", "fenics_hom", "train", data, "--out", str(out),
           "--threads", "2"]
    print("+", " ".join(cmd), file=sys.stderr, flush=True)
    t = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    meta = json.loads((out / "model.json").read_text())
    return {"wall_s": wall, "train_time_s": meta["train_time_s"],
            "samples": meta["data"]["samples"], "validation": meta["errors"]["validation"]}


def committed(model_dir: str) -> dict:
    meta = json.loads((ROOT / model_dir / "model.json").read_text())
    return {"validation": meta["errors"]["validation"], "train_time_s": meta["train_time_s"],
            "threads": meta.get("threads")}


def calibrate() -> dict:
    """This machine's speed at the two things a training spends its time on, so times taken
    on different machines can be compared: dense float64 products on two threads (the
    polish's J J^T and Cholesky) and small-network forward/backward passes on one (Adam and
    the Jacobian rows).  Best of three each."""
    import numpy as np
    import torch

    torch.set_num_threads(2)
    a = torch.rand(2000, 2000, dtype=torch.float64)
    best = min(_timed(lambda: a @ a) for _ in range(3))
    torch.set_num_threads(1)
    net = torch.nn.Sequential(*(torch.nn.Linear(32, 32) for _ in range(4)))
    x = torch.rand(32, 32)

    def passes():
        for _ in range(500):
            net(x).sum().backward()
    small = min(_timed(passes) for _ in range(3))
    return {"dgemm_gflops_2_threads": float(2 * 2000**3 / best / 1e9),
            "small_mlp_passes_per_s": float(500 / small), "numpy": np.__version__,
            "torch": torch.__version__}


def revision() -> str:
    """The commit the library ran from ("+changes": with uncommitted edits to fenics_hom/)."""
    def git(*a):
        return subprocess.run(["git", "-C", str(ROOT), *a], capture_output=True, text=True,
                              check=False).stdout.strip()
    rev = git("rev-parse", "--short", "HEAD") or "unknown"
    return rev + ("+changes" if git("status", "--porcelain", "--", "fenics_hom") else "")


def _timed(f) -> float:
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def write(rows: dict, earlier: list) -> None:
    """Each row carries the machine it ran on and that machine's calibration (rows of one
    file can come from different machines: a rerun with --only replaces its rows alone, and
    the rows it replaced are kept in `earlier`, listed after the current ones)."""
    OUT.mkdir(exist_ok=True)
    (OUT / "train_time.json").write_text(json.dumps({"rows": rows, "earlier": earlier},
                                                    indent=1))
    md = ["# The default training's cost, alone on two cores\n",
          "Written by `docker/run python3 benchmarks/train_time.py [--only NAME ...]`; "
          "nothing else running.  Each row: `fenics-hom train DATA --out DIR --threads 2` "
          "(the default, no other flags); train = the trainer's own clock (model.json "
          "`train_time_s`), wall = the whole command with its imports.  Budget (issue #11): "
          "750 samples in 300 s.  Validation maxima (energy / moment) of this run beside the "
          "committed model's.  Machine: the row's, with its speed measured before the "
          "training (float64 dgemm on two threads, GFLOP/s; forward/backward passes a second "
          "of a 4 x 32 MLP on a batch of 32 on one thread); code: the commit trained with.\n",
          "| dataset | samples | train (s) | wall (s) | within 300 s | val energy / moment "
          "(this run) | committed model (its train time, threads) | machine | dgemm GFLOP/s, "
          "MLP passes/s | date | code |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    listed = list(rows.items()) + [(f"{r['name']} (earlier run)", r) for r in earlier]
    for name, r in listed:
        v, c = r["validation"], r["committed"]
        cv = c["validation"]
        m = r["machine"]
        cal = m["calibration"]
        md.append(f"| {name} | {r['samples']} | {r['train_time_s']:.0f} | {r['wall_s']:.0f} | "
                  f"{'yes' if r['train_time_s'] <= BUDGET_S else 'no'} | "
                  f"{100 * v['energy_max']:.4f} % / {100 * v['moment_max']:.4f} % | "
                  f"{100 * cv['energy_max']:.4f} % / {100 * cv['moment_max']:.4f} % "
                  f"({c['train_time_s']:.0f} s, {c['threads']} thr) | "
                  f"{m.get('cpu')}, {m.get('cores')} cores, torch {cal['torch']} | "
                  f"{cal['dgemm_gflops_2_threads']:.1f}, {cal['small_mlp_passes_per_s']:.0f} | "
                  f"{m.get('date')} | {r.get('code', '-')} |")
    (OUT / "train_time.md").write_text("\n".join(md) + "\n")


def main(argv=None) -> int:
    from fenics_hom.io import machine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=sorted(RUNS))
    args = ap.parse_args(argv)
    path = OUT / "train_time.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    rows, earlier = old.get("rows", {}), old.get("earlier", [])
    here = {**machine(), "calibration": calibrate()}
    code = revision()
    for name in args.only or RUNS:
        if name in rows and not args.only:
            continue                       # resume: finished rows are kept
        data, model_dir = RUNS[name]
        with tempfile.TemporaryDirectory() as tmp:
            r = train_once(data, Path(tmp) / name)
        r["committed"] = committed(model_dir)
        r["machine"] = here
        r["code"] = code
        if name in rows:
            earlier.append({"name": name, **rows[name]})
        rows[name] = r
        write(rows, earlier)
        print(f"{name}: {r['train_time_s']:.0f} s", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
