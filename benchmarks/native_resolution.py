"""Is the native reference converged, and does the homogenized sheet converge to it?  A
compression scene's native sample (a `native-tets` plate or a `native:CELL.toml` tiling)
solved at several in-plane mesh sizes and element layers through the thickness, and
(--sheet LABEL) the scene's sheet model at the same in-plane mesh sizes; every load step's
kappa1, kappa2 (the fit compression.md reports) compared with the finest native setting's.

    docker/run python3 benchmarks/native_resolution.py [--scene S] [--label native-tets]
        [--settings 0.005:2 0.0025:2 0.0025:4 ...] [--sheet native] [--cases=-w32 ...]
        [--resume]

Settings are mesh_size:layers pairs (m, count), the last the reference.  The tables are
rewritten after every run; --resume keeps the runs already in the JSON (same case, model,
mesh size and layers), so a stopped study goes on where it was.  Solve times exclude setup;
each run records the machine's load average (above 1: other processes shared the cores).
Writes benchmarks/results/native_resolution_<scene>.{md,json}.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
from pathlib import Path


def main(argv=None):
    from dataclasses import replace

    from mpi4py import MPI

    from curvature_runs import run_curvatures
    from scene_models import refuse_missing_models

    from fenics_hom.experiments.compression import load

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_plate.toml")
    p.add_argument("--label", default="native-tets", help="the [models] label of the sample")
    p.add_argument("--settings", nargs="+", default=["0.005:2", "0.0025:2", "0.0025:4"],
                   help="mesh_size:layers pairs; the last is the reference")
    p.add_argument("--sheet", default=None,
                   help="a [models] label of a sheet model, run at each setting's mesh size")
    p.add_argument("--cases", nargs="+", default=None,
                   help="case suffixes to run (e.g. --cases=-w32; default every case)")
    p.add_argument("--resume", action="store_true", help="keep the runs already written")
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    scene, models, native, cases = load(a.scene)
    for label in (a.label, a.sheet):
        if label is not None and label not in models:
            raise SystemExit(f"{a.scene}: no [models] entry {label!r}")
    if not str(models[a.label]).startswith("native"):
        raise SystemExit(f"{a.scene}: [models] {a.label!r} is not a native sample")
    # load() checks only cell files (the command line may replace a network entry)
    refuse_missing_models(p, a.scene, models, [m for m in (a.label, a.sheet) if m is not None])
    # "h:n" (mesh size, element layers) or "h" (the cell's own layers: laminates and shells
    # set theirs in the cell file)
    settings = [(float(s.split(":")[0]), int(s.split(":")[1]) if ":" in s else None)
                for s in a.settings]
    path = Path(a.out) / f"native_resolution_{Path(a.scene).stem}.json"
    runs = json.loads(path.read_text())["runs"] if a.resume and path.exists() else []
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    jobs = [(a.label, h, n, True) for h, n in settings]
    if a.sheet:
        jobs += [(a.sheet, h, None, False) for h in dict.fromkeys(h for h, _ in settings)]
    for suffix, case in cases:
        if a.cases is not None and suffix not in a.cases:
            continue
        for label, h, layers, is_native in jobs:
            key = (suffix, label, h, layers)
            if any((r["case"], r["model"], r["mesh_size"], r["layers"]) == key for r in runs):
                continue
            if not is_native:         # the sheet: its own mesh size, the scene's native table
                ks, prob, _, solve = run_curvatures(replace(case, mesh_size=h), models[label],
                                                    native, MPI.COMM_WORLD)
            else:
                opts = {**native, "mesh_size": h}
                if layers is not None:
                    opts["layers"] = layers
                ks, prob, _, solve = run_curvatures(case, models[label], opts, MPI.COMM_WORLD)
            runs.append({"case": suffix, "width": case.size[1], "model": label,
                         "native": is_native,
                         "mesh_size": h, "layers": layers, "unknowns": prob.n_unknowns(),
                         "solve_s": solve, "load_average": os.getloadavg()[0],
                         "commit": commit,
                         "kappa": {f"{d:.9g}": list(k) for d, k in sorted(ks.items())}})
            print({k: v for k, v in runs[-1].items() if k != "kappa"}, flush=True)
            del prob
            if MPI.COMM_WORLD.rank == 0:
                _write(a, runs, settings)
    if MPI.COMM_WORLD.rank == 0:
        _write(a, runs, settings)


def _diff(r, ref, i) -> float:
    """max over the load steps both reached of |kappa_i - kappa_i,ref| / |kappa_i,ref|."""
    common = [d for d in r["kappa"] if d in ref["kappa"]]
    return max((abs(r["kappa"][d][i] - ref["kappa"][d][i]) / abs(ref["kappa"][d][i])
                for d in common), default=float("nan"))


def richardson(k):
    """(observed order p, extrapolated value) from values k at three mesh sizes that halve
    (coarsest first): p = log2((k0 - k1) / (k1 - k2)),
    k_inf = k2 + (k2 - k1) / (2^p - 1).  None where the differences do not shrink
    monotonically (no asymptotic range)."""
    import math

    d1, d2 = k[0] - k[1], k[1] - k[2]
    if d1 == 0 or d2 == 0 or d1 * d2 < 0 or abs(d2) >= abs(d1):
        return None
    p = math.log2(d1 / d2)
    return p, k[2] + (k[2] - k[1]) / (2**p - 1)


def _extrapolated(runs) -> list[str]:
    """Per case and model, kappa2 at the last load step at the three finest mesh sizes (the
    most layers at each), Richardson's observed order and the extrapolated limit."""
    lines = ["", "Richardson extrapolation of kappa2 at the last load step (the three finest "
             "mesh sizes that halve, the most layers at each):", "",
             "| case | model | mesh sizes (mm) | kappa2 (1/m) | observed order | "
             "extrapolated kappa2 (1/m) |", "|---|---|---|---|---|---|"]
    for case, model in dict.fromkeys((r["case"], r["model"]) for r in runs):
        best = {}
        for r in runs:
            if (r["case"], r["model"]) == (case, model) and (
                    r["mesh_size"] not in best
                    or (r["layers"] or 0) > (best[r["mesh_size"]]["layers"] or 0)):
                best[r["mesh_size"]] = r
        hs = sorted(best, reverse=True)[-3:]
        if len(hs) < 3 or any(abs(hs[i] / hs[i + 1] - 2) > 1e-6 for i in (0, 1)):
            continue
        step = max(set.intersection(*(set(best[h]["kappa"]) for h in hs)), key=float)
        k = [best[h]["kappa"][step][1] for h in hs]
        ext = richardson(k)
        lines.append(f"| {case} | {model} | {', '.join(f'{h * 1e3:g}' for h in hs)} | "
                     f"{', '.join(f'{v:.4f}' for v in k)} | "
                     f"{f'{ext[0]:.2f}' if ext else '-'} | {f'{ext[1]:.4f}' if ext else '-'} |")
    return lines


