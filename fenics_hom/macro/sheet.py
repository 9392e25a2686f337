r"""Macro-scale thin sheet: a Kirchhoff-Love shell on a flat triangle mesh (P2 displacement,
C0 interior penalty), assembled from the effects a scene declares and nothing else.

Kinematics (x = X + u, X = (X1, X2, 0)): tangents t_a = e_a + u_,a, normal n = t1 x t2/|.|,
Green strain eps = sym(H) + 1/2 H^T H (in-plane block), curvature kappa_ab = -n . u_,ab
(forms/shell.py with k = 0; kappa > 0 bends towards -z, as the probe).

Effects (each a term of the energy; undeclared ones are not built, compiled or assembled):
  membrane  int h/2 eps:C:eps                          (closed-form plane-stress SVK)
            without it the sheet is in-plane rigid: the in-plane dofs are dropped
  bending   int h^3/24 kappa:C:kappa, or int Phi(kappa) with a trained network Phi;
            plus on interior facets {M_nn} theta + alpha D/(2 h_F) theta^2,
            theta = -(n+ - n-) . n_F (M = D0 kappa, D0 the network's Hessian at 0, for Phi)
  gravity   -int rho h g . u, ramped by the load factor

Network energies are evaluated exactly at the quadrature points: Phi, m = dPhi/dkappa and the
tangent d2Phi/dkappa2 (torch autograd, batched) go into quadrature-space functions, and the
Jacobian int (C dkappa[du]) . dkappa[v] + m . d2kappa[v, du] is the exact derivative of the
residual int m . dkappa[v], so Newton converges quadratically (tests/test_macro.py).
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from ..solve import ConvergenceError, LUSolver, newton


def _voigt(t):
    import ufl

    return ufl.as_vector([t[0, 0], t[1, 1], 2 * t[0, 1]])


class Sheet:
    """Build once per scene; ``solve(loads)`` runs load steps with cutting."""

    def __init__(self, scene, *, verbose: bool = False, comm=None):
        import basix
        import basix.ufl
        import dolfinx.mesh
        import ufl
        from dolfinx import default_scalar_type, fem
        from mpi4py import MPI

        from ..forms.shell import _curvature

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
        qd = 4
        md = {"quadrature_degree": qd}
        dx = ufl.Measure("dx", domain=mesh, metadata=md)
        dS = ufl.Measure("dS", domain=mesh, metadata=md)
        c = lambda x: fem.Constant(mesh, default_scalar_type(x))   # noqa: E731
        h, E, nu = c(mat.thickness), mat.youngs_modulus, mat.poisson_ratio
        lam_s, mu = c(E * nu / (1 - nu**2)), c(E / (2 * (1 + nu)))
        self.load_factor = c(0.0)
        H = ufl.grad(u)
        eps, kappa, n = _curvature(u, c(0.0), ufl.as_vector([1.0, 0.0, 0.0]), H)
        I2 = ufl.Identity(2)
        Cof = lambda e: lam_s * ufl.tr(e) * I2 + 2 * mu * e       # noqa: E731

        Pi, R_extra, J_extra = 0, 0, 0
        self.terms = []                 # effects actually assembled
        self.network = None
        if "membrane" in eff:
            Pi += 0.5 * h * ufl.inner(Cof(eps), eps) * dx
            self.terms.append("membrane")
        if "bending" in eff:
            if mat.bending_model:
                from ..nn.model import evaluate
                from ..nn.train import load_model

                self.network, meta = load_model(mat.bending_model)
                self.trained_range = float(meta["training_range"]["max_principal_curvature"])
                _, _, D0 = evaluate(self.network, np.zeros((1, 3)))
                D0 = D0[0]
                Qe = basix.ufl.quadrature_element(mesh.basix_cell(), value_shape=(3,),
                                                  degree=qd)
                Qs = basix.ufl.quadrature_element(mesh.basix_cell(), value_shape=(), degree=qd)
                Qt = basix.ufl.quadrature_element(mesh.basix_cell(), value_shape=(3, 3),
                                                  degree=qd)
                self.phi_q = fem.Function(fem.functionspace(mesh, Qs))
                self.m_q = fem.Function(fem.functionspace(mesh, Qe))
                self.C_q = fem.Function(fem.functionspace(mesh, Qt))
                pts, _ = basix.make_quadrature(basix.CellType.triangle, qd)
                kv = _voigt(kappa)
                self._kappa_expr = fem.Expression(kv, pts)
                dk_v = ufl.derivative(kv, u, v)
                R_b = ufl.inner(self.m_q, dk_v) * dx
                R_extra += R_b
                J_extra += ufl.derivative(R_b, u, du) + ufl.inner(
                    self.C_q * ufl.derivative(kv, u, du), dk_v) * dx
                Pi += self.phi_q * dx
                D0c = fem.Constant(mesh, np.array(D0, dtype=default_scalar_type))
                Mv = D0c * kv
                M = ufl.as_matrix([[Mv[0], Mv[2]], [Mv[2], Mv[1]]])
                Dpen = c(max(D0[0, 0], D0[1, 1]))
            else:
                Pi += h**3 / 24 * ufl.inner(Cof(kappa), kappa) * dx
                M = h**3 / 12 * Cof(kappa)
                Dpen = h**3 / 12 * (lam_s + 2 * mu)
            nF = ufl.FacetNormal(mesh)("+")
            n3 = ufl.as_vector([nF[0], nF[1], 0.0])
            theta = -ufl.dot(n("+") - n("-"), n3)
            Mnn = 0.5 * (ufl.dot(nF, M("+") * nF) + ufl.dot(nF, M("-") * nF))
            hF = ufl.avg(ufl.CellDiameter(mesh))
            Pi += (Mnn * theta + c(10.0) * Dpen / (2 * hF) * theta**2) * dS   # D uniform
            self.terms.append("bending")
        if "gravity" in eff:
            g = fem.Constant(mesh, np.array(scene.gravity, dtype=default_scalar_type))
            Pi += -self.load_factor * mat.density * h * ufl.dot(g, u) * dx
            self.terms.append("gravity")

        R = ufl.derivative(Pi, u, v) + R_extra
        J = ufl.derivative(ufl.derivative(Pi, u, v), u, du) + J_extra
        self.energy_form = fem.form(Pi)
        self.residual_form = fem.form(R)
        self.jacobian_form = fem.form(J)
        self.free = self._free_dofs(eff)
        self.setup_time = time.perf_counter() - tic
        self.lu = LUSolver(prefix=f"fenics_hom_sheet_{id(self)}_")
        self._A = self._b = self._IS = None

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
        if "membrane" not in eff:       # in-plane rigid: the in-plane dofs are not unknowns
            fixed[:, :2] = True
        return np.flatnonzero(~fixed.ravel()).astype(np.int32)

    # --------------------------------------------------------------- problem protocol
    def update(self, x):
        self.u.x.array[:] = 0.0
        self.u.x.array[self.free] = x
        self.u.x.scatter_forward()
        if self.network is not None:
            self._update_network()

    def _update_network(self):
        from ..nn.model import evaluate

        ncell = self.mesh.topology.index_map(2).size_local
        cells = np.arange(ncell, dtype=np.int32)
        kap = self._kappa_expr.eval(self.mesh, cells).reshape(-1, 3)
        self.max_curvature_seen = float(np.abs(kap).max())
        phi, m, Hs = evaluate(self.network, kap)
        for f, val, bs in ((self.phi_q, phi, 1), (self.m_q, m, 3), (self.C_q, Hs, 9)):
            dofs = f.function_space.dofmap.list.ravel()     # (cell, point) -> dof
            f.x.array.reshape(-1, bs)[dofs] = val.reshape(-1, bs)

    def energy(self):
        from dolfinx import fem

        return float(fem.assemble_scalar(self.energy_form))

    def gradient(self):
        from dolfinx.fem.petsc import assemble_vector

        b = assemble_vector(self.residual_form)
        g = b.array[self.free].copy()
        b.destroy()
        return g

    def hessian(self):
        from dolfinx.fem.petsc import assemble_matrix
        from petsc4py import PETSc

        A = assemble_matrix(self.jacobian_form)
        A.assemble()
        if self._IS is None:
            self._IS = PETSc.IS().createGeneral(self.free, comm=PETSc.COMM_SELF)
        Af = A.createSubMatrix(self._IS, self._IS)
        A.destroy()
        if self._A is not None:
            self._A.destroy()
        self._A = Af
        return Af

    # --------------------------------------------------------------- load stepping
    def solve(self, x0=None, log=None):
        """Ramp the load factor 0 -> 1 in scene.steps steps; a failed step is halved and
        retried (down to scene.min_step), never skipped.  Returns the list of step records."""
        log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
        sc = self.scene
        x = np.zeros(len(self.free)) if x0 is None else np.asarray(x0, float)
        lam, dlam, records = 0.0, 1.0 / max(1, sc.steps), []
        while lam < 1.0 - 1e-12:
            trial = min(1.0, lam + dlam)
            self.load_factor.value = trial
            self.update(np.zeros_like(x))   # residual scale: the whole load at this factor,
            ref = float(np.linalg.norm(self.gradient())) or 1.0   # not just its increment
            tic = time.perf_counter()
            try:
                res = newton(self, x, ref, rtol=sc.rtol, max_iterations=sc.max_iterations,
                             linear=self.lu, verbose=self.verbose, label=f"load {trial:.4g}")
            except ConvergenceError as exc:
                dlam *= 0.5
                log(f"step to load factor {trial:.4g} failed ({exc}); cut to {dlam:.4g}")
                if dlam < sc.min_step:
                    raise ConvergenceError(
                        f"{sc.source}: load step to {trial:.4g} failed even at the smallest "
                        f"step {sc.min_step:g}: {exc}", getattr(exc, "history", [])) from None
                continue
            x, lam = res.x, trial
            self.update(x)
            rec = {"load_factor": lam, "newton_iterations": res.iterations,
                   "residual_history": res.history, "wall_time_s": time.perf_counter() - tic,
                   "energy": self.energy()}
            records.append(rec)
            log(f"load {lam:.4g}: {res.iterations} Newton iterations, residual "
                f"{res.relative_residual:.2e}")
            if self.network is not None and self.max_curvature_seen > self.trained_range:
                log(f"warning: curvature {self.max_curvature_seen:.3g} 1/m beyond the "
                    f"network's training range ({self.trained_range:g} 1/m)")
        self.x = x
        return records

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
