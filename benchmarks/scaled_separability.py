#!/usr/bin/env python3
"""Is the scaled cell's energy separable, W(eps, kappa) = Psi(eps - eps*(kappa)) + Phi(kappa)?
(issue #13: the scaled strips' kappa1 gap in full contact, which neither the linear nor the
relaxed coupling of the membrane network closes: docs/results.md, "Scaled sheets".)

The homogenized sheet's energy is the stretch sweep's Psi and the bending sweep's Phi, joined
at the bending probe's relaxed strain eps*(kappa) (the `relaxed` coupling, nn/coupling.py; the
`coupled` one uses its tangent at rest C kappa).  That form is exact where the sweeps measured
it (kappa = 0, or eps = eps*) and assumes elsewhere that the cell's membrane response to a
strain away from eps* is the flat cell's.  This study measures it away from eps*: the cell
bent along the lattice axis towards its scales with the macro stretch held at zero
(`fenics-hom probe --fix-macro`, eps = 0; walked from rest on the sweep's own path), against
what the separable forms predict there from
the sweeps' own data (no network fit in between for Phi: the sweep's psi at eps*; the
membrane network of the stretch sweep for Psi):

    relaxed:   W(0, kappa) = psi_sweep(kappa) + Psi(-eps*(kappa)),   n = dPsi(-eps*)
    coupled:   W(0, kappa) = psi_sweep(kappa) + Psi(-C kappa),        n = dPsi(-C kappa)

Before contact the relaxed form should hold (a flat cell's membrane, shifted); once the scales
touch, a cell held at eps = 0 against the strain eps* it wants pushes its scales together
harder, so a separable Psi taken from the flat cell misjudges both the energy and the stress.

    docker/run python3 benchmarks/scaled_separability.py

writes benchmarks/results/scaled_separability.{json,md} (a few minutes: the 40 samples of
the held ray).
"""
from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
OUT = Path(__file__).parent / "results"
CELL = ROOT / "cells" / "scaled.toml"
DATA = ROOT / "data" / "scaled_bending_axes.h5"
MEMBRANE = ROOT / "models" / "scaled-membrane"
CURVATURES = (-2.5, -5.0, -10.0, -15.0, -17.5, -20.0, -22.5, -25.0)   # 1/m, closing side
SPACING = 0.625      # 1/m: the bending sweep's (25 1/m in 40 steps)


def sweep_on_axis():
    """{k: (psi, eps*, contact pairs)} of the bending sweep's theta = 0 ray, closing side."""
    import h5py

    with h5py.File(DATA, "r") as f:
        g = f["samples"]
        a, k = g["angle"][()], g["curvature_magnitude"][()]
        psi, E, pairs = g["energy_density"][()], g["green_strain"][()], g["contact_pairs"][()]
    on = np.abs(a) < 1e-9
    return {round(float(kk), 6): (float(p), e, int(c))
            for kk, p, e, c in zip(k[on], psi[on], E[on], pairs[on])}


def held_ray(probe):
    """{k: ProbeResult} of the held cell along the closing axis ray, on the bending sweep's
    own path (steps of SPACING from rest, each warm-started by extrapolating the last two
    states, as fenics_hom/sweep.py does): in full contact the jammed scales have many
    equilibria, and the path decides which one a probe reaches (a probe from rest in two
    10 1/m steps reached psi = 2.2 J/m^2 at -20 1/m in session 29's run of this study, and
    at -22.5 and -25 1/m states whose scales intersected, which the probe now refuses)."""
    out, hist = {}, [(0.0, None)]
    n = int(round(abs(min(CURVATURES)) / SPACING))
    for j in range(1, n + 1):
        k = -SPACING * j
        x0 = None
        if len(hist) >= 3:
            (k1, x1), (k2, x2) = hist[-2:]
            x0 = x2 + (x2 - x1) * (k - k2) / (k2 - k1)
        elif len(hist) == 2:
            x0 = hist[-1][1] * (k / hist[-1][0])
        res = probe.bend(k, 0.0, x0)
        hist.append((k, probe.state()))
        out[round(k, 6)] = res
    return out


