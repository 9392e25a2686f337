#!/usr/bin/env python3
"""Do rays on the scaled sheet's symmetry lines improve its network where the strips bend?
(issues #11 and #13: the scaled row of Table 1, the compression's kappa1 in full contact).

The sweep of `scripts/scaled.py` lies half a step (0.9 deg) off the lattice's mirror lines,
but the compression strips of `scenes/compression_scaled.toml` bend exactly along a lattice
axis, where in full contact the cell sits in a valley of the energy about a degree wide
(`benchmarks/scaled_branches.py`: at -20 1/m the axis state is 6 % below the sweep's samples
0.9 deg away).  No sample lies in that valley, so the network's energy there is an
interpolation across it.  This study trains the default (batch 128, as the pipeline) on two
datasets that differ only by the symmetry lines' rays, both a fifth of the committed sweep
(so each trains in minutes):

- "offset":  the directions i = 0, 9, 10, 19, ... of the offset sweep (i mod 10 in {0, 9}: a
             set closed under the mirror and the quarter turn, 0.9 deg from each axis), 1,600
             samples;
- "axes":    the same plus the rays at 0, 45, 90 and 135 deg, 1,920 samples;
- "offset-training-judge": the "offset" set with the Lawson rounds judged on the training
             samples' maxima (`--minimax-holdout 0`), so that a round is kept, as it was for
             session 23's network (trained on the offset sweep, 8,000 samples),

from `data/scaled_bending_axes.h5` (the offset sweep extended by those rays:
`cp data/scaled_bending_offset.h5 data/scaled_bending_axes.h5; docker/run fenics-hom sweep
cells/scaled.toml --out data/scaled_bending_axes.h5 --angles 100 --steps 40 --max-curvature 25
--angle-offset 0.5 --extra-angles 0 45 90 135`), and measures each network (i) against every
sample of that file, the axis rays apart, and (ii) in the compression scene against its
native strips (the scene's cached native cases are reused, so only the sheets run), and,
beside the committed network (`models/scaled-moment`, the whole sweep), (iii) the
smallest eigenvalue of each network's Hessian along the closing axis, where the strips live
(kappa = (k1, k2, 0), k2 up to +-2 1/m), and (iv) whether each network's sheet passes contact
onset on the 80 mm strip of `scenes/compression_scaled_long.toml` (native cases reused from
`docs/compression-scaled-long/`).  Session 23's committed network (the offset sweep alone,
restored from git as PREVIOUS) is measured beside the committed one, with where each
network's largest errors lie.

    docker/run python3 benchmarks/scaled_axis_rays.py [--skip-compression]

writes benchmarks/results/scaled_axis_rays.{json,md}; the models and the compression run go
to out/scaled_axis_rays/ (not committed).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
OUT = Path(__file__).parent / "results"
WORK = ROOT / "out" / "scaled_axis_rays"
DATA = ROOT / "data" / "scaled_bending_axes.h5"
SCENE = ROOT / "scenes" / "compression_scaled.toml"
NATIVE_DIR = ROOT / "docs" / "compression-scaled"
# session 23's committed network, trained on the offset sweep alone: (label, git revision)
PREVIOUS = ("session-23", "c494bbcffee9989c694fbd6dcaca3e0379102613")
LARGEST = 10                        # the largest errors listed per network
REGULAR_DIRECTIONS = 100            # the offset sweep's rays: 2 i (k > 0) and 2 i + 1 (k < 0)
# network -> (whether its data hold the symmetry lines' rays, extra `fenics-hom train` flags);
# "offset-training-judge": the offset set with the Lawson rounds judged on the training
# samples' max (no held-out share), so a round is kept, as for session 23's network
SETS = {"offset": (False, ()), "axes": (True, ()),
        "offset-training-judge": (False, ("--minimax-holdout", "0"))}


def subset(src: Path, dst: Path, with_axes: bool) -> int:
    """The directions i with i mod 10 in {0, 9} of the regular rays, and the extra rays (the
    symmetry lines) if `with_axes`, written to `dst` (atomically: an interrupted copy is
    redone); returns the number of samples kept."""
    from fenics_hom.io import read_dataset, write_dataset

    cols, attrs, _ = read_dataset(src)
    direction = cols["ray"] // 2
    keep = (direction < REGULAR_DIRECTIONS) & np.isin(direction % 10, (0, 9))
    if with_axes:
        keep |= direction >= REGULAR_DIRECTIONS
    write_dataset(dst, {name: v[keep] for name, v in cols.items()}, attrs)
    return int(keep.sum())


def train_all(log) -> dict:
    """The trainings not done yet, one thread each, as many at once as there are cores; how
    each ran (threads, trainings at once) is kept beside its model (model-NAME.launch.json)."""
    WORK.mkdir(parents=True, exist_ok=True)
    info, todo = {}, []
    for name, (with_axes, flags) in SETS.items():
        data = WORK / ("axes.h5" if with_axes else "offset.h5")
        info[name] = {"data": str(data.relative_to(ROOT)),
                      "model": str((WORK / f"model-{name}").relative_to(ROOT)),
                      "samples": _count(data) if data.exists() else subset(DATA, data, with_axes),
                      "flags": list(flags)}
        if not (WORK / f"model-{name}" / "model.json").exists():
            todo.append((name, data, flags))
    width = max(1, os.cpu_count() or 1)
    for i in range(0, len(todo), width):
        batch = todo[i:i + width]
        procs = {}
        for name, data, flags in batch:
            log(f"training {name} ({info[name]['samples']} samples)")
            (WORK / f"model-{name}.launch.json").write_text(
                json.dumps({"threads": 1, "concurrent": len(batch)}))
            procs[name] = subprocess.Popen(
                [sys.executable, "-m", "fenics_hom", "train", str(data), "--out",
                 str(WORK / f"model-{name}"), "--batch-size", "128", "--threads", "1", *flags],
                stdout=open(WORK / f"train-{name}.log", "w"), stderr=subprocess.STDOUT)
        for name, p in procs.items():
            if p.wait() != 0:
                raise RuntimeError(f"training {name} failed: see {WORK / f'train-{name}.log'}")
    for name in SETS:
        meta = json.loads((WORK / f"model-{name}" / "model.json").read_text())
        info[name]["train_time_s"] = meta.get("train_time_s")
        launch = WORK / f"model-{name}.launch.json"
        info[name].update(json.loads(launch.read_text()) if launch.exists() else {})
        log_file = WORK / f"train-{name}.log"
        kept = [ln for ln in log_file.read_text().splitlines() if ln.startswith("lawson: kept")] \
            if log_file.exists() else []
        info[name]["lawson"] = kept[-1].removeprefix("lawson: kept ") if kept else None
    return info


def _count(path: Path) -> int:
    import h5py

    with h5py.File(path, "r") as f:
        return int(f["samples/ray"].shape[0])


def restore_previous() -> Path:
    """Session 23's committed network (the whole offset sweep, 8,000 samples), as the commit
    before its replacement left it, into WORK (once)."""
    from fenics_hom.io import model_at_revision

    return model_at_revision(ROOT, PREVIOUS[1], "models/scaled-moment",
                             WORK / f"model-{PREVIOUS[0]}")


def accuracy() -> dict:
    """Each network's max and mean errors on the regular rays and on the symmetry lines'
    rays, its summary's validation maxima, and where its largest errors lie (direction in
    degrees, curvature magnitude in 1/m)."""
    from fenics_hom.nn.data import load_bending
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.train import load_model

    data = load_bending(DATA)
    on_lines = data.ray // 2 >= REGULAR_DIRECTIONS
    closing = data.k < 0
    out = {}
    for name, d in model_dirs().items():
        model, meta = load_model(d)
        phi, m, _ = evaluate(model, data.curvature, hessian=False)
        e = np.abs(phi - data.energy) / data.energy
        mm = np.linalg.norm(m - data.moment, axis=1) / np.linalg.norm(data.moment, axis=1)
        row = {"validation": meta["errors"]["validation"]}
        for label, sel in (("regular rays", ~on_lines), ("symmetry lines", on_lines),
                           ("axis, closing", on_lines & closing & (np.abs(np.sin(
                               2 * data.angle)) < 1e-9))):
            row[label] = {"energy_max": float(e[sel].max()), "moment_max": float(mm[sel].max()),
                          "energy_mean": float(e[sel].mean()),
                          "moment_mean": float(mm[sel].mean()), "samples": int(sel.sum())}
        row["largest"] = {kind: [{"angle_deg": float(np.degrees(data.angle[i]) % 180),
                                  "k": float(data.k[i]), "error": float(err[i])}
                                 for i in np.argsort(err)[::-1][:LARGEST]]
                          for kind, err in (("energy", e), ("moment", mm))}
        row["data"] = meta["data"]["path"]
        out[name] = row
    return out


def scene_with(scene: Path, native_dir: Path, name: str, models: dict) -> tuple[Path, Path]:
    """(scene file, run directory): `scene` with its [models] replaced by its own native entry
    and `models` (label -> model), to run in WORK/name, where the finished native cases of
    `native_dir` are copied so that only the sheets run."""
    import tomllib

    run_dir = WORK / name
    (run_dir / "cases").mkdir(parents=True, exist_ok=True)
    for f in (native_dir / "cases").glob("native*.json"):
        shutil.copy(f, run_dir / "cases" / f.name)
    text = scene.read_text()
    lines = [f'native = "{tomllib.loads(text)["models"]["native"]}"']
    lines += [f'{label} = "{model}"' for label, model in models.items()]
    path = WORK / f"{name}.toml"
    path.write_text(text.split("[models]")[0] + "[models]\n" + "\n".join(lines) + "\n")
    return path, run_dir


def simulate(path: Path, run_dir: Path, *only: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fenics_hom", "simulate", str(path), "--out",
                           str(run_dir), *(("--only", *only) if only else ())], cwd=ROOT,
                          capture_output=True, text=True)


def compression(log) -> dict:
    """The scene with the networks (uncoupled and coupled) beside its native strips."""
    models = {f"{label}{name}": f"{kind}{(WORK / f'model-{name}').relative_to(ROOT)}"
              for name in SETS for label, kind in (("moment-", ""), ("coupled-", "coupled:"))}
    path, run_dir = scene_with(SCENE, NATIVE_DIR, "compression", models)
    log("compression: " + " ".join(SETS))
    r = simulate(path, run_dir)
    if r.returncode != 0:
        raise RuntimeError(f"simulate failed ({r.returncode}): {r.stderr[-2000:]}")
    return json.loads((run_dir / "compression.json").read_text())


LONG_SCENE = ROOT / "scenes" / "compression_scaled_long.toml"
LONG_NATIVE_DIR = ROOT / "docs" / "compression-scaled-long"
AXIS_K1 = (-14.0, -16.0, -17.0, -18.0, -19.0, -20.0, -22.0, -25.0)
AXIS_K2 = (-2.0, -1.0, 0.0, 1.0, 2.0)


def model_dirs() -> dict:
    return {"committed": ROOT / "models" / "scaled-moment", PREVIOUS[0]: restore_previous(),
            **{name: WORK / f"model-{name}" for name in SETS}}


def committed_data() -> str:
    """What the committed network was trained on, from its model.json."""
    d = json.loads((model_dirs()["committed"] / "model.json").read_text())["data"]
    return f"trained on `{d['path']}`, {d['samples']:,} samples"


def axis_hessian() -> dict:
    """Per network and k1: the smallest Hessian eigenvalue over k2 in AXIS_K2, relative to
    the largest, and the smallest d2Phi/dk2^2 (the transverse stiffness)."""
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.train import load_model

    out = {}
    for name, d in model_dirs().items():
        model, _ = load_model(d)
        rows = []
        for k1 in AXIS_K1:
            kap = np.array([[k1, k2, 0.0] for k2 in AXIS_K2])
            _, _, H = evaluate(model, kap, hessian=True)
            ev = np.linalg.eigvalsh(H)
            rows.append({"k1": k1, "min_eig_over_max": float((ev[:, 0] / ev[:, -1]).min()),
                         "min_H22": float(H[:, 1, 1].min())})
        out[name] = rows
    return out


def long_strip(log) -> dict:
    """Each network's sheet on the 80 mm strip, one label at a time (a failed sheet stops
    only its own run): per sheet the exit code, its last message and the last dL reached;
    kappa1 errors per step where the native case has run; the scene's compression (m)."""
    import tomllib

    labels = {f"moment-{name}": str(d.relative_to(ROOT)) for name, d in model_dirs().items()}
    path, run_dir = scene_with(LONG_SCENE, LONG_NATIVE_DIR, "long", labels)
    sheets = {}
    for label in labels:
        log(f"80 mm strip: {label}")
        r = simulate(path, run_dir, label)
        sheets[label] = {"returncode": r.returncode,
                         "message": r.stderr.strip().splitlines()[-1][:300] if r.returncode
                         else ""}
    rows = []
    comp = run_dir / "compression.json"
    if comp.exists():
        rows = json.loads(comp.read_text())["rows"]
        for label, sheet in sheets.items():
            sheet["last_dL"] = max((x["dL"] for x in rows if x["model"] == label), default=0.0)
    return {"sheets": sheets, "errors": errors_by_step({"rows": rows}),
            "compression_m": tomllib.loads(LONG_SCENE.read_text())["load"]["compression"]}


