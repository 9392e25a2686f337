r"""The sheet's energy from the effects a scene declares (UFL), for any unknown field.

U is the mid-surface displacement (a 3-vector UFL expression of the unknown function w, e.g. w
itself, or (w1, w2, A x^2 + B y^2 + C x y) for the paraboloid disk).  Effects:
  membrane  int h/2 eps:C:eps                            (closed-form plane-stress SVK)
            or int Psi(eps)                              (a trained membrane network Psi)
            or int 1/2 e.A.e                             (a laminate's A, Voigt)
  bending   int h^3/24 kappa:C:kappa, or int Phi(kappa)  (a trained network Phi)
            or int 1/2 k.D.k (+ e.B.k with the membrane)  (a laminate: classical lamination
                                                           theory's ABD, e, k Voigt)
            + interior facets: {M_nn} theta + alpha D / (2 h_F) theta^2,
              theta = -(n+ - n-) . n_F, M = D0 kappa and D = |D0| for a network
              (D0 = Phi's Hessian at 0: a linearised consistency term, exact for quadratic Phi;
              |D0| = forms.elastic.penalty_stiffness(D0): the twist included)
  gravity   -lambda int rho h g . U                       (lambda the load factor)
and, for a scene with [load] perturbation = q, -int q sin(pi x / Lx) U3 (not ramped).
A network is evaluated at the quadrature points (update_network): Phi, m = dPhi/dkappa and
the tangent go into quadrature functions, and J = int (C dk[dw]) . dk[v] + m . d2k[v, dw] is
the exact derivative of R = int m . dk[v] (the same for Psi with eps, n = dPsi/deps).
With [material] membrane_coupling the membrane network is evaluated at eps - C kappa, C the
bending sweep's relaxed strain map (nn/data.py: relaxed_strain_map; the bending probe leaves the
macro stretch free): for a laminate, 1/2 (e - C k).A.(e - C k) + 1/2 k.D*.k with C = -A^-1 B
is classical lamination theory's 1/2 e.A.e + e.B.k + 1/2 k.D.k exactly, so the two separately
trained networks recover the membrane-bending coupling the paper leaves out (Sec. 5.1) to first
order; a cell symmetric about its mid-plane has C = 0.  The facet term's moment is then
D0 k - C^T A0 (e - C k) (A0 the membrane network's Hessian at rest).
With membrane_coupling = "relaxed" the membrane network is evaluated at eps - g(kappa), g the
relaxed strain map fitted to the sweep's strain itself (nn/coupling.py): W = Psi(eps - g(kappa))
+ Phi(kappa) then matches both sweeps where they were measured, beyond first order.  Its
residual int n . (d eps - G d kappa) and exact tangent, with G = dg/dkappa and the map's second
derivatives T = sum_i n_i d2g_i/dkappa2 at the quadrature points,
    J = int (C dq[dw]) . dq[v] + n . (d2 eps - G d2 kappa)[v, dw] - d kappa[v] . T d kappa[dw],
dq = d eps - G d kappa; the facet term takes g's tangent at rest as its C.
A membrane network is used relative to its rest state: Psi(eps) - Psi(0) - n(0) . eps, so a
fit's small residual stress at eps = 0 (n(0) != 0 to ~1e-3 of the stress scale) does not make a
flat, unloaded sheet move.
"""
from __future__ import annotations

import numpy as np

from .problem import perturbation_load

QUADRATURE_DEGREE = 4
PENALTY = 10.0


def voigt(t):
    import ufl

    return ufl.as_vector([t[0, 0], t[1, 1], 2 * t[0, 1]])


def sweep_of(model_dir) -> str:
    """The bending sweep a model was trained on (its model.json's data path), checked against
    the sha256 recorded there."""
    import json
    from pathlib import Path

    from ..nn.data import file_hash

    meta = json.loads((Path(model_dir) / "model.json").read_text())
    data = meta.get("data", {})
    path = data.get("path")
    if not path or not Path(path).exists():
        raise FileNotFoundError(f"{model_dir}: its training data {path!r} is not there (the "
                                "membrane coupling is fitted from that sweep's relaxed strain)")
    if data.get("sha256") and file_hash(path) != data["sha256"]:
        raise ValueError(f"{model_dir}: {path} is not the file the model was trained on "
                         "(sha256 differs)")
    return path


