#!/usr/bin/env python3
"""Why the fit is loose, and what accuracy costs in training time (issue: trainer fidelity).

One factor at a time around the default preset, each run a full training:

- scale:   closed-form isotropic plates from a 0.2 mm soft film to a 3 mm board (energies
           eight orders of magnitude apart): biaxial energy error and D12/D11 against plate
           theory (the paper's preset on a plate: models/plate-moment-paper).
- optimizer: the structured sheet's data, Adam only vs Adam + L-BFGS polish of growing length,
           and the paper's protocol: validation errors vs training time.
- regularization: third-order weight and which derivatives it penalizes, on a linear plate,
           a nonlinear closed form (psi = q/2 (1 + gamma q/q_ref), gamma = 0.3) and the
           structured sheet: biaxial error (where the truth is known), fit, non-PSD fraction.
- architecture: width, the quadratic term, rest-state normalization and softplus output,
           the convexity term.
- loss:    Lawson's reweighting towards the minimax fit (the max error Table 1 reports)
           after the least-squares polish (`--minimax-rounds`).
- samples: number of bending directions of the nonlinear closed form (25: the
           regularization section's w3 = 1e-7 row).
- convexity: on the scaled sheet (data convex along its rays, yet the default network's
           Hessian is indefinite on ~18 % of the grid), every fifth ray of its sweep at
           batch 128: the default, the convexity loss at weight 1, and an input-convex
           network (`--convex icnn`): non-PSD fraction against accuracy.
- capacity: on the scaled sheet (its validation maxima above the paper's Table 1 row), every
           fifth ray of the committed model's sweep: the default's width and depth and larger.
- scaled-third: the third-order term's weight on the scaled sheet's symmetrized sweep (every
           fifth ray, the default as it ships otherwise), two seeds each.
- scaled-seeds: the default on the whole symmetrized sweep with two more seeds.
- symmetry: the even network (quadratic monomials of z as inputs, `--parity auto`, the
           default since) against the same training without it, on the structured sheet.
           Every row of the other sections was measured before the even inputs became the
           default and runs with parity "none", so that it reproduces its number.
Every shipped material with the default: docs/table1.md (scripts/models.py).

    docker/run python3 benchmarks/nn_fidelity.py [--quick] [--jobs 2] [--only SECTION]
                                                 [--match LABEL-TEXT]

writes benchmarks/results/nn_fidelity.{json,md,png}; finished runs are kept in the JSON and
skipped when the command is rerun (delete the file to start over).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

OUT = Path(__file__).parent / "results"
DATA = Path(__file__).parent.parent / "data"
FILM = (1.0e5, 0.4, 0.2e-3)      # E (Pa), nu, h (m)
PLATE = (1.0e6, 0.4, 4.0e-3)
BOARD = (1.0e10, 0.3, 3.0e-3)


def biaxial_points(kmax=150.0):
    """Double-curvature states (principal curvatures up to kmax, six directions)."""
    pts = []
    for t in np.linspace(0, math.pi, 6, endpoint=False):
        c, s = math.cos(t), math.sin(t)
        for x1, x2 in ((1, 1), (0.8, -0.4), (-0.5, 0.9), (0.4, 0.2), (-0.7, -0.7), (1, -1)):
            x1, x2 = x1 * kmax, x2 * kmax
            pts.append([x1 * c * c + x2 * s * s, x1 * s * s + x2 * c * c, 2 * (x1 - x2) * c * s])
    return np.array(pts)


def coupling(model, D11):
    """D12/D11 a model implies: its Hessian's (1, 2) entry at rest over D11 of the truth."""
    from fenics_hom.nn.model import evaluate

    _, _, H = evaluate(model, np.zeros((1, 3)))
    return float(H[0, 0, 1] / D11)


