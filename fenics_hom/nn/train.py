"""Training a bending energy density on uniaxial sweep data (paper Sec. 3.3, Eqs. 13-14).

Loss = mean(((Phi - psi)/psi)^2)                             energy (all variants)
     + w_m mean(|dPhi/dkappa - m|^2 / |m|^2)                 moments (moment, no-third-order)
     + w_m mean(((dPhi/dkappa . u - s)/s)^2)                 N-HYLC: s = FD slope along the ray
     + w_3 mean(sum of the four third derivatives^2)          as-quadratic-as-possible

The third-order term differentiates Phi(kappa(x1, x2, t)), kappa = x1 d d^T + x2 d' d'^T, with
respect to the principal curvatures (x1, x2) at fixed direction t (of 100 Phi in 1/m by
default, as the reference; or dimensionless, see TrainSettings.third_units), at fresh random
points each step: double-curvature points with x1, x2 uniform in
+-range_factor * max|k| (moment, energy-only) or single-curvature points x2 = 0 (nhylc).
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from .data import BendingData, split
from .model import EnergyMLP, evaluate
from .taylor import directional, polarize

VARIANTS = ("moment", "energy-only", "no-third-order", "nhylc")


@dataclass(frozen=True)
class TrainSettings:
    variant: str = "moment"
    epochs: int = 1000              # at lr
    epochs_fine: int = 500          # at lr_fine
    lr: float = 1e-3
    lr_fine: float = 1e-4
    batch_size: int = 16
    validation: float = 0.05
    weight_moment: float = 1.0
    weight_third: float = 100.0
    # Units of the third derivatives: "reference" = of 100 Phi (J/m^2) in kappa (1/m), as the
    # authors' code (weight 100); "dimensionless" = of Phi / max psi in kappa / max|k|, the same
    # for every unit system (then ~1e-3 is a good weight for near-linear materials: measured on
    # a 4 mm, 1 MPa plate, 3e-4 left D12 16 % off, 1e-3 gave 2 %, 0.1 stalled training).
    third_units: str = "reference"
    third_points: int = 64
    third_range_factor: float = 200.0 / 150.0
    width: int = 32
    depth: int = 4
    seed: int = 0
    log_every: int = 50
    # Scales of the network's units.  Energies by the smallest sample (every target >= 1) and
    # curvatures by 1 % of the largest (inputs within +-100, like the reference's raw 1/m):
    # measured on the structured sheet, max-scaled energies and unit-range inputs left the
    # network stuck at a constant for 200 epochs, these settings reach 2 % in 200.
    energy_scale: str = "min"       # "min" or "max" of the data, or a number (J/m^2)
    input_scale: float = 0.01       # kappa is divided by input_scale * max|k|

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant {self.variant!r}: must be one of {VARIANTS}")
        if self.third_units not in ("reference", "dimensionless"):
            raise ValueError(f"third_units {self.third_units!r}: 'reference' or 'dimensionless'")


def _directions(t: torch.Tensor):
    c, s = torch.cos(t), torch.sin(t)
    a = torch.stack([c * c, s * s, 2 * c * s], dim=1)
    b = torch.stack([s * s, c * c, -2 * c * s], dim=1)
    return a, b


def third_order_points(n, half_range, input_scale, single, gen):
    """Fresh random principal curvatures (scaled) and directions for the third-order term."""
    x = (2 * torch.rand(n, 2, generator=gen, dtype=torch.float64) - 1) * (half_range / input_scale)
    if single:
        x[:, 1] = 0.0
    t = torch.rand(n, generator=gen, dtype=torch.float64) * math.pi
    return (x, *_directions(t))


def losses(model, variant, kap, m, psi, u, slope, third=None, third_scale=1.0):
    """(energy, moment or gradient, third-order) loss terms in one Taylor-mode pass over the
    batch (order 1 along the coordinate axes) and the third-order points (order 3)."""
    n = len(kap)
    z0 = [(kap / model.input_scale).repeat(3, 1)]
    v = [torch.eye(3, dtype=kap.dtype).repeat_interleave(n, dim=0)]
    if third is not None:
        x, a, b = third
        z0.append((x[:, :1] * a + x[:, 1:] * b).repeat(4, 1))
        v.append(torch.cat([a, b, a + b, a - b]))
    f = directional(model, torch.cat(z0), torch.cat(v), order=3 if third is not None else 1)
    phi = model.energy_scale * f[0][:n]
    grad = (model.energy_scale / model.input_scale) * f[1][:3 * n].reshape(3, n).T
    e = (((phi - psi) / psi) ** 2).mean()
    if variant in ("moment", "no-third-order"):
        mm = (((grad - m) ** 2).sum(1) / (m**2).sum(1)).mean()
    elif variant == "nhylc":
        mm = ((((grad * u).sum(1) - slope) / slope.abs().clamp_min(1e-300)) ** 2).mean()
    else:
        mm = torch.zeros((), dtype=torch.float64)
    if third is None:
        return e, mm, torch.zeros((), dtype=torch.float64)
    d3 = polarize(third_scale * f[3][3 * n:].reshape(4, -1))
    return e, mm, sum(d**2 for d in d3).mean()


def errors(model, data: BendingData, idx) -> dict:
    """Relative L2 errors per sample (energy |dPhi|/psi, moment |dm|/|m|): max and mean."""
    phi, grad, _ = evaluate(model, data.curvature[idx], hessian=False)
    e = np.abs(phi - data.energy[idx]) / np.abs(data.energy[idx])
    m = np.linalg.norm(grad - data.moment[idx], axis=1) / np.linalg.norm(data.moment[idx], axis=1)
    return {"energy_max": float(e.max()), "energy_mean": float(e.mean()),
            "moment_max": float(m.max()), "moment_mean": float(m.mean()), "n": int(len(idx))}


def train(data: BendingData, settings: TrainSettings, log=None):
    """Fit a model; returns (model, history list of dicts, summary dict)."""
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    torch.manual_seed(settings.seed)
    gen = torch.Generator().manual_seed(settings.seed + 1)
    rng = np.random.default_rng(settings.seed + 2)
    tr, va = split(len(data), settings.validation, settings.seed)
    es = {"min": np.abs(data.energy).min(), "max": np.abs(data.energy).max()}.get(
        settings.energy_scale, settings.energy_scale)
    model = EnergyMLP(settings.width, settings.depth,
                      input_scale=settings.input_scale * data.max_curvature,
                      energy_scale=float(es))
    kap_all = torch.as_tensor(data.curvature)
    m_all = torch.as_tensor(data.moment)
    psi_all = torch.as_tensor(data.energy)
    c, s = np.cos(data.angle), np.sin(data.angle)
    u_all = torch.as_tensor(np.stack([c * c, s * s, 2 * c * s], axis=1))
    slope_all = torch.as_tensor(data.fd_slope)
    w3 = 0.0 if settings.variant == "no-third-order" else settings.weight_third
    # chain rule from the network's units (Phi / energy_scale, kappa / input_scale)
    es, ks = float(model.energy_scale), float(model.input_scale)
    if settings.third_units == "reference":
        third_scale = 100.0 * es / ks**3
    else:
        third_scale = es / float(np.abs(data.energy).max()) * (data.max_curvature / ks) ** 3
    wm = 0.0 if settings.variant == "energy-only" else settings.weight_moment
    half_range = settings.third_range_factor * data.max_curvature
    opt = torch.optim.Adam(model.parameters(), lr=settings.lr, foreach=True)
    history, t0 = [], time.perf_counter()
    total = settings.epochs + settings.epochs_fine
    for epoch in range(total):
        if epoch == settings.epochs:
            for grp in opt.param_groups:
                grp["lr"] = settings.lr_fine
        perm = rng.permutation(tr)
        sums = np.zeros(3)
        for i in range(0, len(perm), settings.batch_size):
            b = torch.as_tensor(perm[i:i + settings.batch_size])
            third = third_order_points(settings.third_points, half_range, model.input_scale,
                                       settings.variant == "nhylc", gen) if w3 > 0 else None
            e, mm, l3 = losses(model, settings.variant, kap_all[b], m_all[b], psi_all[b],
                               u_all[b], slope_all[b], third, third_scale)
            loss = e + wm * mm + w3 * l3
            opt.zero_grad()
            loss.backward()
            opt.step()
            sums += [e.item(), mm.item(), l3.item()]
        nb = math.ceil(len(perm) / settings.batch_size)
        if epoch % settings.log_every == 0 or epoch == total - 1:
            val = errors(model, data, va)
            rec = {"epoch": epoch, "energy_loss": sums[0] / nb, "moment_loss": sums[1] / nb,
                   "third_loss": sums[2] / nb, "val_energy_max": val["energy_max"],
                   "val_moment_max": val["moment_max"], "time_s": time.perf_counter() - t0}
            history.append(rec)
            log(f"epoch {epoch:5d}/{total}: loss e {rec['energy_loss']:.3e} m "
                f"{rec['moment_loss']:.3e} d3 {rec['third_loss']:.3e} | val max rel err e "
                f"{val['energy_max']:.2e} m {val['moment_max']:.2e} | {rec['time_s']:.0f} s")
    summary = {"train": errors(model, data, tr), "validation": errors(model, data, va),
               "train_time_s": time.perf_counter() - t0,
               "train_indices": tr.tolist(), "validation_indices": va.tolist()}
    return model, history, summary


def save(model_dir, model: EnergyMLP, settings: TrainSettings, data: BendingData, history,
         summary, kind: str = "bending") -> None:
    import csv

    d = Path(model_dir)
    d.mkdir(parents=True, exist_ok=True)
    torch.save(model.state_dict(), d / "model.pt")
    inputs = ("curvature (k11, k22, 2 k12), 1/m" if kind == "bending"
              else "Green strain (E11, E22, 2 E12)")
    meta = {"kind": kind, "inputs": inputs, "output": "energy density, J/m^2", "architecture": {"width": model.width,
            "depth": model.depth, "activation": "SiLU", "output": "softplus", "dtype": "float64"},
            "input_scale": float(model.input_scale), "energy_scale": float(model.energy_scale),
            "variant": settings.variant, "settings": asdict(settings),
            "data": {"path": data.path, "sha256": data.sha256, "moment_key": data.moment_key,
                     "samples": len(data)},
            "training_range": {"max_principal_curvature": data.max_curvature},
            "errors": {"train": summary["train"], "validation": summary["validation"]},
            "train_time_s": summary["train_time_s"],
            "validation_indices": summary["validation_indices"],
            "torch": torch.__version__}
    (d / "model.json").write_text(json.dumps(meta, indent=1))
    with open(d / "losses.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(history[0]))
        w.writeheader()
        w.writerows(history)
    _plot_losses(d / "loss.png", history, settings.variant)


def _plot_losses(path, history, variant):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for key, lab in (("energy_loss", "energy"), ("moment_loss", "moment / gradient"),
                     ("third_loss", "third order")):
        vals = [max(h[key], 1e-300) for h in history]
        if any(v > 1e-299 for v in vals):
            ax[0].semilogy(ep, vals, label=lab)
    ax[0].set(xlabel="epoch", ylabel="training loss terms", title=f"variant: {variant}")
    ax[0].legend()
    ax[1].semilogy(ep, [h["val_energy_max"] for h in history], label="energy")
    ax[1].semilogy(ep, [h["val_moment_max"] for h in history], label="moment")
    ax[1].set(xlabel="epoch", ylabel="max relative error (validation)")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def load_model(model_dir):
    d = Path(model_dir)
    if not (d / "model.json").exists():
        raise FileNotFoundError(f"{d}: no model.json (not a fenics-hom model directory)")
    meta = json.loads((d / "model.json").read_text())
    arch = meta["architecture"]
    model = EnergyMLP(arch["width"], arch["depth"], meta["input_scale"], meta["energy_scale"])
    model.load_state_dict(torch.load(d / "model.pt", weights_only=True))
    model.eval()
    return model, meta


def with_overrides(settings: TrainSettings, **kw) -> TrainSettings:
    return replace(settings, **{k: v for k, v in kw.items() if v is not None})
