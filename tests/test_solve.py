"""The Newton driver (fenics_hom/solve.py) on small closed-form problems."""
from __future__ import annotations

import numpy as np
import pytest


class DoubleWell:
    """E(x) = sum(x^4/4 - x^2/2): minima at x_i = +-1, a maximum at 0 (Hessian -I there).
    Plain Newton from x = 0.1 converges to the maximum (the nearest root of x^3 - x)."""

    def __init__(self, n=4):
        from petsc4py import PETSc

        self.A = PETSc.Mat().createAIJ((n, n), nnz=1, comm=PETSc.COMM_SELF)
        self.A.setUp()
        self.x = np.zeros(n)

    def update(self, x):
        self.x = np.array(x, float)

    def energy(self):
        return float(np.sum(self.x**4 / 4 - self.x**2 / 2))

    def gradient(self):
        return self.x**3 - self.x

    def hessian(self):
        n = len(self.x)
        self.A.zeroEntries()
        for i in range(n):
            self.A.setValue(i, i, 3 * self.x[i] ** 2 - 1)
        self.A.assemble()
        return self.A


@pytest.mark.parametrize("options", [{}, {"ksp_type": "gmres", "ksp_rtol": 1e-12,
                                          "pc_type": "jacobi"}],
                         ids=["mumps", "iterative"])
def test_minimizing_newton_leaves_a_maximum_with_any_linear_solver(options):
    """minimize=True must find a minimum also when the linear solver reports no inertia (an
    iterative solver, as the native sheet's GAMG): indefiniteness is then detected by the
    step's curvature.  Before, only MUMPS's negative-pivot count was asked, so an iterative
    solver never shifted and Newton converged to the maximum."""
    from fenics_hom.solve import LinearSolver, newton

    p = DoubleWell()
    lin = LinearSolver(prefix=f"test_dw_{len(options)}_", options=options)
    res = newton(p, np.full(4, 0.1), 1.0, rtol=1e-10, max_iterations=60, linear=lin,
                 minimize=True)
    assert np.allclose(np.abs(res.x), 1.0, atol=1e-8)
    plain = newton(DoubleWell(), np.full(4, 0.1), 1.0, rtol=1e-10, max_iterations=60,
                   linear=LinearSolver(prefix=f"test_dw_plain_{len(options)}_", options=options))
    assert np.allclose(plain.x, 0.0, atol=1e-8)      # the maximum: why minimize exists


class SlowValley(DoubleWell):
    """E(x, y) = eps (x^4/4 - x^2/2) + K y^2 / 2 with K >> eps: a stiff dof beside a soft
    one that is unstable at x = 0 (Hessian -eps there), minima at x = +-1.  The smallest
    shift that the driver tries (1e-4 of the mean diagonal, ~K/2) is far above eps, so each
    shifted step moves x by a factor of only ~(1 + 2 eps / (1e-4 K)): the same creep as stiff
    scales turning on a soft substrate."""

    eps, K = 1.0, 1.0e6

    def __init__(self):
        super().__init__(n=2)

    def energy(self):
        x, y = self.x
        return float(self.eps * (x**4 / 4 - x**2 / 2) + self.K * y**2 / 2)

    def gradient(self):
        x, y = self.x
        return np.array([self.eps * (x**3 - x), self.K * y])

    def hessian(self):
        x, _ = self.x
        self.A.zeroEntries()
        self.A.setValue(0, 0, self.eps * (3 * x**2 - 1))
        self.A.setValue(1, 1, self.K)
        self.A.assemble()
        return self.A


def test_shifted_steps_are_expanded_along_a_slow_instability():
    """Shifted Newton creeps down a valley of small negative curvature (~2 % a factorization
    at the rate above, ~230 iterations from x = 0.01 to 1); doubling the full shifted step
    while the energy falls reaches the minimum in tens.  Measured without the doubling: the
    60 shifted steps allowed end near x = 0.03 and plain Newton then converges to the
    maximum x = 0 (62 iterations)."""
    from fenics_hom.solve import LinearSolver, newton

    p = SlowValley()
    res = newton(p, np.array([0.01, 1e-3]), 1.0, rtol=1e-10, max_iterations=30,
                 linear=LinearSolver(prefix="test_valley_"), minimize=True)
    assert abs(abs(res.x[0]) - 1.0) < 1e-8 and abs(res.x[1]) < 1e-12
    assert res.iterations <= 25


class ConcaveCusp(DoubleWell):
    """E(x) = -|x|^(1 + p) / (1 + p), p = 0.1: a maximum at 0, concave everywhere.  Newton's
    step there is -x / p, ten times too long: the line search accepts 1/8 of it (x -> -x/4,
    the residual |x|^p down by 13 %, the energy up), so plain Newton creeps towards the
    maximum, about 170 such steps from x = 1 to a relative residual of 1e-10."""

    p = 0.1

    def __init__(self):
        super().__init__(n=1)

    def energy(self):
        return float(-np.sum(np.abs(self.x) ** (1 + self.p)) / (1 + self.p))

    def gradient(self):
        return -np.sign(self.x) * np.abs(self.x) ** self.p

    def hessian(self):
        self.A.zeroEntries()
        self.A.setValue(0, 0, -self.p * abs(self.x[0]) ** (self.p - 1))
        self.A.assemble()
        return self.A


