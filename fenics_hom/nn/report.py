"""Validation of a trained bending energy: Table-1 errors, Fig. 2/3-style plots, stability."""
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
                     "energy_min": float(phi.min()), "energy_positive": bool(phi.min() > 0),
                     "hessian_min_eig_relative": float(eig.min() / scale),
                     "non_psd_fraction": float(np.mean(eig.min(axis=1) < -1e-8 * scale))}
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


def write_report(out_dir, model, meta: dict, data: BendingData) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    same = meta["data"]["sha256"] == data.sha256
    val = np.array(meta["validation_indices"]) if same else np.arange(len(data))
    rep = {"model_variant": meta["variant"], "data": data.path, "moment_key": data.moment_key,
           "validation_split": "the model's own" if same else "all samples (other dataset)",
           "validation": table_errors(model, data, val),
           "all_samples": table_errors(model, data, np.arange(len(data))),
           "stability": stability(model, meta["training_range"]["max_principal_curvature"])}
    plot_curves(out / "curves.png", model, data)
    plot_polar(out / "polar.png", model, data)
    (out / "report.json").write_text(json.dumps(rep, indent=1))
    v, a, st = rep["validation"], rep["all_samples"], rep["stability"]
    md = [f"# Model report ({meta['variant']} variant)", "",
          f"Data: `{data.path}` ({len(data)} samples, moments: `{data.moment_key}`), "
          f"validation: {rep['validation_split']}.", "",
          "| set | samples | max rel. energy error | max rel. moment error | mean energy | "
          "mean moment |", "|---|---|---|---|---|---|"]
    for name, e in (("validation", v), ("all", a)):
        md.append(f"| {name} | {e['n']} | {100 * e['energy_max']:.3f} % | "
                  f"{100 * e['moment_max']:.3f} % | {100 * e['energy_mean']:.4f} % | "
                  f"{100 * e['moment_mean']:.4f} % |")
    md += ["", "Stability (principal curvatures on a 41 x 41 grid, 12 directions):", "",
           "| range | energy finite | min energy | non-PSD Hessian fraction | min eig / max |",
           "|---|---|---|---|---|"]
    for name, s in st.items():
        md.append(f"| {name} (|x| <= {s['half_range']:g} 1/m) | {s['energy_finite']} | "
                  f"{s['energy_min']:.3e} | {s['non_psd_fraction']:.3f} | "
                  f"{s['hessian_min_eig_relative']:.2e} |")
    md += ["", "![curves](curves.png)", "", "![polar](polar.png)", ""]
    (out / "report.md").write_text("\n".join(md))
    return rep
