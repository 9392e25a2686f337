"""Training a bending energy density on uniaxial sweep data (paper Sec. 3.3, Eqs. 13-14).

Loss = mean(((Phi - psi)/psi)^2)                             energy (all variants)
     + w_m mean(|dPhi/dkappa - m|^2 / |m|^2)                 moments (moment, no-third-order)
     + w_m mean(((dPhi/dkappa . u - s)/s)^2)                 N-HYLC: s = FD slope along the ray
     + w_3 mean(sum of the four third derivatives^2)          as-quadratic-as-possible
     + w_c mean(min(0, lambda_min(Hessian))^2)                convexity (off in the paper)

The third-order term differentiates Phi(kappa(x1, x2, t)), kappa = x1 d d^T + x2 d' d'^T, with
respect to the principal curvatures (x1, x2) at fixed direction t, at random points: double-
curvature points with x1, x2 uniform in +-range_factor * max|k| (moment, energy-only) or
single-curvature points x2 = 0 (nhylc).

Two presets (`PRESETS`):

- "default": dimensionless from the data itself.  z = kappa / max|k|, Phi = max(psi) h(z) with
  h's energy and moments zero at rest (model.py), the third-order and convexity terms on h(z),
  so a dataset multiplied by any stiffness or curvature unit trains to the same h.  Adam
  (fresh third-order points every step), then a full-batch Levenberg-Marquardt polish in
  float64 on fixed points (lm.py): the loss is a near zero-residual least-squares problem that
  Adam and L-BFGS (Nocedal & Wright, Numerical Optimization, Ch. 7; still `polish = "lbfgs"`)
  stall above, not a capacity limit (benchmarks/nn_fidelity.py).
- "paper": the authors' protocol: raw curvatures in 1/m, targets times 100, softplus output,
  third derivatives of 100 Phi in 1/m with weight 100, Adam 1e-3 x 1000 + 1e-4 x 500 epochs,
  batch 16, no polish.
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np
import torch

from .data import BendingData, is_even, split
from .invariants import SQUARES
from .jacobian import data_rows, supported
from .model import EnergyMLP, evaluate
from .taylor import energy_directional, moments, principal_third_derivatives

VARIANTS = ("moment", "energy-only", "no-third-order", "nhylc")


@dataclass(frozen=True)
class TrainSettings:
    preset: str = "default"
    variant: str = "moment"
    epochs: int = 100               # Adam at lr
    epochs_fine: int = 0            # Adam at lr_fine
    lr: float = 1e-3
    lr_fine: float = 1e-4
    batch_size: int = 32
    # full-batch polish after Adam: "lm" (Levenberg-Marquardt, lm.py) or "lbfgs"; iterations
    # are Jacobians for "lm", loss evaluations for "lbfgs" (0: no polish)
    polish: str = "lm"
    polish_iterations: int = 240
    polish_points: int = 128        # fixed third-order / convexity points during the polish
    # LM only: after the least-squares polish, `minimax_rounds` rounds of `minimax_iterations`
    # Jacobians each on Lawson-reweighted samples (towards the max error, the metric Table 1
    # reports; 0: plain least squares).  A share `minimax_holdout` of the training samples is
    # held out of the reweighting, and the round (or the fit before them) with the smallest
    # max error on those is kept (_lawson_rounds): where the training max sits on a feature
    # the network cannot resolve (the scaled sheet's contact onset next to the lattice axes),
    # reweighting towards it spoils the rest, and only samples outside the reweighting show it
    # (0: judge by the training max).  A round multiplies a sample's weight by its error to
    # the power `minimax_step`: 1 is Lawson's update, 0.5 halves each jump of the weights
    # between refits.  Twelve half steps, measured from one least-squares fit per seed on the
    # scaled sheet, kept validation maxima of 0.30 % / 1.62 % (seed 0) and 0.61 % / 1.98 %
    # (seed 1) where three of Lawson's kept 0.89 % / 2.19 % and 2.45 % / 4.45 %
    # (benchmarks/results/lawson_variants.md); on the structured sheet 0.0014 % / 0.0073 %
    # against 0.0018 % / 0.0096 %.
    minimax_rounds: int = 12
    minimax_iterations: int = 20
    minimax_holdout: float = 0.1
    minimax_step: float = 0.5
    validation: float = 0.05
    weight_moment: float = 1.0
    weight_third: float = 1e-7
    weight_convex: float = 0.0
    # Units of the third derivatives: "reference" = of 100 Phi (J/m^2) in kappa (1/m), as the
    # authors' code (weight 100); "dimensionless" = of Phi / max psi in kappa / max|k|, the same
    # for every unit system.
    third_units: str = "dimensionless"
    third_points: int = 64
    # which third derivatives in the principal curvatures (x1, x2) are penalized: "all" four
    # (paper Eq. 14) or "transverse": with x1 the larger |principal curvature|, only f_122 and
    # f_222, the two that uniaxial data (x2 = 0) leave free, so the term does not fight a
    # material's genuine nonlinearity along its bending rays (f_111, f_112 are data there)
    third_terms: str = "transverse"
    third_range_factor: float = 200.0 / 150.0
    width: int = 32
    depth: int = 4
    output: str = "linear"          # "softplus" (paper) or "linear"
    rest: bool = True               # energy and moments zero at kappa = 0 by construction
    quadratic: bool = True          # + 1/2 z.A z, A initialized from the smallest curvatures
    # "auto": an even network (model.py) when the data are even (data.is_even: a cell
    # symmetric about its mid-plane), "even" / "none": always / never
    parity: str = "auto"
    # inputs invariant under the cell's in-plane symmetries (nn/invariants.py): "auto" the
    # operations a symmetrized sweep records (data.symmetry; fenics-hom symmetrize), "square"
    # (mirror and quarter turn), "mirror", or "none"; kink > 0: their squares rounded to
    # sqrt(l^2 + kink^2) - kink (in network input units), able to follow a corner on a mirror line
    symmetry: str = "auto"
    # 0.02: 2 % of the curvature range, about the distance from a mirror line of the rays
    # nearest it at contact onset on the scaled sheet's sweep.  On its symmetrized sweep plain
    # squares (0) fit to 3.15 % / 5.56 % validation maxima (energy / moment), 0.02 to
    # 0.89 % / 2.19 %, 0.005 to 0.56 % / 1.61 % but its compressed strips' Newton stalled on
    # the sharper corner where they bend along the lattice axis, and 0.05 to 1.15 % / 2.28 %
    # with slower strips (docs/table1.md; docs/results.md, "Scaled sheets", sessions 39-41).
    # One training each: two more seeds at 0.02 fit to 1.01 % / 3.05 % and 2.45 % / 4.45 %
    # (benchmarks/results/nn_fidelity.md, "scaled-seeds"), so the fit does not rank the
    # roundings; the strips' Newton does (0.005 and 0.01 fail or cut steps, 0.05 iterates more)
    kink: float = 0.02
    # "rounded": each even invariant rounded (kink > 0); "both": squared and rounded side by
    # side (nn/invariants.py)
    squares: str = "rounded"
    # "icnn": an input-convex network (model.py), PSD Hessian everywhere by construction;
    # "none": the plain MLP
    convex: str = "none"
    # network units: Phi = energy_scale * h(kappa / input_scale)
    energy_scale: str = "max"       # "max" or "min" of the data's psi, or a number (J/m^2)
    input_scale: str = "max"        # "max" (max|k|) or a number (1/m)
    seed: int = 0
    log_every: int = 50

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant {self.variant!r}: must be one of {VARIANTS}")
        if self.third_units not in ("reference", "dimensionless"):
            raise ValueError(f"third_units {self.third_units!r}: 'reference' or 'dimensionless'")
        if self.third_terms not in ("all", "transverse"):
            raise ValueError(f"third_terms {self.third_terms!r}: 'all' or 'transverse'")
        if self.output not in ("softplus", "linear"):
            raise ValueError(f"output {self.output!r}: 'softplus' or 'linear'")
        if self.parity not in ("auto", "even", "none"):
            raise ValueError(f"parity {self.parity!r}: 'auto', 'even' or 'none'")
        if self.symmetry not in ("auto", "square", "mirror", "none"):
            raise ValueError(f"symmetry {self.symmetry!r}: 'auto', 'square', 'mirror' or "
                             "'none'")
        if not self.kink >= 0:
            raise ValueError(f"kink = {self.kink}: must be >= 0")
        if self.squares not in SQUARES:
            raise ValueError(f"squares {self.squares!r}: one of {SQUARES}")
        if self.convex not in ("icnn", "none"):
            raise ValueError(f"convex {self.convex!r}: 'icnn' or 'none'")
        if self.polish not in ("lm", "lbfgs"):
            raise ValueError(f"polish {self.polish!r}: 'lm' or 'lbfgs'")
        if not 0 < self.minimax_step <= 1:
            raise ValueError(f"minimax_step = {self.minimax_step}: must be in (0, 1]")


PRESETS = {
    "default": TrainSettings(),
    "paper": TrainSettings(preset="paper", epochs=1000, epochs_fine=500, batch_size=16,
                           polish_iterations=0, minimax_rounds=0, weight_third=100.0,
                           third_units="reference",
                           third_terms="all",
                           output="softplus", rest=False, quadratic=False, energy_scale="0.01",
                           input_scale="1", parity="none", symmetry="none"),
}


def preset(name: str, **overrides) -> TrainSettings:
    if name not in PRESETS:
        raise ValueError(f"preset {name!r}: one of {sorted(PRESETS)}")
    return with_overrides(PRESETS[name], **overrides)


def _directions(t: torch.Tensor):
    c, s = torch.cos(t), torch.sin(t)
    a = torch.stack([c * c, s * s, 2 * c * s], dim=1)
    b = torch.stack([s * s, c * c, -2 * c * s], dim=1)
    return a, b


def third_order_points(n, half_range, input_scale, single, gen):
    """Random principal curvatures (scaled, |x1| >= |x2|) and directions for the third-order
    term (the order of x1, x2 is a relabeling: t + pi/2 swaps them)."""
    x = (2 * torch.rand(n, 2, generator=gen, dtype=torch.float64) - 1) * (half_range / input_scale)
    swap = x[:, 0].abs() < x[:, 1].abs()
    x[swap] = x[swap].flip(1)
    if single:
        x[:, 1] = 0.0
    t = torch.rand(n, generator=gen, dtype=torch.float64) * math.pi
    return (x, *_directions(t))


_PAIRS = ((0, 1), (0, 2), (1, 2))


def _hessian_directions():
    e = torch.eye(3, dtype=torch.float64)
    return torch.cat([e, torch.stack([e[i] + e[j] for i, j in _PAIRS])])


def _hessians(d2):
    """3x3 Hessians from second derivatives along e1, e2, e3, e1+e2, e1+e3, e2+e3 (rows)."""
    # built out of place: the LM polish differentiates it under vmap, which refuses writes
    # into a tensor made outside the vmapped function
    off = {(i, j): 0.5 * (d2[3 + k] - d2[i] - d2[j]) for k, (i, j) in enumerate(_PAIRS)}
    rows = [torch.stack([d2[i] if i == j else off[min(i, j), max(i, j)] for j in range(3)],
                        dim=-1) for i in range(3)]
    return torch.stack(rows, dim=-2)


def residual_terms(model, variant, kap, m, psi, u, slope, third=None, third_scale=1.0,
                   convex=False, third_terms="all"):
    """The loss's residuals, unweighted: energy (n,), moment or gradient (n, 3) / (n, 1) /
    (n, 0), third-order (P, 2 or 4) and convexity (P,), by Taylor-mode passes: order 1 along
    the coordinate axes at the samples; at the regularization points order 3 along a, b,
    a + b, a - b and, for the convexity term, order 2 along six directions (the full Hessian by
    polarization)."""
    phi, grad = moments(model, kap)
    re = (phi - psi) / psi
    if variant in ("moment", "no-third-order"):
        rm = (grad - m) / m.norm(dim=1, keepdim=True)
    elif variant == "nhylc":
        rm = (((grad * u).sum(1) - slope) / slope.abs().clamp_min(1e-300))[:, None]
    else:
        rm = grad[:, :0]
    if third is None:
        empty = phi[:0]
        return re, rm, empty[:, None], empty
    x, a, b = third
    zt = x[:, :1] * a + x[:, 1:] * b
    d3 = [third_scale * d for d in principal_third_derivatives(model, x, a, b)]
    r3 = torch.stack(d3 if third_terms == "all" else d3[2:], dim=1)
    rc = zt[:, 0] * 0.0
    if convex:
        dirs = _hessian_directions().repeat_interleave(len(zt), dim=0)
        f2 = energy_directional(model, zt.repeat(6, 1), dirs, order=2)
        lam = torch.linalg.eigvalsh(_hessians(f2[2].reshape(6, -1)))[:, 0]
        rc = torch.clamp(lam, max=0.0)
    return re, rm, r3, rc


def losses(model, variant, kap, m, psi, u, slope, third=None, third_scale=1.0, convex=False,
           third_terms="all"):
    """(energy, moment or gradient, third-order, convexity) loss terms: mean squares of the
    residual_terms."""
    re, rm, r3, rc = residual_terms(model, variant, kap, m, psi, u, slope, third, third_scale,
                                    convex, third_terms)
    zero = torch.zeros((), dtype=torch.float64)

    def mean_sq(r):
        return (r**2).reshape(len(r), -1).sum(1).mean() if r.numel() else zero

    return mean_sq(re), mean_sq(rm), mean_sq(r3), mean_sq(rc)


def sample_errors(model, data: BendingData, idx):
    """The relative errors of each sample of idx, energy |dPhi|/psi and moment |dm|/|m|, with
    the network's Phi and dPhi/dk there."""
    phi, grad, _ = evaluate(model, data.curvature[idx], hessian=False)
    psi, mom = data.energy[idx], data.moment[idx]
    e = np.abs(phi - psi) / np.abs(psi)
    m = np.linalg.norm(grad - mom, axis=1) / np.linalg.norm(mom, axis=1)
    return e, m, phi, grad


