r"""UFL forms of the periodic bending probe on a rod network: geometrically exact
(Simo-Reissner) rods, P2 elements on a mesh of intervals in the sheet's plane.

Why not discrete elastic rods (paper Sec. 3.2, [BWR*08, BAV*10]): a finite-element rod shares
the joint's position *and rotation* unknowns among the rods that meet there (rigid joints
without joint code), takes its exact Hessian from UFL, and runs through the same prolongation,
Newton solver, sweep and output as every other cell.  It converges (with the segment length)
to the Cosserat rod with shear, which differs from the unshearable Kirchhoff rod that discrete
elastic rods discretize by the shear compliance, O((r/L)^2) between joints L apart;
``shear = "unshearable"`` gives the Kirchhoff limit (README: measured comparison).

Unknowns per node: the displacement u (3) of the flat centreline X, and the Gibbs (Cayley)
vector c (3) of the rotation R(c) = I + 2/(1 + c.c) (C + C^2), C = [c]_x, of the section
relative to the map's frame: finite rotations up to (not including) a half turn, with no
singularity at c = 0.  First displace, then map (forms/shell.py): w = X + u goes onto the
cylinder of curvature tensor K (K = k d d^T in a probe), whose frame Rot(w) turns along the
rod at the rate Rot^T Rot_,s = [e3 x K w_,s]_x.  Working in that rotating frame, with
s the rest arc length, t0 the rest tangent, R0 = [d1, d2, d3] = [e3 x t0, e3, t0] the rest
section frame and Lambda = R(c) R0 (Gamma evaluated without cancellation: rod_strains),

    Gamma = Lambda^T (I + w3 K) w_,s - e_3        (shears Gamma_1, Gamma_2; stretch Gamma_3)
    kappa = Lambda^T (e3 x K w_,s + omega_c),   omega_c = 2/(1 + c.c) (c_,s + c x c_,s)
    W     = 1/2 (E A Gamma_3^2 + k G A (Gamma_1^2 + Gamma_2^2)
                 + E I_1 kappa_1^2 + E I_2 kappa_2^2 + beta kappa_3^2)      per unit length

(omega_c: the spatial rate of R(c)).  Elliptical section, semi-axes a along d1 (in the sheet's
plane) and b along d2 (its normal): A = pi a b, I_1 = pi a b^3/4 (bending out of the plane),
I_2 = pi a^3 b/4, torsional rigidity beta = G pi a^3 b^3/(a^2 + b^2) (App. B); k is Cowper's
6 (1 + nu)/(7 + 6 nu) of the circle.

Moments (paper Eq. 10-12, App. B): each section carries the bending moment M_1 = E I_1 kappa_1
and the torque M_3 = beta kappa_3; in the rest section's in-plane axes (t0, d1) its moment
tensor is [[M_1, -M_3/2], [-M_3/2, 0]] (signs: kappa > 0 bends towards -z with m11 > 0, the
twist of a rod along x is -k12), rotated to the patch and averaged: m = (1/A) int T m T^T ds.
The conjugate moment is (1/A) dPi/dK as for shells.  Section properties are DG0 fields.
"""
from __future__ import annotations

import math

import ufl

from . import jit
from .solid import QUANTITIES, CellForms

COWPER = "cowper"


def section_constants(youngs_modulus: float, poisson_ratio: float, a: float, b: float,
                      shear: str = COWPER) -> dict:
    """Stiffnesses of an elliptical section (SI): EA, kGA (both shear directions), EI1 (out of
    plane), EI2 (in plane), beta."""
    E, nu = youngs_modulus, poisson_ratio
    G = E / (2 * (1 + nu))
    area = math.pi * a * b
    ks = 6 * (1 + nu) / (7 + 6 * nu)
    # unshearable: the Kirchhoff constraint by a penalty, 1e4 times the shear stiffness
    kGA = ks * G * area * (1e4 if shear == "unshearable" else 1.0)
    return {"EA": E * area, "kGA": kGA, "EI1": E * math.pi * a * b**3 / 4,
            "EI2": E * math.pi * a**3 * b / 4, "beta": G * math.pi * a**3 * b**3 / (a**2 + b**2)}


def rest_frame(mesh):
    """Unit rest tangent t0 and the section frame R0 = [e3 x t0, e3, t0] (columns)."""
    J = ufl.Jacobian(mesh)
    t = ufl.as_vector([J[0, 0], J[1, 0], J[2, 0]])
    t0 = t / ufl.sqrt(ufl.dot(t, t))
    d1 = ufl.as_vector([-t0[1], t0[0], 0.0])
    e3 = ufl.as_vector([0.0, 0.0, 1.0])
    R0 = ufl.as_matrix([[d1[i], e3[i], t0[i]] for i in range(3)])
    return t0, R0