def dataset(spec, tmp):
    """(path, closed-form energy or None, D or None) of a run's data spec."""
    from fenics_hom.nn.synthetic import closed_form, isotropic_D, make_dataset

    if spec["kind"] == "file":
        return str(DATA / spec["name"]), None, None
    if spec["kind"] == "rays":      # every n-th ray of a committed sweep (a shorter training)
        path = Path(tmp) / f"{Path(spec['name']).stem}_every{spec['every']}.h5"
        if not path.exists():
            every_nth_ray(DATA / spec["name"], path, spec["every"])
        return str(path), None, None
    D = isotropic_D(*spec["plate"])
    gamma, angles = spec.get("gamma", 0.0), spec.get("angles", 25)
    path = Path(tmp) / f"syn_{spec['plate']}_{gamma}_{angles}.h5"
    if not path.exists():
        make_dataset(path, D, gamma, angles=angles)
    return str(path), closed_form(D, gamma), D


def every_nth_ray(src, dst, n: int):
    """A copy of the sweep `src` with the samples of rays 0, n, 2n, ... only."""
    import h5py

    with h5py.File(src, "r") as f, h5py.File(dst, "w") as g:
        for k, v in f.attrs.items():
            g.attrs[k] = v
        keep = f["samples/ray"][()] % n == 0
        out = g.create_group("samples")
        for name, d in f["samples"].items():
            c = out.create_dataset(name, data=d[()][keep])
            for k, v in d.attrs.items():
                c.attrs[k] = v


def one(job):
    import torch

    from fenics_hom.nn.data import load_bending
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.report import stability
    from fenics_hom.nn.train import preset, train

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        path, truth, D = dataset(job["data"], tmp)
        data = load_bending(path)
        s = preset(job.get("preset", "default"), **{**job.get("settings", {}), "log_every": 10**9})
        t0, c0 = time.perf_counter(), time.process_time()
        # "threads": the LM polish's BLAS threads (fenics-hom train --threads), for the row
        # that times the default as a user on an idle two-core machine runs it
        model, _, summary = train(data, s, log=lambda m: None, threads=job.get("threads", 1))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    v, a = summary["validation"], summary["all_samples"]
    st = stability(model, data.max_curvature)
    # cpu / wall of a one-thread training: below ~0.9 it shared a core (a contended time)
    res = {"train_s": wall, "cpu_s": cpu, "val_energy_max": v["energy_max"],
           "val_moment_max": v["moment_max"],
           "val_energy_mean": v["energy_mean"], "val_moment_mean": v["moment_mean"],
           "signed_energy_max_all": a["signed_energy_max"],
           "signed_moment_max_all": a["signed_moment_max"],
           "non_psd_training_range": st["training_range"]["non_psd_fraction"],
           "non_psd_beyond": st["beyond"]["non_psd_fraction"]}
    if truth is not None:
        kap = biaxial_points(data.max_curvature)
        phi, _, _ = evaluate(model, kap, hessian=False)
        ref = truth(kap)[0]
        res["biaxial_energy_max"] = float(np.max(np.abs(phi - ref) / ref))
        res["d12_over_d11_error"] = coupling(model, D[0, 0]) - D[0, 1] / D[0, 0]
    return {**job, "result": res}


