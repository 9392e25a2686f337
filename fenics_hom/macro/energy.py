r"""The sheet's energy from the effects a scene declares (UFL), for any unknown field.

U is the mid-surface displacement (a 3-vector UFL expression of the unknown function w, e.g. w
itself, or (w1, w2, A x^2 + B y^2 + C x y) for the paraboloid disk).  Effects:
  membrane  int h/2 eps:C:eps                            (closed-form plane-stress SVK)
  bending   int h^3/24 kappa:C:kappa, or int Phi(kappa)  (a trained network Phi)
            + interior facets: {M_nn} theta + alpha D / (2 h_F) theta^2,
              theta = -(n+ - n-) . n_F, M = D0 kappa and D = max diag D0 for a network
              (D0 = Phi's Hessian at 0: a linearised consistency term, exact for quadratic Phi)
  gravity   -lambda int rho h g . U                       (lambda the load factor)
A network is evaluated at the quadrature points (update_network): Phi, m = dPhi/dkappa and
the tangent go into quadrature functions, and J = int (C dk[dw]) . dk[v] + m . d2k[v, dw] is
the exact derivative of R = int m . dk[v].
"""
from __future__ import annotations

import numpy as np

QUADRATURE_DEGREE = 4
PENALTY = 10.0


def voigt(t):
    import ufl

    return ufl.as_vector([t[0, 0], t[1, 1], 2 * t[0, 1]])


class SheetEnergy:
    def __init__(self, mesh, U, w, v, dw, material, effects, gravity, load_factor):
        import basix
        import basix.ufl
        import ufl
        from dolfinx import default_scalar_type, fem

        from ..forms.shell import _curvature

        qd = QUADRATURE_DEGREE
        md = {"quadrature_degree": qd}
        dx = ufl.Measure("dx", domain=mesh, metadata=md)
        dS = ufl.Measure("dS", domain=mesh, metadata=md)

        def c(x):
            return fem.Constant(mesh, np.array(x, dtype=default_scalar_type))

        mat = material
        h, E, nu = c(mat.thickness), mat.youngs_modulus, mat.poisson_ratio
        lam_s, mu = c(E * nu / (1 - nu**2)), c(E / (2 * (1 + nu)))
        eps, kappa, n = _curvature(U, c(0.0), ufl.as_vector([1.0, 0.0, 0.0]), ufl.grad(U))
        I2 = ufl.Identity(2)

        def Cof(e):
            return lam_s * ufl.tr(e) * I2 + 2 * mu * e

        self.mesh, self.kappa, self.eps = mesh, kappa, eps
        Pi, R_extra, J_extra = 0, 0, 0
        self.terms, self.network = [], None
        self.max_curvature_seen, self.trained_range = 0.0, float("inf")
        if "membrane" in effects:
            Pi += 0.5 * h * ufl.inner(Cof(eps), eps) * dx
            self.terms.append("membrane")
        if "bending" in effects:
            kv = voigt(kappa)
            if mat.bending_model:
                from ..nn.model import evaluate
                from ..nn.train import load_model

                import torch

                # a 4 x 32 network on a few thousand points: torch's thread pool costs more
                # than it gains (backward passes 7x slower with 2 threads, measured here)
                torch.set_num_threads(1)
                self.network, meta = load_model(mat.bending_model)
                self.trained_range = float(meta["training_range"]["max_principal_curvature"])
                D0 = evaluate(self.network, np.zeros((1, 3)))[2][0]
                cell = mesh.basix_cell()
                self.phi_q, self.m_q, self.C_q = (
                    fem.Function(fem.functionspace(mesh, basix.ufl.quadrature_element(
                        cell, value_shape=shape, degree=qd))) for shape in ((), (3,), (3, 3)))
                pts, _ = basix.make_quadrature(basix.CellType.triangle, qd)
                self.kappa_expr = fem.Expression(kv, pts)
                dk_v = ufl.derivative(kv, w, v)
                R_b = ufl.inner(self.m_q, dk_v) * dx
                R_extra += R_b
                J_extra += ufl.derivative(R_b, w, dw) + ufl.inner(
                    self.C_q * ufl.derivative(kv, w, dw), dk_v) * dx
                Pi += self.phi_q * dx
                Mv = c(D0) * kv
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
            Pi += (Mnn * theta + c(PENALTY) * Dpen / (2 * hF) * theta**2) * dS   # D uniform
            self.terms.append("bending")
        if "gravity" in effects:
            Pi += -load_factor * mat.density * h * ufl.dot(c(gravity), U) * dx
            self.terms.append("gravity")
        self.Pi = Pi
        self.R = ufl.derivative(Pi, w, v) + R_extra
        self.J = ufl.derivative(ufl.derivative(Pi, w, v), w, dw) + J_extra

    def update_network(self, hessian: bool = False):
        """Phi and m at the quadrature points (and the tangent with hessian=True: 10x the cost
        of Phi and m, so only before a Jacobian assembly, not in line searches)."""
        from ..nn.model import evaluate

        ncell = self.mesh.topology.index_map(2).size_local
        kap = self.kappa_expr.eval(self.mesh, np.arange(ncell, dtype=np.int32)).reshape(-1, 3)
        self.max_curvature_seen = float(np.abs(kap).max())
        phi, m, Hs = evaluate(self.network, kap, hessian=hessian)
        fields = ((self.phi_q, phi, 1), (self.m_q, m, 3)) + (
            ((self.C_q, Hs, 9),) if hessian else ())
        for f, val, bs in fields:
            dofs = f.function_space.dofmap.list.ravel()     # (cell, point) -> dof
            f.x.array.reshape(-1, bs)[dofs] = val.reshape(-1, bs)
