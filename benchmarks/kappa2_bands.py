#!/usr/bin/env python3
"""What a compressed strip's kappa2 measures, and where across the width the models part.

compression.md's kappa2 is 2 B of the fit z = A cos(pi x / Lc) + B y^2 cos(pi x / Lc) + D
(the paper's Eq. 16) by least squares over the points of each model's own mesh.  Where the
transverse profile z(y) is not a parabola (next to a free edge a bent sheet's transverse
curvature changes over a boundary layer of width about (R^2 D / A)^(1/4), R = 1 / kappa1, D
and A the bending and membrane stiffness; sqrt(R h) / 12^(1/4) for a plate: Timoshenko &
Woinowsky-Krieger, Theory of Plates and Shells, Sec. 11), B depends on how the points are
spread over the width, so two meshes of one surface give two kappa2.  Here every model's mid-
surface is evaluated at the same reference grid (natives from the scene's output files, their
mid-plane vertices interpolated linearly, or with --solve-natives solved here; sheet models
solved here; both evaluated exactly on their finite element spaces) and fitted on it: over
the whole grid, over central bands |y - Ly / 2| <= f Ly / 2, and over each half of the width
alone (the fit's basis is even in y: a half is the strip that half and its mirror image
make; a surface symmetric across the width gives both halves the whole width's value).  The
same fit over each model's own points is shown beside it.  A transverse profile
z(y) - z(Ly / 2) at mid-length, native
against the models, is plotted for the last load step.

    docker/run python3 benchmarks/kappa2_bands.py [--scene S] [--dir D] [--cases=-w75 ...]
        [--sheets LABEL ...] [--solve-natives]
        [--mesh-sizes 0.002 ...] [--native-mesh-sizes 0.001 ...] [--bands 1 0.8 0.6 0.4 0.2]
        [--extra-natives LABEL=native:CELL ...] [--spacing 2.5e-4] [--replot]

(serial: the point evaluation runs on one rank).  --mesh-sizes solves each sheet model at those
sizes too (default: the scene's own), --native-mesh-sizes each native sample, --extra-natives
other native samples of the case (the same material cut elsewhere, benchmarks/shifted_cell.py).
Writes
benchmarks/results/kappa2_bands_<scene>.{json,md,png}.
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

OUT = Path(__file__).parent / "results"


def reference_grid(size, spacing: float) -> np.ndarray:
    """(n, 2) points of a regular grid over the reference rectangle, just inside its edges,
    with an even number of rows in y, none on the mid-line: the two halves of the width then
    partition it, and a symmetric surface gives each half the whole grid's fit."""
    Lx, Ly = size
    nx = max(3, int(round(Lx / spacing)) + 1)
    ny = 2 * max(2, int(round(Ly / spacing / 2)))
    e = 1e-9 * max(Lx, Ly)
    gx, gy = np.meshgrid(np.linspace(e, Lx - e, nx), np.linspace(e, Ly - e, ny))
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def native_on_grid(path: Path, grid: np.ndarray):
    """{dL: displacement (n, 3) at the grid points, NaN off the mid-surface} of a native
    case's output file, or None (a line mesh: rods have no mid-surface)."""
    from scipy.interpolate import LinearNDInterpolator

    from fenics_hom.experiments.surface_distance import mid_surface, read_steps

    X, kind, cells, steps = read_steps(path)
    surface = mid_surface(X, kind, cells)
    if surface is None:
        return None
    on, _ = surface
    return {t: LinearNDInterpolator(X[on, :2], u[on])(grid) for t, u in steps.items()}


def grid_cells(mesh, grid):
    """(points (n, 3) on the reference mid-plane z = 0, which of them a cell holds, one cell
    each): the search done once per mesh (a sheet, a shell or a solid sample), serial."""
    import dolfinx.geometry as geo

    pts = np.zeros((len(grid), 3))
    pts[:, :2] = grid
    tree = geo.bb_tree(mesh, mesh.topology.dim)
    cells = geo.compute_colliding_cells(mesh, geo.compute_collisions_points(tree, pts), pts)
    hit = np.array([len(cells.links(i)) > 0 for i in range(len(pts))])
    first = np.array([cells.links(i)[0] for i in np.flatnonzero(hit)], np.int32)
    return pts, hit, first


