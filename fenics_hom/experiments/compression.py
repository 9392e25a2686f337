"""Compression experiment (paper Eq. 16, Figs. 6, 8, 9) from a scene file: a sheet scene
(fenics_hom/macro/scene.py; effects membrane + bending, left/right pinned, [load] compression,
steps, imperfection) plus a [models] table, label -> one of
  "closed-form"        the sheet with the closed-form plate energies
  "native-tets"        the plate as a 3D solid of 10-node tets (macro/native.py)
  "native:CELL.toml"   the cell tiled over the sample as a 3D solid (structured sheets)
  a model directory    the sheet with that bending network ([material] membrane_model, if
                       given, is the membrane network of every such label)
and [scene] experiment = "compression".  Optional tables: [native] mesh_size, layers, solver
("mumps" or "gamg"), frozen (modified Newton, default false) for the native samples, and
[widths] values = [...] (m) to repeat everything at several sample widths (paper Fig. 8).
Runs under ``mpirun -n N``: every model's mesh is distributed over the ranks.

After every load step the deformed mid-surface is fitted, by linear least squares on all dof
points, with z = A cos(pi x/L') + B y^2 cos(pi x/L') + D (x, y from the sheet's centre,
L' = Lx - dL the current length); at the midpoint kappa1 = -A (pi/L')^2 (along the
compression), kappa2 = 2 B, Gaussian curvature kappa1 kappa2.  Writes DIR/compression.csv,
DIR/compression.json (rows and Table-2 timings: unknowns, nodes, wall time per model and
width), DIR/compression.png (kappa1, kappa2 against dL), DIR/<label>[-w<mm>].xdmf (the
displacement per step) and, with several widths, DIR/gaussian_vs_width.png.
"""
from __future__ import annotations

import csv
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..config import ConfigError

NATIVE_KEYS = {"mesh_size", "layers", "solver", "frozen"}


def fit_curvatures(P: np.ndarray, size, dL: float):
    Lx, Ly = size
    Lc = Lx - dL
    x, y, z = P[:, 0] - 0.5 * Lx, P[:, 1] - 0.5 * Ly, P[:, 2]
    c = np.cos(np.pi * x / Lc)
    M = np.stack([c, y**2 * c, np.ones_like(x)], axis=1)
    (A, B, D), *_ = np.linalg.lstsq(M, z, rcond=None)
    k1, k2 = -A * (np.pi / Lc) ** 2, 2 * B
    return {"A": float(A), "B": float(B), "D": float(D), "kappa1": float(k1),
            "kappa2": float(k2), "gaussian": float(k1 * k2),
            "fit_rms": float(np.sqrt(np.mean((M @ [A, B, D] - z) ** 2)))}


def load(path):
    """(scene, models, native options, widths)."""
    from ..macro.scene import parse, read_toml

    path = Path(path)
    d = read_toml(path)
    models = d.pop("models", None)
    if not isinstance(models, dict) or not models:
        raise ConfigError(f"{path}: [models] is required (label = 'closed-form', "
                          "'native-tets', 'native:CELL.toml' or a model dir)")
    native = d.pop("native", {})
    bad = set(native) - NATIVE_KEYS
    if bad:
        raise ConfigError(f"{path}: [native] unknown key(s) {sorted(bad)}; allowed "
                          f"{sorted(NATIVE_KEYS)}")
    widths = d.pop("widths", {}).get("values")
    if widths is not None and (not isinstance(widths, list) or not widths or any(
            not isinstance(w, (int, float)) or w <= 0 for w in widths)):
        raise ConfigError(f"{path}: [widths] values = {widths!r}: a list of widths > 0 (m)")
    for label, model in models.items():
        if isinstance(model, str) and model.startswith("native:"):
            cell = Path(model[len("native:"):])
            if not cell.exists():
                raise ConfigError(f"{path}: [models] {label} = {model!r}: no such cell file")
    d["scene"] = {k: v for k, v in d.get("scene", {}).items() if k != "experiment"}
    closed = any(m in ("closed-form", "native-tets") for m in models.values())
    scene = parse(d, str(path), bending_network=not closed)
    if scene.compression <= 0:
        raise ConfigError(f"{path}: [load] compression must be > 0 (m)")
    return scene, models, native, widths


def build(scene, model, native, comm):
    """The problem for one [models] entry."""
    if model == "native-tets":    # the plate as a 3D solid: the native-scale sample
        from ..macro.native import native_plate

        m = scene.material
        return native_plate(scene, youngs_modulus=m.youngs_modulus,
                            poisson_ratio=m.poisson_ratio, thickness=m.thickness, comm=comm,
                            solver=native.get("solver", "mumps"),
                            frozen=bool(native.get("frozen", False)))
    if model.startswith("native:"):
        from ..config import load as load_cell
        from ..macro.native import native_cell_sample

        return native_cell_sample(scene, load_cell(model[len("native:"):]),
                                  mesh_size=native.get("mesh_size"),
                                  layers=native.get("layers"), comm=comm,
                                  solver=native.get("solver", "mumps"),
                                  frozen=bool(native.get("frozen", False)))
    from ..macro.sheet import Sheet

    sc = scene if model == "closed-form" else replace(
        scene, material=replace(scene.material, bending_model=model))
    return Sheet(sc, comm=comm)