def plan(quick: bool):
    from dataclasses import asdict

    from fenics_hom.nn.train import TrainSettings

    lin = {"kind": "synthetic", "plate": PLATE}
    nonlin = {"kind": "synthetic", "plate": PLATE, "gamma": 0.3}
    struct = {"kind": "file", "name": "structured_bending.h5"}
    jobs = []

    # rows measured before the Levenberg-Marquardt polish became the default (Adam 300 +
    # L-BFGS 3000) keep those settings, named in their labels and the "polish" column; every
    # other row runs the default as it ships (Adam 100 + LM 120) with one factor changed
    before_lm = {"polish": "lbfgs", "polish_iterations": 3000, "epochs": 300}

    def add(section, label, data, preset="default", lbfgs=False, threads=1, parity="none",
            as_ships=False, **settings):
        # as_ships: the default as it ships today with only `settings` changed, every
        # setting recorded (so a later change of the default reruns the row, and the table
        # shows what it ran); the other rows pin the settings of the session that measured them
        if as_ships:
            settings = {**asdict(TrainSettings()), **settings}
            settings.pop("preset")
        elif preset == "default":
            settings = {**(before_lm if lbfgs else
                           {"epochs": 100, "polish": "lm", "polish_iterations": 120}),
                        "parity": parity, "minimax_rounds": 0, **settings}
        jobs.append({"section": section, "label": label, "data": data, "preset": preset,
                     "settings": settings, **({"threads": threads} if threads > 1 else {})})

    for name, p in (("film 0.2 mm, 0.1 MPa", FILM), ("board 3 mm, 10 GPa", BOARD)):
        add("scale", f"{name}, default", {"kind": "synthetic", "plate": p})
        add("scale", f"{name}, Adam 300 + L-BFGS 3000", {"kind": "synthetic", "plate": p},
            lbfgs=True)
    for w, terms in ((0.0, "transverse"), (1e-4, "all")):
        add("regularization", f"linear plate, w3 = {w:g}, {terms}", lin, lbfgs=True,
            weight_third=w, third_terms=terms)
    for w, terms in ((0.0, "transverse"), (1e-7, "transverse"), (1e-4, "transverse"),
                     (1e-4, "all")):
        add("regularization", f"nonlinear plate, w3 = {w:g}, {terms}", nonlin, lbfgs=True,
            weight_third=w, third_terms=terms)
    for w in (0.0, 1e-8, 1e-4):
        add("regularization", f"structured, w3 = {w:g}, transverse", struct, weight_third=w)
    for n in (13, 49):
        # against the regularization section's nonlinear w3 = 1e-7 row (25 directions)
        add("samples", f"nonlinear plate, {n} directions", {**nonlin, "angles": n}, lbfgs=True)
    # the structured sheet swept in 49 directions (1,470 samples: `fenics-hom sweep
    # cells/structured.toml --angles 49 --out data/structured_bending_49.h5`), against
    # the optimizer section's default row (25): is the fit limited by angular sampling?
    add("samples", "structured, 49 directions (default)",
        {"kind": "file", "name": "structured_bending_49.h5"})
    add("architecture", "linear plate, no quadratic term", lin, quadratic=False)
    add("architecture", "structured, width 64", struct, width=64)
    add("architecture", "structured, softplus output, no rest terms, no quadratic term", struct,
        output="softplus", rest=False, quadratic=False)
    add("architecture", "structured, convexity weight 1e-2", struct, weight_convex=1e-2)
    for it in (0, 1000, 3000):
        add("optimizer", f"Adam 300 + L-BFGS {it}", struct, lbfgs=True, polish_iterations=it)
    add("optimizer", "Adam 300 + LM 120", struct, epochs=300)
    for it in (40, 120, 300):
        add("optimizer", f"Adam 100 + LM {it}" + (" (default)" if it == 120 else ""), struct,
            polish_iterations=it)
    add("optimizer", "paper protocol (Adam 1000 + 500, batch 16)", struct, "paper")
    # towards the reported metric (max error) instead of mean squares: Lawson rounds after
    # the least-squares polish, at more Jacobians and at the default's count
    add("loss", "structured, LM 120 + Lawson 5 x 20", struct, minimax_rounds=5,
        minimax_iterations=20)
    add("loss", "structured, LM 80 + Lawson 4 x 10 (the default's 120 Jacobians)", struct,
        polish_iterations=80, minimax_rounds=4, minimax_iterations=10)
    add("symmetry", "structured, parity none (the default before)", struct)
    add("symmetry", "structured, even inputs (parity auto: the default)", struct, parity="auto")
    add("symmetry", "structured, even inputs, LM 240", struct, parity="auto",
        polish_iterations=240)
    scaled5 = {"kind": "rays", "name": "scaled_bending.h5", "every": 5}
    add("convexity", "scaled, every 5th ray (1,599 samples), default", scaled5,
        parity="auto", batch_size=128)
    add("convexity", "scaled, every 5th ray, convexity weight 1", scaled5, parity="auto",
        batch_size=128, weight_convex=1.0)
    add("convexity", "scaled, every 5th ray, input-convex network", scaled5, parity="auto",
        batch_size=128, convex="icnn")
    # a weaker convexity loss on the offset sweep's every fifth ray, against the capacity
    # section's default row (same data and settings): how much convexity, at what fit?
    offset5 = {"kind": "rays", "name": "scaled_bending_offset.h5", "every": 5}
    for w in (1e-2, 1e-1):
        add("convexity", f"scaled offset sweep, every 5th ray, convexity weight {w:g}", offset5,
            parity="auto", batch_size=128, weight_convex=w)
    # is the scaled sheet's fit limited by the network's size?  The committed model's sweep
    # (the offset directions), every fifth ray, batch 128, at the default's size and larger
    add("capacity", "scaled offset sweep, every 5th ray, width 32, depth 4 (default)", offset5,
        parity="auto", batch_size=128)
    add("capacity", "scaled offset sweep, every 5th ray, width 64", offset5, parity="auto",
        batch_size=128, width=64)
    add("capacity", "scaled offset sweep, every 5th ray, depth 6", offset5, parity="auto",
        batch_size=128, depth=6)
    # is the scaled sheet's energy maximum (before contact, next to the closing axis: docs/
    # scaled-report) held up by the third-order term?  Its symmetrized sweep's every fifth ray
    # with the default as it ships (invariant inputs, LM 240, Lawson rounds), batch 128, the
    # term's weight at the default, a tenth of it and zero, two seeds each (a single training
    # per setting cannot separate settings whose maxima differ by less than the seed moves them)
    sym5 = {"kind": "rays", "name": "scaled_bending_symmetric.h5", "every": 5}
    for w in (1e-7, 1e-8, 0.0):
        for seed in (0, 1):
            add("scaled-third", f"scaled symmetrized sweep, every 5th ray, w3 = {w:g}, "
                f"seed {seed}", sym5, as_ships=True, batch_size=128, weight_third=w, seed=seed)
    # and on the whole symmetrized sweep (8,320 samples, the scene's network models/scaled-
    # moment being seed 0): how far the seed alone (initialization, Adam's batches, the
    # validation split and the Lawson hold-out) moves the Table 1 row
    for seed in (1, 2):
        add("scaled-seeds", f"scaled symmetrized sweep, default, seed {seed}",
            {"kind": "file", "name": "scaled_bending_symmetric.h5"}, as_ships=True,
            batch_size=128, seed=seed)
    # run alone (--only threads --jobs 1): the default as `fenics-hom train --threads 2` runs it
    add("threads", "structured, default, LM on 2 BLAS threads, idle machine", struct,
        threads=2)
    if quick:
        for j in jobs:
            j["settings"].update(epochs=20, polish_iterations=50, epochs_fine=0)
    return jobs


