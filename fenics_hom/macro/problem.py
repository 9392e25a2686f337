"""What every macro-scale problem shares, sheet and native sample alike: newton()'s protocol
for a field with fixed dofs on the scene's pinned edges (DirichletProblem), the load stepping
with cuts (step_loads) and the compression scenes' lateral nudge (perturbation_load).

Kept apart from the sheet's energy (macro/energy.py, macro/sheet.py) so that the native samples
(macro/native.py), which use only this, do not depend on the homogenized sheet's code: a
change to the sheet leaves the cached native runs current (experiments/cache.py).
"""
from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

from ..solve import ConvergenceError, newton


def perturbation_load(mesh, q, Lx):
    """q sin(pi x / Lx) (Pa) as a UFL expression: the compression scenes' lateral nudge."""
    import ufl

    x = ufl.SpatialCoordinate(mesh)
    return q * ufl.sin(ufl.pi * x[0] / Lx)


class DirichletProblem:
    """newton()'s protocol for a field u with fixed dofs: u = load * u_bc, u[free] = x.
    Subclasses set u, V, u_bc, X, scene, forms (energy, residual, Jacobian), lu, verbose and a
    mid-surface mask, call _set_free(fixed), and may override the hooks.

    Distributed meshes: x is this rank's share (its owned free dofs); energies and dot products
    are summed over the ranks, the Hessian is the distributed submatrix of the free dofs."""

    _IS = _A = _full = None
    fixed_pattern = True   # the Hessian's nonzeros never change (contact's barrier adds some)
    scene: Any                  # set by the subclass
    X: np.ndarray               # dof coordinates (n, 3)
    mid_mask = slice(None)
    block = 3          # unknowns per node, the displacement first (rods: 6)

    def _set_free(self, fixed):
        """fixed: (local dof blocks, block) bool.  Free = owned and not fixed."""
        imap = self.V.dofmap.index_map
        fixed = np.array(fixed, bool, copy=True)
        fixed[imap.size_local:] = True            # ghosts belong to their owners' share
        self.free = np.flatnonzero(~fixed.ravel()).astype(np.int32)
        self._global_free = (self.free + self.block * imap.local_range[0]).astype(np.int32)
        self.comm = self.V.mesh.comm
        # the first free dof of this rank in the free-dof submatrix's numbering
        self.free_offset = int(self.comm.exscan(len(self.free)) or 0)

    def _support_on(self, mid):
        """A native sample held at its dof points `mid` (its mid-plane) along the pinned
        edges, or at every point of the footprint when the scene holds one (pinned_depth: a
        clamp, as the sheet's held area): the free dofs and the mid-surface mask; a sample no
        edge holds is refused."""
        support = mid if self.scene.pinned_depth is None else np.ones(len(self.X), bool)
        fixed = self._pin_edges(self.X, support)
        if not self.V.mesh.comm.allreduce(int(fixed.sum())):
            raise ValueError("native sample: no pinned edge, the sample floats")
        self._set_free(fixed)
        self.mid_mask = mid

    def _pin_edges(self, X, support):
        """Fixed dofs (n, block) of the scene's pinned edges at the dof points in `support`
        (all of them for the sheet, the mid-plane for solids), and self.u_bc: their prescribed
        values per unit load factor (the left and right edges move together by
        scene.compression, each by half).  Only the displacement is held: rotations (rods)
        stay free, as the edges of a sheet are free to rotate."""
        Lx, Ly = self.scene.size
        tol = 1e-9 * max(Lx, Ly)
        # scene.pinned_span: only the middle of each edge (the points within half of it of
        # the edge's midpoint) is held
        half = 0.5 * (self.scene.pinned_span or 2 * max(Lx, Ly)) + tol
        across_x = np.abs(X[:, 1] - 0.5 * Ly) <= half
        across_y = np.abs(X[:, 0] - 0.5 * Lx) <= half
        # scene.pinned_depth: the points within that distance of the edge (a footprint)
        depth = (self.scene.pinned_depth or 0.0) + tol
        on = {"left": (X[:, 0] < depth) & across_x,
              "right": (X[:, 0] > Lx - depth) & across_x,
              "bottom": (X[:, 1] < depth) & across_y,
              "top": (X[:, 1] > Ly - depth) & across_y}
        fixed = np.zeros((len(X), self.block), bool)
        for edge in self.scene.pinned:
            fixed[on[edge] & support, :3] = True
        u_bc = np.zeros((len(X), self.block))
        u_bc[on["left"] & support, 0] = 0.5 * self.scene.compression
        u_bc[on["right"] & support, 0] = -0.5 * self.scene.compression
        u_bc[~fixed] = 0.0
        self.u_bc = u_bc.ravel()
        return fixed

    def dot(self, a, b) -> float:
        return float(self.comm.allreduce(float(np.dot(a, b))))

    def n_unknowns(self) -> int:
        return int(self.comm.allreduce(len(self.free)))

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

        return float(self.comm.allreduce(fem.assemble_scalar(self.forms[0])))

    def gradient(self):
        from petsc4py import PETSc

        from dolfinx.fem.petsc import assemble_vector

        b = assemble_vector(self.forms[1])
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        g = b.array[self.free].copy()
        b.destroy()
        return g

    def hessian(self):
        """The free dofs' Hessian.  The full matrix is assembled into one matrix kept for the
        run, and while the pattern is fixed the free block is extracted into the same matrix
        every time, so the factorization keeps its symbolic phase (ordering and analysis),
        which PETSc redoes for every new matrix object: on the tiled shells' 330,000 unknowns
        that phase alone took about 20 s an iteration."""
        from petsc4py import PETSc

        from dolfinx.fem.petsc import assemble_matrix, create_matrix

        self._before_hessian()
        if self._full is None:
            self._full = create_matrix(self.forms[2])
        A = self._full
        A.zeroEntries()
        assemble_matrix(A, self.forms[2])
        A.assemble()
        if self._IS is None:
            self._IS = PETSc.IS().createGeneral(self._global_free, comm=self.comm)
        if self._A is not None and self.fixed_pattern:
            Af = A.createSubMatrix(self._IS, self._IS, submat=self._A)
        else:
            if self._A is not None:
                self._A.destroy()
            Af = A.createSubMatrix(self._IS, self._IS)
        self._A = Af
        self._after_hessian(Af)
        return Af

    def _after_hessian(self, A):
        pass

    def predictor(self) -> np.ndarray:
        """Free dofs of the affine in-plane field that matches the moving edges per unit load
        (u1 = dL (1/2 - x/Lx)): a load step starts from the last state plus this increment,
        the pre-buckling answer, instead of a jump at the edges alone."""
        Lx = self.scene.size[0]
        lin = np.zeros((len(self.X), self.block))
        lin[:, 0] = self.scene.compression * (0.5 - self.X[:, 0] / Lx)
        return lin.ravel()[self.free]

    def initial_guess(self):
        """Zero, plus the scene's imperfection: a sin(pi x / Lx) bump of u3."""
        u = np.zeros((len(self.X), self.block))
        u[:, 2] = self.scene.imperfection * np.sin(np.pi * self.X[:, 0] / self.scene.size[0])
        return u.ravel()[self.free]

    def mid_surface(self):
        """Deformed positions of the mid-surface dof points (n, 3), of all ranks."""
        n_owned = self.V.dofmap.index_map.size_local
        P = self.X + self.u.x.array.reshape(-1, self.block)[:, :3]
        mask = np.zeros(len(P), bool)
        mask[self.mid_mask] = True
        mask[n_owned:] = False
        return np.vstack(self.comm.allgather(P[mask]))

    def log(self, msg):
        if self.comm.rank == 0:
            print(msg, file=sys.stderr, flush=True)

    def solve(self, x0=None, log=None, on_step=None):
        return step_loads(self, x0, log=log or self.log, on_step=on_step)


