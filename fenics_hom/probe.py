"""The periodic probe: one unit cell, forms compiled once, solved for many load states.

Bending: uniaxial curvature k along theta (kappa = k d d^T, Voigt (k c^2, k s^2, 2 k c s)),
macro stretch free (or F = I with ``fix_macro``).  Stretch: kappa = 0 and a prescribed
symmetric macro F.  Results are averaged over the cell's in-plane area A:

    psi = Pi / A,   m = (1/A) int S_ab z dV,   n = (1/A) int S_ab dV   (SI: J/m^2, N, N/m).
"""
from __future__ import annotations

import collections
import math
import sys
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .config import CellConfig
from .solve import LinearSolver, newton


@dataclass
class _LoadStart:
    """Where a solve's guess continues from: curvature, reduced state, the contact extras'
    mapped positions there, and whether it lies on the solve's own ray (a bisected step can
    start from it)."""
    k: float
    x: np.ndarray
    positions: list
    same_ray: bool


@dataclass
class ProbeResult:
    mode: str
    curvature_magnitude: float
    angle: float
    curvature: list[float]          # (k11, k22, 2 k12), 1/m
    energy_density: float           # J/m^2
    moment: list[float]             # (m11, m22, m12), N (= N m / m): (1/A) int S z dV
    moment_conjugate: list[float]   # (1/A) int sym(w3 (I + w3 kappa) F S F^T) dV: d psi/d kappa
    membrane_stress: list[float]    # (n11, n22, n12), N/m, from S
    membrane_force: list[float]     # (1/A) int sym(dW/dF) dV, N/m: zero for a free macro F
    dpsi_dk: float                  # exact derivative of psi along the ray, N
    macro_F: list[list[float]]
    green_strain: list[float]       # macro (E11, E22, 2 E12)
    newton_iterations: int
    residual_norm: float
    relative_residual: float
    dofs: int
    reduced_dofs: int
    wall_time_s: float
    residual_history: list[float] = field(default_factory=list)
    min_distance: float = 0.0       # m, smallest scale-scale distance (0 without contact)
    contact_pairs: int = 0          # active barrier pairs (0 without contact)
    # stability of the state returned (``[solver] stability``): negative eigenvalues of the
    # reduced Hessian (0: a minimum; -1: not checked) and saddles left on the way to it
    negative_modes: int = -1
    saddles_left: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