def run(scene_path, out, log=None, models=None, membrane_model=None):
    """models: {label: model} entries that replace or extend the scene's [models];
    membrane_model: replaces [material] membrane_model (e.g. a pipeline's own training)."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    root = comm.rank == 0
    log = log or (lambda s: print(s, file=sys.stderr, flush=True) if root else None)
    scene, scene_models, native, widths = load(scene_path)
    models = {**scene_models, **(models or {})}
    if membrane_model:
        from ..macro.scene import _check_model

        _check_model(str(scene_path), "membrane_model", membrane_model, "membrane")
        scene = replace(scene, material=replace(scene.material, membrane_model=membrane_model))
    out = Path(out)
    if root:
        out.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    rows, timing = [], {}
    cases = [(w, replace(scene, size=(scene.size[0], float(w)))) for w in widths] \
        if widths else [(scene.size[1], scene)]

    for width, sc in cases:
        for label, model in models.items():
            from ..macro.output import StepWriter

            key = label if not widths else f"{label}-w{width * 1e3:.0f}"
            # a finished case is kept in DIR/cases/KEY.json and reused while the scene file
            # and the models are the same, on any number of ranks (long runs resume where they
            # stopped; the timing record keeps the ranks it was measured on)
            stamp = case_stamp(scene_path, model, sc.material.membrane_model, width)
            cached = out / "cases" / f"{key}.json"
            if cached.exists():
                old = json.loads(cached.read_text())
                if old.get("stamp") == stamp:
                    rows += old["rows"]
                    timing[key] = old["timing"]
                    log(f"{key}: reused {cached}")
                    continue
            n_rows = len(rows)
            tic = time.perf_counter()
            problem = build(sc, model, native, comm)

            def on_step(rec, problem=problem, label=label, sc=sc, width=width):
                dL = rec["load_factor"] * sc.compression
                fit = fit_curvatures(problem.mid_surface(), sc.size, dL)
                row = {"model": label, "width": width, "dL": dL, **fit,
                       "newton_iterations": rec["newton_iterations"]}
                rows.append(row)
                writer.write(dL)
                log(f"{key:>16s} dL = {dL * 1e3:6.2f} mm  kappa1 = {fit['kappa1']:8.3f}  "
                    f"kappa2 = {fit['kappa2']:8.3f} 1/m  ({rec['newton_iterations']} Newton, "
                    f"{rec['wall_time_s']:.1f} s)")

            with StepWriter(problem, out / f"{key}.xdmf") as writer:
                records = problem.solve(on_step=on_step)
            timing[key] = {"model": label, "width": width,
                           "wall_time_s": time.perf_counter() - tic,
                           "setup_time_s": problem.setup_time,
                           "unknowns": problem.n_unknowns(),
                           "nodes": int(problem.V.dofmap.index_map.size_global),
                           "steps": len(records), "ranks": comm.size,
                           "newton_iterations": sum(r["newton_iterations"] for r in records),
                           "factorizations": problem.lu.factorizations}
            del problem
            if root:
                from ..io import atomic_write_text

                cached.parent.mkdir(exist_ok=True)
                atomic_write_text(cached, json.dumps({"stamp": stamp, "rows": rows[n_rows:],
                                                      "timing": timing[key]}, indent=1))
    if root:
        write(rows, timing, models, out, widths)
    return rows, timing


# the modules whose code decides a compression case's numbers (meshes, forms, the sheets,
# the solver, the networks' evaluation, the curvature fit)
CODE = ("fenics_hom.forms", "fenics_hom.meshes", "fenics_hom.macro", "fenics_hom.solve",
        "fenics_hom.meshing", "fenics_hom.config", "fenics_hom.contact", "fenics_hom.nn.model",
        "fenics_hom.nn.taylor", "fenics_hom.nn.train", "fenics_hom.experiments.compression")


def case_stamp(scene_path, model: str, membrane_model, width: float) -> dict:
    """What a cached case's numbers depend on: the scene file, the model (its weights, or the
    native cell file's content), the membrane network, the width and the code."""
    from ..nn.data import file_hash

    native = model.startswith("native")
    return {"scene_sha256": file_hash(scene_path), "model": model,
            "model_sha256": _model_hash(model), "width": width,
            "membrane_sha256": None if native else _model_hash(membrane_model),
            "native_cell_sha256": file_hash(model[len("native:"):])
            if model.startswith("native:") else None,
            "code_sha256": code_hash()}


