"""Validation of a trained bending energy: Table-1 errors (ours and the authors' printout
statistic), the samples where they are largest, Fig. 2/3-style plots, stability (energy,
Hessian PSD) with a map of where the Hessian is indefinite."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .data import BendingData
from .model import evaluate
from .train import errors as table_errors


def principal_grid(half_range: float, n: int = 41, n_angles: int = 12):
    """Voigt curvatures of principal values (x1, x2) in [-R, R]^2 along several directions."""
    x = np.linspace(-half_range, half_range, n)
    x1, x2 = np.meshgrid(x, x, indexing="ij")
    out = []
    for t in np.linspace(0, math.pi, n_angles, endpoint=False):
        c, s = math.cos(t), math.sin(t)
        out.append(np.stack([x1 * c * c + x2 * s * s, x1 * s * s + x2 * c * c,
                             2 * (x1 - x2) * c * s], axis=-1).reshape(-1, 3))
    return np.concatenate(out)


# Paper Table 1 (max relative L2 errors on validation), by our cell types
PAPER_TABLE1 = {"shell": ("Bi-material Shell", 0.00024, 0.0016),
                "layered": ("Multi-layer Sheet", 0.00119, 0.0037),
                "structured": ("Thick Structured Sheet", 0.00004, 0.0001),
                "rods": ("Rod Network", 0.00164, 0.0053),
                "scaled": ("Scaled Sheet", 0.00234, 0.0277)}


def cell_type(path) -> str | None:
    """The cell type recorded in a sweep file (None for synthetic or foreign data)."""
    import h5py

    with h5py.File(path, "r") as f:
        cfg = f.attrs.get("config")
    if cfg is None:
        return None
    return json.loads(cfg).get("cell", {}).get("type")


def ray_convexity(data: BendingData) -> dict:
    """Is the data convex along its rays?  d^2 psi / dk^2 by differences of the exact slope
    m . u along each ray, relative to its largest value."""
    c, s = np.cos(data.angle), np.sin(data.angle)
    slope = (data.moment * np.stack([c * c, s * s, 2 * c * s], 1)).sum(1)
    d2: list[np.ndarray] = []
    for r in np.unique(data.ray):
        i = np.flatnonzero(data.ray == r)
        o = i[np.argsort(data.k[i])]
        if len(o) > 2:
            d2.append(np.gradient(slope[o], data.k[o]))
    d2_all = np.concatenate(d2)
    rel = float(d2_all.min() / np.abs(d2_all).max())
    return {"min_second_derivative_relative": rel, "convex_along_rays": bool(rel > -1e-3)}


def pair_convexity(data: BendingData, tol: float = 1e-3, chunk: int = 400) -> dict:
    """Can any convex energy pass through the data?  Values psi_i and gradients m_i at points
    k_i admit a convex interpolant iff psi_j >= psi_i + m_i . (k_j - k_i) for every pair
    (the first-order condition; Taylor, Hendrickx & Glineur 2017, convex interpolation).
    Unlike the ray test this sees non-convexity across rays.  A pair fails when the gap is
    below -tol times the larger of its two energies; per sample: its worst gap."""
    K, M, P = data.curvature, data.moment, data.energy
    worst = np.empty(len(P))
    failed = 0
    for a in range(0, len(P), chunk):
        b = slice(a, a + chunk)
        gap = P[None, :] - P[b, None] - (M[b] @ K.T - (M[b] * K[b]).sum(1)[:, None])
        rel = gap / np.maximum(P[None, :], P[b, None])
        worst[b] = rel.min(axis=1)
        failed += int((rel < -tol).sum())
    bad = worst < -tol
    return {"min_gap_relative": float(worst.min()), "tolerance": tol,
            "failing_pair_fraction": failed / len(P) ** 2,
            "failing_sample_fraction": float(bad.mean()),
            "failing_k_range": ([float(data.k[bad].min()), float(data.k[bad].max())]
                                if bad.any() else None),
            "convex": bool(not bad.any()), "worst_per_sample": worst}


def plot_nonconvex(path, data: BendingData, conv: dict):
    """The samples where the data admit no convex interpolant (worst first-order gap), over
    the ray direction and the signed curvature."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = conv["worst_per_sample"]
    bad = w < -conv["tolerance"]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(data.angle[~bad], data.k[~bad], ".", color="0.8", ms=3, label="convex-consistent")
    sc = ax.scatter(data.angle[bad], data.k[bad], c=-w[bad], s=14, cmap="magma_r",
                    norm=matplotlib.colors.LogNorm(conv["tolerance"], max(-w.min(), 2e-3)))
    fig.colorbar(sc, label="worst first-order gap / energy")
    ax.set(xlabel="ray direction theta (rad)", ylabel="signed curvature k (1/m)",
           title=f"data failing the convexity test: {100 * bad.mean():.1f} % of samples")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def stability(model, max_curvature: float, beyond: float = 0.2) -> dict:
    """Energy finite and positive, Hessian PSD: over the training range and 20 % beyond."""
    res = {}
    for name, R in (("training_range", max_curvature),
                    ("beyond", (1 + beyond) * max_curvature)):
        kap = principal_grid(R)
        phi, _, H = evaluate(model, kap)
        eig = np.linalg.eigvalsh(H)
        scale = np.abs(eig).max()
        res[name] = {"half_range": R, "points": int(len(kap)),
                     "energy_finite": bool(np.all(np.isfinite(phi))),
                     # Phi(0) = 0 for rest-normalized models: positive away from the origin
                     "energy_min": float(phi.min()),
                     "energy_positive": bool(phi[np.abs(kap).max(1) > 0].min() > 0),
                     "hessian_min_eig_relative": float(eig.min() / scale),
                     "non_psd_fraction": float(np.mean(eig.min(axis=1) < -1e-8 * scale))}
    return res


