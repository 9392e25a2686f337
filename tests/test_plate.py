"""Homogeneous isotropic plate against classical plate theory, and hard cases.

Closed form (Kirchhoff plate theory, e.g. Timoshenko & Woinowsky-Krieger, Theory of Plates and
Shells, ch. 1): D = E h^3 / (12 (1 - nu^2)),
m = D [[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu)/2]] (k11, k22, 2 k12), psi = 1/2 kappa . m.
For small curvature the exact 3D solution is a quadratic displacement, which P2 tets represent
exactly, so the probe must match to far better than the 0.5 % asked for.
"""
import math

import numpy as np
import pytest

from fenics_hom.probe import Probe, voigt_curvature
from fenics_hom.solve import ConvergenceError


def closed_form(E, nu, h, k, theta):
    D = E * h**3 / (12 * (1 - nu**2))
    Dm = D * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, 0.5 * (1 - nu)]])
    kap = voigt_curvature(k, theta)
    m = Dm @ kap
    return 0.5 * kap @ m, m, D


@pytest.mark.parametrize("model", ["neo-hookean", "saint-venant-kirchhoff"])
def test_plate_matches_plate_theory_at_several_angles(plate_config, model):
    probe = Probe(plate_config(material__model=model))
    k = 0.5
    for theta in (0.0, 0.4, math.pi / 2, 2.5):
        r = probe.bend(k, theta)
        psi, m, D = closed_form(1e6, 0.3, 1e-3, k, theta)
        assert r.energy_density == pytest.approx(psi, rel=5e-3)
        assert np.allclose(r.moment, m, rtol=0, atol=5e-3 * D * k)
        assert np.allclose(r.moment_conjugate, m, rtol=0, atol=5e-3 * D * k)
        assert r.energy_density == pytest.approx(0.5 * np.dot(r.curvature, r.moment), rel=1e-3)
    r0 = probe.bend(k, 0.0)
    assert r0.moment[1] / r0.moment[0] == pytest.approx(0.3, rel=5e-3)  # m22/m11 = nu


def test_results_do_not_depend_on_units(plate_config):
    """Lengths x10, curvature /10: strains are equal, psi scales x10, m x100 (E h^3 k)."""
    a = Probe(plate_config()).bend(2.0, 0.3)
    b = Probe(plate_config(cell__size=[0.04, 0.04], cell__thickness=0.01, mesh__size=0.01)
              ).bend(0.2, 0.3)
    assert b.energy_density == pytest.approx(10 * a.energy_density, rel=1e-6)
    assert np.allclose(b.moment, 100 * np.array(a.moment), rtol=1e-6, atol=1e-9 * abs(b.moment[0]))
    assert b.newton_iterations == a.newton_iterations


def test_zero_and_tiny_curvature_are_solved(plate_config):
    probe = Probe(plate_config())
    r0 = probe.bend(0.0, 0.7)
    assert r0.newton_iterations == 0 and r0.energy_density == 0.0 and r0.moment == [0, 0, 0]
    r = probe.bend(1e-9, 0.7)
    assert r.newton_iterations >= 1, "tiny curvature must be solved, not accepted at the start"
    psi, m, D = closed_form(1e6, 0.3, 1e-3, 1e-9, 0.7)
    assert r.energy_density == pytest.approx(psi, rel=5e-3)
    assert np.allclose(r.moment, m, rtol=0, atol=5e-3 * D * 1e-9)
    assert all(math.isfinite(x) for x in r.moment + [r.energy_density])


def test_near_incompressible_plate(plate_config):
    r = Probe(plate_config(material__poisson_ratio=0.49)).bend(0.5, 0.2)
    psi, m, D = closed_form(1e6, 0.49, 1e-3, 0.5, 0.2)
    assert r.energy_density == pytest.approx(psi, rel=5e-3)
    assert np.allclose(r.moment, m, rtol=0, atol=5e-3 * D * 0.5)


def test_cell_ten_times_thinner_than_wide(plate_config):
    r = Probe(plate_config(cell__size=[0.01, 0.01], mesh__size=0.002)).bend(1.0, 0.6)
    psi, m, D = closed_form(1e6, 0.3, 1e-3, 1.0, 0.6)
    assert r.energy_density == pytest.approx(psi, rel=5e-3)
    assert np.allclose(r.moment, m, rtol=0, atol=5e-3 * D)


def test_stiffness_contrast_1_to_1000_stripes(plate_config):
    """Stripes of E = 1e9 and 1e6 Pa (nu = 0), each half the cell, parallel to y.

    Bending along the stripes (curvature k22) loads them in parallel: D22 is the arithmetic
    mean of E h^3/12.  Bending across them (k11) loads them in series: thin-plate theory gives
    the harmonic mean, and the 3D cell must lie between the two bounds.
    """
    from fenics_hom.config import parse

    from .conftest import plate_dict

    d = plate_dict(mesh__size=0.0005)
    del d["material"]
    d["materials"] = {"soft": {"model": "saint-venant-kirchhoff", "youngs_modulus": 1e6,
                               "poisson_ratio": 0.0},
                      "stiff": {"model": "saint-venant-kirchhoff", "youngs_modulus": 1e9,
                                "poisson_ratio": 0.0}}
    d["cell"]["base"] = "soft"
    d["cell"]["regions"] = [{"material": "stiff",
                             "polygon": [[0, 0], [0.002, 0], [0.002, 0.004], [0, 0.004]]}]
    probe = Probe(parse(d, "stripes.toml"))
    h, k = 1e-3, 0.5
    arith = 0.5 * (1e9 + 1e6) * h**3 / 12
    harm = 1.0 / (0.5 * (12 / (1e9 * h**3) + 12 / (1e6 * h**3)))
    r22 = probe.bend(k, math.pi / 2)
    r11 = probe.bend(k, 0.0)
    for r in (r22, r11):
        assert r.residual_norm == r.residual_norm and math.isfinite(r.energy_density)
    assert r22.moment[1] / k == pytest.approx(arith, rel=1e-2)
    assert harm * 0.999 <= r11.moment[0] / k <= arith


def test_non_convergence_is_a_clear_error_not_nan(plate_config):
    probe = Probe(plate_config(solver__max_iterations=1, solver__rtol=1e-14))
    with pytest.raises(ConvergenceError, match="did not converge") as err:
        probe.bend(50.0, 0.0)
    assert "residual history" in str(err.value)