def step_loads(problem, x0=None, log=None, on_step=None):
    """Ramp the load factor 0 -> 1 in scene.steps steps; a failed step is halved and retried
    (down to scene.min_step), never skipped, and the step doubles back after each success.
    Returns the list of step records.  problem: Sheet or NativePlate (newton()'s protocol plus
    scene, set_load, initial_guess)."""
    log = log or getattr(problem, "log", None) or (
        lambda msg: print(msg, file=sys.stderr, flush=True))
    sc = problem.scene
    x = problem.initial_guess() if x0 is None else np.asarray(x0, float)
    lam, dlam, records = 0.0, 1.0 / max(1, sc.steps), []
    dlam0 = dlam
    pred = problem.predictor()
    model = getattr(problem, "model", None)
    last = None           # (load factor, state) of the step before the last converged one
    failed: list[int] = []   # Newton iterations of each failed attempt since the last success
    while lam < 1.0 - 1e-12:
        # never step past the scene's next load step, so every one of them is reported
        grid = (np.floor(lam / dlam0 + 1e-9) + 1.0) * dlam0
        trial = min(1.0, lam + dlam, grid)
        problem.set_load(trial)
        problem.update(np.zeros_like(x))   # residual scale: the whole load at this factor,
        g0 = problem.gradient()            # not just its increment
        ref = float(np.sqrt(problem.dot(g0, g0))) or 1.0
        tic = time.perf_counter()
        guess = _first_guess(problem, x, lam, trial, pred, last)
        try:
            res = newton(problem, guess, ref, rtol=sc.rtol,
                         max_iterations=sc.max_iterations,
                         linear=problem.lu, verbose=problem.verbose, label=f"load {trial:.4g}",
                         minimize=True)
        except ConvergenceError as exc:
            # its residual history: the initial residual and one per iteration
            failed.append(max(0, len(getattr(exc, "history", [])) - 1))
            dlam *= 0.5
            log(f"step to load factor {trial:.4g} failed ({exc}); cut to {dlam:.4g}")
            if dlam < sc.min_step:
                raise ConvergenceError(
                    f"{sc.source}: load step to {trial:.4g} failed even at the smallest "
                    f"step {sc.min_step:g}: {exc}", getattr(exc, "history", [])) from None
            continue
        last = (lam, x)
        x, lam = res.x, trial
        dlam = min(2.0 * dlam, dlam0)      # a cut step grows back once steps succeed again
        problem.update(x)
        # the failed attempts' iterations are work the step cost too (the case's wall time
        # has them; the step's wall_time_s is its converged attempt's)
        rec = {"load_factor": lam, "newton_iterations": res.iterations,
               "failed_attempts": len(failed), "failed_newton_iterations": sum(failed),
               "residual_history": res.history, "wall_time_s": time.perf_counter() - tic,
               "energy": problem.energy()}
        failed = []
        records.append(rec)
        if on_step is not None:
            on_step(rec)
        log(f"load {lam:.4g}: {res.iterations} Newton iterations, residual "
            f"{res.relative_residual:.2e}")
        seen = model.max_curvature_seen if model is not None else 0.0
        if model is not None and seen > model.trained_range:
            log(f"warning: curvature {seen:.3g} 1/m beyond the network's training range "
                f"({model.trained_range:g} 1/m)")
    problem.x = x
    return records


