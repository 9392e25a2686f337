#!/usr/bin/env python3
"""Does the scaled sheet's sweep sample the lowest equilibrium next to the symmetry axes?
(issues #11 and #13: the scaled sheet's Table 1 row and its compression's kappa1 in contact).

The homogenized energy is the minimum of the cell's energy over its equilibria (paper Sec. 3,
Eq. 1: the fluctuation minimizes).  A sweep reaches each sample by continuation along its ray
from rest, so where the cell has several stable states it samples the branch its path leads to.
`benchmarks/scaled_axis.py` found the contact pattern changing within a degree of the lattice
axes.  This study follows the states of the symmetry directions themselves (the lattice axis,
0 deg, and the diagonal, 45 deg; the sweep of `scripts/scaled.py` lies half a step off them)
sideways: at every closing curvature of the sweep past -15 1/m it continues the direction's
state in angle, in steps of at most STEP_DEG, to the sweep's nearest directions, and compares
the energy reached there with the sweep's own sample (`data/scaled_bending_offset.h5`).  A
lower energy at the same curvature and direction means the sweep's sample is not the
minimizer.  The committed network (`models/scaled-moment`) is evaluated on the axis states,
which no sample covers, though the compression strips of `scenes/compression_scaled.toml` bend
exactly along the axis.

    docker/run python3 benchmarks/scaled_branches.py

writes benchmarks/results/scaled_branches.{json,md}.  Each source direction's rows are kept
in scaled_branches.partial.json as soon as it is done (a source takes tens of minutes in full
contact), so a stopped run resumes with the next source.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scaled_axis import STEP, probe_ray  # the sibling study's ray (benchmarks/ is on the path)

ROOT = Path(__file__).parent.parent
OUT = Path(__file__).parent / "results"
DATA = ROOT / "data" / "scaled_bending_offset.h5"
START = -15.0                       # 1/m: from here on (contact onset ~ -17 1/m on the axis)
STEP_DEG = 0.3                      # the angular continuation's largest step
# source direction -> the sweep's directions next to it (half and one and a half steps away)
TARGETS = {0.0: (0.9, 2.7), 45.0: (45.9, 47.7)}


def sweep_samples(path: Path) -> dict:
    """(k rounded, angle in degrees rounded) -> (psi, moment) of the sweep's samples."""
    import h5py

    with h5py.File(path, "r") as f:
        s = f["samples"]
        k, a = s["curvature_magnitude"][:], np.degrees(s["angle"][:])
        psi, m = s["energy_density"][:], s["moment_conjugate"][:]
    return {(round(float(ki), 4), round(float(ai), 2)): (float(p), mi.tolist())
            for ki, ai, p, mi in zip(k, a, psi, m)}


def follow(probe, source_deg: float, targets, to: float, log):
    """The source direction's ray from rest to `to` (scaled_axis.probe_ray: the sweep's steps
    and guesses); past START, at each step, its state continued in angle to every target."""
    from fenics_hom.solve import ConvergenceError

    rows = []

    def sideways(k, res, state):
        if k > START + 1e-9:
            return
        row = {"k": k, "source_deg": source_deg, "source": _sample(res), "targets": {}}
        for t in targets:
            x, reached = state, None
            sub = max(1, math.ceil(abs(t - source_deg) / STEP_DEG - 1e-9))
            try:
                for i in range(1, sub + 1):
                    a = source_deg + (t - source_deg) * i / sub
                    reached = probe.bend(k, math.radians(a), x, continuation=False)
                    x = probe.state()
                row["targets"][t] = _sample(reached)
            except ConvergenceError as exc:
                log(f"  k {k:g}: continuation {source_deg} -> {t} deg failed: {exc}")
                row["targets"][t] = None
        rows.append(row)
        log(f"source {source_deg:g} deg k {k:7.3f}: psi {res.energy_density:.5e} "
            + " ".join(f"{t}: {r['psi']:.5e}" for t, r in row["targets"].items() if r))

    probe_ray(probe, math.radians(source_deg), -abs(to), (), log, on_step=sideways)
    return rows


def _sample(res) -> dict:
    return {"psi": res.energy_density, "m": list(res.moment_conjugate),
            "curvature": list(res.curvature), "contact_pairs": res.contact_pairs,
            "negative_modes": res.negative_modes, "min_distance": res.min_distance}


def network_errors(rows) -> None:
    """The committed network's relative errors on the source (symmetry-direction) states."""
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.train import load_model

    model, _ = load_model(ROOT / "models" / "scaled-moment")
    kap = np.array([r["source"]["curvature"] for r in rows])
    phi, m, _ = evaluate(model, kap, hessian=False)
    for r, p, mm in zip(rows, phi, m):
        s = r["source"]
        s["net_energy_error"] = float((p - s["psi"]) / s["psi"])
        s["net_moment_error"] = float(np.linalg.norm(mm - s["m"]) / np.linalg.norm(s["m"]))


