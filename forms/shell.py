r"""UFL forms of the periodic bending probe on a Kirchhoff-Love shell cell: P2 triangles with a
C0 interior penalty for the bending terms (paper Sec. 3.2 "Discrete Shells"; here continuous).

Unknown: the displacement u (3 components, P2) of the flat mid-surface X = (X1, X2, 0), and
through the periodic constraints a symmetric macro stretch.  First displace, then map, as in
forms/solid.py: w = X + u, x = Phi_k(w) on the cylinder of curvature k along d = (c, s, 0).
With grad Phi_k = Rot(k d.w) (I + k w3 d d^T) and dRot/dphi = Rot Omega, Omega = d e3^T - e3 d^T,
the tangents and second derivatives in the rotating frame (the energy is frame-invariant, and
no 1/k appears) are

    t_a   = (I + k w3 d d^T) w_,a
    x_,ab = (I + k w3 d d^T) w_,ab + k w3_,b (d.w_,a) d + k (d.w_,b) Omega t_a.

Membrane strain  eps = sym(H) + 1/2 H^T H + g/2 (F^T d)(F^T d)^T   (2x2, in-plane block of
                 H = grad u; g = k w3 (2 + k w3); = 1/2 (t_a.t_b - delta_ab) without cancellation)
Curvature        kappa_ab = -n . x_,ab,   n = t_1 x t_2 / |t_1 x t_2|   (kappa = k d d^T, u = 0)
Energy density   W = h/2 eps:C:eps + h^3/24 kappa:C:kappa,   C:e = lambda_s tr(e) I + 2 mu e,
                 lambda_s = E nu / (1 - nu^2), mu = E / (2 (1 + nu))  (plane-stress SVK, Koiter)

kappa is element-wise (P2 is only C0), so every interior facet F (conormal n_F of its '+'
side) carries the symmetric interior-penalty terms of the bending energy,

    theta = -(n+ - n-) . n_F                  (-> the slope jump [grad w3] . n_F, linearised)
    Pi_F  = int_F {M_nn} theta + alpha {D} / (2 h_F) theta^2,
    M = h^3/12 C:kappa,   D = E h^3 / (12 (1 - nu^2)),   h_F = {cell diameter},

which vanish on C1 surfaces (consistent) and make the discrete energy coercive for alpha large
enough ([mesh] penalty, default 10).  Periodic seam: the mesh carries one layer of ghost
triangles beyond the far sides, slaved by the prolongation to their periodic partners (plus the
macro stretch), so the seam's facets carry the same terms as interior ones; ghosts carry no cell
integral.  Material (lambda_s, mu) are DG0 fields, so ghosts see their partner's material.

Post-processing: m = (1/A) int h^3/12 C:kappa dA (the paper's Eq. 7: element moments from the
element curvature and the local stiffness, averaged over the patch), n = h C:eps, dW/dk, and
the conjugate moment (1/A) dPi/dK (cells and facets, membrane terms included: see
mapped_surface), whose component along the ray is dpsi/dk exactly.
"""
from __future__ import annotations

import ufl

from . import jit
from .elastic import interior_penalty, plane_stress_lame, plate_law
from .solid import QUANTITIES, CellForms


