"""Levenberg-Marquardt on a least-squares training loss, in float64.

The training loss is a sum of squared residuals r(p) (energy, moment, third-order terms, each
scaled by the square root of its weight over its count), so a Gauss-Newton model of it needs
only the residuals' Jacobian J = dr/dp.  With the damping of Levenberg (1944) and Marquardt
(1963) and the gain-ratio update of Nielsen (1999, "Damping parameter in Marquardt's method",
IMM-REP-1999-05; Madsen, Nielsen & Tingleff, "Methods for non-linear least squares problems",
2004, Sec. 3.2), each step solves

    (J^T J + lambda I) dp = J^T r,   or in the dual form when there are fewer residuals than
    (J J^T + lambda I) y = r, dp = J^T y,   parameters (the same step).

For the small networks here (a few thousand parameters) this reaches loss levels that Adam and
L-BFGS stall above (benchmarks/nn_fidelity.py, "optimizer"): the loss is close to a zero-
residual problem, where Gauss-Newton converges fast and first-order methods crawl.
"""
from __future__ import annotations

import math

import torch


def levenberg_marquardt(residual, jacobian, p0: torch.Tensor, iterations: int,
                        callback=None, lam0: float = 1e-3, rtol: float = 1e-4,
                        patience: int = 20, floor: float = 1e-16):
    """Minimize |residual(p)|^2 from p0.  jacobian(p) -> (rows, len(p)).  Stops after
    `iterations` Jacobians, or when the loss fell by less than rtol over `patience` of them,
    or below `floor` (the residuals are relative errors: 1e-16 is an RMS error of 1e-8, far
    below any sweep's accuracy; data an exact quadratic fits, such as a linear plate's, get
    there), or when the damping has grown past any useful step.  callback(it, p, loss)
    after each step.  Returns (p, loss, iterations)."""
    p = p0.detach().clone()
    r = residual(p).detach()
    f = float(r @ r)
    if not math.isfinite(f):
        raise FloatingPointError("training loss is not finite at the start of the LM polish")
    lam, nu = lam0, 2.0
    best = [f]
    it = 0
    for it in range(1, iterations + 1):
        J = jacobian(p).detach()
        dual = J.shape[0] < J.shape[1]
        G = J @ J.T if dual else J.T @ J
        g = None if dual else J.T @ r
        eye = torch.eye(G.shape[0], dtype=G.dtype)
        scale = float(G.diagonal().mean())
        while True:
            # G + lam I is symmetric positive definite: Cholesky (half an LU's cost)
            L, info = torch.linalg.cholesky_ex(G + lam * scale * eye)
            if int(info) != 0:              # not numerically SPD: damp more
                lam, nu = lam * nu, 2 * nu
                continue
            rhs = r if g is None else g
            step = torch.cholesky_solve(rhs[:, None], L)[:, 0]
            if dual:
                step = J.T @ step
            r_new = residual(p - step).detach()
            f_new = float(r_new @ r_new)
            pred = f - float(((r - J @ step) ** 2).sum())
            rho = (f - f_new) / pred if pred > 0 else -1.0
            if rho > 0 and math.isfinite(f_new):  # accepted (a NaN loss never is)
                p, r, f = p - step, r_new, f_new
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                break
            lam, nu = lam * nu, 2 * nu
            if lam > 1e12:
                return p, f, it
        if callback is not None:
            callback(it, p, f)
        best.append(f)
        if f < floor:
            break
        if len(best) > patience and best[-1 - patience] - f < rtol * best[-1 - patience]:
            break
    return p, f, it
