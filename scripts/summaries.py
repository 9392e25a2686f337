#!/usr/bin/env python3
"""The numbers the prose quotes, computed from the experiments' own output files, so no
summary is typed by hand (docs/summary.md; docs/results.md and the README point to it).

    docker/run python3 scripts/summaries.py     (after the experiments: docs/*/compression.json,
                                                 docs/paraboloid/paraboloid.json)

Per compression experiment and model: the largest relative error of kappa1 and kappa2 against
each native model of the scene over all load steps and widths, and the speed-up (native solve
time over the model's, per width, setup and JIT compilation excluded; Table 2).  Per paraboloid
model: the largest relative error of B against the native sheet at A >= 5 1/m (the criterion
of issue #11) on every disk.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from fenics_hom.experiments.compression_output import curvature_errors, solve_time

ROOT = Path(__file__).resolve().parents[1]


def currency(out_dir: Path) -> str:
    """How many of an experiment's cached cases the current code and scene would reuse: the
    others' rows were computed by other code (rerun them with `fenics-hom simulate`)."""
    from fenics_hom.experiments.cache import scene_name, scenes_by_name, stale_cases

    scenes = scenes_by_name(ROOT / "scenes")
    scene = scenes.get(scene_name(out_dir))
    cases = sorted((out_dir / "cases").glob("*.json"))
    if scene is None or not cases:
        return "-"
    stale = stale_cases(out_dir, scene)
    return f"{len(cases) - len(stale)} of {len(cases)}"


def compression(path: Path) -> list[str]:
    d = json.loads(path.read_text())
    rows, timing = d["rows"], d["timing"]
    models = list(dict.fromkeys(r["model"] for r in rows))
    refs = [m for m in models if m.startswith("native")]
    current = currency(path.parent)
    if not refs:
        return [f"| {path.parent.name} | {m} | (no native model) | | | | | | | | {current} |"
                for m in models]
    out = []
    for ref in refs:
        out += _against(path, rows, timing, models, ref, d.get("mirror_symmetric", ()),
                        current)
    return out


def _against(path, rows, timing, models, ref, mirror_labels=(), current="-") -> list[str]:
    base = {(r["width"], round(r["dL"], 9)): r for r in rows if r["model"] == ref}
    # the bending scale of each case: the reference's largest |kappa1| over its steps
    scale: dict = {}
    for (w, _), b in base.items():
        scale[w] = max(scale.get(w, 0.0), abs(b["kappa1"]))
    out = []
    for m in models:
        if m == ref or (m.startswith("native") and models.index(m) < models.index(ref)):
            continue
        e1 = e2 = g1 = g2 = g2c = 0.0
        mirror, flipped = m in mirror_labels, False
        for r in rows:
            b = base.get((r["width"], round(r["dL"], 9)))
            if r["model"] != m or b is None:
                continue
            r1, r2, flip = curvature_errors(r, b, mirror)
            e1, e2, flipped = max(e1, r1), max(e2, r2), flipped or flip
            g2 = max(g2, r2 * abs(b["kappa2"]) / abs(b["kappa1"]))
            g2c = max(g2c, r2 * abs(b["kappa2"]) / scale[r["width"]])
            g1 = max(g1, r1 * abs(b["kappa1"]) / scale[r["width"]])
        speed = []
        for t in timing.values():
            if t["model"] != m:
                continue
            nat = [u for u in timing.values() if u["model"] == ref and u["width"] == t["width"]]
            if nat:
                speed.append(solve_time(nat[0]) / solve_time(t))
        lo, hi = (f"{min(speed):.1f}", f"{max(speed):.1f}") if speed else ("", "")
        sp = f"{lo}-{hi}x" if lo != hi else f"{lo}x" if speed else "-"
        ranks = sorted({t.get("ranks", 1) for t in timing.values() if t["model"] in (m, ref)})
        cut = f"{_failed(timing, m)} / {_failed(timing, ref)}"
        name = f"{m} (vs {ref}{', mirrored where it buckled the other way' if flipped else ''})"
        out.append(f"| {path.parent.name} | {name} | {100 * e1:.2f} % | {100 * g1:.2f} % | "
                   f"{100 * e2:.2f} % | {100 * g2:.2f} % | {100 * g2c:.2f} % | {sp} | {cut} | "
                   f"{', '.join(map(str, ranks))} | {current} |")
    return out


