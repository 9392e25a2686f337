#!/usr/bin/env python3
"""Is the scaled sheet's fit limited by its data next to the lattice axes in full contact?
(issue #11: the scaled row of Table 1.)

Both committed scaled networks have their largest errors within a few degrees of the lattice
axes at -17 to -25 1/m, where the sweep crosses between contact branches
(`benchmarks/results/scaled_branches.md`), so the energy as sampled has a kink or a jump in
the direction there.  This study trains two networks alike with the default (batch 128, as
the pipeline) on a fifth of the offset sweep that keeps its rays next to the axes (the
directions i with i mod 10 in {0, 9}, 0.9 deg from each axis: the "offset" set of
`benchmarks/scaled_axis_rays.py`), one on that set ("all") and one without its samples
within EXCLUDE_DEG of a lattice axis at k <= K_CONTACT ("no axis contact"), and compares
both on the samples they share and on the excluded ones.  If the excluded samples are what
holds the fit back, the second network is much tighter on the shared samples.  (Every fifth
ray, as `nn_fidelity.py`'s scaled rows, would not do: its closing rays lie 4.5 deg and more
from the axes.)

    docker/run python3 benchmarks/scaled_kink.py

writes benchmarks/results/scaled_kink.{json,md}; the two trainings run at once, one thread
each (models in out/scaled_kink/, not committed).
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
OUT = Path(__file__).parent / "results"
WORK = ROOT / "out" / "scaled_kink"
DATA = ROOT / "data" / "scaled_bending_offset.h5"
DIRECTIONS = 100            # the sweep's regular directions; ray = 2 i (k > 0), 2 i + 1
EXCLUDE_DEG = 3.0           # degrees from the nearest lattice axis
K_CONTACT = -17.0           # 1/m: contact onset along the axes (scaled_axis.md)
FLAGS = ("--batch-size", "128", "--threads", "1")


def masks(f) -> tuple[np.ndarray, np.ndarray]:
    """(kept by the fifth of the directions, near an axis in full contact), per sample."""
    ray = f["samples/ray"][()]
    direction = ray // 2
    angle = np.degrees(f["samples/angle"][()]) % 90.0
    k = f["samples/curvature_magnitude"][()]       # signed: k < 0 closes
    near = (np.minimum(angle, 90.0 - angle) < EXCLUDE_DEG) & (k <= K_CONTACT)
    return (direction < DIRECTIONS) & np.isin(direction % 10, (0, 9)), near


def subset(dst: Path, keep: np.ndarray) -> int:
    """The samples of DATA where `keep`, written to `dst` (atomically)."""
    from fenics_hom.io import read_dataset, write_dataset

    cols, attrs, _ = read_dataset(DATA)
    write_dataset(dst, {name: v[keep] for name, v in cols.items()}, attrs)
    return int(keep.sum())


def errors(model_dir: Path, sel: np.ndarray) -> dict:
    from fenics_hom.nn.data import load_bending
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.train import load_model

    data = load_bending(DATA)
    model, _ = load_model(model_dir)
    phi, m, _ = evaluate(model, data.curvature[sel], hessian=False)
    e = np.abs(phi - data.energy[sel]) / data.energy[sel]
    mm = np.linalg.norm(m - data.moment[sel], axis=1) / np.linalg.norm(data.moment[sel], axis=1)
    return {"energy_max": float(e.max()), "moment_max": float(mm.max()),
            "energy_mean": float(e.mean()), "moment_mean": float(mm.mean()),
            "samples": int(sel.sum())}


def main() -> int:
    import h5py

    tic = time.perf_counter()
    WORK.mkdir(parents=True, exist_ok=True)
    with h5py.File(DATA, "r") as f:
        fifth, near = masks(f)
    sets = {"all": fifth, "no axis contact": fifth & ~near}
    procs, info = {}, {}
    for name, keep in sets.items():
        slug = name.replace(" ", "-")
        data, model = WORK / f"{slug}.h5", WORK / f"model-{slug}"
        info[name] = {"samples": subset(data, keep) if not data.exists() else int(keep.sum())}
        if not (model / "model.json").exists():
            procs[name] = subprocess.Popen(
                [sys.executable, "-m", "fenics_hom", "train", str(data), "--out", str(model),
                 *FLAGS], stdout=open(WORK / f"train-{slug}.log", "w"),
                stderr=subprocess.STDOUT)
    for name, p in procs.items():
        if p.wait() != 0:
            print(f"training {name} failed: see {WORK}", file=sys.stderr)
            return 3
    shared, excluded = fifth & ~near, fifth & near
    rows = {}
    for name in sets:
        model = WORK / f"model-{name.replace(' ', '-')}"
        meta = json.loads((model / "model.json").read_text())
        rows[name] = {**info[name], "train_time_s": meta["train_time_s"],
                      "validation": meta["errors"]["validation"],
                      "shared": errors(model, shared), "excluded": errors(model, excluded)}
    result = {"rows": rows, "exclude_deg": EXCLUDE_DEG, "k_contact": K_CONTACT,
              "machine": f"{platform.processor() or platform.machine()}, "
                         f"{os.cpu_count()} cores", "wall_time_s": time.perf_counter() - tic}
    OUT.mkdir(exist_ok=True)
    (OUT / "scaled_kink.json").write_text(json.dumps(result, indent=1))

    def pair(d, kind="max"):
        return f"{100 * d['energy_' + kind]:.2f} % / {100 * d['moment_' + kind]:.2f} %"

    lines = ["# The scaled sheet's fit without its samples next to the axes in full contact", "",
             f"Written by `docker/run python3 benchmarks/scaled_kink.py` ({result['machine']}, "
             f"{result['wall_time_s']:.0f} s, both trainings at once on one thread each).  "
             "The directions i mod 10 in {0, 9} of `data/scaled_bending_offset.h5` (0.9 deg "
             "from each axis), the default training at batch 128; 'no axis contact' leaves "
             f"out its samples within {EXCLUDE_DEG:g} deg of a lattice axis at k <= "
             f"{K_CONTACT:g} 1/m.  Errors |Phi - psi| / psi and |dPhi/dk - m| / |m|, energy / "
             "moment; 'shared': the samples both were trained or validated on; 'excluded': "
             "the left-out ones.", "",
             "| network | samples | train (s) | validation max (own split) | shared: max | "
             "shared: mean | excluded: max | excluded: mean |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['samples']} | {r['train_time_s']:.0f} | "
                     f"{pair(r['validation'])} | {pair(r['shared'])} | "
                     f"{pair(r['shared'], 'mean')} | {pair(r['excluded'])} | "
                     f"{pair(r['excluded'], 'mean')} |")
    (OUT / "scaled_kink.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
