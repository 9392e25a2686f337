#!/usr/bin/env python3
"""The accuracy floor of the bending data itself (issue: trainer fidelity, "noise floor").

A network can fit a sweep only as well as the sweep is a smooth potential.  Three measurements
per dataset, independent of any network:

- along each bending direction (both signs and the rest state, 31 points to +-max|k|): a joint
  least-squares fit of the energy and its exact ray derivative dpsi/dk by one polynomial
  P(k) = k^2 sum_n c_n T_n(k / K) (zero energy and moment at rest), residuals relative to
  psi and to |m|, against the degree.  A smooth, energy-moment consistent ray converges
  spectrally to round-off; a plateau above it is the data's floor along the ray.  The same
  fit of psi alone and of dpsi/dk alone shows whether energy and moment disagree.
- across directions, at each signed |k|: the energy and the moment in the ray's frame
  (m_dd, m_pp, m_dp) as trigonometric polynomials of period pi in the angle, max relative
  residual against the number of harmonics: how much angular detail the data holds.
- Newton tolerance: the samples where the default network misses the moment most, probed
  again with the cell's Newton tolerance tightened 1e4 times (needs dolfinx): the change of
  psi and m is the solver's share of the floor.

Against these, the default network's errors at the same samples (models/<material>-moment).

    docker/run python3 benchmarks/data_floor.py [--no-reprobe] [--only NAME ...]

writes benchmarks/results/data_floor.{json,md,png}.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
OUT = Path(__file__).parent / "results"
# label -> (dataset, default network or None)
MATERIALS = {name: (f"data/{name}_bending.h5", f"models/{name}-moment")
             for name in ("plate", "structured", "sandwich", "bimaterial", "rods")}
MATERIALS["structured, 49 directions"] = ("data/structured_bending_49.h5", None)
# the scaled sheet: 100 directions half a step off the lattice axes, contact from ~17 1/m
MATERIALS["scaled"] = ("data/scaled_bending_offset.h5", "models/scaled-moment")
# the symmetries of a cell (a square lattice with a square-symmetric motif): the images of a
# sample there are states at other curvatures of the same energy, so the data must agree with
# them; "mirror": y -> -y (k12 -> -k12), "quarter": a quarter turn (k11 <-> k22, k12 -> -k12)
SYMMETRIES = {"plate": ("mirror", "quarter"), "scaled": ("mirror", "quarter"),
              "scaled, symmetrized": ("mirror", "quarter")}
DEGREES = (2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22)
HARMONICS = (1, 2, 3, 4, 6, 8, 10, 12, 16)


def read(path):
    import h5py

    with h5py.File(path, "r") as f:
        g = f["samples"]
        key = "moment_conjugate" if "moment_conjugate" in g else "moment"
        return {"kappa": g["curvature"][()], "m": g[key][()], "psi": g["energy_density"][()],
                "angle": g["angle"][()], "k": g["curvature_magnitude"][()],
                "dpsi_dk": g["dpsi_dk"][()], "step": g["step"][()],
                "config": f.attrs["config_source"]}


def ray_basis(x, degree):
    """x^2 T_n(x) and its x-derivative, n = 0..degree-2: (values, derivatives), (len(x), n)."""
    n = degree - 1
    T = np.polynomial.chebyshev.chebvander(x, n - 1)
    dT = np.stack([np.polynomial.chebyshev.chebval(x, np.polynomial.chebyshev.chebder(
        np.eye(n)[i])) for i in range(n)], axis=1)
    return x[:, None] ** 2 * T, 2 * x[:, None] * T + x[:, None] ** 2 * dT


def ray_fits(d, degree):
    """Max relative residuals over all directions of the polynomial fits along the rays:
    {"joint_energy", "joint_moment", "energy_only", "moment_only"}."""
    K = np.abs(d["k"]).max()
    scale = np.linalg.norm(d["m"], axis=1)
    out = dict.fromkeys(("joint_energy", "joint_moment", "energy_only", "moment_only"), 0.0)
    for a in np.unique(d["angle"]):
        i = np.flatnonzero(d["angle"] == a)
        if len(i) < degree:
            continue
        x = d["k"][i] / K
        V, dV = ray_basis(x, degree)
        dV = dV / K
        we, wm = 1.0 / d["psi"][i], 1.0 / scale[i]
        A = np.vstack([V * we[:, None], dV * wm[:, None]])
        b = np.concatenate([d["psi"][i] * we, d["dpsi_dk"][i] * wm])
        c = np.linalg.lstsq(A, b, rcond=None)[0]
        r = A @ c - b
        out["joint_energy"] = max(out["joint_energy"], np.abs(r[:len(i)]).max())
        out["joint_moment"] = max(out["joint_moment"], np.abs(r[len(i):]).max())
        ce = np.linalg.lstsq(V * we[:, None], d["psi"][i] * we, rcond=None)[0]
        out["energy_only"] = max(out["energy_only"],
                                 np.abs((V @ ce - d["psi"][i]) * we).max())
        cm = np.linalg.lstsq(dV * wm[:, None], d["dpsi_dk"][i] * wm, rcond=None)[0]
        out["moment_only"] = max(out["moment_only"],
                                 np.abs((dV @ cm - d["dpsi_dk"][i]) * wm).max())
    return {k: float(v) for k, v in out.items()}


def ray_frame(m, angle):
    """Voigt moments (m11, m22, m12) in the frame of the bending direction d = (c, s) and
    p = (-s, c): (m_dd, m_pp, m_dp)."""
    c, s = np.cos(angle), np.sin(angle)
    m11, m22, m12 = m.T
    return np.stack([c * c * m11 + s * s * m22 + 2 * c * s * m12,
                     s * s * m11 + c * c * m22 - 2 * c * s * m12,
                     c * s * (m22 - m11) + (c * c - s * s) * m12], axis=1)


def angular_fits(d, harmonics):
    """Max relative residuals (energy over psi, moment over |m|) of trigonometric fits of
    period pi in the angle at each signed curvature magnitude; None where the directions are
    too few for that many harmonics (2 h + 1 coefficients need more than 2 h + 1 of them)."""
    mf = ray_frame(d["m"], d["angle"])
    scale = np.linalg.norm(d["m"], axis=1)
    e_max = m_max = 0.0
    fitted = False
    for k in np.unique(d["k"]):
        i = np.flatnonzero(d["k"] == k)
        if len(i) <= 2 * harmonics + 1:
            continue
        fitted = True
        t = d["angle"][i]
        cols = [np.ones_like(t)] + [f(2 * h * t) for h in range(1, harmonics + 1)
                                     for f in (np.cos, np.sin)]
        B = np.stack(cols, axis=1)
        for vals, norm, is_energy in ((d["psi"][i], d["psi"][i], True),
                                      *((mf[i, j], scale[i], False) for j in range(3))):
            c = np.linalg.lstsq(B, vals, rcond=None)[0]
            r = float(np.abs((B @ c - vals) / norm).max())
            if is_energy:
                e_max = max(e_max, r)
            else:
                m_max = max(m_max, r)
    return {"energy": e_max, "moment": m_max} if fitted else {"energy": None, "moment": None}


def symmetry_gaps(d, ops):
    """Max relative differences between each sample and the image of its partner under the
    cell's symmetries (the sample at the mirrored or turned direction and the same signed |k|):
    energy over the larger psi, moment over |m|; the number of pairs and of those whose moment
    differs by more than 1 %.  A sweep whose states are the energy's minimizers agrees with
    its images to its solver tolerance; a larger gap means the two rays reached different
    equilibria (branches)."""
    from fenics_hom.symmetry import GENERATORS, angle_image, voigt_image

    deg = np.round(np.degrees(d["angle"]), 6)
    at = {(a, round(float(k), 9)): i for i, (a, k) in enumerate(zip(deg, d["k"]))}
    de = dm = 0.0
    pairs = far = 0
    for i in range(len(d["psi"])):
        for op in ops:
            Q = GENERATORS[op]      # its inverse acts on tensors alike (Q^-1 = +-Q here)
            turn = round(np.degrees(angle_image(Q, d["angle"][i])), 6) % 180.0
            j = at.get((turn, round(float(d["k"][i]), 9)))
            if j is None or j == i:
                continue
            pairs += 1
            de = max(de, abs(d["psi"][i] - d["psi"][j]) / max(d["psi"][i], d["psi"][j]))
            gap = (np.linalg.norm(d["m"][i] - voigt_image(Q, d["m"][j]))
                   / np.linalg.norm(d["m"][i]))
            dm, far = max(dm, gap), far + (gap > 0.01)
    return {"pairs": pairs, "energy_max": float(de), "moment_max": float(dm),
            "moment_above_1pct": int(far)}


def network_errors(d, model_dir):
    """Per-sample relative errors of a trained model (energy, moment)."""
    from fenics_hom.nn.model import evaluate
    from fenics_hom.nn.train import load_model

    model, _ = load_model(model_dir)
    phi, grad, _ = evaluate(model, d["kappa"], hessian=False)
    return (np.abs(phi - d["psi"]) / d["psi"],
            np.linalg.norm(grad - d["m"], axis=1) / np.linalg.norm(d["m"], axis=1))


def reprobe(config, kappa_mag, angle, tighten=1e-4):
    """(psi, m) of one sample probed again with the cell's Newton rtol times `tighten`."""
    import tomllib

    src = ROOT / config
    cfg = tomllib.loads(src.read_text())
    rtol = cfg.get("solver", {}).get("rtol", 1e-8) * tighten
    text = src.read_text()
    own = cfg.get("solver", {})
    if "rtol" in own:
        raise SystemExit(f"{src}: sets its own [solver] rtol; edit this benchmark to override it")
    extra = f"rtol = {rtol:g}\n" + ("" if "max_iterations" in own else "max_iterations = 60\n")
    # the cell's own [solver] table (stability, ...) gains the keys; else a new table
    text = (text.replace("[solver]\n", "[solver]\n" + extra, 1) if "solver" in cfg
            else text + "\n[solver]\n" + extra)
    with tempfile.TemporaryDirectory() as tmp:
        cell = Path(tmp) / src.name
        cell.write_text(text)
        # relative paths in the cell (a mesh file, say) resolve against the original folder
        res = subprocess.run([sys.executable, "-m", "fenics_hom", "probe", str(cell),
                              "--curvature", repr(float(kappa_mag)), "--angle",
                              repr(float(angle)), "--json"], check=True, capture_output=True,
                             text=True, cwd=ROOT)
    out = json.loads(res.stdout)
    m = out.get("moment_conjugate", out["moment"])
    return float(out["energy_density"]), np.asarray(m, float), rtol