def errors(model, data: BendingData, idx) -> dict:
    """Per-sample relative errors (sample_errors): max and mean; and the statistic the
    authors' training script prints (signed, over the given samples): max of 1 - Phi/psi and
    of (m_i - dPhi/dk_i)/|m| over samples and components."""
    e, m, phi, grad = sample_errors(model, data, idx)
    psi, mom = data.energy[idx], data.moment[idx]
    norm = np.linalg.norm(mom, axis=1)
    return {"energy_max": float(e.max()), "energy_mean": float(e.mean()),
            "moment_max": float(m.max()), "moment_mean": float(m.mean()), "n": int(len(idx)),
            "signed_energy_max": float(np.max(1 - phi / psi)),
            "signed_moment_max": float(np.max((mom - grad) / norm[:, None]))}


def _scale(spec, data_values: dict) -> float:
    if spec in data_values:
        return float(data_values[spec])
    try:
        val = float(spec)
    except ValueError:
        raise ValueError(f"scale {spec!r}: one of {sorted(data_values)} or a number") from None
    if not val > 0:
        raise ValueError(f"scale {spec!r}: must be > 0")
    return val


def build_model(data: BendingData, s: TrainSettings) -> EnergyMLP:
    psi = np.abs(data.energy)
    es = _scale(s.energy_scale, {"min": psi.min(), "max": psi.max()})
    ks = _scale(s.input_scale, {"max": data.max_curvature})
    # an input-convex network takes z itself (convex in z z^T is not convex in z)
    even = s.parity == "even" or (s.parity == "auto" and s.convex != "icnn" and is_even(data))
    model = EnergyMLP(s.width, s.depth, input_scale=ks, energy_scale=es, output=s.output,
                      rest=s.rest, quadratic=s.quadratic, even=even, convex=s.convex == "icnn",
                      symmetry=symmetry_of(data, s, even), kink=s.kink, squares=s.squares)
    if s.quadratic:
        model.set_quadratic(initial_stiffness(
            data, ks, es, use_moments=s.variant in ("moment", "no-third-order")))
    return model