def membrane(eps: np.ndarray):
    """The stretch network's energy and stress relative to rest (as the sheet uses it)."""
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.train import load_model

    net, _ = load_model(MEMBRANE)
    phi0, n0, _ = evaluate(net, np.zeros((1, 3)), hessian=False)
    phi, n, _ = evaluate(net, eps.reshape(-1, 3), hessian=False)
    q = eps.reshape(-1, 3)
    return phi.ravel() - phi0[0] - q @ n0[0], n - n0[0]


def main(argv=None) -> int:
    from fenics_hom.config import load
    from fenics_hom.io import machine
    from fenics_hom.nn.data import relaxed_strain_map
    from fenics_hom.nn.model import one_thread
    from fenics_hom.probe import Probe

    one_thread()
    t0 = time.perf_counter()
    sweep = sweep_on_axis()
    C = relaxed_strain_map(DATA)
    probe = Probe(load(CELL), fix_macro=True)
    held = held_ray(probe)
    rows = []
    for k in CURVATURES:
        psi_free, eps_star, pairs_free = sweep[round(k, 6)]
        res = held[round(k, 6)]
        kap = np.array([k, 0.0, 0.0])
        lin = C @ kap
        (Wr, Wc), (nr, nc) = zip(*[(e[0], s[0]) for e, s in
                                   (membrane(-eps_star), membrane(-lin))])
        rows.append({"k": k, "contact_pairs_free": pairs_free,
                     "contact_pairs_fixed": res.contact_pairs,
                     "psi_free": psi_free, "eps_star": [float(x) for x in eps_star],
                     "C_kappa": [float(x) for x in lin],
                     "psi_fixed": res.energy_density,
                     "n_fixed": res.membrane_stress,
                     "W_relaxed": psi_free + float(Wr), "n_relaxed": [float(x) for x in nr],
                     "W_coupled": psi_free + float(Wc), "n_coupled": [float(x) for x in nc]})
        r = rows[-1]
        print(f"k = {k:6.2f}: psi fixed {r['psi_fixed']:.4e}  relaxed {r['W_relaxed']:.4e}  "
              f"coupled {r['W_coupled']:.4e}  n11 fixed {r['n_fixed'][0]:+.3e}  relaxed "
              f"{r['n_relaxed'][0]:+.3e}", file=sys.stderr, flush=True)
    out = {"machine": machine(), "platform": platform.machine(), "cell": str(CELL.name),
           "data": DATA.name, "membrane_model": MEMBRANE.name,
           "wall_time_s": time.perf_counter() - t0, "rows": rows}
    OUT.mkdir(exist_ok=True)
    (OUT / "scaled_separability.json").write_text(json.dumps(out, indent=1))
    md = ["# Is the scaled cell's energy separable in stretch and bending?", "",
          f"Written by `docker/run python3 benchmarks/scaled_separability.py` "
          f"({out['platform']}, {out['wall_time_s']:.0f} s).  The cell bent along the lattice "
          "axis towards its scales (theta = 0, k < 0) with the macro stretch held at zero "
          "(`--fix-macro`), walked from rest in the bending sweep's own steps of "
          f"{SPACING} 1/m, against the separable energies' prediction at eps = 0 from the "
          f"sweeps' own data: the bending sweep's psi at its relaxed strain eps* "
          f"(`{DATA.name}`) plus the stretch network's Psi (`models/{MEMBRANE.name}`, "
          "relative to rest) at -eps* (relaxed coupling) or at -C kappa (linear coupling).  "
          "Energies in J/m^2, stresses n11 in N/m; contact pairs of the free (sweep) and the "
          "held probe.", "",
          "| k (1/m) | pairs free / held | E11* | psi held | relaxed: W | error | coupled: W "
          "| error | n11 held | relaxed: n11 | coupled: n11 |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        er = r["W_relaxed"] / r["psi_fixed"] - 1
        ec = r["W_coupled"] / r["psi_fixed"] - 1
        md.append(f"| {r['k']:g} | {r['contact_pairs_free']} / {r['contact_pairs_fixed']} | "
                  f"{r['eps_star'][0]:.2e} | {r['psi_fixed']:.4g} | {r['W_relaxed']:.4g} | "
                  f"{100 * er:+.1f} % | {r['W_coupled']:.4g} | {100 * ec:+.1f} % | "
                  f"{r['n_fixed'][0]:+.4g} | {r['n_relaxed'][0]:+.4g} | "
                  f"{r['n_coupled'][0]:+.4g} |")
    (OUT / "scaled_separability.md").write_text("\n".join(md) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