def on_grid_points(u, located) -> np.ndarray:
    """The displacement u at the located grid points, NaN where no cell holds one (a hole)."""
    pts, hit, first = located
    out = np.full((len(pts), 3), np.nan)
    out[hit] = u.eval(pts[hit], first).reshape(int(hit.sum()), -1)[:, :3]
    return out


def solved_on_grid(case, model, native, grid, comm):
    """({dL: displacement at the grid points}, {dL: [kappa1, kappa2] fitted on the model's
    own mid-surface points, as compression.md}, unknowns, solve s) of a model solved on
    `case` (a sheet, or a native sample whose mesh `native` sets)."""
    from fenics_hom.experiments.compression import build, fit_curvatures

    prob = build(case, model, native, comm)
    located = grid_cells(prob.V.mesh, grid)
    on_grid, own = {}, {}

    def on_step(rec):
        dL = round(rec["load_factor"] * case.compression, 9)
        on_grid[dL] = on_grid_points(prob.u, located)
        fit = fit_curvatures(prob.mid_surface(), case.size, dL)
        own[dL] = [fit["kappa1"], fit["kappa2"]]

    tic = time.perf_counter()
    prob.solve(on_step=on_step, log=lambda m: None)
    return on_grid, own, prob.n_unknowns(), time.perf_counter() - tic


def fits(P: np.ndarray, grid_y, size, dL: float, bands) -> dict[str, list[float]]:
    """{f: [kappa1, kappa2]}: compression.fit_curvatures on the points whose reference y is
    within f Ly / 2 of the mid-line."""
    from fenics_hom.experiments.compression import fit_curvatures

    out = {}
    for f in bands:
        sel = np.abs(grid_y - 0.5 * size[1]) <= f * 0.5 * size[1] + 1e-12
        fit = fit_curvatures(P[sel], size, dL)
        out[f"{f:g}"] = [fit["kappa1"], fit["kappa2"]]
    # each half of the width alone (the fit's basis is even in y, so a half is the strip that
    # half and its mirror image would make): equal for a surface symmetric across the width
    for name, sel in (("left", grid_y < 0.5 * size[1]), ("right", grid_y > 0.5 * size[1])):
        fit = fit_curvatures(P[sel], size, dL)
        out[name] = [fit["kappa1"], fit["kappa2"]]
    return out


def profile(grid, U, size) -> tuple[list[float], list[float]]:
    """(y, z(y) - z(Ly / 2)) along the grid line nearest mid-length."""
    x0 = grid[np.argmin(np.abs(grid[:, 0] - 0.5 * size[0])), 0]
    line = np.flatnonzero(np.isclose(grid[:, 0], x0))
    y, z = grid[line, 1], U[line, 2]
    zc = np.interp(0.5 * size[1], y, z)
    return y.tolist(), (z - zc).tolist()


def profile_measures(r, ref) -> dict:
    """The last step's transverse profile against native's (m): each edge's drop, the largest
    distance from native's over the whole width and over its central 60 %; for native itself
    also its distance from its mirror image z(Ly - y) and its cell-scale ripple there (the
    largest distance from a running mean over one cell in y; None without a cell)."""
    y, z = (np.asarray(v) for v in r["profile"])
    yn, zn = (np.asarray(v) for v in ref["profile"])
    dist = np.abs(np.interp(yn, y, z) - zn)
    mid = np.abs(yn - 0.5 * (yn[0] + yn[-1])) <= 0.3 * (yn[-1] - yn[0])
    out = {"edge_drops": [float(z[0]), float(z[-1])], "distance": float(dist.max()),
           "distance_central": float(dist[mid].max())}
    if r is ref:
        out["mirror"] = float(np.abs(np.interp(yn[-1] + yn[0] - yn, yn, zn) - zn).max())
        out["ripple"] = None
        if ref.get("cell_height"):
            k = max(1, int(round(ref["cell_height"] / (yn[1] - yn[0]))))
            out["ripple"] = float(np.abs(zn - np.convolve(zn, np.ones(k) / k, "same"))[mid].max())
    return out