def cayley_increment(c):
    """R(c) - I = 2/(1 + c.c) (C + C^2), C = [c]_x (R(c) the Cayley rotation)."""
    C = ufl.as_matrix([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
    return 2.0 / (1.0 + ufl.dot(c, c)) * (C + C * C)


def rod_strains(t0, dw_s, w3, c, c_s, R0, K):
    """(Gamma, kappa, Lambda) in the section frame, for the rest tangent t0, the tangent's
    change dw_s = d u / d s (flat), normal offset w3, rotation vector c and its rate, rest
    frame R0 and map curvature K (3x3).  Gamma = R0^T ((R^T - I) t0 + R^T delta) with
    delta = dw_s + w3 K w_s: no 1 - 1 cancellation, so tiny strains keep their digits."""
    dR = cayley_increment(c)
    R = ufl.Identity(3) + dR
    e3 = ufl.as_vector([0.0, 0.0, 1.0])
    w_s = t0 + dw_s
    delta = dw_s + w3 * (K * w_s)
    omega = ufl.cross(e3, K * w_s) + 2.0 / (1.0 + ufl.dot(c, c)) * (c_s + ufl.cross(c, c_s))
    Gamma = R0.T * (dR.T * t0 + R.T * delta)
    Lam = R * R0
    kappa = Lam.T * omega
    return Gamma, kappa, Lam


def rod_energy(Gamma, kappa, S):
    """Energy per unit length; S the section stiffnesses (dict of UFL scalars)."""
    return 0.5 * (S["EA"] * Gamma[2]**2 + S["kGA"] * (Gamma[0]**2 + Gamma[1]**2)
                  + S["EI1"] * kappa[0]**2 + S["EI2"] * kappa[1]**2 + S["beta"] * kappa[2]**2)


def section_fields(mesh, cell_material, materials, names, section):
    """DG0 fields of the section stiffnesses (per rod material)."""
    import numpy as np
    from dolfinx import fem

    Q0 = fem.functionspace(mesh, ("DG", 0))
    dofs = Q0.dofmap.list[:, 0]
    fields = {}
    per = [section_constants(materials[m].youngs_modulus, materials[m].poisson_ratio,
                             *section.semi_axes, section.shear) for m in names]
    for key in ("EA", "kGA", "EI1", "EI2", "beta"):
        f = fem.Function(Q0, name=key)
        f.x.array[dofs] = np.array([p[key] for p in per])[cell_material]
        fields[key] = f
    return fields


def build_cell(cell_mesh, config) -> CellForms:
    import basix.ufl
    import numpy as np
    from dolfinx import default_scalar_type, fem

    mesh = cell_mesh.mesh
    V = fem.functionspace(mesh, ("Lagrange", config.mesh.degree, (6,)))
    U = fem.Function(V, name="u")
    v, dU = ufl.TestFunction(V), ufl.TrialFunction(V)
    k_c = fem.Constant(mesh, default_scalar_type(0.0))
    cs = fem.Constant(mesh, np.array([1.0, 0.0], dtype=default_scalar_type))
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree":
                                                  config.mesh.quadrature_degree})
    S = section_fields(mesh, cell_mesh.cell_material, config.materials,
                       cell_mesh.material_names, config.cell.section)

    t0, R0 = rest_frame(mesh)
    u = ufl.as_vector([U[i] for i in range(3)])
    c = ufl.as_vector([U[3 + i] for i in range(3)])
    G = ufl.grad(U)                                   # (6, 3), tangential
    H = ufl.variable(ufl.as_matrix([[G[i, j] for j in range(3)] for i in range(3)]))
    c_s = ufl.as_vector([ufl.dot(ufl.as_vector([G[3 + i, j] for j in range(3)]), t0)
                         for i in range(3)])
    k = ufl.variable(k_c)
    dvec = ufl.as_vector([cs[0], cs[1]])
    K2 = ufl.variable(k * ufl.outer(dvec, dvec))
    K = ufl.as_matrix([[K2[0, 0], K2[0, 1], 0.0], [K2[1, 0], K2[1, 1], 0.0], [0.0, 0.0, 0.0]])
    Gamma, kappa, Lam = rod_strains(t0, H * t0, u[2], c, c_s, R0, K)
    Gamma, kappa = ufl.variable(Gamma), ufl.variable(kappa)
    W = rod_energy(Gamma, kappa, S)
    Pi = W * dx

    # moments (Eq. 10-12): section tensor in (t0, d1), rotated to the patch
    M1, M3 = S["EI1"] * kappa[0], S["beta"] * kappa[2]
    T = ufl.as_matrix([[t0[0], -t0[1]], [t0[1], t0[0]]])     # columns t0, d1 (in-plane)
    m_cs = ufl.as_matrix([[M1, -0.5 * M3], [-0.5 * M3, 0.0]])
    m = T * m_cs * T.T
    f = Lam * ufl.diff(W, Gamma)                       # section force, map frame
    n = ufl.sym(ufl.outer(ufl.as_vector([f[0], f[1]]), ufl.as_vector([t0[0], t0[1]])))
    P = ufl.diff(W, H)
    Mc = ufl.diff(W, K2)
    vals = [W, m[0, 0], m[1, 1], m[0, 1], n[0, 0], n[1, 1], n[0, 1],
            P[0, 0], P[1, 1], 0.5 * (P[0, 1] + P[1, 0]), ufl.diff(W, k),
            Mc[0, 0], Mc[1, 1], 0.5 * (Mc[0, 1] + Mc[1, 0])]
    Qel = basix.ufl.element("DG", mesh.basix_cell(), 0, shape=(len(QUANTITIES),))
    Qs = fem.functionspace(mesh, Qel)
    q = ufl.TestFunction(Qs)
    q_terms = sum(val * q[i] for i, val in enumerate(vals)) * dx

    R = ufl.derivative(Pi, U, v)
    J = ufl.derivative(R, U, dU)
    forms = CellForms(V, U, k_c, cs, S, jit.form(Pi), jit.form(R), jit.form(J),
                       jit.form(q_terms), Qs, dx, block=6)
    forms.u3_weights = jit.form(v[2] * dx)
    forms.output_fields = (("axial_force", ufl.diff(W, Gamma)[2]),
                           ("bending_moment", M1), ("in_plane_moment", S["EI2"] * kappa[1]),
                           ("torque", M3), ("shear_force", ufl.as_vector(
                               [ufl.diff(W, Gamma)[0], ufl.diff(W, Gamma)[1]])))
    forms.section = config.cell.section
    return forms
