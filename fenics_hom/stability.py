"""Stable equilibria for the periodic probe: a converged state counts only if it is a minimum.

The homogenized energy of a load state is the minimum of the cell's energy over periodic
fluctuations.  Newton converges to any stationary point, and where the load keeps a symmetry
of the cell (a bending ray along a lattice axis or diagonal of the scaled sheet) the symmetric
state stays stationary after it has lost stability: it is a saddle, and its energy and moments
are not the cell's.  Measured on cells/scaled.toml: along theta = 0 the reduced Hessian has one
negative eigenvalue from -18.1 1/m and two from -19.4 1/m, while rays 0.25 deg off the axis
fold at -17.7 1/m (their Newton stalls); along the diagonal one at -20.6 and -21.3 1/m.

With ``[solver] stability`` on, the probe asks after each converged solve for the inertia
of the reduced Hessian K' = Kr + U C U^T (Kr = P^T K P factored by MUMPS LDL^T, U C U^T the
rank-2 zero-mean-normal term): periodic.MeanFreeSolver.negative_pivots, by Haynsworth's
inertia additivity, from one factorization and the two back-substitutions a step needs anyway.
When K' is indefinite, shift-invert Lanczos (scipy's eigsh on the same factorization) gives
the eigenvectors of its eigenvalues nearest zero, widening the window until a negative one is
among them; the state is pushed along the most negative
one (both signs tried, the push bounded by collision detection) and the minimizing Newton
(solve.newton, minimize=True: the Hessian shifted to positive definite while indefinite)
descends to a stable state.  Nocedal & Wright, Numerical Optimization, 2nd ed., Sec. 3.4
(Hessian modification) and Sec. 2.1 (second-order conditions) are the textbook background.
"""
from __future__ import annotations

import numpy as np

PUSH = 1e-3          # first push along the unstable mode, of the problem's length scale
ATTEMPTS = 3         # saddles left in a row before giving up (each: Lanczos + a Newton solve)


def negative_modes(problem, linear) -> int | None:
    """Negative eigenvalues of the reduced Hessian at the problem's current state (the
    factorization is refreshed there); None when the linear solver reports no inertia."""
    linear.factor(problem.hessian())
    return linear.negative_pivots()


def unstable_direction(problem, linear, count: int) -> np.ndarray | None:
    """Eigenvector of the most negative eigenvalue of K' found near zero (the factorization
    of negative_modes' call is reused), or None when Lanczos finds no negative one."""
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigsh

    n = problem.n_free
    A = linear.operator
    op = LinearOperator((n, n), matvec=lambda x: linear.reduced_mult(A, x), dtype=float)
    inv = LinearOperator((n, n), matvec=linear.resolve, dtype=float)
    # shift-invert about 0 returns the eigenvalues nearest 0 first, and a negative one can lie
    # beyond several small positive ones (measured: -23.8 beside 1.7-3.4 on the scaled axis
    # at -18.1 1/m), so the window widens until it holds one.  (The lower end of the
    # transformed spectrum, "SA", would target the negative ones directly, but ARPACK did not
    # converge on it within 15 minutes there.)
    k = count + 8
    while True:
        try:
            vals, vecs = eigsh(op, k=min(k, n - 2), sigma=0.0, OPinv=inv, which="LM",
                               tol=1e-6, v0=np.ones(n), maxiter=50 * k)
        except ArpackNoConvergence as exc:       # the converged part is still usable
            vals, vecs = exc.eigenvalues, exc.eigenvectors
        if len(vals) and vals.min() < 0:
            break
        if k >= 64 or k >= n - 2:
            return None
        k *= 2
    return vecs[:, int(np.argmin(vals))]


def leave_saddle(problem, linear, x: np.ndarray, energy: float, count: int, solve, log):
    """A stable state near the saddle x (count negative modes), or None when none was found.
    solve(x0) runs the minimizing Newton from x0 and returns its NewtonResult."""
    from .solve import ConvergenceError

    v = unstable_direction(problem, linear, count)
    if v is None:
        return None
    # push only as far as the energy falls along the mode (tenfold shorter until it does):
    # the negative curvature can be confined to a tiny neighbourhood (measured on the scaled
    # axis at -18.1 1/m: d2E/dt2 < 0 at 1e-4 of the largest fluctuation, > 0 at 1e-3), and
    # a longer push lands on another, higher equilibrium
    unit = problem.length_scale * v / np.abs(v).max()
    bound = getattr(problem, "max_step", None)
    for sign in (1.0, -1.0):
        t = PUSH
        while t > 1e-8:
            dx = sign * t * unit
            if bound is not None:
                dx = min(1.0, 0.5 * bound(x, dx)) * dx
            problem.update(x + dx)
            if problem.energy() < energy:
                break
            t *= 0.1
        else:
            continue
        try:
            res = solve(x + dx)
        except ConvergenceError as exc:
            log(f"leaving the saddle with sign {sign:+g} failed: {exc}")
            continue
        problem.update(res.x)
        e = problem.energy()
        if e < energy - 1e-12 * abs(energy):
            log(f"left a saddle with {count} negative mode(s): energy {energy:.9e} -> {e:.9e}")
            return res
    problem.update(x)
    return None


def stable_solve(problem, linear, res, solve, log):
    """res (a converged NewtonResult) unchanged when its state is a minimum; otherwise the
    stable state found from it.  Returns (result, negative modes left, saddles left)."""
    count = negative_modes(problem, linear)
    left = 0
    while count and left < ATTEMPTS:
        problem.update(res.x)
        better = leave_saddle(problem, linear, res.x, problem.energy(), count, solve, log)
        if better is None:
            break
        res, left = better, left + 1
        problem.update(res.x)
        count = negative_modes(problem, linear)
    problem.update(res.x)
    return res, (-1 if count is None else count), left