def test_minimizing_newton_fails_fast_when_plain_steps_creep_towards_a_saddle(monkeypatch):
    """Once the shifts are off (here after one shifted step), plain Newton on an indefinite
    Hessian climbs.  Creeping towards the maximum, it used to spend the whole iteration
    limit (60); now it fails after MAX_CLIMBING rising steps that did not cut the residual
    tenfold, and says why, so a load-stepping caller cuts its step early."""
    import fenics_hom.solve as solve

    monkeypatch.setattr(solve, "MAX_SHIFTED", 1)
    with pytest.raises(solve.ConvergenceError, match="creeping towards a saddle") as err:
        solve.newton(ConcaveCusp(), np.array([1.0]), 1.0, rtol=1e-10, max_iterations=60,
                     linear=solve.LinearSolver(prefix="test_cusp_"), minimize=True)
    assert len(err.value.history) <= 2 + solve.MAX_CLIMBING + 1


def _grid_matrix(m, diagonal, coupling):
    """A symmetric matrix with the pattern of the 5-point stencil on an m x m grid."""
    from petsc4py import PETSc

    n = m * m
    A = PETSc.Mat().createAIJ((n, n), nnz=5, comm=PETSc.COMM_SELF)
    fill_grid_matrix(A, m, diagonal, coupling)
    return A


def fill_grid_matrix(A, m, diagonal, coupling):
    A.zeroEntries()
    for i in range(m):
        for j in range(m):
            r = i * m + j
            A.setValue(r, r, diagonal[r])
            for c in ([(i + 1) * m + j] if i + 1 < m else []) + ([r + 1] if j + 1 < m else []):
                A.setValue(r, c, coupling[r])
                A.setValue(c, r, coupling[r])
    A.assemble()


def test_linear_solver_refactors_when_delayed_pivots_exhaust_the_mumps_workspace():
    """The analysis of a positive definite Hessian sizes MUMPS's workspace without delayed
    pivots; the same pattern turned strongly indefinite (a buckling sheet, symbolic
    factorization reused) needs more (INFOG(1) = -9).  The solver must refactor with a larger
    ICNTL(14) and return the solution, not fail the Newton step."""
    from fenics_hom.solve import LinearSolver

    m = 50
    n = m * m
    rng = np.random.default_rng(0)
    A = _grid_matrix(m, np.full(n, 4.0), np.full(n, -1.0))
    # no margin on the estimate, so the first indefinite factorization runs out of workspace
    solver = LinearSolver(prefix="test_mumps_workspace_", options={"mat_mumps_icntl_14": 0})
    b = rng.standard_normal(n)
    solver.solve(A, b)
    assert solver.workspace_retries == 0
    fill_grid_matrix(A, m, 1e-8 * rng.standard_normal(n), 1.0 + rng.random(n))
    x = solver.solve(A, b)
    assert solver.workspace_retries >= 1
    y = A.createVecLeft()
    xv = A.createVecRight()
    xv.array[:] = x
    A.mult(xv, y)
    assert np.linalg.norm(y.array - b) <= 1e-8 * np.linalg.norm(b)
    assert solver.negative_pivots() > n // 10      # it did factor the indefinite matrix


DISTRIBUTED_WORKSPACE = """
import json
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc
from fenics_hom.solve import LinearSolver

comm = MPI.COMM_WORLD
m = 50
n = m * m
A = PETSc.Mat().createAIJ((n, n), nnz=(5, 4), comm=comm)
A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
lo, hi = A.getOwnershipRange()


def fill(diagonal, coupling):
    A.zeroEntries()
    for r in range(lo, hi):
        i, j = divmod(r, m)
        A.setValue(r, r, diagonal[r])
        for c in [r - m, r + m] + ([r - 1] if j > 0 else []) + ([r + 1] if j + 1 < m else []):
            if 0 <= c < n:
                a, b = min(r, c), max(r, c)
                A.setValue(r, c, coupling[a] if b == a + m else coupling[a] * 0.5 + 0.5)
    A.assemble()


rng = np.random.default_rng(0)
fill(np.full(n, 4.0), np.full(n, -1.0))
solver = LinearSolver(prefix="test_mumps_workspace_mpi_", options={"mat_mumps_icntl_14": 0},
                      comm=comm)
b = rng.standard_normal(n)[lo:hi]
solver.solve(A, b)
first = solver.workspace_retries
fill(1e-8 * rng.standard_normal(n), 1.0 + rng.random(n))
x = solver.solve(A, b)
xv, y = A.createVecs()
xv.array[:] = x
A.mult(xv, y)
res = comm.allreduce(float(np.sum((y.array - b) ** 2)))
nb = comm.allreduce(float(np.sum(b ** 2)))
if comm.rank == 0:
    print("RESULT " + json.dumps({"first": first, "retries": solver.workspace_retries,
                                  "relres": (res / nb) ** 0.5,
                                  "neg": solver.negative_pivots()}))
"""


def test_linear_solver_grows_the_mumps_workspace_on_two_ranks():
    """The same recovery with the matrix distributed (the native samples' solves): MUMPS's
    INFOG is global, so both ranks refactor together and the step is solved."""
    from .mpi import run_result

    out = run_result(DISTRIBUTED_WORKSPACE, 2)
    assert out["first"] == 0 and out["retries"] >= 1
    assert out["relres"] < 1e-8
    assert out["neg"] > 50 * 50 // 10