def _write(a, runs, settings) -> None:
    """The tables so far (rewritten after every run, so a long study keeps what it did)."""
    from fenics_hom.io import machine

    def native_at(case, h, layers):
        return next((q for q in runs if q["case"] == case and q["model"] == a.label
                     and q["mesh_size"] == h and q["layers"] == layers), None)

    finest, info = settings[-1], machine()
    lines = [f"# Native sample resolution\n\nScene `{a.scene}`, native model `{a.label}`"
             f"{f', sheet model `{a.sheet}`' if a.sheet else ''}, machine {info}.  "
             "Differences: max over load steps of |kappa - kappa_ref| / |kappa_ref|, against "
             f"the native sample at the finest setting ({finest[0] * 1e3:g} mm, "
             f"{finest[1] if finest[1] is not None else 'the cell file'} "
             "layers) and, for the sheet, against the native sample at the same in-plane mesh "
             "size with the most layers run.  Solve times exclude setup; load: the 1-minute "
             "load average at the run's end (above 1: other processes shared the cores).\n",
             "| case | model | mesh size (mm) | layers | unknowns | vs finest native: kappa1, "
             "kappa2 | vs native at this mesh: kappa2 | kappa1, kappa2 at the last step (1/m) "
             "| solve (s) | load |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        ref = native_at(r["case"], *finest)
        same = max((q for q in runs if q["case"] == r["case"] and q["model"] == a.label
                    and q["mesh_size"] == r["mesh_size"]), key=lambda q: q["layers"] or 0,
                   default=None)
        fin = (f"{100 * _diff(r, ref, 0):.2f} %, {100 * _diff(r, ref, 1):.2f} %"
               if ref else "-")
        sheet = not r.get("native", r["layers"] is not None)
        here = f"{100 * _diff(r, same, 1):.2f} %" if same and sheet else ""
        last = list(r["kappa"].values())[-1]
        lines.append(f"| {r['case']} | {r['model']} | {r['mesh_size'] * 1e3:g} | "
                     f"{r['layers'] if r['layers'] is not None else '-'} | {r['unknowns']} | "
                     f"{fin} | {here} | {last[0]:.4f}, {last[1]:.4f} | {r['solve_s']:.1f} | "
                     f"{r['load_average']:.1f} |")
    lines += _extrapolated(runs)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"native_resolution_{Path(a.scene).stem}"
    (out / f"{stem}.json").write_text(json.dumps({"machine": info, "scene": a.scene,
                                                  "label": a.label, "sheet": a.sheet,
                                                  "runs": runs}, indent=1))
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