def _failed(timing: dict, model: str) -> str:
    """A model's load-step attempts that failed and were cut, over its cases, with their
    Newton iterations in brackets ("-" where a case was run before they were counted)."""
    ts = [t for t in timing.values() if t["model"] == model]
    if any("failed_attempts" not in t for t in ts):
        return "-"
    n = sum(t["failed_attempts"] for t in ts)
    return f"{n} ({sum(t['failed_newton_iterations'] for t in ts)})" if n else "0"


def surface_distance(path: Path) -> list[str]:
    """Per homogenized case with a distance record: the distance of its vertices to the native
    mid-surface at the last common step (max off the sheet's boundary, mean) and the largest
    over the steps, in mm and over the sample's larger side."""
    from fenics_hom.experiments.surface_distance import summary

    d = json.loads(path.read_text())
    out = []
    for key, steps in d.get("surface_distance", {}).items():
        t = d["timing"][key]
        m = summary(steps, max(t["width"], t.get("length", 0.0)))
        out.append(f"| {path.parent.name} | {key} | {m['dL'] * 1e3:.1f} | "
                   f"{m['max_interior_m'] * 1e3:.2f} | {m['mean_m'] * 1e3:.2f} | "
                   f"{m['max_over_side']:.1%} | {m['worst_m'] * 1e3:.2f} |")
    return out


def reference_convergence(path: Path) -> list[str]:
    """The native sample at its scene's setting against its finest run (native_resolution)."""
    from fenics_hom.experiments.compression import load

    d = json.loads(path.read_text())
    scene, _, native, _ = load(ROOT / d["scene"])
    h0 = native.get("mesh_size", scene.mesh_size)
    n0 = native.get("layers", 2)       # None in a run: the cell file's own layers
    out = []
    for case in dict.fromkeys(r["case"] for r in d["runs"]):
        runs = [r for r in d["runs"] if r["case"] == case and r["model"] == d["label"]]
        finest = min(runs, key=lambda r: (r["mesh_size"], -(r["layers"] or 0)))
        own = next((r for r in runs if abs(r["mesh_size"] - h0) < 1e-12
                    and r["layers"] in (n0, None)), None)
        if own is None or own is finest:
            continue
        err = []
        for i in (0, 1):
            err.append(max(abs(own["kappa"][k][i] - finest["kappa"][k][i])
                           / abs(finest["kappa"][k][i]) for k in own["kappa"]
                           if k in finest["kappa"]))
        out.append(f"| {d['scene']} | {case or '-'} | {d['label']} | {h0 * 1e3:g}, "
                   f"{own['layers'] or 'cell'} | {finest['mesh_size'] * 1e3:g}, "
                   f"{finest['layers'] or 'cell'} | {100 * err[0]:.2f} % | "
                   f"{100 * err[1]:.2f} % |")
    return out


def refined_sheet(path: Path) -> list[str]:
    """The homogenized sheet's errors against native at the scene's own mesh size and at the
    finest one run (benchmarks/macro_settings.py): where they differ, the scene's agreement
    is partly discretization error and the finest is the model's own."""
    from fenics_hom.experiments.compression import load

    d = json.loads(path.read_text())
    scene = load(ROOT / d["scene"])[0]
    out = []
    for model, case in dict.fromkeys((r["model"], r["case"]) for r in d["rows"]):
        rows = [r for r in d["rows"] if (r["model"], r["case"]) == (model, case)]
        own = next((r for r in rows if abs(r["mesh_size"] - scene.mesh_size) < 1e-12
                    and r["quadrature_degree"] == scene.quadrature_degree), None)
        finest = min(rows, key=lambda r: (r["mesh_size"], -r["quadrature_degree"]))
        if own is None or own is finest:
            continue
        out.append(f"| {d['scene']} | {case or '-'} | {model} | {own['mesh_size'] * 1e3:g} | "
                   f"{100 * own['err_kappa1']:.2f} %, {100 * own['err_kappa2']:.2f} % | "
                   f"{finest['mesh_size'] * 1e3:g} | {100 * finest['err_kappa1']:.2f} %, "
                   f"{100 * finest['err_kappa2']:.2f} % |")
    return out


