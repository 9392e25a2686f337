#!/usr/bin/env python3
"""Every committed network, retrained from the committed sweeps with `fenics-hom train`, its
report, and the Table 1 comparison with the paper (docs/table1.md, docs/table1.json).

    docker/run python3 scripts/models.py [--jobs 2] [--only NAME ...] [--force]

A model whose model.json already records the same data (sha256) and the same command is kept
(so a killed run resumes); --force retrains.  Reports go to docs/<name>-report/ for the
materials and to models/<name>/report/ for the plate ablation models.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# the default until session 43 (three of Lawson's full steps): the models of earlier studies
# keep it, so their rows stay what those studies measured, and so do the membrane networks
# until they are retrained with today's default and the scenes rerun with them (not yet:
# docs/results.md, "Scaled sheets", session 43)
LAWSON3 = ["--minimax-step", "1", "--minimax-rounds", "3"]

# name -> (dataset, extra train flags, report directory)
MODELS = {
    "structured-moment": ("data/structured_bending.h5", [], "docs/structured-report"),
    "sandwich-moment": ("data/sandwich_bending.h5", [], "docs/sandwich-report"),
    "bimaterial-moment": ("data/bimaterial_bending.h5", [], "docs/bimaterial-report"),
    "bimaterial-membrane": ("data/bimaterial_stretch.h5", LAWSON3, None),
    "structured-membrane": ("data/structured_stretch.h5", LAWSON3, None),
    "sandwich-membrane": ("data/sandwich_stretch.h5", LAWSON3, None),
    "rods-moment": ("data/rods_bending.h5", [], "docs/rods-report"),
    "rods-membrane": ("data/rods_stretch.h5", LAWSON3, None),
    # the paper's 8,000 samples at batch 128 (scripts/scaled.py: half a step off the axes),
    # plus 320 on rays along the lattice's mirror lines, where the compressed strips bend, swept
    # with the probe's contact checks (data/scaled_bending_checked.h5) and each orbit under the
    # square cell's mirror and quarter turn put on its lowest branch (fenics-hom symmetrize),
    # so the default takes the square's invariant inputs with corners rounded at 0.02: the
    # scene's network (docs/results.md, "Scaled sheets", session 40)
    "scaled-moment": ("data/scaled_bending_symmetric.h5", ["--batch-size", "128"],
                      "docs/scaled-report"),
    # the same plan before the checks, not symmetrized, on the raw curvature inputs: the
    # scene's network until session 40
    "scaled-moment-axes": ("data/scaled_bending_axes.h5",
                           ["--batch-size", "128", *LAWSON3],
                           "models/scaled-moment-axes/report"),
    # the scene's network with the default until session 43 (three Lawson rounds), and with
    # five instead of three: whether the rounds, still lowering the held-out max at the third,
    # close the energy column (they do not: session 40, docs/results.md); and the symmetrized
    # sweep with sharper (d = 0.005, 0.01) and wider (0.05) corners and with plain squares
    # (0): the sharpest fits tighter, but its 4 cm strip fails on two ranks (session 39); the
    # others fit looser and solve slower (sessions 39-40); and each even invariant squared and
    # rounded side by side (--squares both): looser, its largest errors in full contact next
    # to the axis (session 41); and six rounds of the shorter Lawson step (--minimax-step
    # 0.5), the best of benchmarks/lawson_variants.py's iterations at six rounds (session 42)
    **{name: ("data/scaled_bending_symmetric.h5", ["--batch-size", "128", *flags],
              f"models/{name}/report")
       for name, flags in (("scaled-moment-lawson3", LAWSON3),
                           ("scaled-moment-lawson5", ["--minimax-step", "1",
                                                      "--minimax-rounds", "5"]),
                           ("scaled-moment-symmetric", ["--kink", "0.005", *LAWSON3]),
                           ("scaled-moment-symmetric-k01", ["--kink", "0.01", *LAWSON3]),
                           ("scaled-moment-symmetric-k05", ["--kink", "0.05", *LAWSON3]),
                           ("scaled-moment-symmetric-plain", ["--kink", "0", *LAWSON3]),
                           ("scaled-moment-both", ["--squares", "both", *LAWSON3]),
                           ("scaled-moment-damped", ["--minimax-step", "0.5",
                                                     "--minimax-rounds", "6"]))},
    # scaled-moment-axes's plan swept again with the probe's contact checks (the 30
    # interpenetrated samples of its file corrected), trained alike on raw inputs: its
    # 4 cm strip stalls at dL = 0.98 mm (docs/results.md, "Scaled sheets", session 31)
    "scaled-moment-checked": ("data/scaled_bending_checked.h5", ["--batch-size", "128",
                                                                 *LAWSON3],
                              "models/scaled-moment-checked/report"),
    "scaled-membrane": ("data/scaled_stretch.h5", LAWSON3, None),
    # the authors' training protocol (--preset paper) on each material's own sweep, beside the
    # default's row: whether a gap to the paper's Table 1 is the data's or the trainer's
    # (batch 128 on the scaled sheet, as the paper trains that material)
    "structured-moment-paper": ("data/structured_bending.h5", ["--preset", "paper"],
                                "models/structured-moment-paper/report"),
    "sandwich-moment-paper": ("data/sandwich_bending.h5", ["--preset", "paper"],
                              "models/sandwich-moment-paper/report"),
    "bimaterial-moment-paper": ("data/bimaterial_bending.h5", ["--preset", "paper"],
                                "models/bimaterial-moment-paper/report"),
    "rods-moment-paper": ("data/rods_bending.h5", ["--preset", "paper"],
                          "models/rods-moment-paper/report"),
    "scaled-moment-paper": ("data/scaled_bending_axes.h5",
                            ["--preset", "paper", "--batch-size", "128"],
                            "models/scaled-moment-paper/report"),
    "plate-moment": ("data/plate_bending.h5", [], "models/plate-moment/report"),
    "plate-moment-paper": ("data/plate_bending.h5", ["--preset", "paper"],
                           "models/plate-moment-paper/report"),
    "plate-energy-only": ("data/plate_bending.h5", ["--variant", "energy-only"],
                          "models/plate-energy-only/report"),
    "plate-nhylc": ("data/plate_bending.h5", ["--variant", "nhylc"],
                    "models/plate-nhylc/report"),
    "plate-no-third": ("data/plate_bending.h5", ["--variant", "no-third-order"],
                       "models/plate-no-third/report"),
}


def run(cmd, log):
    print("+", " ".join(map(str, cmd)), file=sys.stderr, flush=True)
    with open(log, "w") as f:
        subprocess.run([str(c) for c in cmd], check=True, cwd=ROOT, stderr=f)


# settings added to `fenics-hom train` since some models were trained, with the value those
# models were trained with (the behaviour before the setting existed), so a later change of
# the setting's default retrains them
BEFORE_ADDED = {"minimax_step": 1.0}


def up_to_date(name, data, flags) -> bool:
    meta_path = ROOT / "models" / name / "model.json"
    if not meta_path.exists():
        return False
    meta = json.loads(meta_path.read_text())
    from fenics_hom.nn.train import ARCHITECTURE_DEFAULTS

    if _stale(meta, data) or meta.get("command") != flags:
        return False
    stored = {**BEFORE_ADDED, **(meta.get("settings") or {})}
    today = expected_settings(data, flags, meta.get("kind"))
    if not today.get("minimax_rounds") and not stored.get("minimax_rounds"):
        # without Lawson rounds (the paper's protocol) the step is never used
        stored.pop("minimax_step")
        today.pop("minimax_step")
    added = set(today) - set(stored)
    if any(stored.get(k) != today.get(k) for k in set(stored) | set(today) - added):
        return False
    # a setting added since the model was trained keeps it current only where, on this data,
    # it builds the network the model is (invariant inputs: only a symmetrized sweep selects
    # them), so a new option does not retrain every model
    return not added or (architecture_today(data, flags, meta.get("kind"))
                         == {**ARCHITECTURE_DEFAULTS, **meta.get("architecture", {})})


def architecture_today(data, flags, kind) -> dict:
    """The architecture `fenics-hom train DATA FLAGS` would build today (untrained)."""
    from fenics_hom.nn.data import load_any
    from fenics_hom.nn.train import TrainSettings, architecture, build_model

    d, _ = load_any(ROOT / data)
    return architecture(build_model(d, TrainSettings(**expected_settings(data, flags, kind))))


def expected_settings(data, flags, kind) -> dict:
    """The settings `fenics-hom train DATA FLAGS` would train with today (so a changed
    default retrains the models that use it)."""
    import argparse
    from dataclasses import asdict

    from fenics_hom.cli import train as cli

    p = argparse.ArgumentParser()
    cli.add_args(p)
    return asdict(cli.settings(p.parse_args([data, "--out", "-", *flags]), kind or "bending"))


def one(name, force, jobs=1, threads=1):
    from fenics_hom.io import atomic_write_text, machine

    data, flags, report = MODELS[name]
    exe = [sys.executable, "-m", "fenics_hom"]
    out = ROOT / "models" / name
    if force or not up_to_date(name, data, flags):
        out.mkdir(parents=True, exist_ok=True)
        # --threads changes the time, not the model (round-off): not part of the command
        run(exe + ["train", data, "--out", out, *flags, "--threads", threads],
            out / "train.log")
        meta = json.loads((out / "model.json").read_text())
        meta["command"] = flags
        meta["concurrent_trainings"] = jobs     # the train time's conditions
        meta["machine"] = machine()
        atomic_write_text(out / "model.json", json.dumps(meta, indent=1))
    if report:
        run(exe + ["report", out, data, "--out", report], out / "report.log")
    return name


def table1(names):
    from fenics_hom.nn.report import PAPER_TABLE1

    rows = []
    for name in names:
        data, flags, report = MODELS[name]
        if not report or not (ROOT / report / "report.json").exists():
            continue
        rep = json.loads((ROOT / report / "report.json").read_text())
        meta = json.loads((ROOT / "models" / name / "model.json").read_text())
        paper = PAPER_TABLE1.get(rep.get("cell_type"))
        rows.append({"model": name, "data": data, "stale": _stale(meta, data),
                     "preset": meta.get("preset"),
                     "variant": meta["variant"],
                     "validation": rep["validation"], "all_samples": rep["all_samples"],
                     "paper": rep.get("paper_table1"), "train_time_s": meta["train_time_s"],
                     "train_conditions": _conditions(meta), "machine": meta.get("machine"),
                     "non_psd": {k: v["non_psd_fraction"] for k, v in rep["stability"].items()},
                     "data_convex_along_rays": rep["data_convexity"]["convex_along_rays"],
                     "data_first_order": rep["data_convexity"].get("first_order"),
                     "paper_material": paper[0] if paper else None})
    md = ["# Table 1: validation errors of the committed networks", "",
          "Written by `docker/run python3 scripts/models.py` from the models' reports.  Ours: "
          "max over the validation split of |Phi - psi|/psi and |dPhi/dk - m|/|m|; the "
          "authors' printout: max over all samples of the signed 1 - Phi/psi and of the signed "
          "moment components over |m|.  Data convex: whether any convex energy passes "
          "through the samples (first-order test over all pairs, a pair failing when its gap "
          "is below -0.1 % of its larger energy; the share of samples that fail it); where "
          "it does, the network's Hessian should be PSD.  (The ray test is relative to the "
          "largest d2psi/dk2 instead, so a slight non-convexity along a ray can pass the "
          "pair test.)  Train times: "
          f"wall clock, {_machines(rows)}, with the polish's BLAS threads and the number of "
          "trainings run at once.", "",
          "| model | preset, variant | val energy | val moment | paper energy | paper moment | "
          "signed energy (all) | signed moment (all) | data convex | non-PSD (range / +20 %) "
          "| train (s) |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        v, a, p = r["validation"], r["all_samples"], r["paper"]
        pe = f"{100 * p['energy_max']:.3f} %" if p else "-"
        pm = f"{100 * p['moment_max']:.2f} %" if p else "-"
        name = r["model"] + (" (trained on an earlier version of its data: retrain)"
                             if r["stale"] else "")
        md.append(f"| {name} | {r['preset']}, {r['variant']} | "
                  f"{100 * v['energy_max']:.4f} % | {100 * v['moment_max']:.4f} % | {pe} | {pm} | "
                  f"{100 * a['signed_energy_max']:.4f} % | {100 * a['signed_moment_max']:.4f} % | "
                  f"{_convex_text(r['data_first_order'])} | "
                  f"{r['non_psd']['training_range']:.3f} / {r['non_psd']['beyond']:.3f} | "
                  f"{r['train_time_s']:.0f} {r['train_conditions']} |")
    md += ["", "Datasets: " + "; ".join(f"{r['model']} `{r['data']}`" for r in rows) + "."]
    mem = membranes(names)
    md += ["", "## Membrane networks", "",
           "Max relative errors of energy and stress (the conjugate stress d psi/dE) over the "
           "training and validation splits, whether the stretch data are convex along their "
           "rays and as a whole (first-order test), and the fraction of a grid over the "
           "training strains' box (its E11 <= 0 half, where a compressed strip lives, and its "
           "points inside the samples' convex hull, where the network interpolates) where the "
           "network's Hessian is indefinite.",
           "", "| model | train energy | train stress | val energy | val stress | data convex "
           "along rays | data convex | non-PSD (box / E11 <= 0 / sample hull) | min eigenvalue "
           "/ max (box) | train (s) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in mem:
        t, v, st = r["train"], r["validation"], r["stability"]
        md.append(f"| {r['model']} | {100 * t['energy_max']:.2f} % | {100 * t['moment_max']:.2f} % "
                  f"| {100 * v['energy_max']:.2f} % | {100 * v['moment_max']:.2f} % | "
                  f"{'yes' if r['data_convex_along_rays'] else 'no'} "
                  f"({r['data_min_second_derivative_relative']:+.3f}) | "
                  f"{_convex_text(r['data_first_order'])} | "
                  f"{st['strain_box']['non_psd_fraction']:.3f} / "
                  f"{st['compressive']['non_psd_fraction']:.3f} / "
                  f"{_fraction(st['sample_hull']['non_psd_fraction'])} | "
                  f"{st['strain_box']['hessian_min_eig_relative']:+.3f} | "
                  f"{r['train_time_s']:.0f} {r['train_conditions']} |")
    (ROOT / "docs" / "table1.json").write_text(json.dumps(rows, indent=1))
    (ROOT / "docs" / "table1_membrane.json").write_text(json.dumps(mem, indent=1))
    (ROOT / "docs" / "table1.md").write_text("\n".join(md) + "\n")


def _fraction(x) -> str:
    return "-" if x is None else f"{x:.3f}"


def _stale(meta, data) -> bool:
    """Whether the dataset changed since the model was trained on it (its sha256)."""
    from fenics_hom.nn.data import file_hash

    return meta.get("data", {}).get("sha256") != file_hash(ROOT / data)


def _machines(rows) -> str:
    cpus = sorted({f"{m['cpu']}, {m['cores']} cores" for r in rows if (m := r["machine"])})
    return "on " + "; ".join(cpus) if cpus else "machine not recorded"


def _conditions(meta) -> str:
    """How a training's time was taken: BLAS threads of its polish, trainings at once."""
    t, j = meta.get("threads"), meta.get("concurrent_trainings")
    return f"({t} thr, {j} at once)" if t and j else "(conditions not recorded)"


