"""Paraboloid-disk experiment (paper Eq. 15, Figs. 4-5) from a scene file:

    [scene]
    name = "paraboloid-plate"
    experiment = "paraboloid"
    [geometry]
    shape = "disk"
    diameters = [0.01, 0.02, 0.04]     # m
    elements_across = 12               # mesh size = diameter / elements_across
    [material]                         # the sheet (membrane: closed-form plane-stress SVK)
    thickness = 0.001
    youngs_modulus = 1.0e6
    poisson_ratio = 0.3
    [paraboloid]
    A = [1.0, 10.0, 25.0, 50.0]        # prescribed curvature parameter, 1/m (kappa11 = 2 A)
    [models]                           # label -> "closed-form" or a trained model directory
    native = "closed-form"
    moment = "models/plate-moment"

Writes DIR/paraboloid.csv (diameter, A, B, C per model), DIR/paraboloid.json and
DIR/paraboloid.png (B against A, one panel per diameter).
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from ..config import ConfigError


def load(path):
    from ..macro.scene import SheetMaterial, read_toml

    path = Path(path)
    d = read_toml(path)

    for sec in ("geometry", "material", "paraboloid", "models"):
        if sec not in d:
            raise ConfigError(f"{path}: [{sec}] section is required")
    g, m = d["geometry"], d["material"]

    def number(sec, key, value, lo=None, hi=None, what="a number"):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and \
            (lo is None or value > lo) and (hi is None or value < hi)
        if not ok:
            rng = f" in ({lo}, {hi})" if lo is not None and hi is not None else \
                f" > {lo}" if lo is not None else ""
            raise ConfigError(f"{path}: [{sec}] {key} = {value!r}: {what}{rng}")
        return float(value)

    diam = g.get("diameters")
    if not isinstance(diam, list) or not diam:
        raise ConfigError(f"{path}: [geometry] diameters = {diam!r}: positive lengths (m)")
    diam = [number("geometry", "diameters", x, 0.0, what="lengths (m)") for x in diam]
    n_across = g.get("elements_across", 12)
    if not isinstance(n_across, int) or isinstance(n_across, bool) or n_across < 2:
        raise ConfigError(f"{path}: [geometry] elements_across = {n_across!r}: an integer >= 2")
    A = d["paraboloid"].get("A")
    if not isinstance(A, list) or not A:
        raise ConfigError(f"{path}: [paraboloid] A = {A!r}: a list of curvatures (1/m)")
    A = [number("paraboloid", "A", a, what="curvatures (1/m)") for a in A]
    nu = number("material", "poisson_ratio", m.get("poisson_ratio", 0.0), -1.0, 0.5)
    for key in ("thickness", "youngs_modulus"):
        if key not in m:
            raise ConfigError(f"{path}: [material] {key} is required")
    mat = SheetMaterial(number("material", "thickness", m["thickness"], 0.0, what="m"),
                        number("material", "youngs_modulus", m["youngs_modulus"], 0.0,
                               what="Pa"), nu)
    models = d["models"]
    if not isinstance(models, dict) or not models:
        raise ConfigError(f"{path}: [models] must name at least one model (LABEL = DIR or "
                          "\"closed-form\")")
    for label, model in models.items():
        if model != "closed-form" and not (Path(str(model)) / "model.json").exists():
            raise ConfigError(f"{path}: [models] {label} = {model!r}: not \"closed-form\" and "
                              "not a model directory (no model.json)")
    return {"name": d.get("scene", {}).get("name", path.stem), "diameters": diam,
            "elements_across": n_across, "material": mat,
            "A": A, "models": dict(models), "source": str(path)}


def run(scene_path, out, log=None):
    from mpi4py import MPI

    from ..io import atomic_write_text
    from ..macro.paraboloid_disk import ParaboloidDisk
    from .compression_output import csv_text

    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    sc = load(scene_path)
    if MPI.COMM_WORLD.size > 1:
        # the disks are small serial problems (one rank each); under mpirun every rank would
        # run the whole experiment and write the same files
        raise ConfigError(f"{scene_path}: [scene] experiment = 'paraboloid' runs on one rank; "
                          f"run it without mpirun (got {MPI.COMM_WORLD.size} ranks)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for label, model in sc["models"].items():
        mat = sc["material"] if model == "closed-form" else replace(sc["material"],
                                                                   bending_model=model)
        for D in sc["diameters"]:
            tic = time.perf_counter()
            disk = ParaboloidDisk(D, D / sc["elements_across"], mat)
            z = None
            for A in sc["A"]:
                B, C, res = disk.solve(A, z)
                z = res.x
                rows.append({"model": label, "diameter": D, "A": A, "B": B, "C": C,
                             "newton_iterations": res.iterations})
                log(f"{label:>12s} D = {D * 100:g} cm  A = {A:7.3f}  B = {B:9.4f}  "
                    f"C = {C:9.2e}  ({res.iterations} Newton)")
            rows[-1]["wall_time_s"] = time.perf_counter() - tic
    # written whole, as compression's files
    atomic_write_text(out / "paraboloid.csv", csv_text(
        rows, ["model", "diameter", "A", "B", "C", "newton_iterations"]))
    atomic_write_text(out / "paraboloid.json", json.dumps({"scene": sc["name"], "rows": rows},
                                                          indent=1))
    plot(rows, sc, out / "paraboloid.png")
    return rows


def plot(rows, sc, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(sc["diameters"]), figsize=(4.5 * len(sc["diameters"]), 4),
                             squeeze=False)
    for ax, D in zip(axes[0], sc["diameters"]):
        for label in sc["models"]:
            sel = [r for r in rows if r["model"] == label and r["diameter"] == D]
            ax.plot([r["A"] for r in sel], [r["B"] for r in sel], "o-", ms=3, label=label)
        ax.set(title=f"disk {D * 100:g} cm", xlabel="A (1/m)", ylabel="B (1/m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
