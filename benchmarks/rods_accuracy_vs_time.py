#!/usr/bin/env python3
"""Rod network cells: accuracy vs time with the segment length, and the shear model.

For cells/rods.toml (or --cell), each segment length h probes a small ray set (k = 10 and
150 1/m along three directions, warm-started as a sweep is); errors are relative to the
finest h, in energy and in the conjugate moment.  Then the Kirchhoff limit (`shear =
"unshearable"`, what discrete elastic rods model) against the default Cosserat rods at the
finest h: the shear compliance's share of the response.  Times are wall clock in this process
(setup includes the JIT compile only for the first cell of a kind); the ratio column is
against the coarsest setting, run first.

    docker/run python3 benchmarks/rods_accuracy_vs_time.py [--cell cells/rods.toml]

Writes benchmarks/results/rods_accuracy_vs_time.{json,md}.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time
from pathlib import Path

import numpy as np

LOADS = [(k, th) for th in (0.0, 0.8, 1.6) for k in (10.0, 150.0)]


def run(config):
    from fenics_hom.probe import Probe

    tic = time.perf_counter()
    p = Probe(config)
    setup = time.perf_counter() - tic
    out = []
    tic = time.perf_counter()
    for k, th in LOADS:
        r = p.bend(k, th)
        out.append((r.energy_density, np.array(r.moment_conjugate)))
    return setup, time.perf_counter() - tic, out, int(p.n_free)


def errors(res, ref):
    e = max(abs(a[0] - b[0]) / b[0] for a, b in zip(res, ref))
    m = max(np.abs(a[1] - b[1]).max() / np.abs(b[1]).max() for a, b in zip(res, ref))
    return e, m


def main(argv=None):
    from fenics_hom.config import load

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", default="cells/rods.toml")
    ap.add_argument("--out", default="benchmarks/results/rods_accuracy_vs_time")
    args = ap.parse_args(argv)
    cfg = load(args.cell)
    sizes = [0.004, 0.002, 0.001, 0.0005, 0.00025]
    rows, results = [], {}
    for h in sizes:
        c = cfg.with_updates(mesh=dataclasses.replace(cfg.mesh, size=h))
        setup, solve, res, n = run(c)
        results[h] = res
        rows.append({"segment_m": h, "unknowns": n, "setup_s": setup, "solve_s": solve})
        print(f"h = {h * 1e3:.2f} mm: {n} unknowns, {solve:.2f} s", flush=True)
    ref = results[sizes[-1]]
    for row in rows:
        row["energy_error"], row["moment_error"] = errors(results[row["segment_m"]], ref)
        row["time_ratio"] = row["solve_s"] / rows[0]["solve_s"]
    sec = dataclasses.replace(cfg.cell.section, shear="unshearable")
    c = cfg.with_updates(cell=dataclasses.replace(cfg.cell, section=sec),
                         mesh=dataclasses.replace(cfg.mesh, size=sizes[-1]))
    _, _, kirch, _ = run(c)
    shear = {"energy_difference": errors(kirch, ref)[0], "moment_difference": errors(kirch, ref)[1],
             "energy_ratio_k10_theta0": kirch[0][0] / ref[0][0]}
    doc = {"cell": args.cell, "loads": LOADS, "rows": rows, "unshearable_vs_cosserat": shear,
           "machine": {"node": platform.node(), "processor": platform.processor(),
                       "python": platform.python_version()}}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(doc, indent=1))
    md = [f"# Rod cells: accuracy vs time ({args.cell})", "",
          f"Written by `benchmarks/rods_accuracy_vs_time.py` on {platform.node()} "
          f"({platform.processor() or 'cpu'}).  Loads: k = 10 and 150 1/m at theta = 0, 0.8, "
          "1.6 rad; errors: max over them, relative to the finest segment length.", "",
          "| segment (mm) | unknowns | solve (s) | time ratio | energy error | moment error |",
          "|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['segment_m'] * 1e3:.2f} | {r['unknowns']} | {r['solve_s']:.2f} | "
                  f"{r['time_ratio']:.2f} | {r['energy_error']:.2e} | {r['moment_error']:.2e} |")
    md += ["", "Kirchhoff limit (`shear = \"unshearable\"`, the model of discrete elastic rods) "
           f"against the default Cosserat rods at {sizes[-1] * 1e3:.2f} mm: energy differs by "
           f"up to {100 * shear['energy_difference']:.2f} %, moments by "
           f"{100 * shear['moment_difference']:.2f} % (shear compliance of 1 mm rods between "
           "joints 8-10 mm apart)."]
    out.with_suffix(".md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
