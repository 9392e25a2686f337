r"""Macro-scale thin sheet: a Kirchhoff-Love shell on a flat triangle mesh (P2 displacement,
C0 interior penalty), assembled from the effects a scene declares and nothing else.

Kinematics (x = X + u, X = (X1, X2, 0)): tangents t_a = e_a + u_,a, normal n = t1 x t2/|.|,
Green strain eps = sym(H) + 1/2 H^T H (in-plane block), curvature kappa_ab = -n . u_,ab
(forms/shell.py with k = 0; kappa > 0 bends towards -z, as the probe).  The energy of the
declared effects is macro/energy.py's; undeclared ones are not built, compiled or assembled,
and without the membrane effect the sheet is in-plane rigid: its in-plane dofs are dropped.
Network energies are evaluated exactly at the quadrature points, so Newton converges
quadratically (tests/test_macro.py).
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from ..solve import ConvergenceError, LUSolver, newton
from .energy import SheetEnergy


class DirichletProblem:
    """newton()'s protocol for a field u with fixed dofs: u = load * u_bc, u[free] = x.
    Subclasses set u, free, u_bc, X, scene, forms (energy, residual, Jacobian), lu, verbose
    and a mid-surface mask, and may override the hooks."""

    _IS = _A = None
    mid_mask = slice(None)

    def set_load(self, lam: float):
        self._load = lam

    @property
    def load(self) -> float:
        return getattr(self, "_load", 0.0)

    def _after_update(self):
        pass

    def _before_hessian(self):
        pass

    def update(self, x):
        self.u.x.array[:] = self.load * self.u_bc
        self.u.x.array[self.free] = x
        self.u.x.scatter_forward()
        self._after_update()

    def energy(self):
        from dolfinx import fem

        return float(fem.assemble_scalar(self.forms[0]))

    def gradient(self):
        from dolfinx.fem.petsc import assemble_vector

        b = assemble_vector(self.forms[1])
        g = b.array[self.free].copy()
        b.destroy()
        return g

    def hessian(self):
        from dolfinx.fem.petsc import assemble_matrix
        from petsc4py import PETSc

        self._before_hessian()
        A = assemble_matrix(self.forms[2])
        A.assemble()
        if self._IS is None:
            self._IS = PETSc.IS().createGeneral(self.free, comm=PETSc.COMM_SELF)
        Af = A.createSubMatrix(self._IS, self._IS)
        A.destroy()
        if self._A is not None:
            self._A.destroy()
        self._A = Af
        return Af

    def initial_guess(self):
        """Zero, plus the scene's imperfection: a sin(pi x / Lx) bump of u3."""
        u = np.zeros((len(self.X), 3))
        u[:, 2] = self.scene.imperfection * np.sin(np.pi * self.X[:, 0] / self.scene.size[0])
        return u.ravel()[self.free]

    def mid_surface(self):
        """Deformed positions of the mid-surface dof points (n, 3)."""
        return (self.X + self.u.x.array.reshape(-1, 3))[self.mid_mask]

    def solve(self, x0=None, log=None, on_step=None):
        return step_loads(self, x0, log=log, on_step=on_step)


