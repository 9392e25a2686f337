"""The thick structured sheet: energy-moment consistency, symmetry, the range's end."""
import math

import numpy as np
import pytest

from fenics_hom.config import load
from fenics_hom.probe import Probe


@pytest.fixture(scope="module")
def probe():
    return Probe(load("cells/structured.toml"))


def _dkappa(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([c * c, s * s, 2 * c * s])


def test_paper_moment_is_energy_consistent_at_small_curvature(probe):
    """Central difference of psi along the ray vs m . dkappa/dk (paper's m = int S z), 0.5 %."""
    k, dk = 10.0, 0.5
    for theta in (0.0, 0.7):
        lo, mid, hi = (probe.bend(x, theta) for x in (k - dk, k, k + dk))
        fd = (hi.energy_density - lo.energy_density) / (2 * dk)
        assert np.dot(mid.moment, _dkappa(theta)) == pytest.approx(fd, rel=5e-3)


def test_conjugate_moment_is_energy_consistent_over_the_range(probe):
    """The conjugate moment equals d psi/d k along the ray at large curvature as well."""
    theta = 0.3
    x = None
    for k in (30, 60, 90, 99):
        probe.bend(k, theta, x)
        x = probe.state()
    lo, mid, hi = (probe.bend(kk, theta, x) for kk in (99.0, 100.0, 101.0))
    fd = (hi.energy_density - lo.energy_density) / 2.0
    assert np.dot(mid.moment_conjugate, _dkappa(theta)) == pytest.approx(fd, rel=1e-4)
    assert mid.dpsi_dk == pytest.approx(fd, rel=1e-4)


def test_symmetric_cell_has_odd_moments(probe):
    a, b = probe.bend(80.0, 1.1), probe.bend(-80.0, 1.1)
    assert np.allclose(a.moment, -np.array(b.moment), rtol=0, atol=1e-6 * abs(a.moment[0]))
    assert a.energy_density == pytest.approx(b.energy_density, rel=1e-6)


@pytest.mark.parametrize("sign", [1, -1])
def test_range_end_converges_and_is_sensible(probe, sign):
    theta, x, psi_prev = 0.5, None, 0.0
    for k in range(10, 160, 10):
        kk = sign * k
        r = probe.bend(kk, theta, x)
        x = probe.state()
        assert all(math.isfinite(v) for v in r.moment + [r.energy_density])
        assert r.relative_residual <= 1e-8
        assert r.energy_density > psi_prev       # energy grows with |k|
        assert np.sign(np.dot(r.moment, _dkappa(theta))) == sign
        psi_prev = r.energy_density
    assert abs(r.curvature_magnitude) == 150