def profile_row(r) -> str:
    """A table row of r's profile measures (micrometres)."""
    p, um = r["profile_measures"], 1e6
    row = (f"| {r['model']} | {p['edge_drops'][0] * um:.1f} / {p['edge_drops'][1] * um:.1f} | "
           f"{p['distance'] * um:.1f} / {p['distance_central'] * um:.1f} | ")
    if "mirror" not in p:
        return row + "- |"
    ripple = "-" if p["ripple"] is None else f"{p['ripple'] * um:.1f}"
    return row + f"{p['mirror'] * um:.1f} / {ripple} |"


def main(argv=None):
    from mpi4py import MPI

    from scene_models import refuse_missing_models

    from fenics_hom.config import load as load_cell
    from fenics_hom.experiments.compression import CELL_MODELS, load, split_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/compression_bimaterial.toml")
    p.add_argument("--dir", type=Path, default=None,
                   help="the scene's output directory (default docs/<scene name>)")
    p.add_argument("--cases", nargs="+", default=None, help="case suffixes (default all)")
    p.add_argument("--solve-natives", action="store_true",
                   help="solve the native samples here (evaluated exactly) instead of reading "
                   "the scene's files (linear between vertices: on a coarse native mesh that "
                   "errs by about h^2 kappa1 / 8, 90 um for the plate's 5 mm tets at 28 1/m)")
    p.add_argument("--sheets", nargs="+", default=None,
                   help="the sheet models ([models] labels) to solve (default all)")
    p.add_argument("--mesh-sizes", nargs="+", type=float, default=[],
                   help="sheet mesh sizes (m) besides the scene's")
    p.add_argument("--native-mesh-sizes", nargs="+", type=float, default=[],
                   help="native mesh sizes (m) solved here besides the scene's files")
    p.add_argument("--extra-natives", nargs="+", default=[], metavar="LABEL=native:CELL",
                   help="further native samples solved here at the scene's native settings "
                   "(e.g. the same material cut elsewhere: benchmarks/shifted_cell.py)")
    p.add_argument("--bands", nargs="+", type=float, default=[1.0, 0.8, 0.6, 0.4, 0.2])
    p.add_argument("--spacing", type=float, default=2.5e-4, help="grid spacing (m)")
    p.add_argument("--replot", action="store_true",
                   help="rewrite the tables and the plot from the .json this scene's run wrote")
    a = p.parse_args(argv)
    if a.replot:
        d = json.loads((OUT / f"kappa2_bands_{Path(a.scene).stem}.json").read_text())
        for k in ("bands", "spacing", "sheets", "mesh_sizes", "native_mesh_sizes",
                  "extra_natives", "solve_natives"):
            if k in d:
                setattr(a, k, d[k])
        write(a, d["runs"], d.get("machine"))
        return
    comm = MPI.COMM_WORLD
    if comm.size > 1:
        raise SystemExit("kappa2_bands.py runs on one rank (the sheets' point evaluation)")
    scene, models, native, cases = load(a.scene)
    out_dir = a.dir or Path("docs") / scene.name
    extra_labels = {x.partition("=")[0] for x in a.extra_natives}
    natives = [m for m, v in models.items()
               if split_model(v)[0] in CELL_MODELS or v == "native-tets"]
    sheets = [m for m in models if m not in natives and (a.sheets is None or m in a.sheets)]
    # load() checks only cell files (the command line may replace a network entry)
    refuse_missing_models(p, a.scene, models, sheets)
    runs = []
    for suffix, case in cases:
        if a.cases is not None and suffix not in a.cases:
            continue
        grid = reference_grid(case.size, a.spacing)
        own = {}
        if a.solve_natives:
            ref = {}
            for m in natives:
                ref[m], own[m], n, solve = solved_on_grid(case, models[m], native, grid, comm)
                print(f"{m}{suffix}: {n} unknowns, {solve:.0f} s", flush=True)
        else:
            ref = {m: native_on_grid(out_dir / f"{m}{suffix}.xdmf", grid) for m in natives
                   if (out_dir / f"{m}{suffix}.xdmf").exists()}
            ref = {m: v for m, v in ref.items() if v is not None}
        if not ref:
            print(f"case '{suffix}': no native mid-surface in {out_dir}, skipped", flush=True)
            continue
        on_grid = dict(ref)
        for m in sheets:
            for h in dict.fromkeys([case.mesh_size, *a.mesh_sizes]):
                label = m if h == case.mesh_size else f"{m} @ {h * 1e3:g} mm"
                on_grid[label], own[label], n, solve = solved_on_grid(
                    replace(case, mesh_size=h), models[m], native, grid, comm)
                print(f"{label}{suffix}: {n} unknowns, {solve:.0f} s", flush=True)
        for spec in a.extra_natives:
            label, _, model = spec.partition("=")
            on_grid[label], own[label], n, solve = solved_on_grid(case, model, native, grid,
                                                                  comm)
            print(f"{label}{suffix}: {n} unknowns, {solve:.0f} s", flush=True)
        for m in ref:
            for h in a.native_mesh_sizes:
                label = f"{m} @ {h * 1e3:g} mm"
                on_grid[label], own[label], n, solve = solved_on_grid(
                    case, models[m], {**native, "mesh_size": h}, grid, comm)
                print(f"{label}{suffix}: {n} unknowns, {solve:.0f} s", flush=True)
        # the grid points every model covers (a native's cut cells at the edges leave some out)
        steps = sorted(set.intersection(*(set(v) for v in on_grid.values())))
        ok = np.all([np.isfinite(on_grid[m][t]).all(axis=1) for m in on_grid for t in steps],
                    axis=0)
        X = np.hstack([grid, np.zeros((len(grid), 1))])[ok]
        # natives' own-point fits: the rows the scene's run wrote
        rows = json.loads((out_dir / "compression.json").read_text())["rows"] \
            if (out_dir / "compression.json").exists() else []
        for m in ref:
            own.setdefault(m, {round(r["dL"], 9): (r["kappa1"], r["kappa2"]) for r in rows
                               if r["model"] == m and abs(r["width"] - case.size[1]) < 1e-9})
        for m, U in on_grid.items():
            cell_height = None
            if m in ref and split_model(models[m])[0] in CELL_MODELS:
                (_, b), (_, d) = load_cell(split_model(models[m])[1]).cell.lattice
                cell_height = abs(d) or abs(b)
            runs.append({
                "cell_height": cell_height, "case": suffix, "model": m, "native": m in ref,
                "extra_native": m in extra_labels,
                "grid_points": int(ok.sum()),
                "grid": {f"{t:.9g}": fits(X + U[t][ok], grid[ok, 1], case.size, t, a.bands)
                         for t in steps},
                "own_points": {f"{t:.9g}": list(own[m][t]) for t in steps
                               if t in own.get(m, {})},
                "profile": profile(grid[ok], U[steps[-1]][ok], case.size)})
    if comm.rank == 0:
        write(a, runs)


