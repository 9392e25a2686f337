"""Compression experiment (paper Eq. 16, Figs. 6, 8, 9) from a scene file: a sheet scene
(fenics_hom/macro/scene.py; effects membrane + bending, left/right pinned, [load] compression,
steps, imperfection) plus a [models] table, label -> one of
  "closed-form"        the sheet with the closed-form plate energies
  "native-tets"        the plate as a 3D solid of 10-node tets (macro/native.py)
  "native:CELL.toml"   the cell tiled over the sample as a 3D solid (structured sheets)
  a model directory    the sheet with that bending network ([material] membrane_model, if
                       given, is the membrane network of every such label)
  "coupled:DIR"        the sheet with that bending network and the membrane network
                       shifted by its relaxed strain to first order, eps - C kappa
                       ([material] membrane_coupling = true, see macro/energy.py)
  "relaxed:DIR"        the same shifted by the relaxed strain itself, eps - g(kappa)
                       ([material] membrane_coupling = "relaxed", nn/coupling.py)
  "laminate:CELL.toml" the sheet with a layered cell's classical-lamination energy
                       1/2 e.A.e + e.B.k + 1/2 k.D.k (fenics_hom/laminate.py), membrane and
                       bending coupled through B
  "laminate-decoupled:CELL.toml"
                       the same cell as homogenization by separate stretch and bending
                       sweeps sees it: 1/2 e.A.e + 1/2 k.D*.k, D* = D - B A^-1 B (the
                       bending sweep relaxes the membrane; paper Sec. 5.1: bending combined
                       with net stretching is not modelled), no coupling term
and [scene] experiment = "compression".  Optional tables: [native] mesh_size, layers, solver
("mumps" or "gamg"), frozen (modified Newton, default false) for the native samples, and
[widths] values = [...] (m) to repeat everything at several sample widths (paper Fig. 8), or
[sizes] values = [...] (m) to repeat it on square patches of these sides, each compressed by
the same fraction of its length as the scene's [load] compression / [geometry] size[0] (paper
Fig. 7: 27 %, with [boundary] pinned_span holding only the middle of each end).
Runs under ``mpirun -n N``: every model's mesh is distributed over the ranks.

After every load step the deformed mid-surface is fitted, by linear least squares on all dof
points, with z = A cos(pi x/L') + B y^2 cos(pi x/L') + D (x, y from the sheet's centre,
L' = Lx - dL the current length); at the midpoint kappa1 = -A (pi/L')^2 (along the
compression), kappa2 = 2 B, Gaussian curvature kappa1 kappa2.  Writes DIR/compression.csv,
DIR/compression.json (rows and Table-2 timings: unknowns, nodes, wall time per model and
width; a network model's rows also carry max_curvature, the sheet's largest principal
curvature at the network's quadrature points, and training_range, the network's, both in 1/m,
and with a membrane network max_strain and strain_range, the same for the principal Green
strain: where one exceeds its range the network extrapolates), DIR/compression.png (kappa1,
kappa2 against dL), DIR/<label>[-w<mm>].xdmf (the displacement per step) and, with several
widths, DIR/gaussian_vs_width.png.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..config import ConfigError
from .cache import case_stamp
from .compression_output import write

NATIVE_KEYS = {"mesh_size", "layers", "solver", "frozen"}
# [models] entries "PREFIX:TARGET": a cell file after these, a model directory after "coupled"
# and "relaxed"
CELL_MODELS = ("native", "laminate", "laminate-decoupled")
MODEL_PREFIXES = CELL_MODELS + ("coupled", "relaxed")
# [models] entries that name neither a file nor a directory: no network to check or load
BUILT_IN_MODELS = ("closed-form", "native-tets")


def split_model(model: str) -> tuple[str | None, str]:
    """A [models] entry as (prefix, target): ("laminate", "cells/sandwich.toml"),
    ("coupled", "models/x"), or (None, entry) for a model directory, "closed-form" and
    "native-tets"."""
    prefix, sep, target = str(model).partition(":")
    return (prefix, target) if sep and prefix in MODEL_PREFIXES else (None, str(model))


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
    """(scene, models, native options, cases: [(key suffix, scene)])."""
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
    _check_native(path, native)
    widths = _lengths(path, d, "widths", "widths")
    sizes = _lengths(path, d, "sizes", "square sides")
    if sizes is not None and widths is not None:
        raise ConfigError(f"{path}: [widths] and [sizes] exclude each other (sizes sets the "
                          "width too)")
    # the cell files; the network directories in run(), where --model may replace them
    check_models({k: v for k, v in models.items() if split_model(v)[0] in CELL_MODELS},
                 f"{path}: [models]")
    d["scene"] = {k: v for k, v in d.get("scene", {}).items() if k != "experiment"}
    closed = any(m in BUILT_IN_MODELS for m in models.values())
    scene = parse(d, str(path), bending_network=not closed)
    if scene.compression <= 0:
        raise ConfigError(f"{path}: [load] compression must be > 0 (m)")
    return scene, models, native, _cases(scene, widths, sizes)


def check_models(models: dict, where: str) -> None:
    """Before any case runs (a native sample can take hours): each entry names a cell file
    (native:CELL.toml), a closed form, or a directory holding a bending network (plain, or
    after coupled: / relaxed:); `where` starts the messages."""
    from ..macro.scene import check_model_dir

    for label, model in models.items():
        prefix, target = split_model(model)
        if prefix in CELL_MODELS:
            if not Path(target).exists():
                raise ConfigError(f"{where} {label} = {model!r}: no such cell file")
        elif not (prefix is None and target in BUILT_IN_MODELS):
            check_model_dir(f"{where} {label}", target, "bending")


def _lengths(path, d: dict, table: str, what: str):
    """[table] values: a non-empty list of lengths > 0 (m), or None without the table."""
    values = d.pop(table, {}).get("values")
    if values is not None and (not isinstance(values, list) or not values or any(
            not isinstance(w, (int, float)) or w <= 0 for w in values)):
        raise ConfigError(f"{path}: [{table}] values = {values!r}: a list of {what} > 0 (m)")
    return values


def _cases(scene, widths, sizes):
    """[(key suffix, scene)]: one per width or square size, or the scene itself."""
    if widths:
        return [(f"-w{w * 1e3:.0f}", replace(scene, size=(scene.size[0], float(w))))
                for w in widths]
    if sizes:
        ratio = scene.compression / scene.size[0]
        return [(f"-s{s * 1e3:.0f}", replace(scene, size=(float(s), float(s)),
                                             compression=ratio * float(s))) for s in sizes]
    return [("", scene)]


def _check_native(path, native: dict) -> None:
    """[native] values: mesh_size > 0 (m), layers an integer >= 1, solver one of the native
    solvers, frozen a boolean."""
    from ..config import TableChecks
    from ..macro.native import SOLVERS

    check = TableChecks(str(path))
    check.number("native", native, "mesh_size", lo=0.0)
    if "layers" in native:
        check.integer("native", native, "layers", None, lo=1)
    if "solver" in native:
        check.choice("native", native, "solver", sorted(SOLVERS))
    if "frozen" in native:
        check.boolean("native", native, "frozen", None)


def laminate_stiffness(cell_path, coupled: bool = True) -> tuple:
    """(A, B, D) of a layered cell file as nested tuples; coupled=False: (A, 0, D*)."""
    from ..config import load as load_cell
    from ..laminate import abd, bending_stiffness

    config = load_cell(cell_path)
    if config.cell.type != "layered":
        raise ConfigError(f"{cell_path}: [cell] type = {config.cell.type!r}: a laminate "
                          "model needs a 'layered' cell")
    A, B, D = abd(config)
    if not coupled:
        D, B = bending_stiffness(config, free_macro=True), np.zeros_like(B)
    return tuple(tuple(tuple(float(x) for x in row) for row in M) for M in (A, B, D))


def build(scene, model, native, comm):
    """The problem for one [models] entry."""
    if model == "native-tets":    # the plate as a 3D solid: the native-scale sample
        from ..macro.native import native_plate

        m = scene.material
        # [native] mesh_size / layers refine the 3D plate apart from the sheet (default: the
        # sheet's mesh size, 2 layers)
        sc = replace(scene, mesh_size=native.get("mesh_size", scene.mesh_size))
        return native_plate(sc, youngs_modulus=m.youngs_modulus, layers=native.get("layers", 2),
                            poisson_ratio=m.poisson_ratio, thickness=m.thickness, comm=comm,
                            solver=native.get("solver", "mumps"),
                            frozen=bool(native.get("frozen", False)))
    prefix, target = split_model(model)
    if prefix == "native":
        from ..config import load as load_cell
        from ..macro.native import native_cell_sample

        return native_cell_sample(scene, load_cell(target),
                                  mesh_size=native.get("mesh_size"),
                                  layers=native.get("layers"), comm=comm,
                                  solver=native.get("solver", "mumps"),
                                  frozen=bool(native.get("frozen", False)))
    from ..macro.sheet import Sheet

    if prefix in ("laminate", "laminate-decoupled"):
        abd = laminate_stiffness(target, coupled=prefix == "laminate")
        sc = replace(scene, material=replace(scene.material, laminate=abd, bending_model=None,
                                             membrane_model=None))
        return Sheet(sc, comm=comm)
    coupling = {"coupled": True, "relaxed": "relaxed"}.get(prefix or "",
                                                         scene.material.membrane_coupling)
    sc = scene if model == "closed-form" else replace(
        scene, material=replace(scene.material, bending_model=target,
                                membrane_coupling=coupling))
    return Sheet(sc, comm=comm)


def run(scene_path, out, log=None, models=None, membrane_model=None, verbose=False,
        only=None):
    """models: {label: model} entries that replace or extend the scene's [models];
    membrane_model: replaces [material] membrane_model (e.g. a pipeline's own training);
    verbose: Newton's residuals on stderr; only: the labels to run (the others' finished
    cases are reported, their missing ones skipped)."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    root = comm.rank == 0
    log = log or (lambda s: print(s, file=sys.stderr, flush=True) if root else None)
    scene, scene_models, native, cases = load(scene_path)
    # an entry that --model replaces need not exist (the command line may supply it)
    overrides = models or {}
    check_models({k: v for k, v in scene_models.items() if k not in overrides},
                 f"{scene_path}: [models]")
    check_models(overrides, f"{scene_path}: --model")
    models = {**scene_models, **overrides}
    unknown = sorted(set(only or ()) - set(models))
    if unknown:
        from ..config import ConfigError

        raise ConfigError(f"{scene_path}: --only {' '.join(unknown)}: not a [models] label "
                          f"(labels: {', '.join(models)})")
    if membrane_model:
        from ..macro.scene import check_model_dir

        check_model_dir(f"{scene_path}: --membrane-model", membrane_model, "membrane")
        cases = [(k, replace(sc, material=replace(sc.material, membrane_model=membrane_model)))
                 for k, sc in cases]
    out = Path(out)
    if root:
        out.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    rows, timing = [], {}
    for suffix, sc in cases:
        width = sc.size[1]
        for label, model in models.items():
            from ..macro.output import StepWriter

            key = label + suffix
            # a finished case is kept in DIR/cases/KEY.json and reused while the scene's
            # settings (all but [models]) and its model are the same, on any number of ranks
            # (long runs resume where they stopped; the timing record keeps its ranks)
            stamp = case_stamp(scene_path, model, sc.material.membrane_model, width)
            cached = out / "cases" / f"{key}.json"
            if cached.exists():
                old = json.loads(cached.read_text())
                if old.get("stamp") == stamp:
                    rows += old["rows"]
                    timing[key] = old["timing"]
                    log(f"{key}: reused {cached}")
                    continue
            if only and label not in only:
                log(f"{key}: not run (--only {' '.join(only)})")
                continue
            n_rows = len(rows)
            tic = time.perf_counter()
            problem = build(sc, model, native, comm)
            # setup: all of build() (the modules it imports on first use, mesh, forms,
            # networks), not only the problem's own constructor: a first case's imports are a
            # cost of the process, like the forms' JIT compilation
            setup = time.perf_counter() - tic
            problem.verbose = verbose

            def on_step(rec, problem=problem, label=label, sc=sc, width=width):
                dL = rec["load_factor"] * sc.compression
                fit = fit_curvatures(problem.mid_surface(), sc.size, dL)
                row = {"model": label, "width": width, "length": sc.size[0], "dL": dL, **fit,
                       "newton_iterations": rec["newton_iterations"],
                       "failed_newton_iterations": rec["failed_newton_iterations"]}
                contact = getattr(problem, "contact_report", None)
                if contact is not None:        # samples with contact: min_distance, pairs
                    row.update(contact())
                energy = getattr(problem, "model", None)
                if energy is not None and energy.network is not None:
                    # where the sheet leaves the bending network's data (1/m)
                    row.update(max_curvature=energy.max_curvature_seen,
                               training_range=energy.trained_range)
                if energy is not None and energy.membrane is not None:
                    # and the membrane network's (principal Green strain, 1)
                    row.update(max_strain=energy.max_strain_seen,
                               strain_range=energy.membrane.trained_range)
                rows.append(row)
                writer.write(dL)
                log(f"{key:>16s} dL = {dL * 1e3:6.2f} mm  kappa1 = {fit['kappa1']:8.3f}  "
                    f"kappa2 = {fit['kappa2']:8.3f} 1/m  ({rec['newton_iterations']} Newton, "
                    f"{rec['wall_time_s']:.1f} s)")

            with StepWriter(problem, out / f"{key}.xdmf") as writer:
                records = problem.solve(on_step=on_step)
            timing[key] = {"model": label, "width": width, "length": sc.size[0],
                           "wall_time_s": time.perf_counter() - tic,
                           "setup_time_s": max(setup, problem.setup_time),
                           "unknowns": problem.n_unknowns(),
                           "nodes": int(problem.V.dofmap.index_map.size_global),
                           "steps": len(records), "ranks": comm.size,
                           "newton_iterations": sum(r["newton_iterations"] for r in records),
                           # the attempts that failed and were cut (not in newton_iterations)
                           "failed_attempts": sum(r["failed_attempts"] for r in records),
                           "failed_newton_iterations": sum(r["failed_newton_iterations"]
                                                           for r in records),
                           "factorizations": problem.lu.factorizations}
            del problem
            if root:
                from ..io import atomic_write_text

                cached.parent.mkdir(exist_ok=True)
                atomic_write_text(cached, json.dumps({"stamp": stamp, "rows": rows[n_rows:],
                                                      "timing": timing[key]}, indent=1))
    if root:
        ran = {r["model"] for r in rows}
        write(rows, timing, {k: v for k, v in models.items() if k in ran}, out,
              len(cases) > 1)
    return rows, timing
