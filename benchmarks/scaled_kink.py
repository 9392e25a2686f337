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

A third network ("lowest branch") keeps every sample but replaces each excluded one by the
lowest equilibrium known at its curvature: the homogenized energy is the minimum over the
fluctuations (paper Eq. 1), and from -20 1/m on the lattice axis's own state, continued
sideways in angle to 0.9 deg, lies below the sweep's sample there
(`benchmarks/scaled_branches.py`, whose JSON this reads: run it first).  Its images under the
square cell's symmetries (fenics_hom.symmetry) give the other three rays 0.9 deg from an axis.
If the branch crossing is what holds the fit back, this network is tight on the shared
samples and on its own replaced ones.

A fourth ("lowest orbit") also takes, in each orbit of samples under those symmetries, the
lowest member's state for all of them (fenics_hom.symmetry.symmetrize): the mirrored rays
89.1 and 179.1 deg reached branches below the axis state continued to 0.9 deg, so the
continuation alone leaves the four rays next to an axis on different branches.  A fifth
("lowest orbit where branched") does so only for the orbits whose rays reached more than one
branch, and keeps the others as solved (the image average moves every sample by the mesh's
asymmetry).

Two more train on the "lowest orbit" set with inputs invariant under the square's
symmetries (nn/invariants.py: `fenics-hom train --symmetry square`), so the fit cannot leave
the symmetry the set now has: "lowest orbit, invariants" with plain squares, and "lowest
orbit, invariants with corners" with the squares rounded at KINK (`--kink`): the lowest
branch's energy is a minimum of mirror-image branches, which has a corner on each mirror line,
and rounded absolute values can follow it where smooth squares cannot.

    docker/run python3 benchmarks/scaled_branches.py     # once, for the third network
    docker/run python3 benchmarks/scaled_kink.py [--only NAME ...]

--only trains and reports the named networks and keeps the other rows of the last run's
JSON as they were (each row says which run, commit and date it is from).

writes benchmarks/results/scaled_kink.{json,md}; the trainings run at once, one thread each
(models in out/scaled_kink/, not committed; a trained one is kept).
"""
from __future__ import annotations

import json
import math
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
BRANCHES = OUT / "scaled_branches.json"     # the axis state continued sideways
DIRECTIONS = 100            # the sweep's regular directions; ray = 2 i (k > 0), 2 i + 1
EXCLUDE_DEG = 3.0           # degrees from the nearest lattice axis
K_CONTACT = -17.0           # 1/m: contact onset along the axes (scaled_axis.md)
ORBIT = 4                   # rays per orbit of the kept directions (none lies on a mirror)
FLAGS = ("--batch-size", "128", "--threads", "1")
# network input units (|k| / 25 1/m): the near-axis rays' twist component at 0.9 deg is
# 0.03 |k| / 25, 0.025 at -20 1/m, so the corner is rounded well inside the nearest samples
KINK = 0.005
# network -> (the set it is trained on, its flags beyond FLAGS)
NETWORKS = {"all": ("all", ()), "no axis contact": ("no axis contact", ()),
            "lowest branch": ("lowest branch", ()), "lowest orbit": ("lowest orbit", ()),
            "lowest orbit where branched": ("lowest orbit where branched", ()),
            "lowest orbit, invariants": ("lowest orbit", ("--symmetry", "square", "--kink", "0")),
            "lowest orbit, invariants with corners": (
                "lowest orbit", ("--symmetry", "square", "--kink", str(KINK)))}


def masks(f) -> tuple[np.ndarray, np.ndarray]:
    """(kept by the fifth of the directions, near an axis in full contact), per sample."""
    ray = f["samples/ray"][()]
    direction = ray // 2
    angle = np.degrees(f["samples/angle"][()]) % 90.0
    k = f["samples/curvature_magnitude"][()]       # signed: k < 0 closes
    near = (np.minimum(angle, 90.0 - angle) < EXCLUDE_DEG) & (k <= K_CONTACT)
    return (direction < DIRECTIONS) & np.isin(direction % 10, (0, 9)), near


def subset(dst: Path, cols: dict, attrs: dict, keep: np.ndarray) -> int:
    """The samples of `cols` where `keep`, written to `dst` (atomically)."""
    from fenics_hom.io import write_dataset

    write_dataset(dst, {name: v[keep] for name, v in cols.items()}, attrs)
    return int(keep.sum())


def lowest_branch(cols: dict, near: np.ndarray) -> tuple[dict, int]:
    """`cols` with each sample where `near` replaced by the lattice axis's branch continued to
    its direction and curvature (BRANCHES: 0 deg -> 0.9 deg, and its images under the square's
    symmetries), where that branch's energy is lower; returns (columns, samples replaced)."""
    from fenics_hom.symmetry import angle_image, group, voigt_image

    rows = _branch_rows()
    out = {name: v.copy() for name, v in cols.items()}
    angle = np.degrees(cols["angle"])
    replaced = 0
    for r in rows:
        c = r["targets"].get("0.9") if r["source_deg"] == 0.0 else None
        if c is None:
            continue
        for Q in group(("mirror", "quarter")):
            a = math.degrees(angle_image(Q, math.radians(0.9)))
            at = np.flatnonzero(near & np.isclose(angle, a, atol=1e-6)
                                & np.isclose(cols["curvature_magnitude"], r["k"], atol=1e-9))
            for i in at:
                kap = voigt_image(Q, np.array(c["curvature"]))
                if not np.allclose(kap, cols["curvature"][i], rtol=1e-9, atol=1e-9):
                    raise ValueError(f"{BRANCHES}: the image of the 0.9 deg state at k "
                                     f"{r['k']:g} is not the sample's curvature at {a:g} deg")
                if c["psi"] < cols["energy_density"][i]:
                    out["energy_density"][i] = c["psi"]
                    out["moment_conjugate"][i] = voigt_image(Q, np.array(c["m"]))
                    replaced += 1
    return out, replaced