def _convex_text(fo) -> str:
    if fo is None:
        return "-"
    if fo["convex"]:
        return "yes"
    return f"no ({100 * fo['failing_sample_fraction']:.1f} % of samples)"


def membranes(names):
    """Errors and Hessian definiteness of the membrane networks (no report directory)."""
    from fenics_hom.nn.data import load_membrane
    from fenics_hom.nn.report import membrane_stability, pair_convexity, ray_convexity
    from fenics_hom.nn.train import load_model

    rows = []
    for name in names:
        data_path, _, report = MODELS[name]
        meta_path = ROOT / "models" / name / "model.json"
        if report or not meta_path.exists():
            continue
        model, meta = load_model(ROOT / "models" / name)
        if meta.get("kind") != "membrane":
            continue
        data = load_membrane(ROOT / data_path)
        conv = ray_convexity(data)
        rows.append({"model": name, "train": meta["errors"]["train"],
                     "validation": meta["errors"]["validation"],
                     "train_time_s": meta["train_time_s"],
                     "train_conditions": _conditions(meta),
                     "data_convex_along_rays": conv["convex_along_rays"],
                     "data_min_second_derivative_relative":
                         conv["min_second_derivative_relative"],
                     "data_first_order": {k: v for k, v in pair_convexity(data).items()
                                          if k != "worst_per_sample"},
                     "stability": membrane_stability(model, data.curvature)})
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--only", nargs="+", choices=sorted(MODELS))
    p.add_argument("--force", action="store_true")
    p.add_argument("--threads", type=int, default=1,
                   help="threads per training's dense algebra (fenics-hom train --threads)")
    args = p.parse_args(argv)
    names = args.only or list(MODELS)
    with ThreadPoolExecutor(args.jobs) as pool:
        # the trainings that can run at once: no more than there are models to train
        at_once = min(args.jobs, len(names))
        for name in pool.map(lambda n: one(n, args.force, at_once, args.threads), names):
            print(f"done: {name}", file=sys.stderr, flush=True)
    table1(list(MODELS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