def mapped_surface(u, K, H):
    """(eps, kappa, n) of the mid-surface under the map of curvature tensor K (3x3, in-plane
    block; K = k d d^T is the probe's cylinder).  The cylinder's formulas with k d (d . a)
    replaced by K a: t_a = (I + w3 K) w_,a and

        x_,ab = (I + w3 K) w_,ab + w3_,b K w_,a + Omega_b t_a,
        Omega_b = (K w_,b) e3^T - e3 (K w_,b)^T,

    one infinitesimal rotation per direction, so the energy is a function of the whole
    curvature tensor and its derivative dW/dK is the conjugate moment (exactly dpsi/dk along
    the probe's ray, by the chain rule through K = k d d^T)."""
    I32 = ufl.as_matrix([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    I3 = ufl.Identity(3)
    Fw = I32 + H                                  # w_,a as columns
    w3 = u[2]
    Hin = ufl.as_matrix([[H[0, 0], H[0, 1]], [H[1, 0], H[1, 1]]])
    # 1/2 (t_a.t_b - delta_ab) without cancellation
    eps = ufl.sym(Hin) + 0.5 * H.T * H + 0.5 * Fw.T * (2 * w3 * K + w3**2 * K * K) * Fw
    T = (I3 + w3 * K) * Fw                        # t_a as columns
    t = [ufl.as_vector([T[i, a] for i in range(3)]) for a in range(2)]
    nrm = ufl.cross(t[0], t[1])
    n = nrm / ufl.sqrt(ufl.dot(nrm, nrm))
    e3 = ufl.as_vector([0.0, 0.0, 1.0])
    G2 = ufl.grad(ufl.grad(u))                    # w_,ab = u_,ab (X is affine)
    gw3 = ufl.grad(w3)
    Kw = [K * ufl.as_vector([Fw[i, b] for i in range(3)]) for b in range(2)]

    def x_ab(a, b):
        wab = ufl.as_vector([G2[i, a, b] for i in range(3)])
        om_ta = Kw[b] * t[a][2] - e3 * ufl.dot(Kw[b], t[a])
        return wab + w3 * K * wab + gw3[b] * Kw[a] + om_ta

    kappa = ufl.as_matrix([[-ufl.dot(n, x_ab(a, b)) for b in range(2)] for a in range(2)])
    return eps, kappa, n


def build_cell(cell_mesh, config) -> CellForms:
    forms = build(cell_mesh, config.materials, config.mesh.degree,
                  config.mesh.quadrature_degree, config.mesh.penalty)
    forms.wrap = True
    return forms


def build(cell_mesh, materials, degree: int, quadrature_degree: int,
          penalty: float = 10.0) -> CellForms:
    import basix.ufl
    import numpy as np
    from dolfinx import default_scalar_type, fem

    mesh = cell_mesh.mesh
    V = fem.functionspace(mesh, ("Lagrange", degree, (3,)))
    u = fem.Function(V, name="u")
    v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
    k_c = fem.Constant(mesh, default_scalar_type(0.0))
    cs = fem.Constant(mesh, np.array([1.0, 0.0], dtype=default_scalar_type))
    alpha = fem.Constant(mesh, default_scalar_type(penalty))
    h = fem.Constant(mesh, default_scalar_type(cell_mesh.thickness))   # no recompile per cell
    md = {"quadrature_degree": quadrature_degree}
    dx = ufl.Measure("dx", domain=mesh, subdomain_data=cell_mesh.cell_tags, metadata=md)
    dS = ufl.Measure("dS", domain=mesh, subdomain_data=cell_mesh.facet_tags, metadata=md)

    # material fields (DG0): plane-stress lambda and mu of every cell, ghosts included
    Q0 = fem.functionspace(mesh, ("DG", 0))
    lam_s, mu = fem.Function(Q0, name="lambda_s"), fem.Function(Q0, name="mu")
    cell_dofs = Q0.dofmap.list[:, 0]
    names = cell_mesh.material_names
    consts = np.array([plane_stress_lame(materials[m].youngs_modulus,
                                         materials[m].poisson_ratio) for m in names])
    for field, pick in ((lam_s, 0), (mu, 1)):
        field.x.array[cell_dofs] = consts[cell_mesh.cell_material, pick]

    k = ufl.variable(k_c)
    # the curvature tensor as a variable of its own: dW/dK is the conjugate moment
    K2 = ufl.variable(k * ufl.outer(ufl.as_vector([cs[0], cs[1]]), ufl.as_vector([cs[0], cs[1]])))
    K = ufl.as_matrix([[K2[0, 0], K2[0, 1], 0.0], [K2[1, 0], K2[1, 1], 0.0], [0.0, 0.0, 0.0]])
    H = ufl.variable(ufl.grad(u))
    eps, kappa, n = mapped_surface(u, K, H)
    eps, kappa = ufl.variable(eps), ufl.variable(kappa)

    def C(e):
        return plate_law(lam_s, mu, e)

    Wm = 0.5 * h * ufl.inner(C(eps), eps)
    Wb = h**3 / 24 * ufl.inner(C(kappa), kappa)
    W = Wm + Wb
    M = h**3 / 12 * C(kappa)
    N = h * C(eps)

    Dfield = h**3 / 12 * (lam_s + 2 * mu)
    Wf = interior_penalty(M, n, mesh, alpha * ufl.avg(Dfield))

    used = tuple(sorted({int(t) for t in cell_mesh.cell_tags.values if t > 0}))
    dxc, dSb = dx(used), dS(1)
    Pi = W * dxc + Wf * dSb

    Qel = basix.ufl.element("DG", mesh.basix_cell(), 0, shape=(len(QUANTITIES),))
    Qs = fem.functionspace(mesh, Qel)
    q = ufl.TestFunction(Qs)
    P = ufl.diff(W, H)
    Mc, Mcf = ufl.diff(W, K2), ufl.diff(Wf, K2)   # conjugate to (k11, k22, 2 k12): sym part

    def voigt(T):
        return T[0, 0], T[1, 1], 0.5 * (T[0, 1] + T[1, 0])

    vals = [W, M[0, 0], M[1, 1], M[0, 1], N[0, 0], N[1, 1], N[0, 1],
            P[0, 0], P[1, 1], 0.5 * (P[0, 1] + P[1, 0]), ufl.diff(W, k), *voigt(Mc)]
    q_terms = sum(val * q[i] for i, val in enumerate(vals)) * dxc
    q_terms += (ufl.avg(q[0]) * Wf + ufl.avg(q[10]) * ufl.diff(Wf, k)
                + sum(ufl.avg(q[11 + i]) * c for i, c in enumerate(voigt(Mcf)))) * dSb

    R = ufl.derivative(Pi, u, v)
    J = ufl.derivative(R, u, du)
    N3 = ufl.as_matrix([[N[0, 0], N[0, 1], 0.0], [N[1, 0], N[1, 1], 0.0], [0.0, 0.0, 0.0]])
    forms = CellForms(V, u, k_c, cs, {"lambda_s": lam_s, "mu": mu, "penalty": alpha,
                                          "thickness": h},
                       jit.form(Pi), jit.form(R), jit.form(J), jit.form(q_terms), Qs, dx)
    forms.stress_terms = ((dxc, N3),)
    forms.u3_weights = jit.form(v[2] * dxc)     # the cell's own triangles, not the ghosts
    return forms
