#!/usr/bin/env python3
"""Are the scaled sheet's energy and moment data consistent where its network fits loosest?

Along each ray kappa = k u of a bending sweep, d psi / dk = m . u (u in Voigt form, so the
product is the directional derivative; the moment conjugate to the curvature).  Integrating
the sampled m . u from rest with the trapezoid rule over the ray's steps gives an energy that
must match the sampled psi up to the rule's error, O(h^2) where m is smooth and O(h) across a
kink of m (contact onset).  Reported per ray side (closing k < 0, opening k > 0): the largest
relative mismatch before `--onset` (1/m, closing side) and from it on.

Beside it, the committed network's signed energy error (Phi - psi) / psi on the samples of a
band before contact next to the closing lattice axes (`--band` k range, within `--near`
degrees of an axis): whether the fit's largest energy errors there are a smooth offset.

    docker/run python3 benchmarks/scaled_ray_consistency.py [--data H5] [--model DIR]

writes benchmarks/results/scaled_ray_consistency.{json,md}.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
OUT = Path(__file__).parent / "results"


def ray_mismatch(k_signed, kappa, moment, energy):
    """Relative mismatch |int_0^k m . u dk - psi| / psi at each sample of one ray side, the
    samples ordered by |k| (returned with their k)."""
    o = np.argsort(np.abs(k_signed))
    k, kap, m, psi = k_signed[o], kappa[o], moment[o], energy[o]
    u = kap[-1] / k[-1]
    slope = m @ u
    ks, sl = np.concatenate([[0.0], k]), np.concatenate([[0.0], slope])
    integral = np.cumsum(0.5 * (sl[1:] + sl[:-1]) * np.diff(ks))
    return k, np.abs(integral - psi) / psi


def axis_distance_deg(angle):
    """Degrees from the nearest lattice axis (0 or 90 degrees) of a ray's direction."""
    th = np.degrees(angle)
    return np.minimum.reduce([np.abs(((th - a + 90.0) % 180.0) - 90.0) for a in (0.0, 90.0)])


def main(argv=None):
    from fenics_hom.io import machine
    from fenics_hom.nn.data import load_bending
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.train import load_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default=str(ROOT / "data/scaled_bending_symmetric.h5"))
    p.add_argument("--model", default=str(ROOT / "models/scaled-moment"))
    p.add_argument("--onset", type=float, default=-16.5,
                   help="closing-side curvature (1/m) before which no scales touch")
    p.add_argument("--band", type=float, nargs=2, default=(-8.2, -5.5))
    p.add_argument("--near", type=float, default=3.0, help="degrees from a lattice axis")
    args = p.parse_args(argv)
    d = load_bending(args.data)
    before, after = [], []
    for r in np.unique(d.ray):
        i = np.where(d.ray == r)[0]
        for side in (d.k[i] < 0, d.k[i] > 0):
            j = i[side]
            if len(j) < 2:
                continue
            k, rel = ray_mismatch(d.k[j], d.curvature[j], d.moment[j], d.energy[j])
            early = k > args.onset
            before.append(float(rel[early].max()))
            if (~early).any():
                after.append(float(rel[~early].max()))
    model, _ = load_model(args.model)
    phi, _, _ = evaluate(model, d.curvature, hessian=False)
    signed = (phi - d.energy) / d.energy
    lo, hi = args.band
    band = (d.k >= lo) & (d.k <= hi) & (axis_distance_deg(d.angle) <= args.near)
    res = {"data": str(Path(args.data).relative_to(ROOT)),
           "model": str(Path(args.model).relative_to(ROOT)), "onset": args.onset,
           "ray_sides": len(before),
           "before_onset_max": max(before), "before_onset_median": float(np.median(before)),
           "from_onset_max": max(after) if after else 0.0,
           "band": [lo, hi], "near_deg": args.near, "band_samples": int(band.sum()),
           "band_signed_error_min": float(signed[band].min()),
           "band_signed_error_max": float(signed[band].max()),
           "machine": machine()}
    OUT.mkdir(exist_ok=True)
    (OUT / "scaled_ray_consistency.json").write_text(json.dumps(res, indent=1))
    md = ["# Energy-moment consistency of the scaled sheet's sweep along its rays", "",
          f"Written by `docker/run python3 benchmarks/scaled_ray_consistency.py` "
          f"(data `{res['data']}`, network `{res['model']}`).  Mismatch: |int_0^k m . u dk - "
          "psi| / psi with the trapezoid rule over each ray's steps (module docstring).", "",
          "| quantity | value |", "|---|---|",
          f"| ray sides | {res['ray_sides']} |",
          f"| max mismatch before onset (k > {args.onset:g} 1/m) | "
          f"{100 * res['before_onset_max']:.3f} % |",
          f"| median over ray sides of that max | {100 * res['before_onset_median']:.3f} % |",
          f"| max mismatch from onset on | {100 * res['from_onset_max']:.3f} % |",
          f"| band {lo:g} <= k <= {hi:g} 1/m within {args.near:g} deg of an axis: samples | "
          f"{res['band_samples']} |",
          f"| network's signed energy error there, min / max | "
          f"{100 * res['band_signed_error_min']:+.2f} % / "
          f"{100 * res['band_signed_error_max']:+.2f} % |", ""]
    (OUT / "scaled_ray_consistency.md").write_text("\n".join(md))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
