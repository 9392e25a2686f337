#!/usr/bin/env python3
"""What accuracy costs in time, for the probe: mesh size, element order, quadrature degree.

Plate: error in D and in nu against the closed form (D = E h^3 / (12 (1 - nu^2))) at small
curvature, tets and wedges.  Structured sheet: error in psi and |m| at k = 100 1/m against a
refined tet10 run.  Sandwich (the paper's, cells/sandwich.toml): error in the full 3x3 bending
stiffness against classical laminate theory's D* = D - B A^-1 B.  Times are measured in this
process: setup (meshing, forms, matrices; JIT cache warm) and solve.

    docker/run python3 benchmarks/accuracy_vs_time.py [--quick] [--sections plate,sandwich]

writes benchmarks/results/accuracy_vs_time.{md,json,png}; rows of sections not run are kept
from the previous JSON.

"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from fenics_hom.config import load, parse
from fenics_hom.io import machine
from fenics_hom.probe import Probe

OUT = Path(__file__).parent / "results"


class Failed:
    """Stands in for a result when Newton fails (e.g. under-integrated tet10: singular)."""
    energy_density = float("nan")
    moment = [float("nan")] * 3

    def __init__(self, dofs):
        self.dofs = dofs


def run_probe(cfg, loads):
    from fenics_hom.solve import ConvergenceError

    t0 = time.perf_counter()
    p = Probe(cfg)
    setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    x, res = None, None
    try:
        for k, th in loads:
            res = p.bend(k, th, x)
            x = p.state()
    except ConvergenceError as exc:
        print(f"failed: {exc}", file=sys.stderr)
        res = Failed(int(p.prolongation.P.shape[0]))
    return res, setup, time.perf_counter() - t1, p


def plate_rows(quick):
    E, nu, h = 1e6, 0.3, 1e-3
    D = E * h**3 / (12 * (1 - nu**2))
    rows = []
    sizes = (0.002, 0.001) if quick else (0.002, 0.001, 0.0005)
    for element, qds in (("tet4", (1, 2)), ("tet10", (1, 2, 4)), ("prism6", (2,)),
                         ("prism18", (2, 4))):
        for size in sizes:
            for layers in (2, 4):
                for qd in qds:
                    cfg = parse({"cell": {"type": "plate", "size": [0.004, 0.004], "thickness": h},
                                 "material": {"model": "neo-hookean", "youngs_modulus": E,
                                              "poisson_ratio": nu},
                                 "mesh": {"element": element, "size": size, "layers": layers,
                                          "quadrature_degree": qd}}, "bench-plate")
                    r, setup, solve, p = run_probe(cfg, [(1.0, 0.0)])
                    rows.append({"cell": "plate", "element": element, "size_mm": size * 1e3,
                                 "layers": layers, "quadrature_degree": qd, "dofs": r.dofs,
                                 "err_D": abs(r.moment[0] - D) / D,
                                 "err_nu": abs(r.moment[1] / r.moment[0] - nu) / nu,
                                 "setup_s": setup, "solve_s": solve})
                    print(rows[-1], file=sys.stderr, flush=True)
    return rows


def structured_rows(quick):
    base = load(Path(__file__).parents[1] / "cells" / "structured.toml")
    loads = [(k, 0.3) for k in (25.0, 50.0, 75.0, 100.0)]

    def cfg(element, size, layers, qd):
        import dataclasses

        return base.with_updates(mesh=dataclasses.replace(base.mesh, element=element, size=size,
                                                          layers=layers, quadrature_degree=qd))

    ref_size, ref_layers = (0.0007, 6) if quick else (0.0005, 8)
    ref, rs, rt, _ = run_probe(cfg("tet10", ref_size, ref_layers, 4), loads)
    print("reference", ref.dofs, rs, rt, file=sys.stderr, flush=True)
    rows = []
    variants = [("tet10", s, l, q) for s in (0.0015, 0.001, 0.00075) for l in (2, 4)
                for q in (2, 4)] + [("tet4", s, l, 2) for s in (0.001, 0.0005) for l in (4, 8)]
    if quick:
        variants = variants[::3]
    for element, size, layers, qd in variants:
        r, setup, solve, _ = run_probe(cfg(element, size, layers, qd), loads)
        rows.append({"cell": "structured", "element": element, "size_mm": size * 1e3,
                     "layers": layers, "quadrature_degree": qd, "dofs": r.dofs,
                     "err_psi": abs(r.energy_density - ref.energy_density) / ref.energy_density,
                     "err_m": float(np.linalg.norm(np.subtract(r.moment, ref.moment))
                                    / np.linalg.norm(ref.moment)),
                     "setup_s": setup, "solve_s": solve})
        print(rows[-1], file=sys.stderr, flush=True)
    return rows, {"size_mm": ref_size * 1e3, "layers": ref_layers, "dofs": ref.dofs,
                  "psi": ref.energy_density, "moment": ref.moment, "solve_s": rt}


def sandwich_rows(quick):
    import dataclasses

    from fenics_hom.laminate import bending_stiffness, probe_stiffness

    base = load(Path(__file__).parents[1] / "cells" / "sandwich.toml")
    Dstar = bending_stiffness(base)
    rows = []
    variants = [("prism18", s, l, q) for s in (0.002, 0.001, 0.0005) for l in (1, 2, 3)
                for q in (2, 4)] + [("prism6", s, l, 2) for s in (0.001, 0.0005) for l in (2, 4)]
    variants += [("tet10", s, l, 2) for s in (0.001, 0.0005) for l in (1, 2)]
    if quick:
        variants = variants[::4]
    for element, size, per_ply, qd in variants:
        cfg = base.with_updates(mesh=dataclasses.replace(
            base.mesh, element=element, size=size, layers_per_ply=per_ply, quadrature_degree=qd))
        t0 = time.perf_counter()
        p = Probe(cfg)
        setup = time.perf_counter() - t0
        t1 = time.perf_counter()
        Dp = probe_stiffness(p)
        rows.append({"cell": "sandwich", "element": element, "size_mm": size * 1e3,
                     "layers": per_ply, "quadrature_degree": qd,
                     "dofs": int(p.prolongation.P.shape[0]),
                     "err_Dstar": float(np.abs(Dp - Dstar).max() / np.abs(Dstar).max()),
                     "setup_s": setup, "solve_s": time.perf_counter() - t1})
        print(rows[-1], file=sys.stderr, flush=True)
    return rows


def shell_rows(quick):
    """The bi-material honeycomb shell: D (small k) and psi at k = 100 1/m against a refined
    run (size 0.125 mm, quadrature 4, penalty 10)."""
    import dataclasses

    from fenics_hom.laminate import probe_stiffness

    base = load(Path(__file__).parents[1] / "cells" / "bimaterial.toml")

    def run(size, penalty, qd):
        cfg = base.with_updates(mesh=dataclasses.replace(base.mesh, size=size, penalty=penalty,
                                                         quadrature_degree=qd))
        t0 = time.perf_counter()
        p = Probe(cfg)
        setup = time.perf_counter() - t0
        t1 = time.perf_counter()
        D = probe_stiffness(p)
        psi = p.bend(100.0, 0.3).energy_density
        return D, psi, setup, time.perf_counter() - t1, int(p.prolongation.P.shape[0])

    Dref, psiref, _, tref, nref = run(0.00025 if quick else 0.000125, 10.0, 4)
    rows = []
    variants = [(s, a, q) for s in (0.001, 0.0005, 0.00025) for a in (5.0, 10.0, 40.0)
                for q in (2, 4)]
    if quick:
        variants = variants[::5]
    for size, penalty, qd in variants:
        D, psi, setup, solve, dofs = run(size, penalty, qd)
        rows.append({"cell": "shell", "element": f"kirchhoff a={penalty:g}",
                     "size_mm": size * 1e3, "layers": 1, "quadrature_degree": qd, "dofs": dofs,
                     "err_D": float(np.abs(D - Dref).max() / np.abs(Dref).max()),
                     "err_psi": abs(psi - psiref) / psiref, "setup_s": setup, "solve_s": solve})
        print(rows[-1], file=sys.stderr, flush=True)
    return rows, {"dofs": nref, "solve_s": tref}


def table(rows, cell, *errors):
    """Markdown rows of one cell's results; errors: (key, column title) pairs."""
    head = ["element", "size (mm)", "layers", "quadrature", "dofs"] + [t for _, t in errors] + [
        "setup (s)", "solve (s)"]
    out = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for r in rows:
        if r["cell"] == cell:
            vals = [r["element"], f"{r['size_mm']:g}", r["layers"], r["quadrature_degree"],
                    r["dofs"]] + [f"{r[k]:.2e}" for k, _ in errors] + [
                f"{r['setup_s']:.2f}", f"{r['solve_s']:.2f}"]
            out.append("| " + " | ".join(map(str, vals)) + " |")
    return out


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 5, figsize=(25, 4.5))
    for a, (cell, key, lab) in zip(ax, (("plate", "err_D", "plate: rel. error in D"),
                                        ("plate", "err_nu", "plate: rel. error in nu"),
                                        ("structured", "err_m", "structured: rel. error in m"),
                                        ("sandwich", "err_Dstar", "sandwich: rel. error in D*"),
                                        ("shell", "err_D", "bi-material shell: rel. error in D"))):
        for element, marker in (("tet4", "s"), ("tet10", "o"), ("prism6", "v"),
                                ("prism18", "^"), ("kirchhoff a=5", "<"),
                                ("kirchhoff a=10", "D"), ("kirchhoff a=40", ">")):
            for qd, col in zip((1, 2, 4), ("C0", "C1", "C2")):
                sel = [r for r in rows if r["cell"] == cell and r["element"] == element
                       and r["quadrature_degree"] == qd]
                if sel:
                    a.loglog([r["solve_s"] for r in sel], [max(r[key], 1e-12) for r in sel],
                             marker, color=col, label=f"{element}, quadrature {qd}")
        a.set(xlabel="solve time (s)", ylabel=lab)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sections", default="plate,structured,sandwich,shell",
                    help="comma-separated subset to rerun; the others keep their stored rows")
    args = ap.parse_args(argv)
    OUT.mkdir(exist_ok=True)
    sections = set(args.sections.split(","))
    old = OUT / "accuracy_vs_time.json"
    info = json.loads(old.read_text()) if old.exists() else {"rows": []}
    rows = [r for r in info["rows"] if r["cell"] not in sections]
    machines = info.get("machines") or {c: info["machine"] for c in ("plate", "structured")
                                        if "machine" in info}
    if "plate" in sections:
        rows += plate_rows(args.quick)
    if "structured" in sections:
        srows, info["structured_reference"] = structured_rows(args.quick)
        rows += srows
    if "sandwich" in sections:
        rows += sandwich_rows(args.quick)
    if "shell" in sections:
        shrows, info["shell_reference"] = shell_rows(args.quick)
        rows += shrows
    for sec in sections:
        machines[sec] = machine()
    info.update({"machines": machines, "rows": rows})
    info.pop("machine", None)
    ref = info["structured_reference"]
    (OUT / "accuracy_vs_time.json").write_text(json.dumps(info, indent=1))
    plot(rows, OUT / "accuracy_vs_time.png")
    md = ["# Probe accuracy vs time\n", "Machines (per section): " + "; ".join(
        f"{k}: {v}" for k, v in sorted(machines.items())) + "\n",
          "Plate (E = 1 MPa, nu = 0.3, h = 1 mm, 4 x 4 mm cell, k = 1 1/m): errors against "
          "D = E h^3/(12(1 - nu^2)) and nu.\n"]
    md += table(rows, "plate", ("err_D", "err D"), ("err_nu", "err nu"))
    md += ["", f"Structured sheet (ray to k = 100 1/m at theta = 0.3, 4 warm-started samples): "
           f"errors against tet10, {ref['size_mm']:g} mm, {ref['layers']} layers, quadrature 4 "
           f"({ref['dofs']} dofs, {ref['solve_s']:.1f} s).", ""]
    md += table(rows, "structured", ("err_psi", "err psi"), ("err_m", "err m"))
    md += ["", "Sandwich (cells/sandwich.toml: +-pi/4 orthotropic faces, soft core; 'layers' = "
           "element layers per ply): max |D_probe - D*| / max |D*| from three small-curvature "
           "probes (k = 0.5 1/m), against classical laminate theory.", ""]
    md += table(rows, "sandwich", ("err_Dstar", "err D*"))
    if "shell_reference" in info:
        md += ["", "Bi-material shell (cells/bimaterial.toml; element column: interior-penalty "
               "factor alpha): max |D - D_ref| / max |D_ref| at small curvature and the error in "
               f"psi at k = 100 1/m, against size 0.125 mm, quadrature 4, alpha = 10 "
               f"({info['shell_reference']['dofs']} dofs, "
               f"{info['shell_reference']['solve_s']:.1f} s).", ""]
        md += table(rows, "shell", ("err_D", "err D"), ("err_psi", "err psi"))
    md += ["", "![accuracy vs time](accuracy_vs_time.png)", ""]
    (OUT / "accuracy_vs_time.md").write_text("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
