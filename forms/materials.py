r"""Hyperelastic energy densities W(E) written in the Green strain E, free of cancellation.

Written in E (not C = I + 2E) so that strains of 1e-9 keep full relative precision: the probe
must solve kappa = 1e-9 as accurately as kappa = 100.

Saint Venant-Kirchhoff:  W = lambda/2 (tr E)^2 + mu tr(E^2).

Compressible neo-Hookean (the reference's):  W = mu/2 (tr C - 3) - mu ln J + lambda/2 (ln J)^2.
With A = 2E, det C = 1 + delta, delta = tr A + I2(A) + det A (exact) and g(delta) = delta -
ln(1 + delta) >= 0 (a short series for small |delta|), it is rewritten exactly as

    W = mu/2 (g(delta) - I2(A) - det A) + lambda/8 (delta - g(delta))^2,

every term of which is second order in E and computed without subtracting O(1) numbers.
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
