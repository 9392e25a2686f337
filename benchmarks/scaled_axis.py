#!/usr/bin/env python3
"""The scaled sheet's response next to a lattice axis in full contact (issue: trainer fidelity,
the scaled sheet's Table 1 row).

The scaled bending network misses most (7 % energy, 10 % moment) on the rays along the lattice
axes (theta = 0, pi/2) beyond ~ -18 1/m, where the square scales' faces meet parallel.  This
study probes the cell at angles between the axis and the sweep's first ray off it (1.8 deg),
continuing each ray to a closing curvature in the sweep's own steps, and records energy,
moment and contact at a few curvatures: how wide in angle the axis's feature is, next to the
sweep's angular spacing (what a network sampled at 1.8 deg can resolve), and what the default
network predicts there.

    docker/run python3 benchmarks/scaled_axis.py [--angles DEG ...] [--to K]

writes benchmarks/results/scaled_axis.{json,md,png}.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
OUT = Path(__file__).parent / "results"
ANGLES = (0.0, 0.05, 0.1, 0.25, 0.5, 0.9, 1.8, 3.6)     # degrees from the x axis
RECORD = (-15.0, -17.5, -18.75, -20.0)                     # 1/m
# stability pass: rays with saddles (the axis, the diagonal) and one that folds (0.25 deg),
# probed with [solver] stability = "report" (the state Newton converged to) and "leave"
STABILITY_ANGLES = (0.0, 0.25, 45.0)
STABILITY_RECORD = tuple(-17.5 - 0.625 * j for j in range(7))  # -17.5 ... -21.25 1/m
STEP = 0.625                                               # 1/m: the sweep's (25 / 40)


def probe_ray(probe, theta: float, to: float, record, log, on_step=None):
    """Continue from rest to `to` in STEP increments (extrapolated guesses, as a sweep);
    the results at the curvatures `record` as dicts (None past a failure).  on_step(k, res,
    state), if given, runs after every converged step (the ray goes on from `state`)."""
    from fenics_hom.solve import ConvergenceError

    n = round(abs(to) / STEP)
    xs, ks, out = [], [], {}
    for j in range(1, n + 1):
        k = math.copysign(j * STEP, to)
        guess = None
        if len(xs) >= 2:
            guess = xs[-1] + (xs[-1] - xs[-2]) * (k - ks[-1]) / (ks[-1] - ks[-2])
        elif xs:
            guess = xs[-1] * (k / ks[-1])
        try:
            # the guess continues this ray's last state, whatever on_step solved since
            res = probe.bend(k, theta, guess, continuation=False,
                             continues=(ks[-1], xs[-1]) if xs else None)
        except ConvergenceError as exc:
            log(f"  theta {math.degrees(theta):.3f} deg: failed at k = {k:g}: {exc}")
            break
        xs.append(probe.state())
        ks.append(k)
        if on_step is not None:
            on_step(k, res, xs[-1])
        if any(math.isclose(k, r) for r in record):
            out[k] = {"k": k, "psi": res.energy_density, "m": list(res.moment_conjugate),
                      "curvature": list(res.curvature), "contact_pairs": res.contact_pairs,
                      "min_distance": res.min_distance, "newton": res.newton_iterations,
                      "negative_modes": res.negative_modes, "saddles_left": res.saddles_left}
            log(f"  theta {math.degrees(theta):6.3f} deg k {k:7.3f}: psi {res.energy_density:.5e}"
                f" pairs {res.contact_pairs} d_min {res.min_distance:.3e}")
    return out


def network(rows):
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.train import load_model

    model, _ = load_model(ROOT / "models" / "scaled-moment")
    kap = np.array([r["curvature"] for r in rows])
    phi, m, _ = evaluate(model, kap, hessian=False)
    return phi, m


def write(result):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    OUT.mkdir(exist_ok=True)
    (OUT / "scaled_axis.json").write_text(json.dumps(result, indent=1))
    lines = ["# Scaled sheet next to a lattice axis, in full contact", "",
             f"Written by `docker/run python3 benchmarks/scaled_axis.py` "
             f"({result['machine']}, {result['wall_time_s']:.0f} s).  Each angle is one ray "
             f"of cells/scaled.toml from rest in steps of {STEP} 1/m (the sweep's); psi and |m| "
             "relative to the same curvature on the axis; network: models/scaled-moment "
             "(trained on the sweep's rays, 1.8 deg apart).", "",
             "| k (1/m) | angle (deg) | psi (J/m^2) | psi / psi(axis) | m11 (N) | m12 (N) "
             "| contact pairs | min distance (m) | network psi error | network moment error |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['k']:g} | {r['angle_deg']:g} | {r['psi']:.5e} | "
                     f"{r['psi_over_axis']:.4f} | {r['m'][0]:.5f} | {r['m'][2]:.5f} | "
                     f"{r['contact_pairs']} | {r['min_distance']:.3e} | "
                     f"{100 * r['net_energy_error']:.2f} % | {100 * r['net_moment_error']:.2f} % |")
    lines += ["", "## Stability of the converged states", "",
              "The same rays with `[solver] stability = \"report\"` (negative eigenvalues of "
              "the reduced Hessian at the state Newton converged to: 0 is a minimum) and "
              "`\"leave\"` (a saddle pushed along its unstable mode and descended from by the "
              "minimizing Newton; a failed solve retried by it).  A blank: the ray's Newton "
              "stopped before that curvature.", "",
              "| k (1/m) | angle (deg) | psi, report (J/m^2) | negative modes | psi, leave "
              "(J/m^2) | modes left | saddles left | psi change |",
              "|---|---|---|---|---|---|---|---|"]
    for r in result["stability"]:
        rep, lv = r.get("report"), r.get("leave")
        cells = [f"{r['k']:g}", f"{r['angle_deg']:g}"]
        cells += [f"{rep['psi']:.9e}", str(rep["negative_modes"])] if rep else ["", ""]
        cells += ([f"{lv['psi']:.9e}", str(lv["negative_modes"]), str(lv["saddles_left"])]
                  if lv else ["", "", ""])
        cells.append(f"{100 * (lv['psi'] / rep['psi'] - 1):.2e} %" if rep and lv else "")
        lines.append("| " + " | ".join(cells) + " |")
    (OUT / "scaled_axis.md").write_text("\n".join(lines) + "\n")
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for k in sorted({r["k"] for r in rows}):
        sel = sorted((r for r in rows if r["k"] == k), key=lambda r: r["angle_deg"])
        a = [max(r["angle_deg"], 0.02) for r in sel]
        line, = ax[0].semilogx(a, [r["psi_over_axis"] for r in sel], "o-", label=f"k = {k:g}")
        ax[0].semilogx(a, [r["net_psi"] / sel[0]["psi"] for r in sel], "x--",
                       color=line.get_color())
        ax[1].semilogx(a, [r["m"][0] for r in sel], "o-", color=line.get_color())
    ax[0].set(xlabel="angle from the axis (deg; the axis drawn at 0.02)",
              ylabel="psi / psi(axis)", title="energy (o data, x network)")
    ax[1].set(xlabel="angle from the axis (deg)", ylabel="m11 (N)", title="moment m11")
    ax[0].legend()
    fig.tight_layout()
    fig.savefig(OUT / "scaled_axis.png", dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--angles", type=float, nargs="+", default=list(ANGLES))
    ap.add_argument("--to", type=float, default=min(RECORD))
    args = ap.parse_args(argv)
    import os
    import platform

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from fenics_hom.config import load
    from fenics_hom.probe import Probe

    tic = time.perf_counter()
    probe = Probe(load(str(ROOT / "cells" / "scaled.toml")))
    rows = []
    for deg in sorted(args.angles):
        print(f"angle {deg} deg", file=sys.stderr, flush=True)
        got = probe_ray(probe, math.radians(deg), args.to, RECORD,
                        lambda s: print(s, file=sys.stderr, flush=True))
        rows += [{"angle_deg": deg, **r} for r in got.values()]
    phi, m = network(rows)
    for r, p, mm in zip(rows, phi, m):
        axis = next(a for a in rows if a["k"] == r["k"] and a["angle_deg"] == 0.0)
        r["psi_over_axis"] = r["psi"] / axis["psi"]
        r["net_psi"] = float(p)
        r["net_energy_error"] = float(abs(p - r["psi"]) / r["psi"])
        r["net_moment_error"] = float(np.linalg.norm(mm - r["m"]) / np.linalg.norm(r["m"]))
    rows.sort(key=lambda r: (r["k"], r["angle_deg"]))
    stability = {}
    for mode in ("report", "leave"):
        cfg = load(str(ROOT / "cells" / "scaled.toml"))
        cfg = dataclasses.replace(cfg, solver=dataclasses.replace(cfg.solver, stability=mode))
        sprobe = Probe(cfg)
        for deg in STABILITY_ANGLES:
            print(f"stability {mode}: angle {deg} deg", file=sys.stderr, flush=True)
            got = probe_ray(sprobe, math.radians(deg), min(STABILITY_RECORD), STABILITY_RECORD,
                            lambda s: print(s, file=sys.stderr, flush=True))
            for k, r in got.items():
                stability.setdefault((deg, k), {"angle_deg": deg, "k": k})[mode] = r
    stab_rows = sorted(stability.values(), key=lambda r: (r["angle_deg"], -r["k"]))
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    write({"rows": rows, "stability": stab_rows, "wall_time_s": time.perf_counter() - tic,
           "machine": machine, "step": STEP})
    return 0


if __name__ == "__main__":
    sys.exit(main())