def lowest_orbit(cols: dict, keep: np.ndarray, only_branched: bool = False
                 ) -> tuple[dict, dict]:
    """`cols` with the samples where `keep` symmetrized (fenics_hom.symmetry: each orbit under
    the square cell's mirror and quarter turn gets its lowest branch's images), the rest as
    they were; only_branched: only the orbits whose members lie on more than one branch;
    returns (columns, the symmetrization's summary with the samples it changed)."""
    from fenics_hom.symmetry import symmetrize

    sub = {name: v[keep] for name, v in cols.items()}
    out, summary = symmetrize(sub, ("mirror", "quarter"))
    for name in ("angle", "curvature_magnitude"):
        if out[name].shape != sub[name].shape or not np.allclose(out[name], sub[name]):
            raise ValueError(f"{DATA}: the symmetrized subset's samples are not the subset's "
                             f"({name} differs): a position was filled or lost")
    if only_branched:       # orbits whose members all lie on one branch keep their solves
        one = out["symmetry_members"] == ORBIT
        out = {name: np.where(one.reshape(-1, *[1] * (v.ndim - 1)), sub[name], out[name])
               if name in sub else v for name, v in out.items()}
    full = {name: v.copy() for name, v in cols.items()}
    for name in cols:
        full[name][keep] = out[name]
    rel = np.abs(out["energy_density"] / sub["energy_density"] - 1.0)
    summary["changed_by_more_than_1e-6"] = int((rel > 1e-6).sum())
    summary["largest_change"] = float(rel.max())
    return full, summary


def _branch_rows() -> list:
    """The branch study's rows solved with the probe's load-path contact checks: its finished
    file, or the lattice axis's source from an unfinished run (all this study reads)."""
    full = json.loads(BRANCHES.read_text()) if BRANCHES.exists() else {}
    if full.get("load_path_checks"):
        return full["rows"]
    partial = BRANCHES.with_suffix(".partial.json")
    rows = json.loads(partial.read_text())["rows"] if partial.exists() else {}
    if "0.0" in rows:
        return rows["0.0"]
    raise SystemExit(f"{BRANCHES}: no lattice-axis states solved with the probe's load-path "
                     "contact checks (earlier states may interpenetrate); run "
                     "benchmarks/scaled_branches.py")


def _slug(name: str) -> str:
    return name.replace(",", "").replace(" ", "-")


def errors(model_dir: Path, cols: dict, sel: np.ndarray) -> dict:
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.train import load_model

    model, _ = load_model(model_dir)
    psi, mom = cols["energy_density"][sel], cols["moment_conjugate"][sel]
    phi, m, _ = evaluate(model, cols["curvature"][sel], hessian=False)
    e = np.abs(phi - psi) / psi
    mm = np.linalg.norm(m - mom, axis=1) / np.linalg.norm(mom, axis=1)
    return {"energy_max": float(e.max()), "moment_max": float(mm.max()),
            "energy_mean": float(e.mean()), "moment_mean": float(mm.mean()),
            "samples": int(sel.sum())}


