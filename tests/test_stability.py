"""Stability of converged probe states (fenics_hom/stability.py): the inertia of the zero-mean
reduced Hessian against dense eigenvalues, and a compressed thin plate past its Euler load,
whose flat state is a saddle the probe must report and leave."""
import dataclasses
import math

import numpy as np
import pytest

from fenics_hom.probe import Probe
from fenics_hom.stability import negative_modes


def _with_stability(config, mode):
    return dataclasses.replace(config, solver=dataclasses.replace(config.solver, stability=mode))


def _dense_reduced_hessian(probe):
    A = probe.hessian()
    probe.linear.factor(A)
    n = probe.n_free
    K = np.column_stack([probe.linear.reduced_mult(A, e) for e in np.eye(n)])
    return A, 0.5 * (K + K.T), np.abs(K - K.T).max() / np.abs(K).max()


def test_reduced_hessian_is_the_gradients_derivative(plate_config):
    """K' x (the Woodbury operator the inertia is counted on) against central differences of
    the reduced gradient, at a bent state."""
    probe = Probe(plate_config(mesh__size=0.002))
    probe.bend(40.0, 0.3)
    x = probe.state()
    A, _, asym = _dense_reduced_hessian(probe)
    assert asym < 1e-10
    d = np.random.default_rng(0).standard_normal(len(x)) * np.abs(x).max()
    h = 1e-6
    probe.update(x + h * d)
    gp = probe.gradient()
    probe.update(x - h * d)
    gm = probe.gradient()
    probe.update(x)
    fd = (gp - gm) / (2 * h)
    Kd = probe.linear.reduced_mult(A, d)
    assert np.linalg.norm(Kd - fd) < 1e-6 * np.linalg.norm(Kd)


def test_inertia_counts_match_dense_eigenvalues(plate_config):
    """Haynsworth's count (MUMPS's negative pivots of Kr - sigma I plus the rank-2 term's
    correction) equals the number of eigenvalues of K' below sigma, for shifts between
    eigenvalues of a bent plate cell's dense reduced Hessian."""
    probe = Probe(plate_config(mesh__size=0.002))
    probe.bend(40.0, 0.3)
    A, K, _ = _dense_reduced_hessian(probe)
    lam = np.linalg.eigvalsh(K)
    assert negative_modes(probe, probe.linear) == int((lam < 0).sum()) == 0
    for j in (1, 4, 17):
        sigma = 0.5 * (lam[j - 1] + lam[j])
        As = A.copy()
        As.shift(-sigma)
        probe.linear.factor(As)
        assert probe.linear.negative_pivots() == j, (j, sigma, lam[:j + 1])


# a 0.2 mm plate in a 4 mm cell: Euler strain of the (1, 0) periodic mode
# (2 pi / L)^2 t^2 / 12 = 0.8 %, the next modes (0, 1) and (1, 1) need 2.5-2.7 % when only
# F11 is shortened (the transverse stress is nu times the axial)
THIN = dict(cell__thickness=0.0002, mesh__size=0.0005)
EULER = (2 * math.pi / 0.004) ** 2 * 0.0002 ** 2 / 12


@pytest.mark.parametrize("strain", [0.5 * EULER, 2.0 * EULER])
def test_compressed_plate_saddle_is_reported(plate_config, strain):
    """Below its Euler load the flat compressed plate is a minimum; above it, a saddle."""
    probe = Probe(_with_stability(plate_config(**THIN), "report"), fix_macro=True)
    res = probe.stretch(np.array([-strain, 0.0, 0.0]))
    flat = np.abs(probe.forms.u.x.array[2::3]).max()
    # still flat (Newton kept the symmetric state): |u3| no more than the Poisson thickening,
    # nu / (1 - nu) strain t / 2 < 1e-6 m, far below a buckle's tenth of the thickness
    assert flat < 0.01 * 0.0002
    if strain < EULER:
        assert res.negative_modes == 0
    else:
        assert res.negative_modes >= 1


def test_compressed_plate_leaves_the_saddle(plate_config):
    """stability = "leave": past the Euler load the probe returns the buckled minimum, lower
    in energy than the flat saddle and with no negative mode left."""
    strain = 2.0 * EULER
    flat = Probe(_with_stability(plate_config(**THIN), "report"), fix_macro=True)
    e_flat = flat.stretch(np.array([-strain, 0.0, 0.0])).energy_density
    probe = Probe(_with_stability(plate_config(**THIN), "leave"), fix_macro=True)
    res = probe.stretch(np.array([-strain, 0.0, 0.0]))
    assert res.saddles_left >= 1 and res.negative_modes == 0
    assert res.energy_density < (1 - 1e-3) * e_flat
    # the buckle's amplitude: a visible fraction of the thickness
    assert np.abs(probe.forms.u.x.array[2::3]).max() > 0.1 * 0.0002