def write(a, runs, machine=None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    OUT.mkdir(exist_ok=True)
    stem = f"kappa2_bands_{Path(a.scene).stem}"
    machine = machine or {"machine": platform.machine(), "date": time.strftime("%Y-%m-%d")}
    for suffix in dict.fromkeys(r["case"] for r in runs):
        rs = [r for r in runs if r["case"] == suffix]
        ref = next(r for r in rs if r["native"])
        for r in rs:
            r["profile_measures"] = profile_measures(r, ref)
    (OUT / f"{stem}.json").write_text(json.dumps(
        {"scene": a.scene, "bands": a.bands, "spacing": a.spacing, "sheets": a.sheets,
         "mesh_sizes": a.mesh_sizes, "native_mesh_sizes": a.native_mesh_sizes,
         "extra_natives": a.extra_natives, "solve_natives": a.solve_natives,
         "machine": machine, "runs": runs}, indent=1))
    cmd = f"docker/run python3 benchmarks/kappa2_bands.py --scene {a.scene}" + (
        " --solve-natives" if a.solve_natives else "") + (
        f" --sheets {' '.join(a.sheets)}" if a.sheets else "") + "".join(
        f" --{flag} {' '.join(f'{h:g}' for h in hs)}" for flag, hs in
        (("mesh-sizes", a.mesh_sizes), ("native-mesh-sizes", a.native_mesh_sizes)) if hs) + (
        f" --extra-natives {' '.join(a.extra_natives)}" if a.extra_natives else "")
    lines = [f"# kappa2 of `{a.scene}` on a common grid and on central bands of the width", "",
             f"Written by `{cmd}` ({machine['machine']}, {machine['date']}).  kappa2 = 2 B of "
             "compression.md's fit (z = A cos(pi x / Lc) + B y^2 cos(pi x / Lc) + D), here "
             f"on a {a.spacing * 1e3:g} mm grid of reference points that every model covers: "
             "over the whole width (f = 1) and over the central band |y - Ly/2| <= f Ly/2; "
             "'own points': the same fit over the model's own mesh points, as compression.md "
             "computes it.  Error: |kappa2 - native's| / |native's| on the same points.  "
             + ("Natives solved here" if a.solve_natives else
                "Natives from the scene's output files (mid-plane vertices, linear "
                "interpolation)")
             + "; sheets solved here (P2, evaluated exactly).", ""]
    bands = [f"{f:g}" for f in a.bands]
    cases = list(dict.fromkeys(r["case"] for r in runs))
    fig, axes = plt.subplots(1, len(cases), figsize=(5 * len(cases), 3.6), squeeze=False)
    for ax, suffix in zip(axes[0], cases):
        rs = [r for r in runs if r["case"] == suffix]
        ref = next(r for r in rs if r["native"])
        steps = list(ref["grid"])
        show = sorted({steps[0], steps[len(steps) // 2], steps[-1]}, key=float)
        lines += [f"## Case '{suffix or '-'}' (native: {ref['model']}, {ref['grid_points']} "
                  "grid points)", "",
                  "| model | dL (mm) | kappa1 (1/m) | kappa2, own points | " + " | ".join(
                      f"kappa2, f = {f}" for f in bands) + " | kappa2, y < Ly/2 / y > Ly/2 |",
                  "|---|---|---|---|" + "---|" * (len(bands) + 1)]
        for r in rs:
            for t in show:
                def cell(k2, k2n):
                    return f"{k2:.4f}" + ("" if r is ref else
                                          f" ({abs(k2 - k2n) / abs(k2n) * 100:.1f} %)")
                own = f"{r['own_points'][t][1]:.4f}" if t in r["own_points"] else "-"
                cells = [cell(r["grid"][t][f][1], ref["grid"][t][f][1]) for f in bands]
                halves = f"{r['grid'][t]['left'][1]:.4f} / {r['grid'][t]['right'][1]:.4f}"
                lines.append(f"| {r['model']} | {float(t) * 1e3:g} | "
                             f"{r['grid'][t]['1'][0]:.3f} | {own} | " + " | ".join(cells)
                             + f" | {halves} |")
            y, z = r["profile"]
            ax.plot(np.asarray(y) * 1e3, np.asarray(z) * 1e3, "k-" if r is ref else "-",
                    lw=2 if r is ref else 1, label=r["model"])
        lines += ["", f"Transverse profile at mid-length, dL = {float(steps[-1]) * 1e3:g} mm "
                  "(the plot): each edge's drop z(edge) - z(Ly/2), the largest distance from "
                  "native's profile over the whole width and over the central 60 %, and, for "
                  "native, how far its profile is from its own mirror image z(Ly - y) and its "
                  "cell-scale ripple (the largest distance from a "
                  "running mean over one cell in y, on the central 60 %).", "",
                  "| model | edge drop y = 0 / y = Ly (um) | max distance from native: all / "
                  "central 60 % (um) | native: mirror asymmetry / ripple (um) |",
                  "|---|---|---|---|"]
        for r in rs:
            lines.append(profile_row(r))
        lines.append("")
        ax.set_xlabel("y (mm)")
        ax.set_ylabel("z(y) - z(Ly/2) at mid-length (mm)")
        ax.set_title(f"{Path(a.scene).stem}{suffix}, dL = {float(steps[-1]) * 1e3:g} mm",
                     fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / f"{stem}.png", dpi=120)
    (OUT / f"{stem}.md").write_text("\n".join(lines))


if __name__ == "__main__":
    main()
