"""The relaxed strain map (nn/coupling.py) and the sheet whose membrane network is evaluated at
eps - g(kappa) ([material] membrane_coupling = "relaxed", macro/energy.py).

References: finite differences (the map's derivatives, the sheet's residual and Jacobian,
which carry the map's second derivatives), classical lamination theory (the sandwich's
relaxed strain at rest is -A^-1 B kappa), and an exactly representable target for the fit.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest


def _random_map(width=4, seed=3, kappa_scale=20.0, strain_scale=2e-2):
    """A strongly nonlinear map (weights of order one on kappa / 20 1/m)."""
    import torch

    from fenics_hom.nn.coupling import RelaxedStrainMap, _network

    torch.manual_seed(seed)
    net = _network(width)
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(2.0 * torch.randn_like(p))
    flat = torch.nn.utils.parameters_to_vector(net.parameters()).detach().numpy()
    return RelaxedStrainMap(flat, width, kappa_scale, strain_scale, {})


def test_map_derivatives_are_those_of_g():
    """G = dg/dk and T = sum_i n_i d2g_i/dk2 against central differences of g and of G^T n;
    g(0) = 0 exactly."""
    m = _random_map()
    rng = np.random.default_rng(0)
    k = rng.uniform(-25, 25, (5, 3))
    n = rng.normal(size=(5, 3))
    g, G, T = m(k, n)
    assert np.abs(m(np.zeros((1, 3)))[0]).max() == 0.0
    h = 1e-4
    for j in range(3):
        d = np.zeros(3)
        d[j] = h
        gp, Gp, _ = m(k + d)
        gm, Gm, _ = m(k - d)
        assert np.allclose((gp - gm) / (2 * h), G[:, :, j], rtol=1e-6, atol=1e-9 * np.abs(G).max())
        fd = (np.einsum("ni,nij->nj", n, Gp) - np.einsum("ni,nij->nj", n, Gm)) / (2 * h)
        assert np.allclose(fd, T[:, :, j], rtol=1e-5, atol=1e-7 * np.abs(T).max())
    assert np.abs(T).max() > 1e-3 * np.abs(G).max() / 25     # the test map is not linear


def test_fit_recovers_a_map_it_can_represent():
    """Samples of a network of the fit's own architecture: Levenberg-Marquardt from another
    start fits them to far below the strains' size (rms under 1e-4 of the largest strain),
    and the report says so."""
    from fenics_hom.nn.coupling import fit

    true = _random_map(width=4, seed=5)
    rng = np.random.default_rng(1)
    k = rng.uniform(-25, 25, (600, 3))
    eps = true(k)[0]
    m = fit(k, eps, width=4, iterations=300)
    err = np.abs(m(k)[0] - eps)
    assert err.max() < 1e-3 * np.abs(eps).max(), m.fit_report
    assert m.fit_report["rms_error"] < 1e-4 * np.abs(eps).max()
    assert m.fit_report["max_error"] == pytest.approx(list(err.max(0)), rel=1e-9)


def test_relaxed_map_at_rest_is_lamination_theory():
    """The sandwich's sweep: the fitted map's tangent at rest is classical lamination theory's
    -A^-1 B within 3 % of its largest entry (the +-45 faces couple twist to stretch), as the
    linear fit of nn/data.py relaxed_strain_map is."""
    from fenics_hom.experiments.compression import laminate_stiffness
    from fenics_hom.nn.coupling import from_sweep

    A, B, _ = (np.array(x) for x in laminate_stiffness("cells/sandwich.toml"))
    C_clt = -np.linalg.solve(A, B)
    m = from_sweep("data/sandwich_bending.h5")
    G0 = m.tangent0()
    assert np.abs(G0 - C_clt).max() < 0.03 * np.abs(C_clt).max(), (G0, C_clt)


def _relaxed_sheet(monkeypatch, gmap):
    """A small sheet with the sandwich's networks and the membrane network at eps - g(kappa),
    g the given map (in place of the sweep's fit)."""
    from fenics_hom.macro import energy
    from fenics_hom.macro.sheet import Sheet
    from tests.test_macro import strip

    monkeypatch.setattr(energy, "relaxed_map", lambda sweep, comm: gmap)
    base = strip(0.005, effects=("membrane", "bending"), geometry={"size": [0.02, 0.02]},
                 material={"bending_model": "models/sandwich-moment",
                           "membrane_model": "models/sandwich-membrane"})
    return Sheet(replace(base, material=replace(base.material, membrane_coupling="relaxed")))


def test_relaxed_sheet_residual_and_jacobian_are_exact(monkeypatch):
    """With a strongly nonlinear map the sheet's residual is the derivative of its energy and
    its Jacobian the derivative of its residual (central differences along a random
    direction, at a bent and stretched state): the map's Jacobian and its second
    derivatives (the T term) enter both.  Without the T term the Jacobian is off by more than
    the tolerance, so the check can fail."""
    s = _relaxed_sheet(monkeypatch, _random_map())
    s.set_load(0.0)
    rng = np.random.default_rng(2)
    X = s.X
    u = np.stack([0.003 * X[:, 0], -0.002 * X[:, 1],
                  -4.0 * (X[:, 0] - 0.01) ** 2 + 3.0 * X[:, 0] * X[:, 1]], 1).ravel()
    x = u[s.free]
    d = rng.normal(size=len(x)) * 1e-4
    s.update(x)
    g = s.gradient()
    H = s.hessian()
    Hd = H.createVecLeft()
    H.mult(_vec(H, d), Hd)
    h = 1e-4         # central differences: truncation ~ h^2, 3e-7 of the slope here
    e, gr = [], []
    for sign in (1, -1):
        s.update(x + sign * h * d)
        e.append(s.energy())
        gr.append(s.gradient())
    de = (e[0] - e[1]) / (2 * h)
    assert de == pytest.approx(float(g @ d), rel=1e-6)
    fd = (gr[0] - gr[1]) / (2 * h)
    assert np.abs(fd - Hd.array).max() < 1e-5 * np.abs(fd).max()
    # the same without the map's second derivatives (the state's networks are current, so
    # the next Hessian assembles the zeroed T as it is): visibly wrong
    s.update(x)
    s.hessian()
    s.model.membrane.T_q.x.array[:] = 0.0
    A = s.hessian()
    Ad = A.createVecLeft()
    A.mult(_vec(A, d), Ad)
    assert np.abs(fd - Ad.array).max() > 1e-3 * np.abs(fd).max()


def _vec(A, values):
    v = A.createVecRight()
    v.array[:] = values
    return v


def test_relaxed_coupling_recovers_the_laminate_coupling(monkeypatch):
    """The sandwich's networks on u = (a x, 0, -t x y), the membrane network at eps - g(kappa)
    with g fitted to the sandwich's sweep: the energy's odd part in t is laminate theory's
    2 int e.B.k within 3 %, as with the linear coupling (test_macro.py)."""
    from fenics_hom.experiments.compression import laminate_stiffness
    from fenics_hom.nn.coupling import from_sweep
    from tests.test_macro import _twisted_stretch_energy, odd_twist_energy

    a, t, size = 0.01, 0.5, 0.02
    A, B, D = (np.array(m) for m in laminate_stiffness("cells/sandwich.toml"))
    clt = (_twisted_stretch_energy(A, B, D, a, t, size)
           - _twisted_stretch_energy(A, B, D, a, -t, size))
    s = _relaxed_sheet(monkeypatch, from_sweep("data/sandwich_bending.h5"))
    assert odd_twist_energy(s, a, t) == pytest.approx(clt, rel=0.03)


def test_scene_names_the_coupling_choices():
    """[material] membrane_coupling: false, true or "relaxed"; anything else is refused with
    the field and the valid values named (exit 2 through ConfigError)."""
    from fenics_hom.config import ConfigError
    from tests.test_macro import strip

    models = {"bending_model": "models/sandwich-moment",
              "membrane_model": "models/sandwich-membrane"}
    sc = strip(0.005, effects=("membrane", "bending"),
               material={**models, "membrane_coupling": "relaxed"})
    assert sc.material.membrane_coupling == "relaxed"
    with pytest.raises(ConfigError, match=r"\[material\] membrane_coupling = 'nonlinear'.*"
                                          r"false, true.*relaxed"):
        strip(0.005, effects=("membrane", "bending"),
              material={**models, "membrane_coupling": "nonlinear"})