class Sheet(DirichletProblem):
    """Build once per scene; ``solve()`` runs load steps with cutting."""

    def __init__(self, scene, *, verbose: bool = False, comm=None):
        import dolfinx.mesh
        import ufl
        from dolfinx import default_scalar_type, fem
        from mpi4py import MPI

        tic = time.perf_counter()
        self.scene, self.verbose = scene, verbose
        comm = MPI.COMM_SELF if comm is None else comm
        Lx, Ly = scene.size
        nx, ny = (max(1, math.ceil(L / scene.mesh_size)) for L in (Lx, Ly))
        self.mesh = mesh = dolfinx.mesh.create_rectangle(
            comm, [[0.0, 0.0], [Lx, Ly]], [nx, ny], dolfinx.mesh.CellType.triangle,
            diagonal=dolfinx.mesh.DiagonalType.crossed)
        self.V = V = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
        self.u = u = fem.Function(V, name="u")
        v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
        mat, eff = scene.material, set(scene.effects)
        self.load_factor = fem.Constant(mesh, default_scalar_type(0.0))
        self.model = SheetEnergy(mesh, u, u, v, du, mat, eff, scene.gravity, self.load_factor)
        self.terms, self.network = self.model.terms, self.model.network
        Pi, R, J = self.model.Pi, self.model.R, self.model.J
        self.forms = [fem.form(f) for f in (Pi, R, J)]
        self.free = self._free_dofs(eff)
        self.setup_time = time.perf_counter() - tic
        self.lu = LUSolver(prefix=f"fenics_hom_sheet_{id(self)}_")

    # --------------------------------------------------------------- dofs and constraints
    def _free_dofs(self, eff):
        X = self.V.tabulate_dof_coordinates()
        n = len(X)
        fixed = np.zeros((n, 3), bool)
        Lx, Ly = self.scene.size
        tol = 1e-9 * max(Lx, Ly)
        on = {"left": np.abs(X[:, 0]) < tol, "right": np.abs(X[:, 0] - Lx) < tol,
              "bottom": np.abs(X[:, 1]) < tol, "top": np.abs(X[:, 1] - Ly) < tol}
        for edge in self.scene.pinned:
            fixed[on[edge]] = True
        # prescribed values of the fixed dofs per unit load factor (the moving edges)
        self.u_bc = np.zeros((n, 3))
        self.u_bc[on["left"], 0] = 0.5 * self.scene.compression
        self.u_bc[on["right"], 0] = -0.5 * self.scene.compression
        self.u_bc[~fixed] = 0.0
        self.u_bc = self.u_bc.ravel()
        self.X = X
        if "membrane" not in eff:       # in-plane rigid: the in-plane dofs are not unknowns
            fixed[:, :2] = True
        return np.flatnonzero(~fixed.ravel()).astype(np.int32)

    # hooks of DirichletProblem: the load factor is a fem.Constant, the network follows u
    def set_load(self, lam: float):
        self.load_factor.value = lam

    @property
    def load(self) -> float:
        return float(self.load_factor.value)

    def _after_update(self):
        if self.network is not None:
            self.model.update_network()

    def _before_hessian(self):
        if self.network is not None:
            self.model.update_network(hessian=True)

    def displacement_at(self, points):
        """u at points (n, 2) (serial; via dolfinx geometry search)."""
        import dolfinx.geometry as geo

        pts = np.zeros((len(points), 3))
        pts[:, :2] = points
        tree = geo.bb_tree(self.mesh, 2)
        cand = geo.compute_collisions_points(tree, pts)
        cells = geo.compute_colliding_cells(self.mesh, cand, pts)
        idx = [cells.links(i)[0] for i in range(len(pts))]
        return self.u.eval(pts, np.array(idx, np.int32)).reshape(len(pts), 3)


def step_loads(problem, x0=None, log=None, on_step=None):
    """Ramp the load factor 0 -> 1 in scene.steps steps; a failed step is halved and retried
    (down to scene.min_step), never skipped.  Returns the list of step records.  problem:
    Sheet or NativePlate (newton()'s protocol plus scene, set_load, initial_guess)."""
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    sc = problem.scene
    x = problem.initial_guess() if x0 is None else np.asarray(x0, float)
    lam, dlam, records = 0.0, 1.0 / max(1, sc.steps), []
    model = getattr(problem, "model", None)
    while lam < 1.0 - 1e-12:
        trial = min(1.0, lam + dlam)
        problem.set_load(trial)
        problem.update(np.zeros_like(x))   # residual scale: the whole load at this factor,
        ref = float(np.linalg.norm(problem.gradient())) or 1.0   # not just its increment
        tic = time.perf_counter()
        try:
            res = newton(problem, x, ref, rtol=sc.rtol, max_iterations=sc.max_iterations,
                         linear=problem.lu, verbose=problem.verbose, label=f"load {trial:.4g}")
        except ConvergenceError as exc:
            dlam *= 0.5
            log(f"step to load factor {trial:.4g} failed ({exc}); cut to {dlam:.4g}")
            if dlam < sc.min_step:
                raise ConvergenceError(
                    f"{sc.source}: load step to {trial:.4g} failed even at the smallest "
                    f"step {sc.min_step:g}: {exc}", getattr(exc, "history", [])) from None
            continue
        x, lam = res.x, trial
        problem.update(x)
        rec = {"load_factor": lam, "newton_iterations": res.iterations,
               "residual_history": res.history, "wall_time_s": time.perf_counter() - tic,
               "energy": problem.energy()}
        records.append(rec)
        if on_step is not None:
            on_step(rec)
        log(f"load {lam:.4g}: {res.iterations} Newton iterations, residual "
            f"{res.relative_residual:.2e}")
        if model is not None and model.max_curvature_seen > model.trained_range:
            log(f"warning: curvature {model.max_curvature_seen:.3g} 1/m beyond the "
                f"network's training range ({model.trained_range:g} 1/m)")
    problem.x = x
    return records
