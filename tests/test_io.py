"""The bending map used for ParaView output: x = Phi_k,theta(X + u)."""
import math

import numpy as np

from fenics_hom.io import mapped_positions


def test_map_is_a_cylinder_of_radius_one_over_k():
    k, theta = 50.0, 0.6
    c, s = math.cos(theta), math.sin(theta)
    t = np.linspace(-0.01, 0.01, 11)
    X = np.stack([t * c, t * s, np.zeros_like(t)], axis=1)          # a line along d, z = 0
    x = mapped_positions(X, np.zeros_like(X), k, theta)
    centre = np.array([0.0, 0.0, -1.0 / k])                           # bends towards -z
    r = np.linalg.norm((x - centre)[:, [0, 1, 2]] - np.outer((x - centre) @ [-s, c, 0], [-s, c, 0]),
                       axis=1)
    assert np.allclose(r, 1.0 / k, rtol=1e-12)
    assert np.all(x[:, 2] <= 1e-15)
    top = mapped_positions(X + [0, 0, 1e-3], np.zeros_like(X), k, theta)
    arc = np.linalg.norm(np.diff(top, axis=0), axis=1).sum()
    chord_mid = np.linalg.norm(np.diff(x, axis=0), axis=1).sum()
    # top fibres (z = 1 mm) stretch by exactly 1 + k z: the two polygons are similar
    assert abs(arc / chord_mid - (1 + k * 1e-3)) < 1e-12


def test_map_tends_to_identity_as_k_vanishes():
    X = np.random.default_rng(0).uniform(-0.01, 0.01, size=(20, 3))
    for k in (0.0, 1e-12):
        assert np.allclose(mapped_positions(X, np.zeros_like(X), k, 0.3), X, atol=1e-14)