def kappa2_bands(path: Path) -> list[str]:
    """Per sheet model at its scene's mesh (benchmarks/kappa2_bands.py), max over load steps:
    the kappa2 error on the model's own points and on the common grid; the grid's kappa2 gap
    over the case's largest native |kappa1| on the whole width and on its central 60 %;
    native's own spread between its two halves over the same, and at how many steps the
    model's kappa2 lies between them; at the last step the transverse profile's largest
    distance from native's on the central 60 % beside native's ripple over one cell there
    (micrometres; benchmarks/kappa2_bands.py's profile_measures)."""
    d = json.loads(path.read_text())
    out = []
    for case in dict.fromkeys(r["case"] for r in d["runs"]):
        rs = [r for r in d["runs"] if r["case"] == case]
        ref = next(r for r in rs if r["native"])
        g = ref["grid"]
        r0 = ref["profile_measures"]["ripple"]
        ripple = "-" if r0 is None else f"{r0 * 1e6:.1f}"
        # gaps over the case's largest native |kappa1| (a patch's early steps are still flat)
        k1 = max(abs(g[t]["1"][0]) for t in g)
        spread = max(abs(g[t]["left"][1] - g[t]["right"][1]) for t in g) / k1
        others = [r for r in rs if r.get("extra_native")]
        other = "-"
        if others:
            o = others[0]["grid"]
            d2 = [abs(o[t]["1"][1] - g[t]["1"][1]) for t in o]
            other = (f"{100 * max(x / abs(g[t]['1'][1]) for x, t in zip(d2, o)):.1f} % / "
                     f"{100 * max(d2) / k1:.2f} %")
        for r in rs:
            if r is ref or " @ " in r["model"] or r.get("extra_native"):
                continue
            steps = [t for t in r["grid"] if t in g]
            own = [abs(r["own_points"][t][1] - ref["own_points"][t][1])
                   / abs(ref["own_points"][t][1]) for t in steps
                   if t in r["own_points"] and t in ref["own_points"]]
            rel = max(abs(r["grid"][t]["1"][1] - g[t]["1"][1]) / abs(g[t]["1"][1])
                      for t in steps)

            def gap(band):
                return max(abs(r["grid"][t][band][1] - g[t][band][1]) for t in steps) / k1

            inside = sum(min(g[t]["left"][1], g[t]["right"][1]) <= r["grid"][t]["1"][1]
                         <= max(g[t]["left"][1], g[t]["right"][1]) for t in steps)
            dist = r["profile_measures"]["distance_central"]
            own_s = f"{100 * max(own):.1f} %" if own else "-"
            out.append(f"| {d['scene']} | {case or '-'} | {r['model']} | {own_s} | "
                       f"{100 * rel:.1f} % | {100 * gap('1'):.2f} % | {100 * gap('0.6'):.2f} % | "
                       f"{100 * spread:.2f} % | {other} | {inside} of {len(steps)} | "
                       f"{dist * 1e6:.1f} | {ripple} |")
    return out


def paraboloid(path: Path) -> list[str]:
    rows = json.loads(path.read_text())["rows"]
    native = {(r["diameter"], r["A"]): r["B"] for r in rows if r["model"] == "native"}
    out = []
    for m in dict.fromkeys(r["model"] for r in rows):
        if m == "native":
            continue
        err = max(abs(r["B"] - native[(r["diameter"], r["A"])]) / abs(native[(r["diameter"],
                                                                             r["A"])])
                  for r in rows if r["model"] == m and r["A"] >= 5)
        out.append(f"| {m} | {100 * err:.2f} % |")
    return out


