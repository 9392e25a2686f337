"""Contact between scales (fenics_hom/contact.py): the IPC barrier through the probe's map.

A 4 mm cell: a 0.4 mm substrate (E = 1 MPa) under a 3.4 x 3.4 x 1 mm scale (E = 100 MPa), gaps
of 0.6 mm.  Bending towards the scales (k < 0) closes the gaps at the scales' top edges once
|k| z_top L ~ gap, about 125 1/m.
"""
from __future__ import annotations

import numpy as np
import pytest

CELL = {
    "cell": {"type": "scaled", "size": [0.004, 0.004], "substrate_thickness": 0.0004,
             "scale_size": [0.0034, 0.0034], "scale_height": 0.001, "scale_material": "scale",
             "base": "substrate"},
    "materials": {"substrate": {"model": "neo-hookean", "youngs_modulus": 1.0e6,
                                "poisson_ratio": 0.4},
                  "scale": {"model": "neo-hookean", "youngs_modulus": 1.0e8,
                            "poisson_ratio": 0.3}},
    "contact": {},
    "mesh": {"element": "tet10", "size": 0.001},
}


def probe(contact=True):
    import copy

    from fenics_hom.config import parse
    from fenics_hom.probe import Probe

    d = copy.deepcopy(CELL)
    if not contact:
        d.pop("contact")
    return Probe(parse(d, "scaled-test.toml"))


@pytest.fixture(scope="module")
def closing_ray():
    """The closing ray to just past onset, warm-started as a sweep is."""
    p = probe()
    out, states, x = {}, {}, None
    for k in (-100.0, -110.0, -120.0, -125.0, -130.0, -140.0):
        r = p.bend(k, 0.0, x)
        x = p.state()
        out[k], states[k] = r, x
    return p, out, states


def test_undeclared_contact_costs_nothing_and_opening_is_free():
    """Without [contact] nothing of it is built; with it, the opening direction (scales apart)
    has no active pair and the same energy to round-off."""
    plain, with_c = probe(contact=False), probe()
    assert plain.extras == []
    a, b = plain.bend(60.0, 0.3), with_c.bend(60.0, 0.3)
    assert a.min_distance == 0.0 and a.contact_pairs == 0
    assert b.contact_pairs == 0 and b.min_distance > 0.5e-3
    assert b.energy_density == pytest.approx(a.energy_density, rel=1e-12)


def test_barrier_derivatives_through_the_map(closing_ray):
    """Gradient and Hessian of the barrier in the reduced unknowns (map, periodic images and
    the zero-mean normal correction included) against central finite differences, at a state
    with active pairs."""
    p, rays, states = closing_ray
    x0 = states[-125.0]
    p.forms.k.value = -125.0
    p.update(x0)
    bar = p.extras[0]
    rep = bar.report()
    assert rep["contact_pairs"] > 0
    rng = np.random.default_rng(0)
    # a step far below the smallest distance, where the barrier is smooth
    v = rng.standard_normal(len(x0)) * 1e-6 * rep["min_distance"]
    p.update(x0)
    g = bar.gradient()
    Hc, b, gamma = bar.hessian()
    vals = []
    for sgn in (1, -1):
        p.update(x0 + sgn * v)
        vals.append((bar.energy(), bar.gradient()))
    p.update(x0)
    fd = (vals[0][0] - vals[1][0]) / 2
    assert g @ v == pytest.approx(fd, rel=1e-5)
    # the Hessian in z: W^T M W minus the rank-2 zero-mean terms (as the probe's solver adds)
    r = p.mean_free.r[: p.nfree]
    Hv = Hc @ v - r * (b @ v) - b * (r @ v) + gamma * r * (r @ v)
    fdg = (vals[0][1] - vals[1][1]) / 2
    assert np.abs(Hv - fdg).max() < 1e-4 * np.abs(fdg).max()


def test_contact_stiffens_the_closing_side(closing_ray):
    """Past onset the moment-curvature slope on the closing side is several times the slope
    before it; every state keeps the scales apart (min_distance > 0, no NaN)."""
    _, rays, _ = closing_ray
    m = {k: r.moment[0] for k, r in rays.items()}
    before = (m[-110.0] - m[-100.0]) / -10.0
    after = (m[-140.0] - m[-130.0]) / -10.0
    assert rays[-100.0].contact_pairs == 0 and rays[-140.0].contact_pairs > 0
    assert after > 3 * before > 0
    for r in rays.values():
        assert r.min_distance > 0 and np.isfinite(r.energy_density)


def test_contact_needs_scales():
    from fenics_hom.config import ConfigError, parse

    d = {"cell": {"type": "plate", "size": [0.004, 0.004], "thickness": 0.001},
         "material": {"youngs_modulus": 1e6, "poisson_ratio": 0.3}, "contact": {}}
    with pytest.raises(ConfigError, match="contact"):
        parse(d, "plate.toml")