def key(job):
    # parity "none" and no Lawson rounds are what every row measured before those settings
    # existed (or became the default) ran with
    settings = {k: v for k, v in job["settings"].items()
                if (k, v) not in (("parity", "none"), ("minimax_rounds", 0))}
    return json.dumps([job["section"], job["label"], job["preset"], settings,
                       job.get("threads", 1)], sort_keys=True)


def write(results, machine, quick):
    from fenics_hom.io import atomic_write_text

    # atomic: a killed study keeps its last complete file and resumes from it
    atomic_write_text(OUT / "nn_fidelity.json", json.dumps(
        {"machine": machine, "quick": quick, "runs": results}, indent=1))
    md = ["# Trainer fidelity: what accuracy costs in training time", "",
          f"Machine (rows marked † name their own): "
          f"{', '.join(f'{k} {v}' for k, v in machine.items())}.  "
          "One training per row on one thread, two at a time on the two cores (the threads "
          "row: alone, two threads); cpu / wall is the training's CPU time over its wall "
          "time (near 1: it had a core to itself; '-': measured before it was recorded).  "
          "Errors are max relative errors on the 5 % validation split unless named otherwise."
          "  "
          "Regenerate: `docker/run python3 benchmarks/nn_fidelity.py`.", ""]
    sections = list(dict.fromkeys(r["section"] for r in results))
    for sec in sections:
        rows = [r for r in results if r["section"] == sec]
        md += [f"## {sec}", "", "| run | polish | train (s) | cpu / wall | val energy | "
               "val moment | biaxial energy | D12/D11 error | non-PSD (range / +20 %) |",
               "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            x = r["result"]
            bi = f"{100 * x['biaxial_energy_max']:.3g} %" if "biaxial_energy_max" in x else ""
            dc = f"{x['d12_over_d11_error']:+.1e}" if "d12_over_d11_error" in x else ""
            st = r["settings"]
            pol = ("none" if r["preset"] == "paper" or not st.get("polish_iterations", 1)
                   else f"{'L-BFGS' if st.get('polish') == 'lbfgs' else 'LM'} "
                        f"{st.get('polish_iterations')}")
            load = f"{x['cpu_s'] / x['train_s']:.2f}" if "cpu_s" in x else "-"
            load += " *" if x.get("note") else ""
            load += " †" if r.get("machine") else ""
            md.append(f"| {r['label']} | {pol} | {x['train_s']:.0f} | {load} | "
                      f"{100 * x['val_energy_max']:.3g} % "
                      f"| {100 * x['val_moment_max']:.3g} % | {bi} | {dc} | "
                      f"{x['non_psd_training_range']:.3f} / {x['non_psd_beyond']:.3f} |")
        md += [f"\n\\* {r['label']}: {r['result']['note']}" for r in rows
               if r["result"].get("note")]
        md += [f"\n† {r['label']}: on {r['machine']['cpu']}, {r['machine']['cores']} cores, "
               f"{r['machine']['date']}" for r in rows if r.get("machine")]
        md.append("")
    atomic_write_text(OUT / "nn_fidelity.md", "\n".join(md))
    plot(results)


def plot(results):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sections = list(dict.fromkeys(r["section"] for r in results))
    fig, axes = plt.subplots(1, len(sections), figsize=(4.2 * len(sections), 4), squeeze=False)
    for ax, sec in zip(axes[0], sections):
        for i, r in enumerate(r for r in results if r["section"] == sec):
            x = r["result"]
            err = x.get("biaxial_energy_max", x["val_energy_max"])
            ax.loglog(x["train_s"], max(err, 1e-12), "o", color=f"C{i % 10}", label=r["label"])
            # hollow: the validation moment error of the same run
            ax.loglog(x["train_s"], max(x["val_moment_max"], 1e-12), "s", mfc="none",
                      color=f"C{i % 10}")
        lo, hi = ax.dataLim.y0, ax.dataLim.y1
        if hi < 10 * lo:            # less than a decade: log axes would show no labels
            ax.set_yscale("linear")
            ax.set_xscale("linear")
        ax.minorticks_off()
        ax.set(title=sec, xlabel="training time (s)",
               ylabel="max rel. error: o energy, □ moment")
        ax.legend(fontsize=5)
    fig.tight_layout()
    fig.savefig(OUT / "nn_fidelity.png", dpi=120)
    plt.close(fig)


def main(argv=None):
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="tiny trainings (smoke run)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--only", help="run one section")
    p.add_argument("--match", help="run only the rows whose label contains this text")
    args = p.parse_args(argv)
    OUT.mkdir(exist_ok=True)
    path = OUT / "nn_fidelity.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    done = {key(r): r for r in old.get("runs", []) if old.get("quick") == args.quick}
    jobs = [j for j in plan(args.quick) if args.only in (None, j["section"])
            and (args.match is None or args.match in j["label"])]
    todo = [j for j in jobs if key(j) not in done]
    print(f"{len(jobs)} runs, {len(jobs) - len(todo)} already done", file=sys.stderr)
    results = list(done.values())
    with ProcessPoolExecutor(args.jobs) as pool:
        for i, r in enumerate(pool.map(one, todo)):
            r["machine"] = machine()        # its own: rows of one file span sessions
            results.append(r)
            x = r["result"]
            print(f"[{i + 1}/{len(todo)}] {r['section']}: {r['label']}: {x['train_s']:.0f} s, "
                  f"val e {x['val_energy_max']:.2e} m {x['val_moment_max']:.2e}"
                  + (f", biaxial {x['biaxial_energy_max']:.2e}" if "biaxial_energy_max" in x
                     else ""), file=sys.stderr, flush=True)
            order = {key(j): n for n, j in enumerate(plan(args.quick))}
            results.sort(key=lambda r: order.get(key(r), 10**9))
            # the file's machine is the one its rows without their own ran on
            write(results, old.get("machine") or machine(), args.quick)
    if not todo and results:        # nothing to run: the tables from the kept rows
        write(results, old.get("machine") or machine(), args.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