def main() -> int:
    md = ["# Summaries of the experiments (computed, not typed)", "",
          "Written by `docker/run python3 scripts/summaries.py` from the files named in each "
          "table.  Errors are relative to each native model of the scene (native-tets: the 3D "
          "solid; native: the closed-form sheet or the native-scale cell sample).", "",
          "## Compression (docs/compression-*/compression.json)", "",
          "The kappa2 gap on the scale of the bending (max of abs(dk2) / abs(k1), the step's "
          "native k1, and over the case's largest native abs(k1)) beside the relative "
          "kappa2 error: where kappa2 is a small fraction of kappa1 (a strip whose transverse "
          "curvature the membrane suppresses), a large relative error can be a small gap.  "
          "Likewise the kappa1 gap over the case's largest native abs(k1) beside the relative "
          "kappa1 error: at a step where native has not buckled yet (kappa1 near zero) and the "
          "model has, or the other way round, the relative error says little (and the kappa2 "
          "gap over that step's own kappa1 neither: a Fig. 7 patch's first steps).  Cases "
          "current: of the experiment's cached cases, those the current code and scene would "
          "reuse (experiments/cache.py); the rest were computed by earlier code and wait for a "
          "rerun (`fenics-hom simulate`).  Failed attempts: the load-step attempts that "
          "failed and were cut (their Newton iterations in brackets), the model's / the "
          "native's, over the cases; the wall times include them.", "",
          "| experiment | model | max kappa1 error | max kappa1 gap over the case's largest "
          "kappa1 | max kappa2 error | max kappa2 gap over kappa1 | max kappa2 gap over the "
          "case's largest kappa1 | speed-up (Table 2) | failed attempts, model / native | "
          "MPI ranks | cases current |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in sorted(ROOT.glob("docs/compression-*/compression.json")):
        md += compression(p)
    dist = [line for p in sorted(ROOT.glob("docs/compression-*/compression.json"))
            for line in surface_distance(p)]
    if dist:
        md += ["", "## Distance to the native mid-surface (compression.json surface_distance)",
               "", "The paper colours its Fig. 7 patches by each homogenized vertex's distance "
               "to the native mid-surface.  At the last load step both models reached: the "
               "largest distance over the vertices off the sheet's boundary (boundary vertices "
               "face the native sample's cut cells) and the mean over all; then the largest "
               "off-boundary distance over every step.", "",
               "| experiment | case | last dL (mm) | max (mm) | mean (mm) | max / side | "
               "max over steps (mm) |", "|---|---|---|---|---|---|---|"] + dist
    conv = sorted(ROOT.glob("benchmarks/results/native_resolution_*.json"))
    if conv:
        md += ["", "## Are the native references converged? "
               "(benchmarks/results/native_resolution_*.json)", "",
               "Each native sample at the scene's own setting against the same sample at the "
               "finest setting run (max over load steps).  Where the scene's reference is "
               "itself this far from converged, the compression table's kappa2 errors above "
               "measure discretization error as much as the model's.", "",
               "| scene | case | native model | scene's setting (mm, layers) | finest (mm, "
               "layers) | kappa1 | kappa2 |", "|---|---|---|---|---|---|---|"]
        for p in conv:
            md += reference_convergence(p)
    refined = sorted(ROOT.glob("benchmarks/results/macro_settings_*.json"))
    if refined:
        md += ["", "## Is the homogenized sheet converged? "
               "(benchmarks/results/macro_settings_*.json)", "",
               "The homogenized sheet's max errors against the native rows at the scene's mesh "
               "size and at the finest size run.  Where they differ, the compression table's "
               "agreement above is partly the sheet's discretization error; the finest is the "
               "model's own.", "",
               "| scene | case | model | scene's mesh (mm) | kappa1, kappa2 | finest mesh (mm) | "
               "kappa1, kappa2 |", "|---|---|---|---|---|---|---|"]
        for p in refined:
            md += refined_sheet(p)
    bands = sorted(ROOT.glob("benchmarks/results/kappa2_bands_*.json"))
    if bands:
        md += ["", "## What the strips' kappa2 measures (benchmarks/results/kappa2_bands_*.json)",
               "", "compression.md's kappa2 fits a parabola in y to each model's own mesh "
               "points.  Where the transverse profile is not a parabola (free-edge boundary "
               "layers, a native sample's cell-scale ripple), the fit depends on how the points "
               "are spread, so here every model's mid-surface is evaluated on one reference "
               "grid and fitted there: the relative kappa2 error on the model's own points "
               "(as compression.md) and on the grid, the grid's kappa2 gap over the case's "
               "largest native |kappa1| on the whole width and on its central 60 %, native's "
               "own spread between its two "
               "halves (the same fit on each half of the width, equal for a surface symmetric "
               "across it) over the same, where run the same native sample "
               "of the material's cell shifted by half a period (benchmarks/shifted_cell.py: "
               "the same material, its tiling cut elsewhere at the edges) against the scene's "
               "native, the load steps at which the model's "
               "kappa2 lies between native's two halves, and at the last step the transverse "
               "profile's largest distance from native's on the central 60 % beside native's "
               "cell-scale ripple there (micrometres).  Max over load steps.", "",
               "| scene | case | model | kappa2 error, own points | kappa2 error, grid | "
               "kappa2 gap / kappa1, grid | same, central 60 % | native halves' spread / "
               "kappa1 | native cut elsewhere: kappa2 error / gap over kappa1 | steps "
               "within native's halves | profile distance, central 60 % (um) | native ripple "
               "(um) |",
               "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for p in bands:
            md += kappa2_bands(p)
    par = ROOT / "docs" / "paraboloid" / "paraboloid.json"
    if par.exists():
        md += ["", "## Paraboloid disk (docs/paraboloid/paraboloid.json)", "",
               "| model | max B error at A >= 5 1/m, every disk |", "|---|---|"]
        md += paraboloid(par)
    (ROOT / "docs" / "summary.md").write_text("\n".join(md) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