def _commit() -> str:
    """HEAD's short hash, with '+changes' when tracked files differ from it."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=ROOT, capture_output=True, text=True, check=True).stdout
        return head + ("+changes" if dirty.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "-"


def main(argv=None) -> int:
    import argparse

    import h5py

    from fenics_hom.io import read_dataset

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", choices=list(NETWORKS), metavar="NAME",
                    help=f"train and report these networks only: {', '.join(NETWORKS)}")
    args = ap.parse_args(argv)
    names = args.only or list(NETWORKS)
    previous = {}
    if args.only and (OUT / "scaled_kink.json").exists():
        previous = json.loads((OUT / "scaled_kink.json").read_text())["rows"]
    tic = time.perf_counter()
    WORK.mkdir(parents=True, exist_ok=True)
    with h5py.File(DATA, "r") as f:
        fifth, near = masks(f)
    cols, attrs, _ = read_dataset(DATA)
    lowest, replaced = lowest_branch(cols, fifth & near)
    orbit, orbit_summary = lowest_orbit(lowest, fifth)
    branched, branched_summary = lowest_orbit(lowest, fifth, only_branched=True)
    # name -> (samples kept, their values)
    sets = {"all": (fifth, cols), "no axis contact": (fifth & ~near, cols),
            "lowest branch": (fifth, lowest), "lowest orbit": (fifth, orbit),
            "lowest orbit where branched": (fifth, branched)}
    procs, info = {}, {}
    for name in names:
        keep, values = sets[NETWORKS[name][0]]
        data = WORK / f"{NETWORKS[name][0].replace(' ', '-')}.h5"
        slug = _slug(name)
        model = WORK / f"model-{slug}"
        info[name] = {"samples": subset(data, values, attrs, keep) if not data.exists()
                      else int(keep.sum()), "flags": list(NETWORKS[name][1])}
        if not (model / "model.json").exists():
            procs[name] = subprocess.Popen(
                [sys.executable, "-m", "fenics_hom", "train", str(data), "--out", str(model),
                 *FLAGS, *NETWORKS[name][1]], stdout=open(WORK / f"train-{slug}.log", "w"),
                stderr=subprocess.STDOUT)
    for name, p in procs.items():
        if p.wait() != 0:
            print(f"training {name} failed: see {WORK}", file=sys.stderr)
            return 3
    shared, excluded = fifth & ~near, fifth & near
    run = {"commit": _commit(), "date": time.strftime("%Y-%m-%d"),
           "trainings_at_once": len(procs)}
    rows = {}
    for name in NETWORKS:
        if name not in names:
            if name in previous:
                rows[name] = previous[name]
            continue
        values = sets[NETWORKS[name][0]][1]
        model = WORK / f"model-{_slug(name)}"
        meta = json.loads((model / "model.json").read_text())
        rows[name] = {**info[name], "train_time_s": meta["train_time_s"],
                      "validation": meta["errors"]["validation"],
                      "shared": errors(model, values, shared),
                      "excluded": errors(model, values, excluded), "run": run}
    result = {"rows": rows, "exclude_deg": EXCLUDE_DEG, "k_contact": K_CONTACT, "kink": KINK,
              "lowest_branch_replaced": replaced, "lowest_orbit": orbit_summary,
              "lowest_orbit_where_branched": branched_summary,
              "machine": f"{platform.processor() or platform.machine()}, "
                         f"{os.cpu_count()} cores", "wall_time_s": time.perf_counter() - tic}
    OUT.mkdir(exist_ok=True)
    (OUT / "scaled_kink.json").write_text(json.dumps(result, indent=1))

    def when(r):
        w = r.get("run")
        return f"{w['commit']}, {w['date']}, {w['trainings_at_once']} at once" if w else \
            "session 31-32 (before this column)"

    def pair(d, kind="max"):
        return f"{100 * d['energy_' + kind]:.2f} % / {100 * d['moment_' + kind]:.2f} %"

    lines = ["# The scaled sheet's fit without its samples next to the axes in full contact", "",
             f"Written by `docker/run python3 benchmarks/scaled_kink.py` ({result['machine']}, "
             f"the last run {result['wall_time_s']:.0f} s, its trainings at once on one "
             "thread each).  "
             "The directions i mod 10 in {0, 9} of `data/scaled_bending_offset.h5` (0.9 deg "
             "from each axis), the default training at batch 128; 'no axis contact' leaves "
             f"out its samples within {EXCLUDE_DEG:g} deg of a lattice axis at k <= "
             f"{K_CONTACT:g} 1/m.  Errors |Phi - psi| / psi and |dPhi/dk - m| / |m|, energy / "
             "moment; 'shared': the samples all three were trained or validated on; "
             "'excluded': the left-out ones, against the sweep's values, and for 'lowest "
             f"branch' against its own ({replaced} of them replaced by the axis branch "
             "continued there, where lower: `scaled_branches.md`).  'lowest orbit': the "
             "'lowest branch' set symmetrized (each orbit under the square's mirror and "
             "quarter turn takes its lowest member's images, fenics_hom.symmetry; "
             f"{orbit_summary['changed_by_more_than_1e-6']} samples changed by more than "
             f"1e-6, at most {100 * orbit_summary['largest_change']:.2f} %), against its "
             "own values; 'lowest orbit where branched': the same for the orbits whose rays "
             "reached more than one branch only ("
             f"{branched_summary['changed_by_more_than_1e-6']} samples changed), the others "
             "as solved.  'invariants': trained on the 'lowest orbit' set with inputs "
             "invariant under the square's mirror and quarter turn (`--symmetry square`, "
             "nn/invariants.py); 'with corners': their squares rounded to sqrt(l^2 + d^2) - d, "
             f"d = {KINK:g} in network input units (`--kink`).  Run: the commit, date and "
             "number of trainings at once of the row's run (`--only` reruns some rows).", "",
             "| network | samples | train (s) | validation max (own split) | shared: max | "
             "shared: mean | excluded: max | excluded: mean | run |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['samples']} | {r['train_time_s']:.0f} | "
                     f"{pair(r['validation'])} | {pair(r['shared'])} | "
                     f"{pair(r['shared'], 'mean')} | {pair(r['excluded'])} | "
                     f"{pair(r['excluded'], 'mean')} | {when(r)} |")
    (OUT / "scaled_kink.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