def errors_by_step(comp: dict) -> list[dict]:
    """Per width and load step: native kappa1 and each model's relative kappa1 error."""
    rows = []
    by = {}
    for r in comp["rows"]:
        by.setdefault((r.get("width"), r["dL"]), {})[r["model"]] = r
    for (width, dL), models in sorted(by.items(), key=lambda t: (t[0][0] or 0, t[0][1])):
        nat = models.get("native")
        if nat is None:
            continue
        row = {"width": width, "dL": dL, "native_kappa1": nat["kappa1"]}
        for label, r in models.items():
            if label != "native":
                row[label] = (r["kappa1"] - nat["kappa1"]) / abs(nat["kappa1"])
        rows.append(row)
    return rows


def write(result) -> None:
    OUT.mkdir(exist_ok=True)
    (OUT / "scaled_axis_rays.json").write_text(json.dumps(result, indent=1))
    lines = ["# Rays on the scaled sheet's symmetry lines: a fifth of the sweep with and "
             "without them", "",
             f"Written by `docker/run python3 benchmarks/scaled_axis_rays.py` "
             f"({result['machine']}, {result['wall_time_s']:.0f} s; the trainings' threads "
             "and how many ran at once in the table).  Data: `data/scaled_bending_axes.h5`; "
             "sets and settings in the script's docstring.  Errors: |Phi - psi| / psi and "
             "|dPhi/dk - m| / |m| over the file's samples of each kind (the regular rays: "
             "mostly unseen by both networks; the symmetry lines' rays: seen by 'axes' only).",
             "", "| network | samples | train (s) | Lawson: kept | validation energy / moment "
             "(own split) | regular rays: max energy / moment | symmetry lines: max | axis, "
             "closing: max | axis, closing: mean |", "|---|---|---|---|---|---|---|---|---|"]
    def pair(d, kind="max"):
        return f"{100 * d['energy_' + kind]:.2f} % / {100 * d['moment_' + kind]:.2f} %"

    for name in SETS:
        i, a = result["sets"][name], result["accuracy"][name]
        lines.append(f"| {name} | {i['samples']} | {i['train_time_s']:.0f} "
                     f"({i.get('threads', '?')} thr, {i.get('concurrent', '?')} at once) | "
                     f"{i.get('lawson') or '-'} | {pair(a['validation'])} | "
                     f"{pair(a['regular rays'])} | {pair(a['symmetry lines'])} | "
                     f"{pair(a['axis, closing'])} | {pair(a['axis, closing'], 'mean')} |")
    whole = [n for n in result["accuracy"] if n not in SETS]
    lines += ["", "## The networks of the whole sweep", "",
              f"'committed': `models/scaled-moment`; '{PREVIOUS[0]}': the committed network "
              f"of git revision {PREVIOUS[1][:10]}, trained on the offset sweep alone.  Same "
              "columns as above, then the directions (deg) and curvatures (1/m) of the "
              f"{LARGEST} largest energy and moment errors.", "",
              "| network | data | validation (own split) | regular rays: max | symmetry lines: "
              "max | axis, closing: max | axis, closing: mean |", "|---|---|---|---|---|---|---|"]
    for name in whole:
        a = result["accuracy"][name]
        lines.append(f"| {name} | `{a['data']}` | {pair(a['validation'])} | "
                     f"{pair(a['regular rays'])} | {pair(a['symmetry lines'])} | "
                     f"{pair(a['axis, closing'])} | {pair(a['axis, closing'], 'mean')} |")
    for name in whole:
        for kind, top in result["accuracy"][name]["largest"].items():
            lines.append(f"\n{name}, largest {kind} errors: " + ", ".join(
                f"{100 * t['error']:.2f} % ({t['angle_deg']:.1f} deg, {t['k']:g})"
                for t in top) + ".")
    steps = result.get("compression_errors")
    if steps:
        labels = [k for k in steps[0] if k not in ("width", "dL", "native_kappa1")]
        lines += ["", "## Compression (`scenes/compression_scaled.toml`): kappa1 against the "
                  "native strips", "",
                  "Signed relative kappa1 error of each sheet at each load step ('coupled-': "
                  "the membrane network at eps - C kappa, as the scene's `coupled`).", "",
                  "| width (m) | dL (mm) | native kappa1 (1/m) | " + " | ".join(labels) + " |",
                  "|---|---|---|" + "---|" * len(labels)]
        for r in steps:
            lines.append(f"| {r['width']:g} | {1000 * r['dL']:.3g} | {r['native_kappa1']:.3f} | "
                         + " | ".join(f"{100 * r[k]:+.2f} %" if k in r else "-"
                                      for k in labels) + " |")
        lines += ["", "Largest |error| per sheet: " + ", ".join(
            f"{k} {100 * max(abs(r[k]) for r in steps if k in r):.2f} %" for k in labels) + "."]
    hess = result.get("axis_hessian")
    if hess:
        names = list(hess)
        lines += ["", "## The networks' Hessians along the closing axis", "",
                  "Smallest eigenvalue over the largest of d2Phi/dkappa2 at kappa = (k1, k2, 0), "
                  f"the minimum over k2 in {list(AXIS_K2)} 1/m (negative: the sheet is unstable "
                  f"there; 'committed': `models/scaled-moment`, {committed_data()}).", "",
                  "| k1 (1/m) | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        for i, k1 in enumerate(AXIS_K1):
            lines.append(f"| {k1:g} | " + " | ".join(
                f"{hess[n][i]['min_eig_over_max']:+.3f}" for n in names) + " |")
    long = result.get("long_strip")
    if long:
        import re

        lines += ["", "## The 80 mm strip (`scenes/compression_scaled_long.toml`)", "",
                  "| sheet | exit code | dL reached (mm) | message |", "|---|---|---|---|"]
        for label, r in long["sheets"].items():
            failed = re.search(r"load step to ([0-9.]+) failed", r["message"])
            dl_mm = 1000 * long["compression_m"]
            reached = (f"failed at {dl_mm * float(failed.group(1)):.2f}" if failed
                       else f"{1000 * r.get('last_dL', 0):.2f}")
            msg = r["message"].split(": ", 2)[-1].replace("|", "/")[:160]
            lines.append(f"| {label} | {r['returncode']} | {reached} | {msg} |")
        steps = long.get("errors") or []
        if steps:
            labels = [k for k in steps[0] if k not in ("width", "dL", "native_kappa1")]
            lines += ["", "Signed relative kappa1 error against the native strip:", "",
                      "| dL (mm) | native kappa1 (1/m) | " + " | ".join(labels) + " |",
                      "|---|---|" + "---|" * len(labels)]
            for r in steps:
                lines.append(f"| {1000 * r['dL']:.3g} | {r['native_kappa1']:.3f} | " + " | ".join(
                    f"{100 * r[k]:+.2f} %" if k in r else "-" for k in labels) + " |")
    (OUT / "scaled_axis_rays.md").write_text("\n".join(lines) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--skip-compression", action="store_true")
    args = ap.parse_args(argv)

    def log(s):
        print(s, file=sys.stderr, flush=True)

    tic = time.perf_counter()
    if not DATA.exists():
        log(f"{DATA}: missing; see the docstring for the command that extends the sweep")
        return 2
    sets = train_all(log)
    result = {"sets": sets, "accuracy": accuracy(),
              "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"}
    if not args.skip_compression:
        comp = compression(log)
        result["compression_errors"] = errors_by_step(comp)
    result["axis_hessian"] = axis_hessian()
    if not args.skip_compression:
        result["long_strip"] = long_strip(log)
    result["wall_time_s"] = time.perf_counter() - tic
    write(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