def _first_guess(problem, x, lam, trial, pred, last):
    """Newton's start for the load step lam -> trial.  From rest: the last state plus the
    problem's predictor increment.  After two converged states: their secant extrapolated to
    the new load (Crisfield, Non-linear Finite Element Analysis of Solids and Structures,
    vol. 1, Sec. 9.2), which carries a buckled sheet's growing mode along; the affine in-plane
    predictor would instead compress the buckled sheet in its plane by the whole increment,
    past many local bifurcations (measured on the rod network's sheet: 20-136 negative pivots
    at the first iterates, 60-iteration failures and step cuts).  A secant step is cut by
    collision detection (contact) and dropped if the energy there is not finite."""
    affine = x + (trial - lam) * pred
    if last is None or lam - last[0] <= 0.0:
        return _grown_bump(problem, x, affine) if lam == 0.0 else affine
    d = (trial - lam) / (lam - last[0]) * (x - last[1])
    bound = getattr(problem, "max_step", None)
    alpha = min(1.0, 0.9 * bound(x, d)) if bound is not None else 1.0
    guess = x + alpha * d
    problem.update(guess)
    ok = np.isfinite(problem.energy())
    problem.update(x)
    return guess if ok else affine


def _grown_bump(problem, x0, guess, max_doublings: int = 8):
    """The first load step's start with the initial guess's imperfection (x0, the bump)
    doubled while the energy falls: past the bifurcation the bump alone leaves the sheet
    compressed in its plane by the whole first increment, and Newton's shifted steps crawl
    from there towards the buckled amplitude (measured on the rod network's sheet: a 2 mm
    bump where the buckled strip has ~8 mm, two 60-iteration failures before a quarter step
    passed).  Energy evaluations only; doublings stop at contact range (collision
    detection) or a non-finite energy."""
    bound = getattr(problem, "max_step", None)
    problem.update(guess)
    best, e = guess, problem.energy()
    for _ in range(max_doublings):
        trial = best + (best - guess + x0)       # the bump's multiple doubled
        if bound is not None and bound(best, trial - best) < 1.0:
            break
        problem.update(trial)
        et = problem.energy()
        if not (np.isfinite(et) and et < e):
            break
        best, e = trial, et
    problem.update(guess)
    return best