def symmetry_of(data: BendingData, s: TrainSettings, even: bool) -> str | None:
    """The invariants' group (nn/invariants.py GROUPS) a network on these data takes: the
    setting's, or with "auto" the operations the sweep was symmetrized under (data.symmetry:
    only such data are exactly invariant; a raw sweep's images differ by the mesh and by the
    contact branches its rays took).  None for an even network (the monomials already hold
    z -> -z; the combined group's invariants are not built) and for an input-convex one."""
    from .invariants import group_name

    if s.symmetry == "none" or s.convex == "icnn":
        return None
    if s.symmetry != "auto":
        return s.symmetry
    if even or not data.symmetry:
        return None
    try:
        return group_name(data.symmetry)
    except ValueError:
        return None         # a group without built invariants: plain inputs, as before


def initial_stiffness(data: BendingData, input_scale: float, energy_scale: float,
                      use_moments: bool = True):
    """Upper triangle (A11, A12, A13, A22, A23, A33) of A in network units, by least squares on
    the smallest curvatures (the rest stiffness, where a nonlinear material is closest to
    linear): from m = A z, or, for the variants that do not see moments, from psi = z.A z / 2
    (which leaves A12 + 2 A33 to the minimum-norm solution: uniaxial energies see only that)."""
    small = np.abs(data.k) <= np.abs(data.k).min() * (1 + 1e-9)
    if small.sum() < 6:
        small = np.abs(data.k) <= np.quantile(np.abs(data.k), 0.2)
    z = data.curvature[small] / input_scale
    rows, rhs = [], []
    for zi, mi, pi in zip(z, data.moment[small] * input_scale / energy_scale,
                          data.energy[small] / energy_scale):
        if use_moments:
            rows += [[zi[0], zi[1], zi[2], 0, 0, 0], [0, zi[0], 0, zi[1], zi[2], 0],
                     [0, 0, zi[0], 0, zi[1], zi[2]]]
            rhs += list(mi)
        else:
            rows.append([zi[0]**2 / 2, zi[0] * zi[1], zi[0] * zi[2], zi[1]**2 / 2,
                         zi[1] * zi[2], zi[2]**2 / 2])
            rhs.append(pi)
    sol, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    return sol


