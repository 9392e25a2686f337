"""Newton's method with a line search on the energy, for reduced (periodic) systems.

The problem supplies ``update(x)``, ``energy()``, ``gradient() -> ndarray`` and
``hessian() -> PETSc.Mat`` in the reduced unknowns.  Convergence is relative to a residual scale
given by the caller (the problem's own load), so results do not depend on units or on the
curvature's magnitude; a residual already within 100 rtol that full Newton steps stop reducing
is taken as converged at the round-off floor (the result's relative_residual says where).  A
step that makes the energy NaN or increases it is cut; when no cut helps, ConvergenceError
says where and why instead of returning a NaN.

Why not PETSc's SNES or TAO (NLS): their line searches judge a step by the residual norm or by
an objective they evaluate themselves, while here every step must also (i) reject NaN energies
from a network or a barrier outside its domain, (ii) stay within the bound continuous
collision detection gives (contact: no iterate may interpenetrate), (iii) reuse a factorization
across iterations and across the samples of a sweep by our own refactor policy (modified
Newton: about one factorization per sample), (iv) solve with the rank-2 Woodbury correction of
the zero-mean normal constraint on top of that factorization, and (v) on macro scenes shift an
indefinite Hessian by its LDL^T inertia (or the step's curvature) to descend to a minimum,
and lengthen a shifted step while the energy keeps falling (slow instabilities).
Each could be bolted onto SNES through callbacks and shell preconditioners; the loop below is
shorter than those callbacks together and keeps one place where a failure is explained.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

MAX_SHIFTED = 60      # shifted (indefinite-Hessian) iterations per Newton solve, at most
# the minimizing Newton gives up after this many consecutive plain steps that raise the energy
# without cutting the residual tenfold: it is creeping towards a saddle (see newton())
MAX_CLIMBING = 8
# MUMPS INFOG(1) codes of a work array too small for the factorization or the solve: the
# analysis estimates the workspace from the pattern it saw, and an indefinite Hessian's delayed
# pivots (a buckling sheet, symbolic factorization reused across Newton iterations) can need
# more; the remedy is a larger ICNTL(14) (percentage added to the estimate), MUMPS guide 5.x
MUMPS_WORKSPACE_ERRORS = (-8, -9, -11, -14, -15, -17, -20)
MAX_WORKSPACE_RETRIES = 3


class ConvergenceError(RuntimeError):
    def __init__(self, message: str, history: list[float]):
        super().__init__(message)
        self.history = history


@dataclass
class NewtonResult:
    x: np.ndarray
    iterations: int
    residual_norm: float
    relative_residual: float
    history: list[float] = field(default_factory=list)
    timings: dict = field(default_factory=dict)


class Linear(Protocol):
    """What newton() needs of a linear solver (LinearSolver; periodic.MeanFreeSolver)."""

    def solve(self, A, b: np.ndarray) -> np.ndarray: ...

    def negative_pivots(self) -> int | None: ...

    @property
    def has_factor(self) -> bool: ...


class LinearSolver:
    """The Newton step's linear solve through a PETSc KSP (options under a unique prefix):
    by default a MUMPS Cholesky factorization (preonly), or GMRES preconditioned by the last
    factorization (``reuse``), or whatever KSP/PC the options name (e.g. GAMG).

    ``frozen=True`` (modified Newton): ``solve(None, b)`` reuses the current factorization and
    ``solve(A, b)`` refactors; newton() refactors only when the residual contracts slowly, so a
    warm-started sample often costs a few back-substitutions and no factorization.
    ``reuse=True`` keeps the last factorization as a preconditioner for GMRES on the new
    Hessian (neighbouring Newton iterates and samples have close Hessians) and refactors only
    when GMRES needs more than ``max_krylov`` iterations.  Symbolic factorization is reused
    either way, as the pattern never changes.
    """

    def __init__(self, prefix: str = "fenics_hom_newton_", options: dict | None = None,
                 reuse: bool = False, max_krylov: int = 12, frozen: bool = False, comm=None):
        from petsc4py import PETSc

        opts = PETSc.Options()
        # Cholesky (LDL^T with pivoting) suits the symmetric, possibly indefinite, Hessian.
        defaults: dict[str, object] = {"pc_type": "cholesky",
                                       "pc_factor_mat_solver_type": "mumps"}
        if reuse:
            defaults.update({"ksp_type": "gmres", "ksp_rtol": 1e-11, "ksp_atol": 0.0,
                             "ksp_max_it": max_krylov, "ksp_gmres_restart": max_krylov})
        else:
            defaults["ksp_type"] = "preonly"
        merged = {**defaults, **(options or {})}
        if merged.get("pc_type") not in ("cholesky", "lu"):   # no factorization to configure
            merged.pop("pc_factor_mat_solver_type", None)
        for key, val in merged.items():
            opts[prefix + key] = val
        self.prefix = prefix
        self.ksp = PETSc.KSP().create(PETSc.COMM_SELF if comm is None else comm)
        self.ksp.setOptionsPrefix(prefix)
        self.ksp.setFromOptions()
        self.reuse = reuse
        self.frozen = frozen     # modified Newton: the caller decides when to refactor
        self._x: Any = None     # PETSc Vec, Vec, Mat once a solve has run
        self._b: Any = None
        self._M: Any = None
        self.factorizations = 0
        self.krylov_iterations = 0
        self.workspace_retries = 0   # factorizations redone with a larger MUMPS workspace

    def _factor(self, A):
        from petsc4py import PETSc

        if self._M is None:
            self._M = A.duplicate(copy=True)
        else:
            A.copy(self._M, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        self.ksp.setOperators(A, self._M)
        self.factorizations += 1

    def solve(self, A, b: np.ndarray) -> np.ndarray:
        from petsc4py import PETSc

        try:
            return self._solve(A, b)
        except PETSc.Error as exc:
            # e.g. MUMPS on a singular Hessian (under-integrated elements, a mechanism)
            self._M = None
            raise ConvergenceError(f"linear solve failed (PETSc error {exc.ierr}): the Hessian "
                                   "is singular or the factorization broke down", []) from None

    def factor(self, A) -> None:
        """Factor A now, whatever the refactor policy (an inertia count needs the current
        state's factorization); later resolve() calls use it."""
        self._factor(A)
        if self._b is None or self._b.getLocalSize() != A.getLocalSize()[0]:
            self._x, self._b = A.createVecs()
        self.ksp.setUp()
        while self._out_of_workspace():
            self._grow_workspace()
            self.ksp.setUp()

    def resolve(self, b: np.ndarray) -> np.ndarray:
        """Another right-hand side with the operators of the last solve (no refactoring)."""
        self._b.array[:] = b
        self._ksp_solve()
        return self._x.array.copy()

    def _ksp_solve(self) -> None:
        """ksp.solve, refactoring with a larger MUMPS workspace where MUMPS ran out of it."""
        self.ksp.solve(self._b, self._x)
        while self.ksp.getConvergedReason() < 0 and self._out_of_workspace():
            self._grow_workspace()
            self.ksp.solve(self._b, self._x)

    def _out_of_workspace(self) -> bool:
        """MUMPS's last factorization or solve ran out of a work array, and a retry is left."""
        return (self._mumps_infog(1) in MUMPS_WORKSPACE_ERRORS
                and self.workspace_retries < MAX_WORKSPACE_RETRIES)

    def _mumps_infog(self, i: int) -> int | None:
        """MUMPS's INFOG(i) of the last factorization (global over the ranks); None when the
        preconditioner is not a factorization by MUMPS (e.g. GAMG) or nothing was factored."""
        from petsc4py import PETSc

        pc = self.ksp.getPC()
        if pc.getType() not in ("cholesky", "lu"):
            return None
        try:
            return int(pc.getFactorMatrix().getMumpsInfog(i))
        except PETSc.Error:
            return None

    def _grow_workspace(self) -> None:
        """Double ICNTL(14) and redo analysis and factorization of the current operators.
        The KSP is reset because PETSc does not refactor an operator whose state it has seen
        (and a failed factorization keeps its too-small arrays); the next analysis sees the
        current, indefinite values, and later refactorizations keep the larger margin."""
        from petsc4py import PETSc

        A, P = self.ksp.getOperators()
        percent = max(40, 2 * int(self.ksp.getPC().getFactorMatrix().getMumpsIcntl(14)))
        PETSc.Options()[self.prefix + "mat_mumps_icntl_14"] = percent
        self.ksp.reset()
        self.ksp.setFromOptions()
        self.ksp.setOperators(A, P)
        self.workspace_retries += 1
        self.factorizations += 1

    def negative_pivots(self) -> int | None:
        """Negative pivots of the last LDL^T factorization (MUMPS INFOG(12)); None when the
        solver has no factorization to ask (an iterative solver such as GAMG)."""
        return self._mumps_infog(12)

    @property
    def has_factor(self) -> bool:
        return self._M is not None

    def _solve(self, A, b: np.ndarray) -> np.ndarray:
        if self.frozen:
            if A is not None:
                self._factor(A)
            if self._b is None or self._b.getLocalSize() != len(b):
                self._x, self._b = self._M.createVecs()
            self._b.array[:] = b
            self._ksp_solve()
            return self._x.array.copy()
        if self._b is None or self._b.getLocalSize() != len(b):
            self._x, self._b = A.createVecs()
        self._b.array[:] = b
        if not self.reuse:
            self.ksp.setOperators(A)
            self.factorizations += 1
        elif self._M is None:
            self._factor(A)
        else:
            self.ksp.setOperators(A, self._M)
        self._ksp_solve()
        if self.reuse:
            self.krylov_iterations += self.ksp.getIterationNumber()
            if self.ksp.getConvergedReason() < 0:   # stale factorization: refresh once
                self._factor(A)
                self._ksp_solve()
                self.krylov_iterations += self.ksp.getIterationNumber()
        if self.ksp.getConvergedReason() < 0:
            raise ConvergenceError(f"linear solve failed (reason {self.ksp.getConvergedReason()}"
                                   f"{self._mumps_status()})", [])
        return self._x.array.copy()

    def _mumps_status(self) -> str:
        """MUMPS's own error code (INFOG(1), INFOG(2): e.g. -9 workspace too small, -10
        numerically singular), when MUMPS factored."""
        code = self._mumps_infog(1)
        if code is None:
            return ""
        return f"; MUMPS INFOG(1) = {code}, INFOG(2) = {self._mumps_infog(2)}"


def newton(problem, x0: np.ndarray, ref: float, *, rtol: float = 1e-9, max_iterations: int = 30,
           linear: Linear, verbose: bool = False, label: str = "",
           minimize: bool = False) -> NewtonResult:
    """minimize=True (macro scenes, which seek stable equilibria): where the factorization
    shows negative pivots (an indefinite Hessian: e.g. the flat state of a sheet past its
    bifurcation, a saddle that plain Newton converges to), the Hessian is shifted by
    sigma I until it is positive definite, so the step descends towards a minimum; at a
    stable state no shift is needed and convergence is quadratic.  When shifted steps stall
    (the energy falls by less than 1e-4 over five of them) plain Newton takes over: a fitted
    network energy that is slightly non-convex at its equilibrium would otherwise keep the
    shift on (measured: the plate's default moment network stalled at a relative residual of
    1e-3), while leaving a flat saddle releases energy quickly.  A plain step on an indefinite
    Hessian may climb (it is accepted when the residual falls); where MAX_CLIMBING such steps
    in a row raise the energy without cutting the residual tenfold, Newton is creeping
    towards a saddle, not converging to it, and fails with that message so the caller can cut
    its load step (measured on the 6 cm structured patch: 53 climbing steps of 1/32 to 1/512,
    the residual down by 13 %, until the iteration limit; the halved step then converged to
    a minimum in 3 + 7 iterations).  Otherwise (cells) a climbing step is judged by the
    residual."""
    t = {"assemble": 0.0, "hessian": 0.0, "solve": 0.0, "line_search": 0.0}
    # a distributed problem (x = this rank's share) supplies its global dot product
    dot = getattr(problem, "dot", None) or (lambda a, b: float(a @ b))

    def norm(a):
        return float(np.sqrt(dot(a, a)))

    x = np.array(x0, float)
    tic = time.perf_counter()
    problem.update(x)
    g = problem.gradient()
    e = problem.energy()
    t["assemble"] += time.perf_counter() - tic
    hist = [norm(g)]
    scale = ref if ref > 0 else hist[0]

    def log(msg):
        if verbose:
            print(f"  newton{(' ' + label) if label else ''}: {msg}", file=sys.stderr)

    def fail(msg):
        raise ConvergenceError(f"Newton did not converge{(' at ' + label) if label else ''}: "
                               f"{msg}; residual history {['%.3e' % h for h in hist]}", hist)

    if not (np.isfinite(e) and np.isfinite(hist[0])):
        fail("energy or residual is not finite at the initial guess")
    log(f"it 0 |r| = {hist[0]:.3e} (rel {hist[0] / scale if scale else 0:.2e})")
    frozen = getattr(linear, "frozen", False)
    limit = 10 * max_iterations if frozen else max_iterations
    shifts = _ShiftPolicy() if minimize else None
    # the minimizing Newton judges each step by the current Hessian's inertia: a factorization
    # kept from elsewhere (modified Newton) would carry the wrong one
    refresh = not frozen or not linear.has_factor or minimize
    it = 0
    stalled = 0      # consecutive fresh-Hessian iterations that did not halve the residual
    climbing = 0     # consecutive plain steps that raised the energy
    while True:
        if hist[-1] <= rtol * scale:
            break
        # round-off floor: full Newton steps no longer reduce a residual that is already
        # within 100 rtol (sums of many element terms carry ~1e-16 of their size each;
        # measured on rod cells: floors of 1.3e-8 relative at 0.25 mm segments)
        if stalled >= 3 and hist[-1] <= 100 * rtol * scale:
            log(f"stopped at the round-off floor, relative residual {hist[-1] / scale:.2e}")
            break
        if it >= limit:
            fail(f"{limit} iterations reached, relative residual "
                 f"{hist[-1] / scale:.3e} > rtol {rtol:g}")
        it += 1
        fresh = refresh
        tic = time.perf_counter()
        A = problem.hessian() if refresh else None
        t["hessian"] += time.perf_counter() - tic
        tic = time.perf_counter()
        dx = linear.solve(A, -g)
        shifted = False
        if shifts is not None and A is not None:
            try:
                dx, shifted = shifts.step(linear, A, -g, dx, e, log)
            except ConvergenceError as exc:     # no shift made it definite: say where
                fail(str(exc))
        t["solve"] += time.perf_counter() - tic
        refresh = not frozen or (shifts is not None and shifts.on)
        if not np.isfinite(dot(dx, dx)):
            fail(f"the linear solve gave a non-finite step at iteration {it} (singular Hessian?)")
        tic = time.perf_counter()
        accepted, xn, en, alpha = _line_search(problem, x, dx, e, dot(g, dx), hist[-1], norm,
                                               log, fail, it, expand=shifted)
        t["line_search"] += time.perf_counter() - tic
        if not accepted and not fresh:       # a stale factorization: refactor and retry
            problem.update(x)
            refresh = True
            continue
        if not accepted:
            problem.update(x)
            fail(f"line search found no acceptable step at iteration {it}")
        rose = en > e
        x, e = xn, en
        tic = time.perf_counter()
        g = problem.gradient()
        t["assemble"] += time.perf_counter() - tic
        hist.append(norm(g))
        if not np.isfinite(hist[-1]):
            fail(f"residual is not finite after iteration {it}")
        climbing = climbing + 1 if (shifts is not None and rose and not shifted) else 0
        # the residual before the first of them: hist[-1 - climbing]
        if climbing >= MAX_CLIMBING and hist[-1] > 0.1 * hist[-1 - climbing]:
            fail(f"{MAX_CLIMBING} steps in a row raised the energy while the residual fell "
                 f"only from {hist[-1 - climbing]:.3e} to {hist[-1]:.3e}: creeping towards a "
                 "saddle, not a minimum")
        stalled = stalled + 1 if (fresh and hist[-1] > 0.5 * hist[-2]) else 0
        if frozen and hist[-1] > 0.2 * hist[-2]:   # slow contraction: refactor next time
            refresh = True
        log(f"it {it} |r| = {hist[-1]:.3e} (rel {hist[-1] / scale:.2e}) step {alpha:g} "
            f"energy {e:.9e}")
    return NewtonResult(x, it, hist[-1], hist[-1] / scale if scale else 0.0, hist, t)


class _ShiftPolicy:
    """The minimizing Newton's shifts: each fresh Hessian that is indefinite is shifted to
    positive definite (_stabilized) until shifted steps stall (the energy down by < 1e-4 of
    |e| over five of them) or MAX_SHIFTED were taken; plain Newton then finishes (see
    newton's docstring for why)."""

    def __init__(self):
        self.on, self.energies = True, []

    def step(self, linear, A, b, dx, e, log):
        """(step, whether it was shifted) for the Hessian A and right-hand side b."""
        if not self.on:
            return dx, False
        dx, shifted = _stabilized(linear, A, b, dx, log)
        if shifted:
            self.energies.append(e)
            stall = (len(self.energies) > 5
                     and self.energies[-6] - e < 1e-4 * max(abs(e), 1e-300))
            self.on = not stall and len(self.energies) < MAX_SHIFTED
        return dx, shifted


def _line_search(problem, x, dx, e, slope, residual, norm, log, fail, it, expand=False):
    """Backtracking on x + alpha dx from alpha = 1 (or the largest collision-free fraction):
    a descent direction is accepted on the energy's Armijo condition (or when the change is
    below round-off), a climbing one (indefinite Hessian: e.g. buckling) when the residual
    falls.  A non-finite energy (a network or a barrier outside its domain) is never
    accepted.  expand (a step of the shifted Hessian): a full step is doubled while the
    energy keeps falling (see _expanded).  Returns (accepted, x_new, e_new, alpha); the
    problem is left at x_new."""
    alpha = 1.0
    # contact: continuous collision detection bounds the step, so no iterate penetrates
    bound = getattr(problem, "max_step", None)
    if bound is not None:
        frac = bound(x, dx)
        if frac < 1.0:
            if frac <= 1e-12:
                fail(f"no collision-free step at iteration {it} (contact)")
            alpha = 0.9 * frac
            log(f"step bounded by collision detection to {alpha:.3g}")
    descent = slope < 0
    xn, en = x, e
    for _ in range(12):
        xn = x + alpha * dx
        problem.update(xn)
        en = problem.energy()
        if np.isfinite(en):
            # below round-off: both the predicted and the actual change (an energy that
            # rises by more, e.g. a barrier met inside a tiny step, is not round-off)
            floor = 1e-12 * max(abs(e), abs(en), 1e-300)
            roundoff = abs(slope) * alpha <= floor and en - e <= 100 * floor
            if descent and (en <= e + 1e-4 * alpha * slope or roundoff):
                if expand and alpha == 1.0 and not roundoff:
                    return (True, *_expanded(problem, x, dx, en, bound, log))
                return True, xn, en, alpha
            if not descent and norm(problem.gradient()) < residual:   # False for NaN
                return True, xn, en, alpha
        alpha *= 0.5
    return False, xn, en, alpha


def _expanded(problem, x, dx, e1, bound, log, max_doublings: int = 6):
    """The full shifted step, doubled while the energy keeps falling.  Where the Hessian has
    small negative eigenvalues (a slow instability: e.g. stiff scales turning on a soft
    substrate) the smallest positive-definite shift makes the step short along them, and
    the iterate creeps down the valley a fixed distance per factorization (measured: 60
    iterations, energy 8.2e-5 -> 5.4e-5 J, residual not falling); each doubling costs an
    energy evaluation, not a factorization.  Newton with a modified Hessian plus the
    expansion phase of a step-length search (Nocedal & Wright, Numerical Optimization, 2nd
    ed., Sec. 3.4 and 3.5): the best energy seen is kept, and no doubling leaves the
    collision-free range."""
    alpha, e = 1.0, e1
    for _ in range(max_doublings):
        if bound is not None and bound(x + alpha * dx, alpha * dx) < 1.0:
            break       # the doubled step would bring scales into contact range
        problem.update(x + 2 * alpha * dx)
        et = problem.energy()
        if not (np.isfinite(et) and et < e):
            break
        alpha, e = 2 * alpha, et
    if alpha > 1.0:
        log(f"shifted step expanded to {alpha:g}")
    xn = x + alpha * dx
    problem.update(xn)
    return xn, e, alpha


def _curvature(A, dx: np.ndarray) -> float:
    """dx . A dx (a global dot product for distributed operators)."""
    v = A.createVecRight()
    v.array[:] = dx
    w = A.createVecLeft()
    A.mult(v, w)
    out = float(v.dot(w))
    v.destroy()
    w.destroy()
    return out


def _indefinite(linear, A, dx: np.ndarray):
    """Evidence that the (shifted) Hessian is indefinite: MUMPS's negative-pivot count of the
    LDL^T factorization when there is one; otherwise (an iterative solver) negative curvature
    along the step, dx . A dx <= 0 -- a necessary sign only, as an indefinite Hessian can
    still curve upwards along one direction."""
    neg = linear.negative_pivots()
    if neg is not None:
        return neg
    return "negative curvature along the step" if _curvature(A, dx) <= 0 else 0


def _stabilized(linear, A, b, dx, log, max_shifts: int = 30):
    """The step of the Hessian shifted to positive definite (see _indefinite)."""
    neg = _indefinite(linear, A, dx)
    if not neg:
        return dx, False
    diag = A.getDiagonal()
    scale = diag.norm(1) / max(diag.getSize(), 1)   # mean |H_ii|
    diag.destroy()
    # start from half the last shift that worked (neighbouring iterates need similar shifts)
    # and grow it tenfold: each try is a factorization
    sigma, total = max(1e-4 * scale, 0.5 * getattr(linear, "last_shift", 0.0)), 0.0
    for _ in range(max_shifts):
        A.shift(sigma - total)
        total = sigma
        dx = linear.solve(A, b)
        left = _indefinite(linear, A, dx)
        if not left:
            log(f"indefinite Hessian ({neg}{' negative pivots' if isinstance(neg, int) else ''})"
                f": shifted by {total:.3g}")
            linear.last_shift = total
            return dx, True
        sigma *= 10.0
    raise ConvergenceError(f"Hessian still indefinite after a shift of {total:.3g}", [])