def voigt_curvature(k: float, theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([k * c * c, k * s * s, 2 * k * c * s])


class Probe:
    """Build once per cell; ``bend`` and ``stretch`` reuse the compiled forms and matrices."""

    def __init__(self, config: CellConfig, *, fix_macro: bool = False, verbose: bool = False,
                 comm=None):
        from dolfinx.fem.petsc import create_matrix, create_vector

        from .forms import build_cell
        from .meshing import build_cell_mesh
        from .periodic import MeanFreeNormal, MeanFreeSolver, build_prolongation

        tic = time.perf_counter()
        self.config = config
        self.verbose = verbose or config.solver.verbose
        self.cell = build_cell_mesh(config, comm)
        self.forms = build_cell(self.cell, config)
        V = self.forms.V
        coords = V.tabulate_dof_coordinates()[: V.dofmap.index_map.size_local]
        self.prolongation = build_prolongation(coords, self.cell.lattice,
                                               1e-6 * math.sqrt(self.cell.area),
                                               wrap=self.forms.wrap, block=self.forms.block)
        self.free_macro = not fix_macro
        self.P_free = self.prolongation.petsc(self.free_macro)
        self.n_fluct = self.prolongation.n_reduced
        self.n_free = self.n_fluct + (3 if self.free_macro else 0)
        self.z = np.zeros(self.n_fluct + 3)          # reduced state: masters, then h
        self.A = create_matrix(self.forms.jacobian)
        self.b = create_vector(self.forms.residual)
        self.br = self.P_free.createVecRight()
        self.Ar = None
        from dolfinx.fem import assemble_vector as _assemble

        self.mean_free = MeanFreeNormal(_assemble(self.forms.u3_weights).array,
                                        self.prolongation.P, self.forms.block)
        self.lu = LinearSolver(prefix=f"fenics_hom_probe_{id(self)}_",
                               reuse=config.solver.linear == "reuse",
                               frozen=config.solver.linear == "frozen")
        self.linear = MeanFreeSolver(self.lu, self.mean_free, self)
        # declared effects beyond the cell's forms: contact ([contact] in the cell file)
        self.extras = []
        if config.contact is not None:
            from .contact import PeriodicBarrier

            self.extras.append(PeriodicBarrier(self, config.contact))
        self._Ar_total = None
        self.setup_time = time.perf_counter() - tic
        # profile of the Newton steps (s)
        self.timers: dict[str, float] = collections.defaultdict(float)
        self._output_forms = None   # stress form for XDMF output, compiled on first use
        self.negative_modes, self.saddles_left = -1, 0   # of the last solve (_stable)

    # ----------------------------------------------------------------- problem protocol
    def update(self, x: np.ndarray):
        self.z[: self.n_free] = x
        self.forms.u.x.array[:] = self.mean_free.prolong(self.prolongation.P @ self.z, self.z)
        self.forms.u.x.scatter_forward()

    def energy(self) -> float:
        from dolfinx import fem

        return float(fem.assemble_scalar(self.forms.energy)) + sum(e.energy() for e in self.extras)

    def _assemble_residual(self):
        from dolfinx.fem.petsc import assemble_vector

        with self.b.localForm() as loc:
            loc.set(0.0)
        assemble_vector(self.b, self.forms.residual)

    def gradient(self) -> np.ndarray:
        self._assemble_residual()
        self.P_free.multTranspose(self.b, self.br)
        g = self.mean_free.restrict(self.br.array.copy(), self.b.array)
        for e in self.extras:
            g = g + e.gradient()
        return g

    def hessian(self):
        from dolfinx.fem.petsc import assemble_matrix

        tic = time.perf_counter()
        self.A.zeroEntries()
        assemble_matrix(self.A, self.forms.jacobian)
        self.A.assemble()
        tac = time.perf_counter()
        self.Ar = self.A.PtAP(self.P_free) if self.Ar is None else self.A.PtAP(self.P_free, self.Ar)
        self.timers["assemble_hessian"] += tac - tic
        self.timers["ptap"] += time.perf_counter() - tac
        self.rank2_extra = (0.0, 0.0)
        if not self.extras:
            return self.Ar
        return self._with_extras()

    def _with_extras(self):
        """Ar plus the extras' Hessians, in a matrix whose pattern holds every coupling they
        can make (fixed, so factorizations keep their symbolic analysis)."""
        from petsc4py import PETSc

        if self._Ar_total is None:
            dofs = np.unique(np.concatenate([e.dofs() for e in self.extras])).astype(np.int32)
            self._extra_dofs = dofs
            block = PETSc.Mat().createAIJ(self.Ar.getSize(), nnz=len(dofs), comm=PETSc.COMM_SELF)
            block.setValues(dofs, dofs, np.zeros((len(dofs), len(dofs))))
            block.assemble()
            self._Ar_total = self.Ar.copy()
            self._Ar_total.axpy(1.0, block, PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
            block.destroy()
        T = self._Ar_total
        T.zeroEntries()
        T.axpy(1.0, self.Ar, PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        b, gamma = 0.0, 0.0
        dofs = self._extra_dofs
        for e in self.extras:
            Hc, be, ge = e.hessian()
            sub = Hc[dofs][:, dofs].toarray()
            T.setValues(dofs, dofs, sub, addv=PETSc.InsertMode.ADD_VALUES)
            b, gamma = b + be, gamma + ge
        T.assemble()
        self.rank2_extra = (b, gamma)
        return T

    @property
    def length_scale(self) -> float:
        """The cell's in-plane size, sqrt(A) (m): the scale of a push off a saddle."""
        return math.sqrt(self.cell.area)

    def max_step(self, x: np.ndarray, dx: np.ndarray) -> float:
        """Largest fraction of the step dx free of contact intersections (1 without contact)."""
        if not self.extras:
            return 1.0
        self.update(x)
        before = [e.positions() for e in self.extras]
        self.update(x + dx)
        after = [e.positions() for e in self.extras]
        self.update(x)
        return min(e.max_step(a, b) for e, a, b in zip(self.extras, before, after))

    # ----------------------------------------------------------------- load states
    def _set_load(self, k: float, theta: float, h: np.ndarray):
        self.forms.k.value = k
        self.forms.cs.value[:] = (math.cos(theta), math.sin(theta))
        self.z[self.n_fluct:] = h

    def _reference_scale(self, x_ref: np.ndarray) -> float:
        """Norm of the unreduced nodal forces at the load's natural reference state."""
        self.update(x_ref)
        self._assemble_residual()
        return float(self.b.norm())

    def _affine_state(self, h: np.ndarray) -> np.ndarray:
        """Reduced state whose masters follow u = H X (in-plane)."""
        H = np.array([[h[0], h[1]], [h[1], h[2]]])
        x = np.zeros(self.n_free)
        col = self.prolongation.column
        if col is None:
            raise RuntimeError("prolongation without its column map (build_prolongation sets it)")
        nodes = np.flatnonzero(col[:, 0] >= 0)        # free masters
        uv = self.prolongation.coords[nodes, :2] @ H.T
        x[col[nodes, 0]] = uv[:, 0]
        x[col[nodes, 1]] = uv[:, 1]
        if self.free_macro:
            x[self.n_fluct:] = h
        return x

    def bend(self, k: float, theta: float, x0: np.ndarray | None = None,
             continuation: bool = True, continues: tuple | None = None) -> ProbeResult:
        """Uniaxial curvature k (1/m) along theta (rad); x0 warm-starts the reduced state.
        continues: (k_prev, x_prev), the converged state of this ray that x0 continues, when
        it is not this probe's last solve (a caller that solves other loads between a ray's
        steps); the contact checks start the load path there.

        A cold start at large curvature (Newton from the flat cell is far from quadratic
        convergence there) goes by continuation along the ray, in steps of k h <= 0.04 (h the
        thickness; 10 1/m for the 4 mm structured sheet) with extrapolated guesses, as a sweep
        does.  The step is dimensionless, so the path, too, is independent of units.  With
        contact the steps shrink as the scales close in, to the sweep's spacing once they
        touch (_contact_step): a coarser path lands on other equilibria of the jammed scales
        (measured on cells/scaled.toml at -20 1/m, free: psi 10.5 J/m^2 from two 10 1/m
        steps, 0.687 on the sweep's path), so the state reached from rest is the one a
        sweep's small steps reach."""
        coarse = abs(k) * self.cell.thickness / 0.04
        if x0 is not None or not continuation or (coarse <= 1 and not self.extras):
            return self._bend(k, theta, x0, continues)
        tic = time.perf_counter()
        its = 0
        xs, ks = [np.zeros(self.n_free)], [0.0]
        step = abs(k) / max(1, math.ceil(coarse))
        distance = self._rest_distance() if self.extras else math.inf
        while abs(ks[-1]) < abs(k):
            dk = min(step, self._contact_step(distance)) if self.extras else step
            kj = math.copysign(min(abs(k), abs(ks[-1]) + dk), k)
            if abs(k) - abs(kj) < 1e-9 * abs(k):
                kj = k
            # the first step from rest (None: checked against the flat cell, not against
            # whatever this probe solved before)
            guess = None if len(xs) < 2 else xs[-1] + (xs[-1] - xs[-2]) * (kj - ks[-1]) / (
                ks[-1] - ks[-2])
            res = self._bend(kj, theta, guess)
            its += res.newton_iterations
            xs.append(self.state())
            ks.append(kj)
            distance = res.min_distance
        res.wall_time_s = time.perf_counter() - tic
        res.newton_iterations = its
        return res

    def _rest_distance(self) -> float:
        """The scales' smallest distance in the flat, unloaded cell (m)."""
        self._set_load(0.0, 0.0, np.zeros(3))
        self.update(np.zeros(self.n_free))
        return min(e.report()["min_distance"] for e in self.extras)

    # a continuation step once the scales touch, as k h: about the scaled sheet's sweep
    # spacing (0.625 1/m x 2.5 mm = 0.0016), so a probe from rest follows the sweep's branch
    CONTACT_STEP = 0.0025

    def _contact_step(self, distance: float) -> float:
        """A curvature step (1/m) that moves no mapped contact vertex by more than the
        scales' distance at the last state (|dx/dk| <= |w3| s + s^2 / 2 at s = |(w1, w2)|
        from the map's axis, the cylinder map's first order in k, over the collision meshes
        at rest), and not below CONTACT_STEP / h: coarse steps up to contact onset, the
        sweep's spacing through it."""
        rate = 0.0
        for e in self.extras:
            s = np.linalg.norm(e.X[:, :2], axis=1)
            rate = max(rate, float(np.max(np.abs(e.X[:, 2]) * s + 0.5 * s * s)))
        fine = self.CONTACT_STEP / self.cell.thickness
        return max(distance / rate, fine) if rate > 0 else math.inf

    def _bend(self, k: float, theta: float, x0: np.ndarray | None,
              continues: tuple | None = None) -> ProbeResult:
        tic = time.perf_counter()
        start = None if continues is None else self._load_start(theta, x0, continues)
        res = self._solve_bend(k, theta, x0, start=start)
        return self._result("bending", k, theta, res, time.perf_counter() - tic)

    def _solve_bend(self, k: float, theta: float, x0, depth: int = 0, start=None):
        """Newton at (k, theta).  A failed solve is retried by the minimizing Newton from the
        same guess (``[solver] stability = "leave"``: past a fold of the branch there is no
        equilibrium near the guess, and descending the energy reaches the stable one beyond
        it), then, with contact, by bisecting the curvature step from the start on the same
        ray (contact onset can bring a whole edge into the barrier's range within one
        step).  With contact the load change itself is checked too: a new
        curvature moves every mapped point before Newton takes a step, so a guess whose
        straight path from the last converged configuration crosses a contact is reached
        through a bisected step instead (_approach), and a converged state whose scales
        intersect is refused as a failed solve.  start: the state the guess continues from
        (_LoadStart; default: rest without x0, else the last converged state)."""
        from .solve import ConvergenceError

        self._set_load(k, theta, np.zeros(3))
        ref = self._reference_scale(np.zeros(self.n_free))
        guess = np.zeros(self.n_free) if x0 is None else x0
        label = f"k={k:g} 1/m theta={theta:.4f}"
        if start is None:
            start = self._load_start(theta, x0)
        if self._load_path_free(k, theta, np.zeros(3), guess, start) < 1.0:
            return self._approach(k, theta, start, guess, depth, label)
        try:
            try:
                res = newton(self, guess, ref, rtol=self.config.solver.rtol,
                             max_iterations=self.config.solver.max_iterations,
                             linear=self.linear, verbose=self.verbose, label=label)
            except ConvergenceError:
                if self.config.solver.stability != "leave":
                    raise
                self.timers["snap_through"] += 1
                res = newton(self, guess, ref, rtol=self.config.solver.rtol,
                             max_iterations=self.config.solver.max_iterations,
                             linear=self.linear, verbose=self.verbose,
                             label=label + " (minimizing)", minimize=True)
            res = self._stable(res, ref, label)
            self.update(res.x)
            self._refuse_intersections(label)
        except ConvergenceError:
            if (not self.extras or x0 is None or not start.same_ray or depth >= 6
                    or abs(start.k - k) < 1e-12):
                raise
            return self._through_midpoint(k, theta, start, start.x, depth)
        self._remember_configuration(k, theta, bend=True)
        return res

    # ------------------------------------------------------- contact along the load path
    # Newton's line search never crosses a contact (collision detection bounds each step at
    # a fixed load), but a new load moves every mapped point at once: from the flat cell
    # straight to -25 1/m the scaled cell's scales would pass through each other before
    # Newton starts, and the converged "state" would be interpenetrated (measured: psi
    # 1.08 J/m^2 there against 3.46 on the sweep's path of 0.625 1/m steps).
    MAX_APPROACH_DEPTH = 10

    def _positions_at(self, k: float, theta: float, h: np.ndarray, x: np.ndarray):
        """The contact extras' mapped vertex positions of state x at the load (k, theta, h);
        the probe's load and state are restored."""
        saved_k, saved_cs, saved_z = float(self.forms.k.value), self.forms.cs.value.copy(), \
            self.z.copy()
        self._set_load(k, theta, h)
        self.update(x)
        out = [e.positions() for e in self.extras]
        self.forms.k.value = saved_k
        self.forms.cs.value[:] = saved_cs
        self.z[:] = saved_z
        self.update(saved_z[: self.n_free])
        return out

    def _remember_configuration(self, k: float, theta: float, bend: bool):
        """The converged state just solved (bend or stretch), as the next warm start's start."""
        if self.extras:
            self._last_solved = (k, theta, bend, self.state(),
                                 [e.positions() for e in self.extras])

    def _load_start(self, theta: float, x0, continues: tuple | None = None) -> _LoadStart:
        """What a solve's guess continues from: the flat, unloaded cell without x0 (or before
        any solve), else the ray's state `continues` = (k, x) when given, else this probe's
        last converged state (a warm start continues it; a bisected step can start from it
        when it was a bend along the same direction).  Without contact nothing reads the
        positions, so none are computed."""
        if not self.extras:
            return _LoadStart(0.0, np.zeros(self.n_free), [], True)
        last = getattr(self, "_last_solved", None)
        if x0 is not None and continues is not None:
            k_prev, x_prev = float(continues[0]), np.asarray(continues[1])
            return _LoadStart(k_prev, x_prev, self._positions_at(k_prev, theta, np.zeros(3),
                                                                 x_prev), True)
        if x0 is None or last is None:
            rest = self._positions_at(0.0, theta, np.zeros(3), np.zeros(self.n_free))
            return _LoadStart(0.0, np.zeros(self.n_free), rest, True)
        k, th, bend, x, positions = last
        return _LoadStart(k if bend else 0.0, x, positions, bend and th == theta)

    def _load_path_free(self, k, theta, h, guess, start: _LoadStart) -> float:
        """The fraction of the straight path from the start's configuration to the guess at
        the new load that is free of intersections: 1 without contact or when nothing is
        crossed."""
        if not self.extras:
            return 1.0
        after = self._positions_at(k, theta, h, guess)
        return min(e.max_step(a, b) for e, a, b in zip(self.extras, start.positions, after))

    def _approach(self, k, theta, start: _LoadStart, guess, depth, label):
        """Reach (k, theta) through the curvature halfway from the start along its ray, the
        guess halfway too; then k from there."""
        from .solve import ConvergenceError

        self.timers["load_path_cuts"] += 1
        where = f"{label}: the step from k={start.k:g} 1/m would carry scales through each other"
        if not start.same_ray:
            raise ConvergenceError(f"{where} (a state of another direction or of a stretch: "
                                   "reach this load along its own ray)", [])
        if depth >= self.MAX_APPROACH_DEPTH or abs(k - start.k) <= 1e-9 * max(abs(k), 1.0):
            raise ConvergenceError(f"{where} even when cut {depth} times (collision detection "
                                   "on the load path)", [])
        return self._through_midpoint(k, theta, start, 0.5 * (start.x + guess), depth)

    def _through_midpoint(self, k, theta, start: _LoadStart, mid_guess, depth):
        """Solve at the curvature halfway from the start along its ray (from mid_guess), then
        at k from there: the bisected step of both a failed solve and a crossing load path."""
        mid = 0.5 * (start.k + k)
        r_mid = self._solve_bend(mid, theta, mid_guess, depth + 1, start)
        reached = _LoadStart(mid, r_mid.x.copy(), self._last_solved[4], True)
        return self._solve_bend(k, theta, r_mid.x, depth + 1, reached)

    def scales_intersect(self) -> bool:
        """Whether the scales of the current state intersect (False without contact)."""
        import ipctk

        return any(ipctk.has_intersections(e.mesh, np.asfortranarray(e.positions()))
                   for e in self.extras)

    def _refuse_intersections(self, label: str):
        """A converged state whose scales intersect is a failed solve, never a result."""
        from .solve import ConvergenceError

        if self.scales_intersect():
            raise ConvergenceError(f"{label}: the converged state has scales passing "
                                   "through each other", [])

    def _stable(self, res, ref: float, label: str):
        """``[solver] stability``: "report" counts the negative eigenvalues of the reduced
        Hessian at the solution; "leave" also replaces a saddle by the stable state found
        from it (stability.py).  Records the count left and the saddles left behind."""
        self.negative_modes, self.saddles_left = -1, 0
        mode = self.config.solver.stability
        if mode == "off":
            return res
        from .stability import negative_modes, stable_solve

        if mode == "report":
            tic = time.perf_counter()
            count = negative_modes(self, self.linear)
            self.negative_modes = -1 if count is None else count
            self.timers["stability"] += time.perf_counter() - tic
            return res

        def minimize(x0):
            return newton(self, x0, ref, rtol=self.config.solver.rtol,
                          max_iterations=self.config.solver.max_iterations, linear=self.linear,
                          verbose=self.verbose, label=label + " (leaving a saddle)",
                          minimize=True)

        def log(msg):
            if self.verbose:
                print(f"  probe {label}: {msg}", file=sys.stderr)

        tic = time.perf_counter()
        out, self.negative_modes, self.saddles_left = stable_solve(self, self.linear, res,
                                                                   minimize, log)
        self.timers["stability"] += time.perf_counter() - tic
        if out is not res:
            out.iterations += res.iterations
        return out

    def _account(self, res):
        for key, val in res.timings.items():
            self.timers[key] += val

    def stretch(self, h: np.ndarray, x0: np.ndarray | None = None, k: float = 0.0,
                theta: float = 0.0) -> ProbeResult:
        """Prescribed symmetric macro F = I + [[h0, h1], [h1, h2]], at zero curvature or at
        the uniaxial curvature k along theta (the in-plane stiffness of a bent cell); x0
        warm-starts (default: the affine state u = H X, a poor start when bent: pass the
        state of a bend with the free macro stretch)."""
        if self.free_macro:
            raise ValueError("stretch needs a probe built with fix_macro=True")
        tic = time.perf_counter()
        h = np.asarray(h, float)
        self._set_load(k, theta, h)
        x_aff = self._affine_state(h)
        ref = self._reference_scale(x_aff)
        x0 = x_aff if x0 is None else x0
        res = newton(self, x0, ref, rtol=self.config.solver.rtol,
                     max_iterations=self.config.solver.max_iterations, linear=self.linear,
                     verbose=self.verbose, label=f"h={np.round(h, 6).tolist()}")
        res = self._stable(res, ref, f"h={np.round(h, 6).tolist()}")
        self.update(res.x)
        self._refuse_intersections(f"h={np.round(h, 6).tolist()}")
        self._remember_configuration(k, theta, bend=False)
        return self._result("stretch", k, theta, res, time.perf_counter() - tic)

    # ----------------------------------------------------------------- post-processing
    def quantities(self) -> dict:
        from dolfinx.fem.petsc import assemble_vector

        from .forms.solid import QUANTITIES

        vec = assemble_vector(self.forms.quantities)
        tot = vec.array.reshape(-1, len(QUANTITIES)).sum(axis=0) / self.cell.area
        vec.destroy()
        q = dict(zip(QUANTITIES, tot.tolist()))
        c, s = self.forms.cs.value
        along = np.array([c * c, s * s, 2 * c * s])     # dkappa/dk in Voigt form
        for e in self.extras:      # the barrier's energy and its share of the moments
            q["energy"] += e.energy() / self.cell.area
            m = e.moment_conjugate() / self.cell.area
            q["dW_dk"] += float(m @ along)              # exact: the ray's component is dB/dk
            for key, val in zip(("c11", "c22", "c12"), m):
                q[key] += val
        return q

    def macro_F(self) -> np.ndarray:
        h = self.z[self.n_fluct:]
        return np.eye(2) + np.array([[h[0], h[1]], [h[1], h[2]]])

    def _result(self, mode, k, theta, res, wall) -> ProbeResult:
        self._account(res)
        tic = time.perf_counter()
        q = self.quantities()
        self.timers["postprocess"] += time.perf_counter() - tic
        F = self.macro_F()
        Em = 0.5 * (F.T @ F - np.eye(2))
        return ProbeResult(
            mode=mode, curvature_magnitude=float(k), angle=float(theta),
            curvature=[float(x) for x in voigt_curvature(k, theta)], energy_density=q["energy"],
            moment=[q["m11"], q["m22"], q["m12"]],
            moment_conjugate=[q["c11"], q["c22"], q["c12"]],
            membrane_stress=[q["n11"], q["n22"], q["n12"]],
            membrane_force=[q["p11"], q["p22"], q["p12"]], dpsi_dk=q["dW_dk"],
            macro_F=[[float(x) for x in row] for row in F],
            green_strain=[Em[0, 0], Em[1, 1], 2 * Em[0, 1]],
            newton_iterations=res.iterations, residual_norm=res.residual_norm,
            relative_residual=res.relative_residual, dofs=int(self.prolongation.P.shape[0]),
            reduced_dofs=int(self.n_free), wall_time_s=wall, residual_history=res.history,
            negative_modes=self.negative_modes, saddles_left=self.saddles_left,
            **self._contact_report())

    def _contact_report(self) -> dict:
        out = {"min_distance": 0.0, "contact_pairs": 0}
        for e in self.extras:
            rep = e.report()
            out["min_distance"] = rep["min_distance"]
            out["contact_pairs"] += rep["contact_pairs"]
        return out

    def state(self) -> np.ndarray:
        return self.z[: self.n_free].copy()