def relaxed_map(sweep: str, comm):
    """The relaxed strain map of a bending sweep (nn/coupling.py), fitted on rank 0 and sent
    to the others (one fit, the same map on every rank)."""
    from ..nn.coupling import from_sweep
    from ..nn.data import file_hash

    m = from_sweep(sweep, file_hash(sweep)) if comm.rank == 0 else None
    return comm.bcast(m, root=0)


class QuadratureNetwork:
    """A network energy of a Voigt 3-vector expression q(w) at the quadrature points: energy,
    residual and exact tangent forms, and update() to re-evaluate after w changes."""

    def __init__(self, mesh, q, w, v, dw, model_dir, kind, dx, relative=False, shift=None):
        """shift: (k, g), the network evaluated at q - g(k) instead of q: k a Voigt 3-vector
        expression of w, g a map with g(k) -> (g, dg/dk, sum_i n_i d2g_i/dk2) (nn/coupling.py
        RelaxedStrainMap), evaluated at the quadrature points like the network."""
        import basix
        import basix.ufl
        import ufl
        from dolfinx import fem

        from ..nn.model import evaluate, one_thread
        from ..nn.train import load_model

        # a 4 x 32 network on a few thousand points: torch's and OpenBLAS's thread pools
        # cost more than they gain (backward passes 7x slower with 2 threads, measured here)
        one_thread()
        self.network, meta = load_model(model_dir)
        if meta.get("kind", "bending") != kind:
            raise ValueError(f"{model_dir}: a {meta.get('kind')} model where a {kind} energy "
                             "is needed")
        self.trained_range = float(meta["training_range"]["max_principal_curvature"])
        phi0, n0, H0 = evaluate(self.network, np.zeros((1, 3)))
        self.hessian0 = H0[0]
        self.offset = (phi0[0], n0[0]) if relative else (0.0, np.zeros(3))
        qd = dx.metadata()["quadrature_degree"]
        self.mesh = mesh
        self.phi_q, self.m_q, self.C_q = (
            fem.Function(fem.functionspace(mesh, basix.ufl.quadrature_element(
                mesh.basix_cell(), value_shape=shape, degree=qd))) for shape in ((), (3,), (3, 3)))
        pts, _ = basix.make_quadrature(basix.CellType.triangle, qd)
        dq_v, dq_dw = ufl.derivative(q, w, v), ufl.derivative(q, w, dw)
        self.shift = shift
        extra = 0
        if shift is None:
            self.expr = fem.Expression(q, pts)
        else:
            # q - g(k): its variation dq - G dk, its second variation d2q - G d2k - d2g[dk, dk]
            # (G = dg/dk at the points); n . d2g[dk[v], dk[dw]] = dk[v] . T dk[dw]
            k, self.shift_map = shift
            self.G_q, self.T_q = (fem.Function(self.C_q.function_space) for _ in range(2))
            self.expr = fem.Expression(ufl.as_vector([q[0], q[1], q[2], k[0], k[1], k[2]]), pts)
            dk_v, dk_dw = ufl.derivative(k, w, v), ufl.derivative(k, w, dw)
            dq_v, dq_dw = dq_v - self.G_q * dk_v, dq_dw - self.G_q * dk_dw
            extra = -ufl.inner(self.T_q * dk_dw, dk_v) * dx
        R = ufl.inner(self.m_q, dq_v) * dx
        self.Pi, self.R = self.phi_q * dx, R
        self.J = ufl.derivative(R, w, dw) + ufl.inner(self.C_q * dq_dw, dq_v) * dx + extra
        self.max_seen = 0.0
        self._evaluated = (None, False)     # (inputs, with tangents) of the last evaluation

    def update(self, hessian: bool = False):
        """Evaluate at the current w, unless the network's inputs are those of the last
        evaluation (a Newton line search's accepted state is evaluated again before its
        Jacobian, a load step's first guess before its Newton solve)."""
        from ..nn.data import principal_curvatures_max
        from ..nn.model import evaluate

        ncell = self.mesh.topology.index_map(2).size_local
        width = 3 if self.shift is None else 6
        vals = self.expr.eval(self.mesh, np.arange(ncell, dtype=np.int32)).reshape(-1, width)
        last, had_tangents = self._evaluated
        if last is not None and (had_tangents or not hessian) and np.array_equal(vals, last):
            return
        self._evaluated = (vals, hessian)
        q = vals[:, :3]
        if self.shift is not None:
            g, G, _ = self.shift_map(vals[:, 3:])
            q = q - g
        self.max_seen = float(principal_curvatures_max(q).max()) if len(q) else 0.0
        phi, m, Hs = evaluate(self.network, q, hessian=hessian)
        phi = phi.ravel() - self.offset[0] - q @ self.offset[1]
        m = m - self.offset[1]
        fields = ((self.phi_q, phi, 1), (self.m_q, m, 3)) + (
            ((self.C_q, Hs, 9),) if hessian else ())
        if self.shift is not None:
            fields += ((self.G_q, G, 9),)
            if hessian:
                fields += ((self.T_q, self.shift_map(vals[:, 3:], m)[2], 9),)
        for f, val, bs in fields:
            # (owned cell, point) -> dof; ghost cells' points are not integrated here
            dofs = f.function_space.dofmap.list[:ncell].ravel()
            f.x.array.reshape(-1, bs)[dofs] = val.reshape(-1, bs)