def study(name, worst_n, probe):
    data_path, model_path = MATERIALS[name]
    d = read(ROOT / data_path)
    res = {"samples": int(len(d["psi"])),
           "dpsi_dk_vs_moment": float(np.max(np.abs(ray_frame(d["m"], d["angle"])[:, 0]
                                                     - d["dpsi_dk"])
                                             / np.linalg.norm(d["m"], axis=1))),
           "ray": {str(g): ray_fits(d, g) for g in DEGREES},
           "angular": {str(h): angular_fits(d, h) for h in HARMONICS}}
    if name in SYMMETRIES:
        res["symmetry"] = {"operations": list(SYMMETRIES[name]),
                           **symmetry_gaps(d, SYMMETRIES[name])}
    model_dir = ROOT / model_path if model_path else None
    if model_dir is not None and (model_dir / "model.json").exists():
        e, m = network_errors(d, model_dir)
        res["network"] = {"model": str(model_dir.relative_to(ROOT)),
                          "energy_max": float(e.max()), "moment_max": float(m.max())}
        worst = np.argsort(m)[::-1][:worst_n]
        res["worst"] = []
        for i in worst:
            row = {"k": float(d["k"][i]), "angle": float(d["angle"][i]),
                   "network_moment_error": float(m[i]), "network_energy_error": float(e[i])}
            if probe:
                psi2, m2, rtol = reprobe(d["config"], d["k"][i], d["angle"][i])
                row.update(rtol=rtol,
                           energy_change=float(abs(psi2 - d["psi"][i]) / d["psi"][i]),
                           moment_change=float(np.linalg.norm(m2 - d["m"][i])
                                               / np.linalg.norm(d["m"][i])))
            res["worst"].append(row)
            print(f"  {name}: k={row['k']:+.0f} angle={row['angle']:.3f} "
                  f"network {row['network_moment_error']:.2e}"
                  + (f", tighter Newton changes m by {row['moment_change']:.1e}"
                     if probe else ""), file=sys.stderr, flush=True)
    return res


