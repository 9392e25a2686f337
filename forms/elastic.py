"""Isotropic elastic constants and the Kirchhoff plate terms, written once for the probe's
cell forms and the macro sheet alike (plain numbers in, UFL out; importing computes nothing).

    3D Lame:            lambda = E nu / ((1 + nu)(1 - 2 nu)),   mu = E / (2 (1 + nu))
    plane stress:       lambda_s = E nu / (1 - nu^2)            (the 3D law with S33 = 0)
    plate law:          C(e) = lambda_s tr(e) I + 2 mu e
    interior penalty:   W_F = <M_nn> [theta] + penalty / (2 h_F) [theta]^2   on facets,

the C0 interior-penalty form of a Kirchhoff plate with continuous Lagrange elements (Engel et
al. 2002, "Continuous/discontinuous finite element approximations of fourth-order elliptic
problems"; Brenner & Sung 2005): [theta] the jump of the normal's rotation across the facet,
<M_nn> the average normal bending moment, penalty = alpha <D> with D = h^3/12 (lambda_s + 2 mu)
(or penalty_stiffness of the network's tangent at rest on the macro sheet).
"""
from __future__ import annotations


def lame(E: float, nu: float) -> tuple[float, float]:
    """(lambda, mu) of the 3D isotropic law."""
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))


def plane_stress_lame(E: float, nu: float) -> tuple[float, float]:
    """(lambda_s, mu): the plane-stress law of thin sheets (membrane and bending)."""
    return E * nu / (1 - nu**2), E / (2 * (1 + nu))


def plate_law(lam_s, mu, e):
    """C(e) = lambda_s tr(e) I + 2 mu e for a 2x2 strain or curvature e."""
    import ufl

    return lam_s * ufl.tr(e) * ufl.Identity(2) + 2 * mu * e


def penalty_stiffness(D) -> float:
    """The stiffness the interior penalty is scaled by, for a Voigt bending tangent D in
    (k11, k22, 2 k12): the largest diagonal entry of its Mandel form (the shear entry doubled),
    i.e. max(D11, D22, 2 D33).  For the isotropic plate law it is lambda_s + 2 mu, the closed
    form's own value, so network and closed-form sheets are penalized alike; it is within a
    factor 3 of D's largest eigenvalue on symmetric tensors (the size of the consistency term
    <M_nn> [theta] the penalty must dominate).  D11 and D22 alone missed a twist stiffness
    42x the bending ones (the scaled sheet): the unloaded sheet had 568 negative pivots."""
    return float(max(D[0][0], D[1][1], 2 * D[2][2]))


def interior_penalty(M, n, mesh, penalty):
    """The facet energy density W_F of the module docstring: M the 2x2 bending moment field,
    n the surface normal (3-vector field), penalty = alpha <D> (an expression on facets)."""
    import ufl

    nF = ufl.FacetNormal(mesh)("+")
    n3 = ufl.as_vector([nF[0], nF[1], 0.0])
    theta = -ufl.dot(n("+") - n("-"), n3)
    Mnn = 0.5 * (ufl.dot(nF, M("+") * nF) + ufl.dot(nF, M("-") * nF))
    hF = ufl.avg(ufl.CellDiameter(mesh))
    return Mnn * theta + penalty / (2 * hF) * theta**2
