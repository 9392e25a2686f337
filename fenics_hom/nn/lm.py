"""Levenberg-Marquardt on a least-squares training loss, in float64.

The training loss is a sum of squared residuals r(p) (energy, moment, third-order terms, each
scaled by the square root of its weight over its count), so a Gauss-Newton model of it needs
only the residuals' Jacobian J = dr/dp.  With the damping of Levenberg (1944) and Marquardt
(1963) and the gain-ratio update of Nielsen (1999, "Damping parameter in Marquardt's method",
IMM-REP-1999-05; Madsen, Nielsen & Tingleff, "Methods for non-linear least squares problems",
2004, Sec. 3.2), each step solves

    (J^T J + lambda I) dp = J^T r,   or in the dual form when there are fewer residuals than
    (J J^T + lambda I) y = r, dp = J^T y,   parameters (the same step).

The Gram matrix J^T J (or J J^T) is formed by BLAS's symmetric rank-k update (dsyrk: half
the products of a general matrix product; measured 1.8x faster on the structured sheet's
3,104 x 3,431 Jacobian, the polish's largest cost) and factored by LAPACK's Cholesky
(dpotrf), which both touch one triangle only.

For the small networks here (a few thousand parameters) this reaches loss levels that Adam and
L-BFGS stall above (benchmarks/nn_fidelity.py, "optimizer"): the loss is close to a zero-
residual problem, where Gauss-Newton converges fast and first-order methods crawl.
"""
from __future__ import annotations

import math

import numpy as np
import torch


def _gram(J: torch.Tensor, dual: bool, out: np.ndarray) -> np.ndarray:
    """The lower triangle of J J^T (dual) or J^T J, by dsyrk on J's memory (no copy: a
    row-major J is a column-major J^T), written into `out` (square, Fortran-ordered)."""
    from scipy.linalg.blas import dsyrk

    a = J.detach().contiguous().numpy().T        # Fortran-ordered (parameters, rows)
    return dsyrk(1.0, a, beta=0.0, c=out, trans=1 if dual else 0, lower=1, overwrite_c=1)


def _damped_solve(G: np.ndarray, shift: float, rhs: np.ndarray, work: np.ndarray):
    """Solve (G + shift I) x = rhs from G's lower triangle, factoring in `work` (G's shape,
    Fortran-ordered); None if not numerically SPD."""
    from scipy.linalg.lapack import dpotrf, dpotrs

    work[...] = G
    work.flat[::work.shape[0] + 1] += shift
    c, info = dpotrf(work, lower=1, clean=0, overwrite_a=1)
    if info != 0:
        return None
    x, info = dpotrs(c, rhs, lower=1)
    return None if info != 0 else x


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
    # the Gram matrix and its damped copy to factor, kept from one Jacobian to the next
    # rather than allocated and first touched at every step (benchmarks/lm_step.py)
    gram = work = np.zeros((0, 0))
    it = 0
    for it in range(1, iterations + 1):
        J = jacobian(p).detach()
        dual = J.shape[0] < J.shape[1]
        if gram.shape[0] != min(J.shape):
            gram, work = (np.zeros((min(J.shape),) * 2, order="F") for _ in range(2))
        G = _gram(J, dual, gram)
        rhs = (r if dual else J.T @ r).numpy()
        scale = float(G.diagonal().mean())
        while True:
            # G + lam I is symmetric positive definite: Cholesky (half an LU's cost)
            y = _damped_solve(G, lam * scale, rhs, work)
            if y is None:                   # not numerically SPD: damp more
                lam, nu = lam * nu, 2 * nu
                if lam > 1e12:
                    return p, f, it
                continue
            step = torch.from_numpy(np.asarray(y, dtype=np.float64))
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
