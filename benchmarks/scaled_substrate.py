#!/usr/bin/env python3
"""The scaled sheet's substrate: 10-node tets against what a Kirchhoff shell would give.

Issue #13 leaves the substrate's model open: a Kirchhoff shell tied to the scales (the paper),
or a thin layer of 10-node tets.  This measures, on `cells/scaled.toml`, what each side holds:

- the cell's bending stiffness before contact, D = 2 psi / k^2 at a small curvature along the
  lattice axis, at several tet meshes (in-plane size, substrate layers): how far the tets are
  converged;
- the stiffness a Kirchhoff substrate tied under rigid scales would give in the same test.  A
  tie makes the substrate under each scale as rigid as the scale, so the cell bends only over
  the gap g = L - a between scales; in cylindrical bending the moment is the same along x, and
  the mean curvature is the gap's times g / L: D = D_sub L / g with D_sub = E t^3 / (12 (1 -
  nu^2)) (Timoshenko & Woinowsky-Krieger, Theory of Plates and Shells, 1959, Sec. 1-2).
  The scales' own bending adds the compliance (a / g) D_sub / D_scale to the gap's (a the
  scale's length, D_scale = E_s h^3 / (12 (1 - nu_s^2)) of the scale alone): reported, it is
  what "rigid" neglects;
- the substrate's share of the tets' unknowns: what a shell (one surface of nodes instead of
  the layers' 2 n + 1 levels of quadratic nodes) could save at most.

    docker/run python3 benchmarks/scaled_substrate.py [--cell cells/scaled.toml]
        [--settings 2:2 2:4 1:2 0.7:2] [--curvature 1]

settings are in-plane mesh size (mm) : substrate layers.  Writes
benchmarks/results/scaled_substrate.{json,md}.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

OUT = Path(__file__).parent / "results"


def kirchhoff_tied(config) -> dict:
    """D of a Kirchhoff substrate tied under rigid scales, bent along x (see the docstring)."""
    cell, sc = config.cell, config.cell.scales
    mat = config.materials[cell.base]
    E, nu, t = mat.youngs_modulus, mat.poisson_ratio, sc.substrate_thickness
    L, a = cell.lattice[0][0], sc.size[0]   # a rectangular lattice: t1 = (L, 0)
    d_sub = E * t**3 / (12.0 * (1.0 - nu**2))
    ms = config.materials[sc.material]
    d_scale = ms.youngs_modulus * sc.height**3 / (12.0 * (1.0 - ms.poisson_ratio**2))
    return {"D_substrate": d_sub, "D_scale": d_scale, "gap": L - a,
            "D_tied": d_sub * L / (L - a), "gap_over_thickness": (L - a) / t,
            "scale_compliance_share": (a / (L - a)) * d_sub / d_scale}


def probe_setting(base, size: float, layers: int, k: float) -> dict:
    from fenics_hom.probe import Probe

    cfg = replace(base, mesh=replace(base.mesh, size=size, layers=layers))
    tic = time.perf_counter()
    p = Probe(cfg)
    setup = time.perf_counter() - tic
    r = p.bend(k, 0.0)
    V = p.forms.V
    z = V.tabulate_dof_coordinates()[: V.dofmap.index_map.size_local, 2]
    top = 0.5 * base.cell.scales.substrate_thickness
    in_substrate = float(np.mean(z <= top + 1e-9))
    return {"size": size, "layers": layers, "energy": r.energy_density,
            "D": 2.0 * r.energy_density / k**2, "moment": r.moment_conjugate[0],
            "reduced_dofs": r.reduced_dofs, "substrate_share": in_substrate,
            "setup_s": setup, "solve_s": r.wall_time_s}


def main(argv=None):
    from fenics_hom.config import load
    from fenics_hom.io import atomic_write_text, machine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", default="cells/scaled.toml")
    ap.add_argument("--settings", nargs="+", default=["2:2", "2:4", "1:2", "0.7:2"],
                    help="in-plane mesh size (mm) : substrate layers; the first is the "
                         "sweep's")
    ap.add_argument("--curvature", type=float, default=1.0,
                    help="1/m, small enough that no scales touch (default 1)")
    a = ap.parse_args(argv)
    base = load(a.cell)
    rows = []
    for s in a.settings:
        h, n = s.split(":")
        row = probe_setting(base, 1e-3 * float(h), int(n), a.curvature)
        rows.append(row)
        print(f"{s}: D = {row['D']:.4e} N m, {row['reduced_dofs']} unknowns, "
              f"{row['solve_s']:.1f} s", file=sys.stderr, flush=True)
    ref = kirchhoff_tied(base)
    out = {"machine": machine(), "cell": a.cell, "curvature": a.curvature,
           "kirchhoff_tied": ref, "rows": rows}
    OUT.mkdir(exist_ok=True)
    atomic_write_text(OUT / "scaled_substrate.json", json.dumps(out, indent=1))
    finest = rows[-1]["D"]
    md = ["# The scaled sheet's substrate: 10-node tets vs a tied Kirchhoff shell", "",
          f"Written by `docker/run python3 benchmarks/scaled_substrate.py` on {a.cell}; "
          f"machine {machine()}.  D = 2 psi / k^2 at k = {a.curvature:g} 1/m along the "
          "lattice axis (no contact); the tied-shell estimate D_sub L / g puts the whole "
          "hinge in the gap between rigid scales (the module's docstring).", "",
          "| mesh size (mm) | substrate layers | unknowns | substrate share of the dofs | "
          "D (N m) | D / last row's | D / tied shell | solve (s) |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {1e3 * r['size']:g} | {r['layers']} | {r['reduced_dofs']} | "
                  f"{100 * r['substrate_share']:.0f} % | {r['D']:.4e} | "
                  f"{r['D'] / finest:.3f} | {r['D'] / ref['D_tied']:.3f} | "
                  f"{r['solve_s']:.1f} |")
    md += ["", f"Kirchhoff substrate: D_sub = {ref['D_substrate']:.4e} N m, gap g = "
           f"{1e3 * ref['gap']:.2f} mm ({ref['gap_over_thickness']:.2f} substrate "
           f"thicknesses), tied under rigid scales D = {ref['D_tied']:.4e} N m (the scales' own "
           f"bending would add {100 * ref['scale_compliance_share']:.2f} % to its "
           "compliance).", ""]
    atomic_write_text(OUT / "scaled_substrate.md", "\n".join(md))
    print("\n".join(md))


if __name__ == "__main__":
    main()