def write(results, machine):
    OUT.mkdir(exist_ok=True)
    (OUT / "data_floor.json").write_text(json.dumps({"machine": machine, **results}, indent=1))
    pct = lambda v: "-" if v is None else f"{100 * v:.2g} %"  # noqa: E731
    lines = ["# The bending data's own accuracy floor", "",
             f"Machine: {', '.join(f'{k} {v}' for k, v in machine.items())}.  Regenerate: "
             "`docker/run python3 benchmarks/data_floor.py`.  Max relative residuals over all "
             "directions (energy over psi, moment over |m|); the network columns are the "
             "default model's max errors over all samples.", "",
             "## Along the rays: one polynomial for energy and moment (degree of P)", "",
             "| material | " + " | ".join(f"deg {g}" for g in DEGREES[2::2]) +
             " | energy alone | moment alone | network |",
             "|---|" + "---|" * (len(DEGREES[2::2]) + 3)]
    top = str(DEGREES[-1])
    for name, r in results["materials"].items():
        net = r.get("network", {})
        cells = [f"{pct(r['ray'][str(g)]['joint_energy'])} / "
                 f"{pct(r['ray'][str(g)]['joint_moment'])}" for g in DEGREES[2::2]]
        lines.append(f"| {name} | " + " | ".join(cells) +
                     f" | {pct(r['ray'][top]['energy_only'])} | "
                     f"{pct(r['ray'][top]['moment_only'])} | "
                     + (f"{pct(net['energy_max'])} / {pct(net['moment_max'])} |" if net
                        else "- |"))
    lines += ["", "Cells: energy / moment residual.  'alone': energy fitted without its "
              f"derivative, dpsi/dk without the energy, degree {top}.", "",
              "## Across the directions: trigonometric polynomials in the angle (harmonics)",
              "", "Period pi, harmonics cos/sin(2 h theta) up to h, at each signed |k|.  With "
              "25 directions a fit of h = 10 has 21 coefficients for 25 points, close to "
              "interpolation: its residual understates the angular detail (the 49-direction "
              "sweep of the structured sheet shows the converged values); '-': too few "
              "directions.", "", "| material | " + " | ".join(f"{h}" for h in HARMONICS) + " |",
              "|---|" + "---|" * len(HARMONICS)]
    for name, r in results["materials"].items():
        lines.append(f"| {name} | " + " | ".join(
            f"{pct(r['angular'][str(h)]['energy'])} / {pct(r['angular'][str(h)]['moment'])}"
            for h in HARMONICS) + " |")
    lines += ["", "## The cell's symmetries", "",
              "Samples against the images of their partners under the cell's symmetries "
              "(mirror y -> -y, quarter turn; the same signed |k|): a minimizing sweep agrees "
              "with its images to solver tolerance, a gap above it means the two rays reached "
              "different equilibria.  Moment gaps relative to |m|, energy gaps to the larger "
              "psi; a network can fit both sides only by not being symmetric.", "",
              "| material | operations | pairs | energy gap (max) | moment gap (max) | pairs "
              "with moment gap > 1 % |", "|---|---|---|---|---|---|"]
    for name, r in results["materials"].items():
        if "symmetry" in r:
            y = r["symmetry"]
            lines.append(f"| {name} | {', '.join(y['operations'])} | {y['pairs']} | "
                         f"{pct(y['energy_max'])} | {pct(y['moment_max'])} | "
                         f"{y['moment_above_1pct']} |")
    lines += ["", "## Newton tolerance at the network's worst samples", "",
              "| material | k (1/m) | angle | network moment error | rtol | energy change | "
              "moment change |", "|---|---|---|---|---|---|---|"]
    for name, r in results["materials"].items():
        for w in r.get("worst", []):
            lines.append(f"| {name} | {w['k']:+.0f} | {w['angle']:.3f} | "
                         f"{pct(w['network_moment_error'])} | {w.get('rtol', '-')} | "
                         f"{pct(w['energy_change']) if 'energy_change' in w else '-'} | "
                         f"{pct(w['moment_change']) if 'moment_change' in w else '-'} |")
    (OUT / "data_floor.md").write_text("\n".join(lines) + "\n")
    plot(results)


