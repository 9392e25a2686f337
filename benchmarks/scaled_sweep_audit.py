#!/usr/bin/env python3
"""Does the committed scaled sweep hold states whose scales intersect?  (issue #13: "never
returns an interpenetrating state".)

Until the probe checked the load path (fenics_hom/probe.py: a new curvature moves every mapped
point before Newton's first step, which collision detection, bounding Newton's steps at a fixed
load, does not see), a coarse or extrapolated step could land Newton in a state whose scales
had passed through each other: on cells/scaled.toml, two 12.5 1/m steps from rest to -25 1/m
along the lattice axis converged to psi = 1.08 J/m^2 with intersecting scales, where the
sweep's path of 0.625 1/m steps reaches 3.46.  The sweep's rays take small steps, each
warm-started from the last two states; this reruns chosen closing rays of a sweep file with
the checking probe, on the file's own cell and plan (the same code path, fenics_hom/sweep.py),
and compares every sample with the stored one.  A sample the checks leave alone is solved
exactly as before (the same guesses, the same Newton iterates), so it agrees to round-off; a
stored sample that had intersected, or that followed such a state along its ray, differs or is
refused.

    docker/run [mpirun -n 2] python3 benchmarks/scaled_sweep_audit.py [--data H5]
        [--directions 0 10 ...]

(rays spread over the MPI ranks); writes benchmarks/results/scaled_sweep_audit.{json,md}.
With --against H5 (the same plan swept again by the checking probe, `fenics-hom sweep`) it
solves nothing and compares the two files sample by sample, every ray, into
benchmarks/results/scaled_sweep_audit_files.{json,md}.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
OUT = Path(__file__).parent / "results"


def main(argv=None) -> int:
    from mpi4py import MPI

    import h5py

    from fenics_hom.config import parse
    from fenics_hom.io import machine
    from fenics_hom.nn.model import one_thread
    from fenics_hom.probe import Probe
    from fenics_hom.sweep import _solve_ray, bending_plan

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT / "data" / "scaled_bending_axes.h5"))
    ap.add_argument("--directions", type=int, nargs="+",
                    default=list(range(0, 100, 10)) + [100, 101, 102, 103],
                    help="direction indices of the plan (each direction's closing ray)")
    ap.add_argument("--against", help="a sweep of the same plan by the checking probe: compare")
    a = ap.parse_args(argv)
    if a.against:
        return compare_files(a.data, a.against)
    comm = MPI.COMM_WORLD
    one_thread()
    with h5py.File(a.data, "r") as f:
        cfg = parse(tomllib.loads(f.attrs["config_toml"]), f.attrs["config_source"])
        plan_settings = json.loads(f.attrs["sweep"])["plan"]
        g = f["samples"]
        stored = {(int(r), int(s)): (float(e), int(c))
                  for r, s, e, c in zip(g["ray"][()], g["step"][()], g["energy_density"][()],
                                        g["contact_pairs"][()])}
    plan = bending_plan(**plan_settings)
    rays = [plan.rays[2 * d + 1] for d in a.directions]        # sign -1: towards the scales
    probe = Probe(cfg)
    rows, t0 = [], time.perf_counter()
    for ray in rays[comm.rank::comm.size]:
        cuts0 = probe.timers["load_path_cuts"]
        tic = time.perf_counter()
        records, failures = _solve_ray(probe, plan, ray, set(), lambda msg: None)
        diffs = []
        for r in records:
            e_old, _ = stored[(ray.index, r["step"])]
            diffs.append(abs(r["energy_density"] - e_old) / abs(e_old))
        worst = int(np.argmax(diffs)) if diffs else -1
        rows.append({"ray": ray.index, "angle_deg": float(np.degrees(ray.angle)),
                     "samples": len(records), "failed": len(failures),
                     "max_rel_energy_difference": float(max(diffs)) if diffs else None,
                     "at_curvature": float(records[worst]["curvature_magnitude"])
                     if diffs else None,
                     "samples_differing_1e-6": int(sum(d > 1e-6 for d in diffs)),
                     "load_path_cuts": int(probe.timers["load_path_cuts"] - cuts0),
                     "failure": failures[0]["message"][:200] if failures else "",
                     "wall_time_s": time.perf_counter() - tic})
        print(f"rank {comm.rank}: ray {ray.index} ({rows[-1]['angle_deg']:.1f} deg): max "
              f"rel. difference {rows[-1]['max_rel_energy_difference']}, "
              f"{rows[-1]['load_path_cuts']} cuts, {len(failures)} failed",
              file=sys.stderr, flush=True)
    rows = [r for part in comm.gather(rows, root=0) or [] for r in part]
    if comm.rank:
        return 0
    rows.sort(key=lambda r: r["ray"])
    out = {"machine": machine(), "data": Path(a.data).name, "plan": plan_settings,
           "ranks": comm.size, "wall_time_s": time.perf_counter() - t0, "rays": rows}
    OUT.mkdir(exist_ok=True)
    (OUT / "scaled_sweep_audit.json").write_text(json.dumps(out, indent=1))
    md = ["# The scaled sweep's closing rays rerun with the probe's contact checks", "",
          f"Written by `docker/run mpirun -n {comm.size} python3 "
          f"benchmarks/scaled_sweep_audit.py` ({out['wall_time_s']:.0f} s on {comm.size} "
          f"rank(s), {out['machine']['cpu']}): each closing ray (k < 0, towards the scales) of "
          f"`{out['data']}` solved again on the file's own cell and plan, every sample "
          "against the stored one (relative energy difference); load-path cuts: the steps the "
          "probe reached through bisection because the guess's straight path from the last "
          "state crossed a contact; failed: samples the probe refused or could not solve.", "",
          "| ray | direction (deg) | samples | max energy difference | at k (1/m) | "
          "samples differing > 1e-6 | load-path cuts | failed |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        diff = r["max_rel_energy_difference"]
        md.append(f"| {r['ray']} | {r['angle_deg']:.1f} | {r['samples']} | "
                  f"{'-' if diff is None else f'{diff:.1e}'} | {r['at_curvature']} | "
                  f"{r['samples_differing_1e-6']} | {r['load_path_cuts']} | {r['failed']} |")
    (OUT / "scaled_sweep_audit.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


def _samples(path):
    import h5py

    with h5py.File(path, "r") as f:
        g = f["samples"]
        cols = {k: g[k][()] for k in ("ray", "step", "angle", "curvature_magnitude",
                                       "energy_density", "moment", "contact_pairs")}
        plan = json.loads(f.attrs["sweep"])["plan"]
        complete = bool(f.attrs.get("complete", False))
    index = {(int(r), int(s)): i for i, (r, s) in enumerate(zip(cols["ray"], cols["step"]))}
    return cols, index, plan, complete


def compare_files(old_path, new_path) -> int:
    """Every sample of the old sweep against the same (ray, step) of the new one."""
    from fenics_hom.io import machine

    old, oi, plan_old, _ = _samples(old_path)
    new, ni, plan_new, complete = _samples(new_path)
    if plan_old != plan_new:
        raise SystemExit(f"{new_path}: another plan than {old_path} ({plan_new} != {plan_old})")
    rows = []
    for ray in sorted({r for r, _ in oi}):
        keys = [key for key in oi if key[0] == ray and key in ni]
        if not keys:
            continue
        e_old = np.array([old["energy_density"][oi[key]] for key in keys])
        e_new = np.array([new["energy_density"][ni[key]] for key in keys])
        m_old = np.array([old["moment"][oi[key]] for key in keys])
        m_new = np.array([new["moment"][ni[key]] for key in keys])
        de = np.abs(e_new - e_old) / np.abs(e_old)
        dm = np.linalg.norm(m_new - m_old, axis=1) / np.linalg.norm(m_old, axis=1)
        worst = int(np.argmax(de))
        rows.append({"ray": ray, "angle_deg": float(np.degrees(old["angle"][oi[keys[0]]])),
                     "samples": len(keys), "differing_1e-6": int((de > 1e-6).sum()),
                     "max_rel_energy_difference": float(de.max()),
                     "max_rel_moment_difference": float(dm.max()),
                     "at_curvature": float(old["curvature_magnitude"][oi[keys[worst]]]),
                     "energy_old": float(e_old[worst]), "energy_new": float(e_new[worst])})
    differing = [r for r in rows if r["differing_1e-6"]]
    out = {"machine": machine(), "old": Path(old_path).name, "new": Path(new_path).name,
           "new_complete": complete, "plan": plan_old, "rays_compared": len(rows),
           "samples_compared": sum(r["samples"] for r in rows),
           "samples_differing_1e-6": sum(r["differing_1e-6"] for r in rows), "rays": rows}
    OUT.mkdir(exist_ok=True)
    (OUT / "scaled_sweep_audit_files.json").write_text(json.dumps(out, indent=1))
    md = ["# The scaled sweep against its rerun by the checking probe", "",
          f"Written by `docker/run python3 benchmarks/scaled_sweep_audit.py --data "
          f"data/{out['old']} --against data/{out['new']}`: every sample of the committed "
          f"sweep against the same ray and step of the sweep rerun with the probe's contact "
          f"checks ({'complete' if complete else 'not complete yet'}): "
          f"{out['samples_compared']} samples on {out['rays_compared']} rays compared, "
          f"{out['samples_differing_1e-6']} differ by more than 1e-6 in energy.  The rays "
          "that differ (relative energy and moment differences, the largest at k):", "",
          "| ray | direction (deg) | samples | differing | max energy difference | "
          "max moment difference | at k (1/m) | psi old / new (J/m^2) |",
          "|---|---|---|---|---|---|---|---|"]
    for r in differing:
        md.append(f"| {r['ray']} | {r['angle_deg']:.1f} | {r['samples']} | "
                  f"{r['differing_1e-6']} | {r['max_rel_energy_difference']:.1e} | "
                  f"{r['max_rel_moment_difference']:.1e} | {r['at_curvature']:g} | "
                  f"{r['energy_old']:.4g} / {r['energy_new']:.4g} |")
    (OUT / "scaled_sweep_audit_files.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
