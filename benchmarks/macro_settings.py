"""What accuracy costs in time at the macro scale, against the native sheet: the homogenized
sheet's mesh size and quadrature degree on every case (width or square size) of a compression
scene, each run's kappa1, kappa2 at every load step compared with the native sample's, from
the scene's own compression.json (written by `fenics-hom simulate`).

    docker/run python3 benchmarks/macro_settings.py [--scene S] [--native DIR]
        [--settings 0.004:4 0.004:2 0.006:2 ...] [--reference LABEL] [--models LABEL ...]

Times are the solve (setup excluded, as compression.md's speed-up), as ratios to the first
setting's in this process, and against the native case's solve time recorded in
compression.json (another process: indicative; the Table 2 ratio proper comes from one
`fenics-hom simulate` run).  Writes benchmarks/results/macro_settings_<scene>.{md,json} (the
JSON with every run's kappa1, kappa2 by load step dL, m).
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path


def _native_rows(compression_json: Path, label: str):
    d = json.loads(compression_json.read_text())
    rows = [r for r in d["rows"] if r["model"] == label]
    timing = {(t["width"], t.get("length")): t for t in d["timing"].values()
              if t["model"] == label}
    if not rows:
        raise SystemExit(f"{compression_json}: no rows of model {label!r}")
    return rows, timing


def main(argv=None):
    from mpi4py import MPI

    from curvature_runs import run_curvatures
    from scene_models import refuse_missing_models

    from fenics_hom.experiments.compression import load
    from fenics_hom.experiments.compression_output import curvature_errors, mirror_symmetric
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_structured.toml")
    p.add_argument("--native", default=None,
                   help="directory of the scene's compression.json (default docs/<name>)")
    p.add_argument("--settings", nargs="+", default=["0.004:4", "0.004:2", "0.006:4",
                                                      "0.006:2", "0.008:2"],
                   help="mesh_size:quadrature_degree pairs; the first is the baseline")
    p.add_argument("--reference", default="native",
                   help="the [models] label the errors are against (default native)")
    p.add_argument("--models", nargs="+", default=None,
                   help="[models] labels to run (default: every sheet model)")
    p.add_argument("--out", default="benchmarks/results")
    a = p.parse_args(argv)
    scene, models, native, cases = load(a.scene)
    ndir = Path(a.native or f"docs/{scene.name}")
    nrows, ntiming = _native_rows(ndir / "compression.json", a.reference)
    settings = [(float(h), int(q)) for h, q in (s.split(":") for s in a.settings)]
    unknown = sorted(set(a.models or ()) - set(models))
    if unknown:
        p.error(f"--models {' '.join(unknown)}: not a [models] label of {a.scene}")
    run_models = {label: model for label, model in models.items()
                  if not (model.startswith("native") or label == a.reference
                          or (a.models is not None and label not in a.models))}
    # load() checks only cell files (the command line may replace a network entry)
    refuse_missing_models(p, a.scene, models, list(run_models))
    rows = []
    for label, model in run_models.items():
        for suffix, case in cases:
            ref = {round(r["dL"], 9): r for r in nrows if abs(r["width"] - case.size[1]) < 1e-9
                   and abs(r.get("length", case.size[0]) - case.size[0]) < 1e-9}
            nt = next((t for (w, L), t in ntiming.items() if abs(w - case.size[1]) < 1e-9
                       and (L is None or abs(L - case.size[0]) < 1e-9)), None)
            base = None
            # a mid-plane symmetric sheet that buckled to the other side: native's mirror
            mirror = mirror_symmetric(model)
            for h, q in settings:
                ks, prob, _, solve = run_curvatures(
                    replace(case, mesh_size=h, quadrature_degree=q), model, native,
                    MPI.COMM_WORLD)
                base = base or solve
                common = [d for d in ks if d in ref]
                errs = [curvature_errors({"kappa1": ks[d][0], "kappa2": ks[d][1]}, ref[d],
                                         mirror) for d in common]
                nan = float("nan")
                e1 = max((e[0] for e in errs), default=nan)
                e2 = max((e[1] for e in errs), default=nan)
                native_solve = (nt["wall_time_s"] - nt.get("setup_time_s", 0.0)) if nt else None
                rows.append({"model": label, "case": suffix, "width": case.size[1],
                             "length": case.size[0], "mesh_size": h, "quadrature_degree": q,
                             "unknowns": prob.n_unknowns(), "solve_s": solve,
                             "time_ratio": solve / base, "err_kappa1": e1, "err_kappa2": e2,
                             "steps_compared": len(common),
                             "mirrored_steps": sum(e[2] for e in errs),
                             "native_solve_s": native_solve,
                             "speedup_vs_recorded_native": (native_solve / solve
                                                            if native_solve else None),
                             "kappa": {f"{d:.9g}": list(k) for d, k in sorted(ks.items())}})
                print({k: v for k, v in rows[-1].items() if k != "kappa"}, flush=True)
    info = machine()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"macro_settings_{Path(a.scene).stem}"
    if a.reference != "native":
        stem += f"_vs_{a.reference}"
    (out / f"{stem}.json").write_text(json.dumps({"machine": info, "scene": a.scene,
                                                  "reference": a.reference,
                                                  "native": str(ndir / "compression.json"),
                                                  "rows": rows}, indent=1))
    lines = [f"# Homogenized sheet settings against the native sheet\n\nScene `{a.scene}`, "
             f"reference rows (`{a.reference}`) and times from `{ndir / 'compression.json'}`; "
             f"machine {info}.  "
             "Errors: max over load steps of |kappa - kappa_native| / |kappa_native| (against "
             "native's mirror image, -kappa, at steps where a mid-plane symmetric sheet "
             "buckled to the other side: the 'mirrored' column); solve "
             "times exclude setup; the speed-up divides the native solve time recorded there "
             "(another process) by this one.\n",
             "| model | case | mesh size (mm) | quadrature degree | unknowns | err kappa1 | "
             "err kappa2 | mirrored | solve (s) | time / first | speed-up vs recorded native |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        sp = r["speedup_vs_recorded_native"]
        lines.append(f"| {r['model']} | {r['case']} | {r['mesh_size'] * 1e3:g} | "
                     f"{r['quadrature_degree']} | {r['unknowns']} | {100 * r['err_kappa1']:.2f} % "
                     f"| {100 * r['err_kappa2']:.2f} % | {r.get('mirrored_steps', 0)} | "
                     f"{r['solve_s']:.1f} | "
                     f"{r['time_ratio']:.2f} | {'' if sp is None else f'{sp:.1f}x'} |")
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