def membrane_stability(model, strains: np.ndarray, n: int = 11) -> dict:
    """Hessian PSD of a membrane energy over the box of the training strains (E11, E22, 2 E12),
    over its compressive half (E11 <= 0: a strip compressed along x) and over the box's points
    inside the samples' convex hull (where the network interpolates; a box around rays to
    large strains is mostly extrapolation): a network more indefinite than its data costs the
    macro sheet's Newton Hessian shifts."""
    from scipy.spatial import Delaunay, QhullError

    lo, hi = strains.min(axis=0), strains.max(axis=0)
    axes = [np.linspace(a, b, n) for a, b in zip(lo, hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    _, _, H = evaluate(model, grid)
    eig = np.linalg.eigvalsh(H)
    scale = np.abs(eig).max()
    try:
        inside = Delaunay(strains).find_simplex(grid) >= 0
    except QhullError:          # samples spanning no volume: no interior to interpolate in
        inside = np.zeros(len(grid), bool)
    res = {}
    for name, sel in (("strain_box", np.ones(len(grid), bool)),
                      ("compressive", grid[:, 0] <= 0.0), ("sample_hull", inside)):
        e = eig[sel]
        res[name] = {"points": int(sel.sum()),
                     "hessian_min_eig_relative": float(e.min() / scale) if len(e) else None,
                     "non_psd_fraction": float(np.mean(e.min(axis=1) < -1e-8 * scale))
                     if len(e) else None}
    return res


def _orth(m, theta):
    c, s = np.cos(theta), np.sin(theta)
    return m[:, 0] * s * s + m[:, 1] * c * c - 2 * m[:, 2] * c * s


def _along(m, theta):
    c, s = np.cos(theta), np.sin(theta)
    return m[:, 0] * c * c + m[:, 1] * s * s + 2 * m[:, 2] * c * s


def plot_curves(path, model, data: BendingData):
    """Energy and moments (along / orthogonal to the curvature) vs k at three directions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    angles = np.unique(data.angle)
    picks = [angles[np.argmin(np.abs(angles - a))] for a in (0.0, math.pi / 4, math.pi / 2)]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    kk = np.linspace(-data.max_curvature, data.max_curvature, 201)
    for i, th in enumerate(dict.fromkeys(picks)):
        col = f"C{i}"
        sel = np.isclose(data.angle, th)
        c, s = math.cos(th), math.sin(th)
        kap = kk[:, None] * np.array([c * c, s * s, 2 * c * s])
        phi, m, _ = evaluate(model, kap, hessian=False)
        ax[0].plot(data.k[sel], data.energy[sel], "o", color=col, ms=4)
        ax[0].plot(kk, phi, "-", color=col, label=f"theta = {th:.2f}")
        ax[1].plot(data.k[sel], _along(data.moment[sel], th), "o", color=col, ms=4)
        ax[1].plot(kk, _along(m, th), "-", color=col, label=f"along, theta = {th:.2f}")
        ax[1].plot(data.k[sel], _orth(data.moment[sel], th), "s", color=col, ms=4, mfc="none")
        ax[1].plot(kk, _orth(m, th), "--", color=col, label="orthogonal")
    ax[0].set(xlabel="curvature k (1/m)", ylabel="energy density (J/m^2)",
              title="markers: data, lines: network")
    ax[1].set(xlabel="curvature k (1/m)", ylabel="moment (N)")
    ax[0].legend(fontsize=8)
    ax[1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_polar(path, model, data: BendingData, magnitudes=None):
    """Orthogonal moment over the curvature direction for several magnitudes (paper Fig. 2)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ks = np.unique(np.abs(data.k))
    magnitudes = magnitudes or [ks[len(ks) // 3], ks[2 * len(ks) // 3], ks[-1]]
    fig, axes = plt.subplots(1, len(magnitudes), subplot_kw={"projection": "polar"},
                             figsize=(4 * len(magnitudes), 4))
    th = np.linspace(0, 2 * math.pi, 361)
    for ax, k in zip(np.atleast_1d(axes), magnitudes):
        c, s = np.cos(th), np.sin(th)
        _, m, _ = evaluate(model, k * np.stack([c * c, s * s, 2 * c * s], 1), hessian=False)
        ax.plot(th, np.abs(_orth(m, th)), "-", label="network")
        sel = np.isclose(data.k, k)
        t = np.concatenate([data.angle[sel], data.angle[sel] + math.pi])
        mo = np.abs(np.concatenate([_orth(data.moment[sel], data.angle[sel])] * 2))
        ax.plot(t, mo, "o", ms=4, label="data")
        ax.set_title(f"|orthogonal moment| (N), k = {k:g} 1/m", fontsize=9)
    np.atleast_1d(axes)[0].legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def contact_magnitudes(path):
    """Signed curvatures before contact, at its onset and at the range's end on the closing
    side (paper Fig. 2), from a sweep's contact_pairs; None without contact."""
    import h5py

    with h5py.File(path, "r") as f:
        g = f["samples"]
        if "contact_pairs" not in g:
            return None
        pairs, k = g["contact_pairs"][()], g["curvature_magnitude"][()]
    if not np.any(pairs > 0):
        return None
    closing = np.sign(k[pairs > 0][0])
    side = np.sign(k) == closing
    onset = np.abs(k[side & (pairs > 0)]).min()
    free = np.abs(k[side & (np.abs(k) < onset)])
    before = free.max() if len(free) else onset
    return [float(closing * before), float(closing * onset), float(closing * np.abs(k).max())]


def plot_indefinite(path, model, max_curvature: float, n: int = 61):
    """Smallest Hessian eigenvalue (relative to the largest) over principal curvatures
    (x1, x2) in +-1.2 max|k| at four directions; uniaxial data lie on the axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    R = 1.2 * max_curvature
    x = np.linspace(-R, R, n)
    x1, x2 = np.meshgrid(x, x, indexing="ij")
    fig, axes = plt.subplots(1, 4, figsize=(16, 4), sharey=True)
    for ax, t in zip(axes, np.linspace(0, math.pi / 2, 4, endpoint=False)):
        c, s = math.cos(t), math.sin(t)
        kap = np.stack([x1 * c * c + x2 * s * s, x1 * s * s + x2 * c * c,
                        2 * (x1 - x2) * c * s], axis=-1).reshape(-1, 3)
        _, _, H = evaluate(model, kap)
        eig = np.linalg.eigvalsh(H)
        lam = (eig[:, 0] / np.abs(eig).max()).reshape(x1.shape)
        im = ax.pcolormesh(x1, x2, lam, cmap="RdBu", vmin=-0.1, vmax=0.1, shading="auto")
        ax.contour(x1, x2, lam, levels=[0.0], colors="k", linewidths=0.8)
        ax.axhline(0, color="0.3", lw=0.5)
        ax.axvline(0, color="0.3", lw=0.5)
        for v in (-max_curvature, max_curvature):
            ax.axhline(v, color="0.6", lw=0.5, ls=":")
            ax.axvline(v, color="0.6", lw=0.5, ls=":")
        ax.set(title=f"direction {t:.2f} rad", xlabel="x1 (1/m)")
    axes[0].set_ylabel("x2 (1/m)")
    fig.colorbar(im, ax=axes, label="min eigenvalue / max |eigenvalue| (red: indefinite)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def principal(kappa: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Principal curvatures k1 >= k2 (1/m) of Voigt curvatures (k11, k22, 2 k12) and the angle
    of k1's direction from the cell's x axis in degrees, in (-90, 90]."""
    k11, k22, k12 = kappa[:, 0], kappa[:, 1], 0.5 * kappa[:, 2]
    mean, rad = 0.5 * (k11 + k22), np.hypot(0.5 * (k11 - k22), k12)
    angle = np.degrees(0.5 * np.arctan2(2 * k12, k11 - k22))
    return mean + rad, mean - rad, np.where(angle <= -90.0, angle + 180.0, angle)


def worst_samples(model, data: BendingData, idx, n: int = 5) -> dict:
    """The n samples of idx with the largest relative energy error and the n with the largest
    relative moment error (the Table 1 errors' definitions), each with its sample index,
    error, principal curvatures (k_major: the one of larger magnitude) and k_major's direction
    from the cell's x axis in degrees, in (-90, 90]: where a fit is loosest."""
    from .train import sample_errors

    idx = np.asarray(idx)
    e, m, _, _ = sample_errors(model, data, idx)
    err = {"energy": e, "moment": m}
    k1, k2, angle = principal(data.curvature[idx])
    # the principal curvature of larger magnitude first, with its own direction: a uniaxial
    # sample's curvature and the direction it bends in, whatever its sign
    swap = np.abs(k2) > np.abs(k1)
    major, minor = np.where(swap, k2, k1), np.where(swap, k1, k2)
    angle = np.where(swap, angle + 90.0, angle)
    angle = np.where(angle > 90.0, angle - 180.0, angle)
    out = {}
    for name, e in err.items():
        top = np.argsort(e)[::-1][:n]
        out[name] = [{"sample": int(idx[j]), "error": float(e[j]), "k_major": float(major[j]),
                      "k_minor": float(minor[j]), "angle_deg": float(angle[j])} for j in top]
    return out


def write_report(out_dir, model, meta: dict, data: BendingData) -> dict:
    from ..io import atomic_write_text

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    same = meta["data"]["sha256"] == data.sha256
    val = np.array(meta["validation_indices"]) if same else np.arange(len(data))
    ctype = cell_type(data.path)
    paper = PAPER_TABLE1.get(ctype) if ctype else None
    kmax = meta["training_range"]["max_principal_curvature"]
    rep = {"model_variant": meta["variant"], "preset": meta.get("preset", "paper-era"),
           "data": data.path, "moment_key": data.moment_key, "cell_type": ctype,
           "validation_split": "the model's own" if same else "all samples (other dataset)",
           "validation": table_errors(model, data, val),
           "all_samples": table_errors(model, data, np.arange(len(data))),
           "paper_table1": ({"material": paper[0], "energy_max": paper[1],
                             "moment_max": paper[2]} if paper else None),
           "worst_validation_samples": worst_samples(model, data, val),
           "data_convexity": ray_convexity(data),
           "stability": stability(model, kmax)}
    plot_curves(out / "curves.png", model, data)
    # a cell with contact: before contact, at onset and in full contact (paper Fig. 2)
    plot_polar(out / "polar.png", model, data, contact_magnitudes(data.path))
    plot_indefinite(out / "indefinite.png", model, kmax)
    pairs = pair_convexity(data)
    plot_nonconvex(out / "nonconvex.png", data, pairs)
    rep["data_convexity"]["first_order"] = {k: v for k, v in pairs.items()
                                            if k != "worst_per_sample"}
    atomic_write_text(out / "report.json", json.dumps(rep, indent=1))
    v, a, st = rep["validation"], rep["all_samples"], rep["stability"]
    md = [f"# Model report ({rep['preset']} preset, {meta['variant']} variant)", "",
          f"Data: `{data.path}` ({len(data)} samples, moments: `{data.moment_key}`), "
          f"validation: {rep['validation_split']}.", "",
          "Table 1, ours: max over the samples of |Phi - psi| / psi and |dPhi/dk - m| / |m|.",
          "", "| set | samples | max rel. energy error | max rel. moment error | mean energy | "
          "mean moment |", "|---|---|---|---|---|---|"]
    for name, e in (("validation", v), ("all", a)):
        md.append(f"| {name} | {e['n']} | {100 * e['energy_max']:.4f} % | "
                  f"{100 * e['moment_max']:.4f} % | {100 * e['energy_mean']:.4f} % | "
                  f"{100 * e['moment_mean']:.4f} % |")
    if paper:
        md.append(f"| paper Table 1 ({paper[0]}, validation) | | {100 * paper[1]:.3f} % | "
                  f"{100 * paper[2]:.2f} % | | |")
    md += ["", "The authors' training script prints a different statistic: the max over all "
           "samples of the *signed* 1 - Phi/psi and of the signed moment components "
           "(m_i - dPhi/dk_i) / |m|:", "",
           "| set | max signed 1 - Phi/psi | max signed moment component |", "|---|---|---|",
           f"| all | {100 * a['signed_energy_max']:.4f} % | {100 * a['signed_moment_max']:.4f} % |",
           "", "Where the validation errors are largest (principal curvatures, the one of "
           "larger magnitude first, and its direction from the cell's x axis):", "",
           "| error | sample | relative error | k major (1/m) | k minor (1/m) | direction (deg) |",
           "|---|---|---|---|---|---|"]
    for name, rows in rep["worst_validation_samples"].items():
        md += [f"| {name} | {r['sample']} | {100 * r['error']:.4f} % | {r['k_major']:.2f} | "
               f"{r['k_minor']:.2f} | {r['angle_deg']:.1f} |" for r in rows]
    md += ["", f"Data convex along its rays: {rep['data_convexity']['convex_along_rays']} "
           f"(smallest d2psi/dk2 relative to the largest: "
           f"{rep['data_convexity']['min_second_derivative_relative']:.2e}).",
           _first_order_text(rep["data_convexity"]["first_order"]), "",
           "Stability (principal curvatures on a 41 x 41 grid, 12 directions):", "",
           "| range | energy finite | min energy | non-PSD Hessian fraction | min eig / max |",
           "|---|---|---|---|---|"]
    for name, s in st.items():
        md.append(f"| {name} (|x| <= {s['half_range']:g} 1/m) | {s['energy_finite']} | "
                  f"{s['energy_min']:.3e} | {s['non_psd_fraction']:.3f} | "
                  f"{s['hessian_min_eig_relative']:.2e} |")
    md += ["", "![curves](curves.png)", "", "![polar](polar.png)", "",
           "Where the Hessian is indefinite (uniaxial data lie on the axes; dotted: the "
           "training range):", "", "![indefinite](indefinite.png)", "",
           "Where the data themselves admit no convex energy (first-order test over all "
           "sample pairs):", "", "![nonconvex](nonconvex.png)", ""]
    atomic_write_text(out / "report.md", "\n".join(md))
    return rep


def _first_order_text(fo: dict) -> str:
    if fo["convex"]:
        return (f"Across rays too, a convex energy fits the data to within "
                f"{100 * fo['tolerance']:g} % of the energy: every pair passes the first-order "
                f"test (worst gap {fo['min_gap_relative']:.1e} of the energy).")
    lo, hi = fo["failing_k_range"]
    return (f"Across rays the data are not convex: {100 * fo['failing_sample_fraction']:.1f} % "
            f"of the samples (k in [{lo:g}, {hi:g}] 1/m) fail the first-order test (by more "
            f"than {100 * fo['tolerance']:g} % of the energy), worst gap "
            f"{fo['min_gap_relative']:.3f} of the energy; no convex energy passes through them, "
            f"so an indefinite network Hessian there is the data's, not the fit's.")
