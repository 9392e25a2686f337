#!/usr/bin/env python3
"""How much does in-plane compression soften the structured cell's bending?  (issue #14: the
6 cm Fig. 7 patch buckles late.)

The homogenized sheet's energy is a membrane network of the strain plus a bending network of
the curvature (paper Eq. 2; Sec. 5.1 names the missing membrane-bending coupling as a
limitation), so its bending stiffness is the same at every in-plane strain.  The 6 cm patch
buckles natively at 9-11 % mean compression and homogenized at 13.5-16 %, although the
homogenized 10 cm patch buckles with native at ~3 %: at the larger compression the cell's own
bending stiffness may have dropped.  This study probes the cell (cells/structured.toml, fixed
macro stretch) at uniaxial compressions s along x, the lateral stretch relaxed so the lateral
membrane force vanishes (free edges), and bends it there by +-DK along x: the second
difference of the energy over the material curvature (F^T K F, the sheet's curvature measure)
is the bending stiffness at that strain, beside the committed bending network's at rest and
the cell's at s = 0.  A stiffness ratio well below one at the patch's buckling strains is the
coupling the homogenized energy does not have.  It also reports whether the compressed flat
cell is stable (negative modes of the reduced Hessian): a cell that buckles at its own scale
is a different mechanism.

    docker/run python3 benchmarks/membrane_bending.py

writes benchmarks/results/membrane_bending.{json,md}.
"""
from __future__ import annotations

import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
OUT = Path(__file__).parent / "results"
CELL = ROOT / "cells" / "structured.toml"
MODEL = ROOT / "models" / "structured-moment"
MEMBRANE = ROOT / "models" / "structured-membrane"
# the membrane network before the stretch sweep gained free-edge rays (session 27), restored
# from git beside the committed one
PREVIOUS = ("uniaxial and biaxial rays only", "1627db346ef73742f0f77a74579dd9f16da2d761")
WORK = ROOT / "out" / "membrane_bending"
STRAINS = (0.0, -0.02, -0.04, -0.06, -0.08, -0.10, -0.12, -0.14)
STEP = 0.01         # the stretch sweep's step
DK = 2.0            # 1/m: the bend's half step (the network's range is 150 1/m)