def write(result) -> None:
    OUT.mkdir(exist_ok=True)
    (OUT / "scaled_branches.json").write_text(json.dumps(result, indent=1))
    lines = ["# The scaled sheet's sweep against the symmetry directions' own branches", "",
             f"Written by `docker/run python3 benchmarks/scaled_branches.py` "
             f"({result['machine']}, {result['wall_time_s']:.0f} s).  Each symmetry direction's "
             f"ray from rest in the sweep's {STEP} 1/m steps; from {START:g} 1/m on, its state "
             f"continued in angle (steps <= {STEP_DEG} deg) to the sweep's nearest directions at "
             "the same curvature.  'sweep': the sample of `data/scaled_bending_offset.h5` there "
             "(reached along its own ray); 'continued': the symmetry direction's branch; "
             "gap = continued / sweep - 1 (negative: the sweep's sample is not the lowest "
             "equilibrium known).  Network: `models/scaled-moment` on the symmetry direction, "
             "which no sample covers (signed energy error, moment error relative to |m|).  "
             "The symmetry direction's own energies can differ from a ray without excursions "
             "(`scaled_axis.md`) by a few tenths of a per cent from -18 1/m on: in full contact "
             "Newton from the same guess can reach a neighbouring equilibrium depending on the "
             "solves before it (measured once: +0.23 % at -18.125 1/m after one excursion).", ""]
    for src, targets in TARGETS.items():
        head = " | ".join(f"{t} deg: sweep / continued / gap" for t in targets)
        lines += [f"## From {src:g} deg", "",
                  f"| k (1/m) | psi at {src:g} deg (J/m^2) | pairs | {head} | network energy "
                  "| network moment |",
                  "|---|---|---|" + "---|" * len(targets) + "---|---|"]
        for r in (r for r in result["rows"] if r["source_deg"] == src):
            cells = [f"{r['k']:g}", f"{r['source']['psi']:.5e}",
                     str(r["source"]["contact_pairs"])]
            for t in targets:
                c, s = r["targets"].get(str(t), r["targets"].get(t)), r["sweep"].get(str(t))
                if c is None or s is None:
                    cells.append("-")
                    continue
                cells.append(f"{s:.5e} / {c['psi']:.5e} / {100 * (c['psi'] / s - 1):+.2f} %")
            cells += [f"{100 * r['source']['net_energy_error']:+.2f} %",
                      f"{100 * r['source']['net_moment_error']:.2f} %"]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    low = [g for g in result["gaps"] if g < 0]
    lines += [f"Continued states below the sweep's sample: {len(low)} of "
              f"{len(result['gaps'])}; the largest drop {100 * min(result['gaps']):+.2f} %."]
    (OUT / "scaled_branches.md").write_text("\n".join(lines) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--to", type=float, default=-25.0, help="last closing curvature (1/m)")
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from fenics_hom.config import load
    from fenics_hom.io import atomic_write_text
    from fenics_hom.probe import Probe

    tic = time.perf_counter()
    data = sweep_samples(DATA)
    probe = Probe(load(str(ROOT / "cells" / "scaled.toml")))
    partial = OUT / "scaled_branches.partial.json"
    done = json.loads(partial.read_text()) if partial.exists() else {"to": args.to, "rows": {}}
    if done["to"] != args.to:
        raise SystemExit(f"{partial}: a run to {done['to']:g} 1/m; remove it to run to "
                         f"{args.to:g}")
    for src, targets in TARGETS.items():
        if str(src) in done["rows"]:
            continue
        got = follow(probe, src, targets, args.to,
                     lambda s: print(s, file=sys.stderr, flush=True))
        done["rows"][str(src)] = [{**r, "targets": {str(t): c for t, c in r["targets"].items()}}
                                  for r in got]
        OUT.mkdir(exist_ok=True)
        atomic_write_text(partial, json.dumps(done))
    rows = [r for src in TARGETS for r in done["rows"][str(src)]]
    network_errors(rows)
    gaps = []
    for r in rows:
        r["sweep"] = {}
        for t, c in r["targets"].items():
            s = data.get((round(r["k"], 4), round(float(t), 2)))
            r["sweep"][t] = s[0] if s else None
            if s and c:
                gaps.append(c["psi"] / s[0] - 1)
    write({"rows": rows, "gaps": gaps, "wall_time_s": time.perf_counter() - tic,
           "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
           "targets": {str(k): v for k, v in TARGETS.items()},
           # solved with the probe's contact checks on the load path (session 31 on)
           "load_path_checks": True})
    partial.unlink()
    return 0


if __name__ == "__main__":
    sys.exit(main())