def code_hash() -> str:
    """sha256 over the sources of CODE (a package: all its .py files), so a cached case is
    not reused across code changes."""
    import hashlib
    import importlib

    h = hashlib.sha256()
    for name in CODE:
        mod = importlib.import_module(name)
        path = Path(mod.__file__)
        files = sorted(path.parent.glob("*.py")) if path.name == "__init__.py" else [path]
        for f in files:
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def _model_hash(model):
    """The weights' hash of a model directory (None for closed-form and native entries)."""
    from ..nn.data import file_hash

    f = Path(str(model)) / "model.pt" if model else None
    return file_hash(f) if f is not None and f.exists() else None


def write(rows, timing, models, out, widths):
    with open(out / "compression.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=["model", "width", "dL", "kappa1", "kappa2",
                                            "gaussian", "fit_rms", "newton_iterations"],
                            extrasaction="ignore")
        wr.writeheader()
        wr.writerows(rows)
    (out / "compression.json").write_text(json.dumps({"rows": rows, "timing": timing},
                                                     indent=1))
    plot(rows, models, out / "compression.png")
    if widths:
        plot_widths(rows, models, out / "gaussian_vs_width.png")
    (out / "compression.md").write_text(tables(rows, timing, models))


def tables(rows, timing, models) -> str:
    """Markdown: kappa1 / kappa2 per model and load step, errors against the first native
    model (or the first model), and the timing table (Table 2) with speed-ups."""
    labels = list(models)
    # errors only against a native-scale model (a closed-form sheet is not ground truth)
    ref = next((l for l in labels if str(models[l]).startswith("native")), None)
    others = [l for l in labels if l != ref] if ref else []
    out = []
    for w in sorted({r["width"] for r in rows}):
        sel = {(r["model"], round(r["dL"], 9)): r for r in rows if r["width"] == w}
        steps = sorted({d for (l, d) in sel if l == (ref or labels[0])})
        out += [f"Width {w * 1e2:.2f} cm: kappa1 / kappa2 (1/m)" + (
                    f", and relative errors against '{ref}' (|dk1| / |k1|, |dk2| / |k2|)"
                    if ref else " (no native-scale model: no errors)") + "\n",
                "| dL (mm) | " + " | ".join(labels + [f"err {l}" for l in others]) + " |",
                "|---" * (1 + len(labels) + len(others)) + "|"]
        for d in steps:
            cells, errs = [], []
            r0 = sel.get((ref, d))
            for l in labels:
                r = sel.get((l, d))
                cells.append(f"{r['kappa1']:.3f} / {r['kappa2']:.3f}" if r else "-")
                if ref and l != ref:
                    errs.append(f"{abs(r['kappa1'] - r0['kappa1']) / abs(r0['kappa1']):.1%} / "
                                f"{abs(r['kappa2'] - r0['kappa2']) / abs(r0['kappa2']):.1%}"
                                if r else "-")
            out.append(f"| {d * 1e3:.1f} | " + " | ".join(cells + errs) + " |")
        out.append("")
    out += ["Timings (Table 2; wall time includes setup and form compilation when not "
            "cached)\n", "| case | ranks | nodes | unknowns | load steps | Newton iterations "
            "| factorizations | wall (s) | speed-up vs native |", "|---" * 9 + "|"]
    for key, t in timing.items():
        nat = next((v for k, v in timing.items() if v["width"] == t["width"]
                    and str(models.get(v["model"], "")).startswith("native")), None)
        sp = f"{nat['wall_time_s'] / t['wall_time_s']:.1f}x" if nat else "-"
        out.append(f"| {key} | {t['ranks']} | {t['nodes']} | {t['unknowns']} | {t['steps']} | "
                   f"{t['newton_iterations']} | {t['factorizations']} | "
                   f"{t['wall_time_s']:.1f} | {sp} |")
    return "\n".join(out) + "\n"


def plot_widths(rows, models, path):
    """Gaussian curvature at the largest dL against the sample width, per model (Fig. 8)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
    for label in models:
        sel = [r for r in rows if r["model"] == label]
        if not sel:
            continue
        dL = max(r["dL"] for r in sel)
        ws = sorted({r["width"] for r in sel})
        K = [next(r["gaussian"] for r in sel if r["width"] == w and r["dL"] == dL) for w in ws]
        ax.plot([w * 1e2 for w in ws], K, "o-", label=f"{label} (dL = {dL * 1e3:.0f} mm)")
    ax.set(xlabel="sample width (cm)", ylabel="Gaussian curvature K (1/m^2)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot(rows, models, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    widths = sorted({r.get("width") for r in rows})
    for label in models:
        for w in widths:
            sel = [r for r in rows if r["model"] == label and r.get("width") == w]
            name = label if len(widths) == 1 else f"{label}, {w * 1e2:.1f} cm"
            for a, key in zip(ax, ("kappa1", "kappa2")):
                a.plot([r["dL"] * 1e3 for r in sel], [r[key] for r in sel], "o-", ms=3,
                       label=name)
    for a, key in zip(ax, ("kappa1 (along the compression)", "kappa2 (across)")):
        a.set(xlabel="dL (mm)", ylabel=f"{key}, 1/m")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