def main(argv=None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from fenics_hom.config import load
    from fenics_hom.io import model_at_revision
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.train import load_model
    from fenics_hom.probe import Probe
    from fenics_hom.sweep import free_edge_stretch

    tic = time.perf_counter()
    cfg = load(str(CELL))
    cfg = dataclasses.replace(cfg, solver=dataclasses.replace(cfg.solver, stability="report"))
    probe = Probe(cfg, fix_macro=True)
    model, _ = load_model(MODEL)
    _, _, H = evaluate(model, np.zeros((1, 3)), hessian=True)
    network_D = float(H[0, 0, 0])
    membrane, meta = load_model(MEMBRANE)
    strain_range = float(meta["training_range"]["max_principal_curvature"])
    previous, meta_prev = load_model(model_at_revision(
        ROOT, PREVIOUS[1], "models/structured-membrane", WORK / "previous-membrane"))
    prev_range = float(meta_prev["training_range"]["max_principal_curvature"])
    rows, hist = [], []
    for s in STRAINS:
        # the free-edge state (fenics_hom.sweep: the lateral stretch relaxed to zero lateral
        # membrane force), continued from the last in the stretch sweep's steps
        flat, h = free_edge_stretch(probe, 0.0, s, hist, STEP)
        fluct = probe.state() - probe._affine_state(h)
        hist = [(h, fluct)]
        s2 = float(h[2])
        F11 = 1.0 + s
        x = probe._affine_state(h) + fluct
        psi = {}
        for k in (-DK, DK):
            res = probe.stretch(h, x, k=k, theta=0.0)
            psi[k] = res.energy_density
        d2_k = (psi[DK] + psi[-DK] - 2.0 * flat.energy_density) / DK**2
        # the conjugate stress S = dpsi/dE (P = F S, F diagonal) beside the membrane
        # network's at the same Green strain
        E = np.array([[s + s * s / 2, s2 + s2 * s2 / 2, 0.0]])
        _, S_net, _ = evaluate(membrane, E, hessian=False)
        _, S_prev, _ = evaluate(previous, E, hessian=False)
        rows.append({"s": s, "lateral": s2, "psi_flat": flat.energy_density,
                     "n11": flat.membrane_force[0], "n22": flat.membrane_force[1],
                     "S11": flat.membrane_force[0] / F11, "green_strain": E[0].tolist(),
                     "S11_network": float(S_net[0, 0]), "S22_network": float(S_net[0, 1]),
                     "S11_previous": float(S_prev[0, 0]), "S22_previous": float(S_prev[0, 1]),
                     "negative_modes": int(flat.negative_modes),
                     "D_current": d2_k, "D_material": d2_k / F11**4})
        print(f"s {s:+.3f} lateral {s2:+.4f}: n11 {flat.membrane_force[0]:.4e} N/m, "
              f"D {d2_k / F11**4:.5e} (material), negative modes {flat.negative_modes}",
              file=sys.stderr, flush=True)
    D0 = rows[0]["D_material"]
    for r in rows:
        r["ratio_to_rest"] = r["D_material"] / D0
    result = {"rows": rows, "network_D": network_D, "dk": DK, "membrane_range": strain_range,
              "previous": {"label": PREVIOUS[0], "commit": PREVIOUS[1], "range": prev_range},
              "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
              "wall_time_s": time.perf_counter() - tic}
    OUT.mkdir(exist_ok=True)
    (OUT / "membrane_bending.json").write_text(json.dumps(result, indent=1))
    lines = ["# The structured cell's bending stiffness under in-plane compression", "",
             f"Written by `docker/run python3 benchmarks/membrane_bending.py` "
             f"({result['machine']}, {result['wall_time_s']:.0f} s).  `cells/structured.toml` "
             "at a fixed macro stretch: axial s along x, the lateral stretch relaxed to zero "
             "lateral membrane force; bent along x by +-"
             f"{DK:g} 1/m; D = d2psi/dkappa11^2 over the material curvature (F^T K F, the "
             "sheet's measure), by the second difference.  The homogenized sheet's bending "
             "network (`models/structured-moment`) has one D at every strain: "
             f"{network_D:.5e} J (at rest; the cell's own at s = 0: {D0:.5e} J).  "
             "Negative modes: of the flat compressed cell's reduced Hessian (0: stable).  "
             "S11 = dpsi/dE11 of the cell (P11 / F11) beside the committed membrane network's "
             "(`models/structured-membrane`, trained to a principal Green strain of "
             f"{strain_range:.3f}) and the previous one's ({PREVIOUS[0]}, to "
             f"{prev_range:.3f}; git revision {PREVIOUS[1][:10]}) at the same Green strain, "
             "and their S22 (the cell's is zero: the lateral stretch is relaxed).", "",
             "| s (axial) | lateral stretch | E11 | D (J) | D / D(s = 0) | negative modes | "
             "S11 cell (N/m) | S11 / S22 network | S11 / S22 previous network |",
             "|---" * 9 + "|"]
    for r in rows:
        lines.append(f"| {r['s']:+.2f} | {r['lateral']:+.4f} | {r['green_strain'][0]:+.4f} | "
                     f"{r['D_material']:.5e} | {r['ratio_to_rest']:.3f} | "
                     f"{r['negative_modes']} | {r['S11']:.3f} | {r['S11_network']:.3f} / "
                     f"{r['S22_network']:+.3f} | {r['S11_previous']:.3f} / "
                     f"{r['S22_previous']:+.3f} |")
    (OUT / "membrane_bending.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