class SheetEnergy:
    def __init__(self, mesh, U, w, v, dw, material, effects, gravity, load_factor,
                 perturbation=0.0, size_x=1.0, quadrature_degree=QUADRATURE_DEGREE):
        import ufl
        from dolfinx import default_scalar_type, fem

        from ..forms.elastic import (
            interior_penalty,
            penalty_stiffness,
            plane_stress_lame,
            plate_law,
        )
        from ..forms.shell import mapped_surface

        qd = quadrature_degree
        md = {"quadrature_degree": qd}
        dx = ufl.Measure("dx", domain=mesh, metadata=md)
        dS = ufl.Measure("dS", domain=mesh, metadata=md)

        def c(x):
            return fem.Constant(mesh, np.array(x, dtype=default_scalar_type, order="C"))

        mat = material
        h = c(mat.thickness)
        E, nu = mat.youngs_modulus, mat.poisson_ratio
        # the flat reference: the probe's mapped surface at zero curvature tensor
        eps, kappa, n = mapped_surface(U, ufl.as_matrix([[0.0] * 3] * 3), ufl.grad(U))
        lam = None if mat.laminate is None else [c(x) for x in mat.laminate]
        closed = lam is None and (("membrane" in effects and not mat.membrane_model)
                                  or ("bending" in effects and not mat.bending_model))
        if closed:
            if E is None:
                raise ValueError("a closed-form membrane or bending energy needs "
                                 "[material] youngs_modulus")
            lam_s, mu = (c(x) for x in plane_stress_lame(E, nu))

        def Cof(e):
            return plate_law(lam_s, mu, e)

        self.mesh, self.kappa, self.eps = mesh, kappa, eps
        Pi, R_extra, J_extra = 0, 0, 0
        self.terms, self.network, self.membrane = [], None, None
        self.coupling = None
        shift = None
        if mat.membrane_coupling and {"membrane", "bending"} <= set(effects):
            from ..nn.data import relaxed_strain_map

            if not (mat.membrane_model and mat.bending_model):
                raise ValueError("membrane_coupling shifts a membrane network by a bending "
                                 "network's relaxed strain: both models are needed")
            if mat.membrane_coupling == "relaxed":
                shift = (voigt(kappa), relaxed_map(sweep_of(mat.bending_model), mesh.comm))
                self.coupling = shift[1].tangent0()      # the facet term's linearization
            else:
                self.coupling = relaxed_strain_map(sweep_of(mat.bending_model))
            self.coupling_constant = c(self.coupling)
        if "membrane" in effects:
            if mat.membrane_model:
                q = voigt(eps)
                if self.coupling is not None and shift is None:
                    q = q - self.coupling_constant * voigt(kappa)
                self.membrane = QuadratureNetwork(mesh, q, w, v, dw,
                                                  mat.membrane_model, "membrane", dx,
                                                  relative=True, shift=shift)
                Pi += self.membrane.Pi
                R_extra += self.membrane.R
                J_extra += self.membrane.J
            elif lam is not None:
                ev = voigt(eps)
                Pi += 0.5 * ufl.dot(ev, lam[0] * ev) * dx
            else:
                Pi += 0.5 * h * ufl.inner(Cof(eps), eps) * dx
            self.terms.append("membrane")
        if "bending" in effects:
            kv = voigt(kappa)
            if mat.bending_model:
                self.network = QuadratureNetwork(mesh, kv, w, v, dw, mat.bending_model,
                                                 "bending", dx)
                Pi += self.network.Pi
                R_extra += self.network.R
                J_extra += self.network.J
                D0 = self.network.hessian0
                Mv = c(D0) * kv
                if self.coupling is not None and self.membrane is not None:
                    Cc, A0 = self.coupling_constant, self.membrane.hessian0
                    Mv = Mv - ufl.transpose(Cc) * c(A0) * (voigt(eps) - Cc * kv)
                    D0 = D0 + self.coupling.T @ A0 @ self.coupling
                M = ufl.as_matrix([[Mv[0], Mv[2]], [Mv[2], Mv[1]]])
                Dpen = c(penalty_stiffness(D0))
            elif lam is not None:
                # the moment conjugate to k: D k, plus B^T e where the membrane is declared
                Mv = lam[2] * kv
                Pi += 0.5 * ufl.dot(kv, Mv) * dx
                if "membrane" in effects:
                    ev = voigt(eps)
                    Pi += ufl.dot(ev, lam[1] * kv) * dx
                    Mv = Mv + ufl.transpose(lam[1]) * ev
                M = ufl.as_matrix([[Mv[0], Mv[2]], [Mv[2], Mv[1]]])
                Dpen = c(penalty_stiffness(np.asarray(mat.laminate[2])))
            else:
                Pi += h**3 / 24 * ufl.inner(Cof(kappa), kappa) * dx
                M = h**3 / 12 * Cof(kappa)
                Dpen = h**3 / 12 * (lam_s + 2 * mu)
            Pi += interior_penalty(M, n, mesh, c(PENALTY) * Dpen) * dS   # D uniform
            self.terms.append("bending")
        if "gravity" in effects:
            Pi += -load_factor * mat.density * h * ufl.dot(c(gravity), U) * dx
            self.terms.append("gravity")
        if perturbation:
            Pi += -perturbation_load(mesh, perturbation, size_x) * U[2] * dx
            self.terms.append("perturbation")
        self.Pi = Pi
        self.R = ufl.derivative(Pi, w, v) + R_extra
        self.J = ufl.derivative(ufl.derivative(Pi, w, v), w, dw) + J_extra

    @property
    def networks(self):
        return [q for q in (self.membrane, self.network) if q is not None]

    @property
    def max_curvature_seen(self) -> float:
        """The largest principal curvature (1/m) at the bending network's quadrature points at
        the last update, over all ranks (collective)."""
        return self._global_max_seen(self.network)

    @property
    def trained_range(self) -> float:
        return self.network.trained_range if self.network is not None else float("inf")

    @property
    def max_strain_seen(self) -> float:
        """The largest principal strain (of the membrane network's input, Green-Lagrange) at its
        quadrature points at the last update, over all ranks (collective)."""
        return self._global_max_seen(self.membrane)

    def _global_max_seen(self, q) -> float:
        if q is None:
            return 0.0
        from mpi4py import MPI

        return self.mesh.comm.allreduce(q.max_seen, op=MPI.MAX)

    def update_network(self, hessian: bool = False):
        """Network energies and gradients at the quadrature points (and the tangents with
        hessian=True: 10x the cost, so only before a Jacobian assembly, not in line
        searches)."""
        for q in self.networks:
            q.update(hessian)
