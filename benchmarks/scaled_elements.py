#!/usr/bin/env python3
"""The paper's App. C / Fig. 10 on our scaled sheet: bending moments from stress integration
(the paper's m = (1/A) int S z dV) against finite differences of the energy along the ray,
with the scales (and substrate) in 4-node and in 10-node tets.

Along the lattice axis (theta = 0) from 0 to +-25 1/m, warm-started outwards as a sweep is; the
finite-difference moment is the central difference of psi on the same grid (second order), so
both columns come from the same solves.  Also the conjugate moment (exact dpsi/dk) and the
time per sample: what the element costs.

    docker/run python3 benchmarks/scaled_elements.py [--cell cells/scaled.toml] [--step 2.5]

writes benchmarks/results/scaled_elements.{json,md,png}.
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


def ray(cfg, ks):
    """Probe results at curvatures ks (sorted, containing 0's neighbours), warm-started
    outwards from the smallest |k| on each side."""
    from fenics_hom.probe import Probe

    p = Probe(cfg)
    out = {}
    for side in (ks[ks > 0], ks[ks < 0][::-1]):
        x = None
        for k in side:
            tic = time.perf_counter()
            r = p.bend(float(k), 0.0, x)
            x = p.state()
            out[float(k)] = {"energy": r.energy_density, "moment": r.moment[0],
                             "conjugate": r.moment_conjugate[0], "dpsi_dk": r.dpsi_dk,
                             "contact_pairs": r.contact_pairs, "wall_time_s":
                             time.perf_counter() - tic, "dofs": r.reduced_dofs}
    return out


def main(argv=None):
    from fenics_hom.config import load
    from fenics_hom.io import atomic_write_text, machine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", default="cells/scaled.toml")
    ap.add_argument("--kmax", type=float, default=25.0)
    ap.add_argument("--step", type=float, default=2.5)
    args = ap.parse_args(argv)
    base = load(args.cell)
    n = round(args.kmax / args.step)
    ks = np.concatenate([-args.step * np.arange(n, 0, -1), args.step * np.arange(1, n + 1)])
    results = {}
    for element in ("tet4", "tet10"):
        cfg = replace(base, mesh=replace(base.mesh, element=element))
        data = ray(cfg, ks)
        kk = np.array(sorted(data))
        psi = np.array([data[k]["energy"] for k in kk])
        # psi(0) = 0 joins the two sides; central differences inside, one-sided at the ends
        kz = np.insert(kk, np.searchsorted(kk, 0.0), 0.0)
        pz = np.insert(psi, np.searchsorted(kk, 0.0), 0.0)
        fd = np.gradient(pz, kz)
        fd = np.delete(fd, np.searchsorted(kk, 0.0))
        for k, f in zip(kk, fd):
            data[k]["moment_fd"] = float(f)
        results[element] = data
        mean = np.mean([d["wall_time_s"] for d in data.values()])
        print(f"{element}: {len(kk)} samples, {mean:.2f} s each", file=sys.stderr, flush=True)
    OUT.mkdir(exist_ok=True)
    atomic_write_text(OUT / "scaled_elements.json", json.dumps(
        {"machine": machine(), "cell": args.cell, "results": results}, indent=1))
    md = ["# App. C / Fig. 10: moments by stress integration vs finite differences of psi",
          "", f"Cell `{args.cell}`, theta = 0, machine: "
          f"{', '.join(f'{k} {v}' for k, v in machine().items())}.  Regenerate: `docker/run "
          "python3 benchmarks/scaled_elements.py`.  m = (1/A) int S z (the paper's), FD = "
          "central difference of psi along the ray (one-sided at the range's ends, and "
          "across the kink where contact sets in), conj = exact dpsi/dk.", "",
          "| element | k (1/m) | pairs | m (int S z) | FD of psi | conj | "
          "(m - FD)/|FD| | s/sample |", "|---|---|---|---|---|---|---|---|"]
    for element, data in results.items():
        for k in sorted(data):
            d = data[k]
            rel = (d["moment"] - d["moment_fd"]) / abs(d["moment_fd"])
            md.append(f"| {element} | {k:+.1f} | {d['contact_pairs']} | {d['moment']:.4e} | "
                      f"{d['moment_fd']:.4e} | {d['conjugate']:.4e} | {100 * rel:+.2f} % | "
                      f"{d['wall_time_s']:.2f} |")
    atomic_write_text(OUT / "scaled_elements.md", "\n".join(md) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for i, (element, data) in enumerate(results.items()):
        kk = sorted(data)
        ax.plot(kk, [data[k]["moment"] for k in kk], "-o", ms=3, color=f"C{i}",
                label=f"{element}: stress integration")
        ax.plot(kk, [data[k]["moment_fd"] for k in kk], "--", color=f"C{i}",
                label=f"{element}: finite differences of psi")
    ax.set(xlabel="curvature k (1/m), theta = 0", ylabel="moment m11 (N)",
           title="Scaled sheet: moments by element (paper Fig. 10)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "scaled_elements.png", dpi=130)
    return 0


if __name__ == "__main__":
    sys.exit(main())
