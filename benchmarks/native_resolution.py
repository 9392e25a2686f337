"""Is the native reference converged?  A compression scene's native sample (a `native-tets`
plate or a `native:CELL.toml` tiling) solved at several in-plane mesh sizes and element layers
through the thickness, every load step's kappa1, kappa2 (the fit compression.md reports)
compared with the finest setting's, and the time each costs.

    docker/run python3 benchmarks/native_resolution.py [--scene S] [--label native]
        [--settings 0.005:2 0.0025:2 0.0025:4 ...] [--cases -w32 ...]

Settings are mesh_size:layers pairs (m, count), the last the reference; the first is the time
baseline (solve ratios in this process, setup excluded).  Writes
benchmarks/results/native_resolution_<scene>.{md,json}.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path


def main(argv=None):
    from mpi4py import MPI

    from curvature_runs import run_curvatures

    from fenics_hom.experiments.compression import load

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_plate.toml")
    p.add_argument("--label", default="native-tets", help="the [models] label of the sample")
    p.add_argument("--settings", nargs="+", default=["0.005:2", "0.0025:2", "0.0025:4"],
                   help="mesh_size:layers pairs; the last is the reference")
    p.add_argument("--cases", nargs="+", default=None,
                   help="case suffixes to run (e.g. -w32; default every case)")
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    scene, models, native, cases = load(a.scene)
    if a.label not in models or not str(models[a.label]).startswith("native"):
        raise SystemExit(f"{a.scene}: [models] {a.label!r} is not a native sample")
    settings = [(float(h), int(n)) for h, n in (s.split(":") for s in a.settings)]
    runs = []
    for suffix, case in cases:
        if a.cases is not None and suffix not in a.cases:
            continue
        base = None
        for h, layers in settings:
            ks, prob, _, solve = run_curvatures(
                case, models[a.label], {**native, "mesh_size": h, "layers": layers},
                MPI.COMM_WORLD)
            base = base or solve
            runs.append({"case": suffix, "width": case.size[1], "mesh_size": h,
                         "layers": layers, "unknowns": prob.n_unknowns(), "solve_s": solve,
                         "time_ratio": solve / base,
                         # the machine's other work during the run (times are contended)
                         "load_average": os.getloadavg()[0],
                         "kappa": {f"{d:.9g}": list(k) for d, k in sorted(ks.items())}})
            print({k: v for k, v in runs[-1].items() if k != "kappa"}, flush=True)
            del prob
            _write(a, runs)


def _write(a, runs) -> None:
    """The tables so far (rewritten after every run, so a long study keeps what it did)."""
    from fenics_hom.io import machine

    for r in runs:       # against the case's finest (last) setting, on the steps both reached
        ref = [q for q in runs if q["case"] == r["case"]][-1]["kappa"]
        common = [d for d in r["kappa"] if d in ref]
        for i in (0, 1):
            r[f"diff_kappa{i + 1}"] = max(abs(r["kappa"][d][i] - ref[d][i]) / abs(ref[d][i])
                                          for d in common) if common else float("nan")
    info = machine()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"native_resolution_{Path(a.scene).stem}"
    (out / f"{stem}.json").write_text(json.dumps({"machine": info, "scene": a.scene,
                                                  "label": a.label, "runs": runs}, indent=1))
    lines = [f"# Native sample resolution\n\nScene `{a.scene}`, model `{a.label}`, machine "
             f"{info}.  Differences: max over load steps of |kappa - kappa_ref| / |kappa_ref|, "
             "the reference being the case's last (finest) setting run so far; solve times "
             "exclude setup, ratios to the case's first setting; load: the 1-minute load "
             "average at the run's end (above 1: other processes shared the cores).\n",
             "| case | mesh size (mm) | layers | unknowns | diff kappa1 | diff kappa2 | "
             "kappa1, kappa2 at the last step (1/m) | solve (s) | time / first | load |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        last = list(r["kappa"].values())[-1]
        lines.append(f"| {r['case']} | {r['mesh_size'] * 1e3:g} | {r['layers']} | "
                     f"{r['unknowns']} | {100 * r['diff_kappa1']:.2f} % | "
                     f"{100 * r['diff_kappa2']:.2f} % | {last[0]:.4f}, {last[1]:.4f} | "
                     f"{r['solve_s']:.1f} | {r['time_ratio']:.2f} | "
                     f"{r.get('load_average', 0):.1f} |")
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")



if __name__ == "__main__":
    main()