class _Objective:
    """The training loss on a batch, with the weights and unit conversions of one setting."""

    def __init__(self, model, data: BendingData, s: TrainSettings):
        self.model, self.s = model, s
        self.kap = torch.as_tensor(data.curvature)
        self.m = torch.as_tensor(data.moment)
        self.psi = torch.as_tensor(data.energy)
        c, sn = np.cos(data.angle), np.sin(data.angle)
        self.u = torch.as_tensor(np.stack([c * c, sn * sn, 2 * c * sn], axis=1))
        self.slope = torch.as_tensor(data.fd_slope)
        self.w3 = 0.0 if s.variant == "no-third-order" else s.weight_third
        self.wm = 0.0 if s.variant == "energy-only" else s.weight_moment
        self.wc = s.weight_convex
        # N-HYLC penalizes all third derivatives, at single-curvature points
        self.third_terms = "all" if s.variant == "nhylc" else s.third_terms
        # chain rule from the network's units (Phi / energy_scale, kappa / input_scale)
        es, ks = float(model.energy_scale), float(model.input_scale)
        if s.third_units == "reference":
            self.third_scale = 100.0 * es / ks**3
        else:
            self.third_scale = es / float(np.abs(data.energy).max()) * (data.max_curvature / ks)**3
        self.half_range = s.third_range_factor * data.max_curvature

    def points(self, n, gen):
        if self.w3 <= 0 and self.wc <= 0:
            return None
        return third_order_points(n, self.half_range, self.model.input_scale,
                                  self.s.variant == "nhylc", gen)

    def __call__(self, idx, third):
        e, mm, l3, lc = losses(self.model, self.s.variant, self.kap[idx], self.m[idx],
                               self.psi[idx], self.u[idx], self.slope[idx], third,
                               self.third_scale, convex=self.wc > 0,
                               third_terms=self.third_terms)
        return e + self.wm * mm + self.w3 * l3 + self.wc * lc, (e, mm, l3, lc)