def plot(results):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    for name, r in results["materials"].items():
        line, = a.semilogy(DEGREES, [r["ray"][str(g)]["joint_moment"] for g in DEGREES],
                           "o-", label=name)
        hs = [h for h in HARMONICS if r["angular"][str(h)]["moment"] is not None]
        b.semilogy(hs, [r["angular"][str(h)]["moment"] for h in hs], "o-",
                   color=line.get_color(), label=name)
        if "network" in r:
            for ax in (a, b):
                ax.axhline(r["network"]["moment_max"], color=line.get_color(), ls=":", lw=1)
    a.set(xlabel="degree of the ray polynomial", ylabel="max relative moment residual",
          title="along the rays (joint energy + moment fit)")
    b.set(xlabel="harmonics in the angle", ylabel="max relative moment residual",
          title="across directions, per |k|")
    a.legend(fontsize=8)
    b.text(0.02, 0.02, "dotted: default network's max moment error", transform=b.transAxes,
           fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "data_floor.png", dpi=120)


def main(argv=None):
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--no-reprobe", action="store_true", help="skip the Newton-tolerance probes "
                   "(no dolfinx needed)")
    p.add_argument("--worst", type=int, default=3,
                   help="worst samples listed (and re-probed) per material")
    p.add_argument("--only", nargs="+", choices=sorted(MATERIALS), metavar="NAME",
                   help="study these datasets again, keep the others' results from "
                        "data_floor.json (default: all)")
    args = p.parse_args(argv)
    results = {"materials": {}}
    old = OUT / "data_floor.json"
    kept = json.loads(old.read_text())["materials"] if args.only and old.exists() else {}
    for name, (data_path, _) in MATERIALS.items():
        if not (ROOT / data_path).exists():
            continue
        if args.only and name not in args.only:
            if name in kept:
                results["materials"][name] = kept[name]
            continue
        print(f"{name} ...", file=sys.stderr, flush=True)
        results["materials"][name] = study(name, args.worst, not args.no_reprobe)
    write(results, machine())
    print(f"wrote {OUT / 'data_floor.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
