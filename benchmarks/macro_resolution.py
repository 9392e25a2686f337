"""What accuracy costs in time at the macro scale: the homogenized sheet's mesh size against the
midpoint curvatures of a compression scene and the wall time.

    docker/run python3 benchmarks/macro_resolution.py [--scene S] [--sizes 0.008 0.006 ...]

For every [models] entry of the scene that is a sheet (closed-form or a network; native samples
are skipped), the scene is run at each mesh size; errors are against the finest size's
kappa1, kappa2 at every load step (max over steps, relative to that step's |kappa1|), times are
ratios to the coarsest run in the same process.  Writes
benchmarks/results/macro_resolution_<scene>.{md,json}.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path


def main(argv=None):
    from mpi4py import MPI

    from curvature_runs import run_curvatures

    from fenics_hom.experiments.compression import load
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_structured_small.toml")
    p.add_argument("--sizes", type=float, nargs="+",
                   default=[0.008, 0.006, 0.004, 0.003, 0.002])
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    scene, models, native, _ = load(a.scene)
    from scene_models import refuse_missing_models

    refuse_missing_models(p, a.scene, models,
                          [m for m, v in models.items() if not v.startswith("native")])
    rows = []
    for label, model in models.items():
        if model.startswith("native"):
            continue
        runs = {}
        for h in sorted(a.sizes, reverse=True):
            ks, prob, built, solved = run_curvatures(replace(scene, mesh_size=h), model,
                                                     native, MPI.COMM_WORLD)
            runs[h] = {"time_s": built + solved, "k": ks, "unknowns": prob.n_unknowns()}
            print(label, h, runs[h]["time_s"], flush=True)
        ref = runs[min(runs)]
        t0 = runs[max(runs)]["time_s"]
        for h, r in sorted(runs.items(), reverse=True):
            common = [d for d in ref["k"] if d in r["k"]]
            e1 = max(abs(r["k"][d][0] - ref["k"][d][0]) / abs(ref["k"][d][0]) for d in common)
            e2 = max(abs(r["k"][d][1] - ref["k"][d][1]) / abs(ref["k"][d][0]) for d in common)
            rows.append({"model": label, "mesh_size": h, "unknowns": r["unknowns"],
                         "time_s": r["time_s"], "time_ratio": r["time_s"] / t0,
                         "err_kappa1": e1, "err_kappa2": e2, "reference_size": min(runs)})
    info = machine()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"macro_resolution_{Path(a.scene).stem}"
    (out / f"{stem}.json").write_text(json.dumps({"machine": info, "scene": a.scene,
                                                  "rows": rows}, indent=1))
    lines = [f"# Homogenized sheet: mesh size vs curvature error and time\n\nScene "
             f"`{a.scene}`; machine {info}.  Errors: max over load steps of "
             "|kappa - kappa_ref| / |kappa1_ref|, reference = the finest size; times include "
             "form compilation (cached after the first run of a size).\n",
             "| model | mesh size (mm) | unknowns | err kappa1 | err kappa2 | time (s) | "
             "time / coarsest |", "|---|---|---|---|---|---|---|"]
    lines += [f"| {r['model']} | {r['mesh_size'] * 1e3:g} | {r['unknowns']} | "
              f"{r['err_kappa1']:.2e} | {r['err_kappa2']:.2e} | {r['time_s']:.1f} | "
              f"{r['time_ratio']:.1f} |" for r in rows]
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