def train(data: BendingData, settings: TrainSettings, log=None, threads: int = 1):
    """Fit a model; returns (model, history list of dicts, summary dict).  threads: of the LM
    polish's dense algebra (the result does not depend on it beyond round-off)."""
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    s = settings
    torch.manual_seed(s.seed)
    gen = torch.Generator().manual_seed(s.seed + 1)
    rng = np.random.default_rng(s.seed + 2)
    tr, va = split(len(data), s.validation, s.seed)
    model = build_model(data, s)
    objective = _Objective(model, data, s)
    history, t0 = [], time.perf_counter()

    def record(stage, step, sums):
        val = errors(model, data, va)
        rec = {"stage": stage, "epoch": step, "energy_loss": sums[0], "moment_loss": sums[1],
               "third_loss": sums[2], "convex_loss": sums[3],
               "val_energy_max": val["energy_max"], "val_moment_max": val["moment_max"],
               "time_s": time.perf_counter() - t0}
        history.append(rec)
        log(f"{stage} {step:5d}: loss e {sums[0]:.3e} m {sums[1]:.3e} d3 {sums[2]:.3e} "
            f"cvx {sums[3]:.3e} | val max rel err e {val['energy_max']:.2e} "
            f"m {val['moment_max']:.2e} | {rec['time_s']:.0f} s")

    opt = torch.optim.Adam(model.parameters(), lr=s.lr, foreach=True)
    total = s.epochs + s.epochs_fine
    for epoch in range(total):
        if epoch == s.epochs:
            for grp in opt.param_groups:
                grp["lr"] = s.lr_fine
        perm = rng.permutation(tr)
        sums = np.zeros(4)
        for i in range(0, len(perm), s.batch_size):
            b = torch.as_tensor(perm[i:i + s.batch_size])
            loss, parts = objective(b, objective.points(s.third_points, gen))
            opt.zero_grad()
            loss.backward()
            opt.step()
            sums += [p.item() for p in parts]
        if epoch % s.log_every == 0 or epoch == total - 1:
            record("adam", epoch, sums / math.ceil(len(perm) / s.batch_size))
    if s.polish_iterations > 0:
        run = polish_lm if s.polish == "lm" else polish
        every = max(1, s.log_every // 10) if s.polish == "lm" else s.log_every
        extra = {"threads": threads, "every": every} if s.polish == "lm" else {}
        its, parts = run(model, objective, tr, s, gen,
                         lambda it, parts: record(s.polish, it, parts)
                         if it % every == 0 else None, **extra)
        record(s.polish, its, parts)
    summary = {"train": errors(model, data, tr), "validation": errors(model, data, va),
               "all_samples": errors(model, data, np.arange(len(data))),
               "train_time_s": time.perf_counter() - t0, "threads": threads,
               "train_indices": tr.tolist(), "validation_indices": va.tolist()}
    return model, history, summary


def polish(model, objective, tr, s: TrainSettings, gen, callback=None):
    """Full-batch L-BFGS (strong Wolfe line search) on the training samples and a fixed set of
    regularization points, until the loss stops decreasing or polish_iterations are spent."""
    idx = torch.as_tensor(tr)
    third = objective.points(s.polish_points, gen)
    opt = torch.optim.LBFGS(model.parameters(), lr=1.0, max_iter=s.polish_iterations,
                            history_size=50, tolerance_grad=1e-14, tolerance_change=1e-16,
                            line_search_fn="strong_wolfe")
    state = {"it": 0, "parts": [0.0] * 4}

    def closure():
        opt.zero_grad()
        loss, parts = objective(idx, third)
        if not torch.isfinite(loss):
            raise FloatingPointError("training loss is not finite in the L-BFGS polish")
        loss.backward()
        state["parts"] = [p.item() for p in parts]
        if callback is not None:
            callback(state["it"], state["parts"])
        state["it"] += 1
        return loss

    opt.step(closure)
    return state["it"], state["parts"]


class _Residuals(torch.nn.Module):
    """The objective's residual vector as a module of the model's parameters (for
    torch.func.functional_call): "data" residuals of a batch of samples and "reg" residuals of
    a batch of regularization points, each scaled so that their squares sum to the loss."""

    def __init__(self, model, objective, n_samples: int, n_points: int):
        super().__init__()
        self.model = model
        self.__dict__["objective"] = objective      # not a submodule
        self.ws = (1.0 / n_samples, objective.wm / n_samples)
        self.wr = (objective.w3 / max(n_points, 1), objective.wc / max(n_points, 1))

    def forward(self, part, *t):
        o = self.objective
        if part == "data_jacobian":     # jacobian.py's rows of the "data" part
            *columns, row_factors, out = t
            return data_rows(self.model, o.s.variant, *columns, self.ws, row_factors, out)
        if part == "data":
            kap, m, psi, u, slope = t
            re, rm, _, _ = residual_terms(self.model, o.s.variant, kap, m, psi, u, slope)
            # rows sample by sample (the Jacobian is built per sample)
            return torch.cat([re[:, None] * self.ws[0] ** 0.5, rm * self.ws[1] ** 0.5],
                             dim=1).reshape(-1)
        x, a, b = t
        z = torch.zeros(0, 3, dtype=torch.float64)
        _, _, r3, rc = residual_terms(self.model, o.s.variant, z, z, z[:, 0], z, z[:, 0],
                                      (x, a, b), o.third_scale, o.wc > 0, o.third_terms)
        parts = [r3 * self.wr[0] ** 0.5]
        if o.wc > 0:
            parts.append(rc[:, None] * self.wr[1] ** 0.5)
        return torch.cat(parts, dim=1).reshape(-1)      # rows point by point


def lm_problem(model, objective, tr, s: TrainSettings, gen, threads: int = 1, weights=None,
               fast_rows: bool = True):
    """The polish's least-squares problem on the training samples `tr` and a fixed set of
    regularization points: (residual(flat), jacobian(flat), flat0, third), flat the model's
    parameters as one vector (torch's parameters order), third the regularization points (or
    None).  Jacobian rows in residual's row order: the data rows by jacobian.py where it
    covers the model (fast_rows), else by torch.func (vmap of reverse mode over samples), as
    the regularization rows always; with jacobian.py's rows the returned array is the same
    one at every call, overwritten by the next (writing the rows into a fresh one cost
    several times writing into this one, measured in the polish).  weights: a mutable
    (n_samples, 1 + moment rows) tensor of per-row factors of the data residuals (read at
    every call; None: all ones)."""
    from torch.func import functional_call, jacrev, vmap
    from torch.nn.utils import parameters_to_vector

    from .model import blas_threads

    idx = torch.as_tensor(tr)
    data = [t[idx] for t in (objective.kap, objective.m, objective.psi, objective.u,
                             objective.slope)]
    third = objective.points(s.polish_points, gen)
    res = _Residuals(model, objective, len(idx), 0 if third is None else len(third[0]))
    names = [n for n, _ in res.named_parameters()]
    shapes = [p.shape for _, p in res.named_parameters()]
    fast = fast_rows and supported(model)

    def unflat(flat):
        out, i = {}, 0
        for n, sh in zip(names, shapes):
            out[n] = flat[i:i + sh.numel()].reshape(sh)
            i += sh.numel()
        return out

    def residual(flat):
        out = [functional_call(res, unflat(flat), ("data", *data))]
        if weights is not None:
            out[0] = out[0] * weights.reshape(-1)
        if third is not None:
            out.append(functional_call(res, unflat(flat), ("reg", *third)))
        return torch.cat(out)

    def one(name):
        # parameters as a dict, not slices of one vector: reverse mode into slices of a flat
        # vector costs a full-length scatter per parameter tensor (3.5x the Jacobian's time)
        return lambda params, *t: functional_call(res, params, (name, *(x[None] for x in t)))

    def rows(jac):
        """{name: (n, rows per item, *shape)} -> (n * rows per item, parameters)"""
        blocks = [jac[n].reshape(jac[n].shape[0], jac[n].shape[1], -1) for n in names]
        return torch.cat(blocks, dim=2).reshape(-1, sum(b.shape[2] for b in blocks))

    buffer: list[torch.Tensor] = []
    n_data = len(idx) * (1 + objective_moment_rows(objective))

    def jacobian(flat):
        params = unflat(flat)
        # the per-sample Jacobians are many small products: one BLAS thread is faster there
        blas_threads(1)
        try:
            reg = None if third is None else rows(vmap(jacrev(one("reg")),
                                                       in_dims=(None, 0, 0, 0))(params, *third))
            if fast:
                # written into one array: each pass over it costs as much as its rows
                shape = (n_data + (0 if reg is None else len(reg)), flat.numel())
                if not buffer or buffer[0].shape != shape:
                    buffer[:] = [torch.empty(shape, dtype=torch.float64)]
                J = buffer[0]
                functional_call(res, params, ("data_jacobian", *data, weights, J[:n_data]))
                if reg is not None:
                    J[n_data:] = reg
                return J
            out = [rows(vmap(jacrev(one("data")), in_dims=(None,) + (0,) * len(data))(
                params, *data))]
            if weights is not None:
                out[0] = out[0] * weights.reshape(-1, 1)
        finally:
            blas_threads(threads)
        return torch.cat(out + ([] if reg is None else [reg]))

    return residual, jacobian, parameters_to_vector(res.parameters()).detach(), third


def objective_moment_rows(objective) -> int:
    """Moment residual rows per sample of the objective's variant (3, 1 or 0)."""
    return {"moment": 3, "no-third-order": 3, "nhylc": 1}.get(objective.s.variant, 0)


def lawson_update(weights: torch.Tensor, r: torch.Tensor, rows: int, step: float = 1.0) -> None:
    """One step of Lawson's algorithm (C. L. Lawson, "Contributions to the theory of linear
    least maximum approximation", PhD thesis, UCLA 1961; see Rice & Usow, Math. Comp. 22, 1968)
    towards the minimax fit, per loss term: a sample's squared-residual weight w is multiplied
    by its current error (energy |r_e|, moment |r_m| over its rows) to the power `step` (1:
    Lawson's; below 1 a shorter step of the weights) and the term's weights renormalized to
    mean 1, so samples at the max gain weight and well-fitted ones lose it.  `weights` holds
    square roots of w (factors of the residual rows); r the weighted data residuals in the
    same (n, rows) layout, updated in place."""
    w2 = weights**2
    err = (r.reshape(-1, rows) / weights).abs()
    parts = [(slice(0, 1), err[:, :1]), (slice(1, rows), err[:, 1:].norm(dim=1, keepdim=True))]
    for cols, e in parts:
        if cols.stop <= cols.start:
            continue
        new = w2[:, cols] * (e if step == 1.0 else e**step)
        new = new / new.mean().clamp_min(1e-300)
        # a floor keeps every sample in the fit (Lawson's weights may otherwise vanish)
        weights[:, cols] = new.clamp_min(1e-3).sqrt()


def polish_lm(model, objective, tr, s: TrainSettings, gen, callback=None, threads: int = 1,
              every: int = 1):
    """Levenberg-Marquardt (lm.py) on lm_problem.  callback(it, loss parts) every `every`
    Jacobians (the parts cost a loss evaluation)."""
    from torch.nn.utils import vector_to_parameters

    from .lm import levenberg_marquardt
    from .model import blas_threads

    idx = torch.as_tensor(tr)
    rows = 1 + objective_moment_rows(objective)
    weights = torch.ones(len(idx), rows, dtype=torch.float64)
    residual, jacobian, flat0, third = lm_problem(model, objective, tr, s, gen, threads,
                                                  weights)

    def parts_now():
        with torch.no_grad():
            _, parts = objective(idx, third)
        return [p.item() for p in parts]

    def set_params(flat):
        with torch.no_grad():
            vector_to_parameters(flat, model.parameters())

    def sample_max(flat, positions):
        """Max relative energy error plus max relative moment (or slope) error over the
        training samples at `positions`: the two maxima Table 1 reports."""
        set_params(flat)
        o, i = objective, idx[torch.as_tensor(positions, dtype=torch.long)]
        with torch.no_grad():
            re, rm, _, _ = residual_terms(model, s.variant, o.kap[i], o.m[i], o.psi[i],
                                          o.u[i], o.slope[i])
        return float(re.abs().max()) + (float(rm.norm(dim=1).max()) if rm.shape[1] else 0.0)

    def step_done(it, flat, loss):
        if callback is not None and it % every == 0:
            set_params(flat)
            callback(it, parts_now())

    # the polish's dense J J^T and Cholesky are the only large matrices of a training: they
    # get `threads` BLAS threads, everything else stays single-threaded
    blas_threads(threads)
    try:
        flat, _, its = levenberg_marquardt(residual, jacobian, flat0, s.polish_iterations,
                                           step_done)
        if s.minimax_rounds:
            flat, its = _lawson_rounds(s, flat, its, weights, rows, residual, jacobian,
                                       sample_max, step_done)
    finally:
        blas_threads(1)
    set_params(flat)
    return its, parts_now()


def lawson_holdout(n: int, share: float, seed: int) -> np.ndarray:
    """Positions (in the training split) of the samples the Lawson rounds do not reweight."""
    k = int(round(share * n))
    return np.sort(np.random.default_rng(seed + 3).permutation(n)[:k]) if k else np.zeros(0, int)


# a held-out max over a few dozen samples resolves differences of about this much: within
# it a later Lawson round (nearer the minimax fit) is preferred to an earlier one
LAWSON_TIE = 0.1


def kept_round(maxima) -> int:
    """Which of the states before and after the Lawson rounds to keep, from their held-out
    maxima (the fit before the rounds first): the latest within LAWSON_TIE of the best."""
    best = min(maxima)
    return max(i for i, e in enumerate(maxima) if e <= (1 + LAWSON_TIE) * best)


def _lawson_rounds(s, flat, its, weights, rows, residual, jacobian, sample_max, step_done):
    """s.minimax_rounds rounds of Lawson reweighting, each s.minimax_iterations LM Jacobians;
    the held-out training samples stay in the fit at their least-squares weight (1) but are
    not reweighted, which next to the reweighted samples' growing weights leaves them nearly
    out of it.  Lawson's iteration is not monotone in the max error and may trade the rest of
    the fit for the samples it reweights, so the state with the smallest held-out max is kept
    (the least-squares fit before the rounds, which saw those samples fully, or a round; the
    latest of those within LAWSON_TIE of the best).  Never the validation split's.
    sample_max(flat, positions): max energy + max moment error there."""
    from .lm import levenberg_marquardt

    n = weights.shape[0]
    held = lawson_holdout(n, s.minimax_holdout, s.seed)
    judge = held if len(held) else np.arange(n)
    what = "held-out" if len(held) else "training"
    held_t = torch.as_tensor(held, dtype=torch.long)
    states = [(sample_max(flat, judge), flat)]
    print(f"lawson: before the rounds, {what} max energy + moment error {states[0][0]:.3e}",
          file=sys.stderr, flush=True)
    for k in range(s.minimax_rounds):
        lawson_update(weights, residual(flat).detach()[:weights.numel()], rows,
                      s.minimax_step)
        weights[held_t] = 1.0
        flat, _, m = levenberg_marquardt(residual, jacobian, flat, s.minimax_iterations, None)
        its += m
        step_done(its, flat, None)
        states.append((sample_max(flat, judge), flat))
        print(f"lawson round {k + 1}: {what} max energy + moment error {states[-1][0]:.3e}",
              file=sys.stderr, flush=True)
    k = kept_round([e for e, _ in states])
    print(f"lawson: kept {'the fit before the rounds' if k == 0 else f'round {k}'}",
          file=sys.stderr, flush=True)
    return states[k][1], its


# the architecture entries added after models were first saved, at the values that reproduce
# what those models are (a model.json without them was trained without invariant inputs)
ARCHITECTURE_DEFAULTS = {"symmetry": None, "kink": 0.0, "squares": "rounded"}


def architecture(model: EnergyMLP) -> dict:
    """model.json's "architecture": what load_model rebuilds the network from."""
    return {"width": model.width, "depth": model.depth,
            "activation": "softplus" if model.convex else "SiLU", "output": model.output,
            "rest": model.rest, "quadratic": model.quadratic, "even": model.even,
            "symmetry": model.symmetry, "kink": model.kink, "squares": model.squares,
            "convex": model.convex,
            "dtype": "float64"}


def save(model_dir, model: EnergyMLP, settings: TrainSettings, data: BendingData, history,
         summary, kind: str = "bending") -> None:
    import csv

    d = Path(model_dir)
    d.mkdir(parents=True, exist_ok=True)
    torch.save(model.state_dict(), d / "model.pt")
    inputs = ("curvature (k11, k22, 2 k12), 1/m" if kind == "bending"
              else "Green strain (E11, E22, 2 E12)")
    meta = {"kind": kind, "inputs": inputs, "output": "energy density, J/m^2",
            "architecture": architecture(model),
            "input_scale": float(model.input_scale), "energy_scale": float(model.energy_scale),
            "preset": settings.preset, "variant": settings.variant, "settings": asdict(settings),
            "data": {"path": data.path, "sha256": data.sha256, "moment_key": data.moment_key,
                     "samples": len(data)},
            "training_range": {"max_principal_curvature": data.max_curvature},
            "errors": {"train": summary["train"], "validation": summary["validation"],
                       "all_samples": summary["all_samples"]},
            "train_time_s": summary["train_time_s"], "threads": summary.get("threads", 1),
            "validation_indices": summary["validation_indices"],
            "torch": torch.__version__}
    (d / "model.json").write_text(json.dumps(meta, indent=1))
    keys = list(dict.fromkeys(k for h in history for k in h))
    with open(d / "losses.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(history)
    _plot_losses(d / "loss.png", history, f"{settings.preset} preset, {settings.variant}")


def _plot_losses(path, history, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [h["time_s"] for h in history]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for key, lab in (("energy_loss", "energy"), ("moment_loss", "moment / gradient"),
                     ("third_loss", "third order"), ("convex_loss", "convexity")):
        vals = [max(h.get(key, 0.0), 1e-300) for h in history]
        if any(v > 1e-299 for v in vals):
            ax[0].semilogy(t, vals, label=lab)
    ax[0].set(xlabel="training time (s)", ylabel="training loss terms", title=title)
    ax[0].legend()
    ax[1].semilogy(t, [h["val_energy_max"] for h in history], label="energy")
    ax[1].semilogy(t, [h["val_moment_max"] for h in history], label="moment")
    switch = [h["time_s"] for h in history if h.get("stage") == "lbfgs"][:1]
    for x in switch:
        ax[1].axvline(x, color="0.6", ls=":", label="L-BFGS polish from here")
    ax[1].set(xlabel="training time (s)", ylabel="max relative error (validation)")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def load_model(model_dir):
    """(model, meta) of a trained model directory, for inference: eval mode, weights frozen
    (so the rest terms are computed once, EnergyMLP.rest_terms)."""
    d = Path(model_dir)
    if not (d / "model.json").exists():
        raise FileNotFoundError(f"{d}: no model.json (not a fenics-hom model directory)")
    meta = json.loads((d / "model.json").read_text())
    arch = meta["architecture"]
    model = EnergyMLP(arch["width"], arch["depth"], meta["input_scale"], meta["energy_scale"],
                      output=arch.get("output", "softplus"), rest=arch.get("rest", False),
                      quadratic=arch.get("quadratic", False), even=arch.get("even", False),
                      convex=arch.get("convex", False), symmetry=arch.get("symmetry"),
                      kink=arch.get("kink", 0.0), squares=arch.get("squares", "rounded"))
    model.load_state_dict(torch.load(d / "model.pt", weights_only=True))
    model.eval()
    model.requires_grad_(False)
    return model, meta


def with_overrides(settings: TrainSettings, **kw) -> TrainSettings:
    known = {f.name for f in fields(TrainSettings)}
    return replace(settings, **{k: v for k, v in kw.items() if v is not None and k in known})
