r"""Hyperelastic energy densities W(E) written in the Green strain E, free of cancellation.

Written in E (not C = I + 2E) so that strains of 1e-9 keep full relative precision: the probe
must solve kappa = 1e-9 as accurately as kappa = 100.

Saint Venant-Kirchhoff:  W = lambda/2 (tr E)^2 + mu tr(E^2).

Compressible neo-Hookean (the reference's):  W = mu/2 (tr C - 3) - mu ln J + lambda/2 (ln J)^2.
With A = 2E, det C = 1 + delta, delta = tr A + I2(A) + det A (exact) and g(delta) = delta -
ln(1 + delta) >= 0 (a short series for small |delta|), it is rewritten exactly as

    W = mu/2 (g(delta) - I2(A) - det A) + lambda/8 (delta - g(delta))^2,

every term of which is second order in E and computed without subtracting O(1) numbers.

Orthotropic (the sandwich's faces): the orthotropic Saint Venant-Kirchhoff energy

    W = 1/2 sum_ij C_ij e_ii e_jj + sum_{i<j} G_ij (e_ij^2 + e_ji^2),   e = R^T E R,

with e the Green strain in the material axes (R: rotation by the ply angle about the normal),
C the inverse of the normal block of the orthotropic compliance (1/E_i on the diagonal,
-nu_ij/E_i off it) and G_ij the shear moduli.  Its linearisation is orthotropic Hooke's law;
Li and Barbic (2015) start from the same energy and change it only under large compression
(inversion), which bending probes of sheets do not reach.  Shear moduli default to Huber's
estimate (config.huber_shear_moduli), which LB15 use to set them from E_i and nu_ij.  Both
index orders of e appear in every term, so ufl.diff gives the symmetric stress (an energy
written with e_12 alone gives a non-symmetric one: S_12 doubled, S_21 zero).
"""
from __future__ import annotations

import ufl


def _g(delta):
    """delta - ln(1 + delta): a 6-term series for |delta| < 1e-3 (truncation < 1e-18 relative);
    beyond, the direct form loses at most ~3.5 of 16 digits."""
    series = sum(((-1) ** n) * delta**n / n for n in range(2, 8))
    return ufl.conditional(ufl.lt(abs(delta), 1e-3), series, delta - ufl.ln(1 + delta))


def neo_hookean(E, lmbda, mu):
    A = 2 * E
    trA = ufl.tr(A)
    i2 = 0.5 * (trA**2 - ufl.inner(A, A))  # A symmetric: tr(A A) = A:A
    dA = ufl.det(A)
    delta = trA + i2 + dA
    g = _g(delta)
    return 0.5 * mu * (g - i2 - dA) + 0.125 * lmbda * (delta - g) ** 2


def saint_venant_kirchhoff(E, lmbda, mu):
    return 0.5 * lmbda * ufl.tr(E) ** 2 + mu * ufl.inner(E, E)


ENERGIES = {"neo-hookean": neo_hookean, "saint-venant-kirchhoff": saint_venant_kirchhoff}


def orthotropic_svk(E, C, G, cs):
    """C: 3x3 normal stiffness, G: (G12, G13, G23), cs: (cos, sin) of the ply angle."""
    R = ufl.as_matrix([[cs[0], -cs[1], 0.0], [cs[1], cs[0], 0.0], [0.0, 0.0, 1.0]])
    e = R.T * E * R
    W = 0.5 * sum(C[i, j] * e[i, i] * e[j, j] for i in range(3) for j in range(3))
    for g, (i, j) in zip((G[0], G[1], G[2]), ((0, 1), (0, 2), (1, 2))):
        W = W + g * (e[i, j] ** 2 + e[j, i] ** 2)
    return W


def material_constants(mesh, mat) -> tuple:
    """fem.Constants of one material (so a material change does not recompile the forms)."""
    import math

    import numpy as np
    from dolfinx import default_scalar_type, fem

    def c(x):
        return fem.Constant(mesh, np.array(x, dtype=default_scalar_type))  # a C-ordered copy

    if mat.orthotropic:
        C = mat.stiffness
        return (c(C[:3, :3]), c([C[5, 5], C[4, 4], C[3, 3]]),
                c([math.cos(mat.angle), math.sin(mat.angle)]))
    return tuple(c(x) for x in mat.lame)


def energy(model: str, E, constants):
    if model == "orthotropic":
        return orthotropic_svk(E, *constants)
    return ENERGIES[model](E, *constants)
