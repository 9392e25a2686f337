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
    r = p.mean_free.r[: p.n_free]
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


def _voigt(k, theta):
    c, s = np.cos(theta), np.sin(theta)
    return k * np.array([c * c, s * s, 2 * c * s])


@pytest.mark.parametrize("k", [-110.0, -120.0, -140.0])
def test_energy_and_conjugate_moment_consistent_through_onset(closing_ray, k):
    """The paper's Fig. 3 claim as finite differences: before onset (-110 1/m), just past it
    (-120: the gap first closes between -110 and -120) and in contact (-140), dpsi/dk along
    the ray and dpsi/dtheta across it equal the conjugate moment's projections m . dkappa/dk
    and m . dkappa/dtheta (the barrier's share included), to the central differences' O(h^2)."""
    p, rays, states = closing_ray
    r = rays[k]
    m = np.array(r.moment_conjugate)
    # ht: at onset two faces meet parallel, and states a few 1e-4 rad apart can settle on
    # neighbouring equilibria (active sets of 80 vs 82 pairs, energies 3e-5 apart, measured at
    # +-2e-4 rad); 1e-3 rad steps over that and its O(h^2) error is still ~1e-7 of m k
    hk, ht = 0.05, 1e-3
    psi = {}
    for key, (kk, tt) in {"k+": (k + hk, 0.0), "k-": (k - hk, 0.0),
                          "t+": (k, ht), "t-": (k, -ht)}.items():
        psi[key] = p.bend(kk, tt, states[k]).energy_density
    fd_k = (psi["k+"] - psi["k-"]) / (2 * hk)
    fd_t = (psi["t+"] - psi["t-"]) / (2 * ht)
    dk = _voigt(1.0, 0.0)
    dt = (_voigt(k, ht) - _voigt(k, -ht)) / (2 * ht)
    assert m @ dk == pytest.approx(r.dpsi_dk, rel=1e-9)
    assert fd_k == pytest.approx(m @ dk, rel=1e-4)
    # across the ray the derivative is small (the cell's twist coupling): judge it on the scale
    # of the moment itself
    assert abs(fd_t - m @ dt) < 1e-4 * np.linalg.norm(m) * abs(k)


def test_barrier_conjugate_moment_local_model_matches_the_map():
    """The transverse component of the barrier's conjugate moment uses a parallel-surface
    model near each collision; applied to the two uniaxial directions, where the exact answer
    comes from the map (dB/dk, dB/dtheta), the same model agrees to its first-order error
    k s, s the largest distance of a collision's vertex from its centre."""
    import math

    from fenics_hom.contact import cylinder_map

    p = probe()
    x = None
    for k in (-120.0, -130.0, -140.0):
        p.bend(k, 0.3, x)
        x = p.state()
    b = p.extras[0]
    k, th = b._load()
    w = b.flat_positions()
    xs = cylinder_map(w, k, th)[0]
    col = b._collisions(xs)
    assert len(col) > 0
    d = np.array([math.cos(th), math.sin(th)])
    e = np.array([-d[1], d[0]])
    along = across = extent = 0.0
    for i in range(len(col)):
        ids = [j for j in col[i].vertex_ids(b.edges, b.faces) if j >= 0]
        g = np.asarray(b.barrier.gradient(col[i], xs[ids].ravel())).reshape(-1, 3)
        centre = np.r_[w[ids, :2].mean(axis=0), 0.0]
        gl = g @ cylinder_map(centre[None], k, th)[1][0]
        sd, se = (w[ids, :2] - centre[:2]) @ d, (w[ids, :2] - centre[:2]) @ e
        extent = max(extent, float(np.hypot(sd, se).max()))
        z = w[ids, 2]
        along += float((z * sd * (gl[:, :2] @ d) - 0.5 * sd**2 * gl[:, 2]).sum())
        across += float((z * (se * (gl[:, :2] @ d) + sd * (gl[:, :2] @ e))
                         - sd * se * gl[:, 2]).sum())
    gx = b.barrier.gradient(col, b.mesh, np.asfortranarray(xs))
    tol = abs(k) * extent
    assert 0 < tol < 0.2
    assert along == pytest.approx(b.dB_dk(), rel=tol)
    exact_across = float(gx @ b.map_theta_derivative(w, k, th).ravel()) / k
    assert across == pytest.approx(exact_across, rel=tol)


def test_onset_exactly_at_a_sample(closing_ray):
    """A sample where the closest pair sits at dhat (the barrier's support starts there; the
    barrier is C2 at dhat, so nothing jumps): located by the secant method on min_distance, it
    converges with a finite energy and a gap."""
    p, rays, states = closing_ray
    dhat = p.extras[0].dhat
    (k0, d0), (k1, d1) = (-110.0, rays[-110.0].min_distance), (-120.0, rays[-120.0].min_distance)
    assert d0 > dhat > d1
    x = states[-110.0]
    for _ in range(4):
        k2 = k1 + (dhat - d1) * (k1 - k0) / (d1 - d0)
        r = p.bend(k2, 0.0, x)
        (k0, d0), (k1, d1) = (k1, d1), (k2, r.min_distance)
        if abs(d1 - dhat) < 1e-3 * dhat:
            break
    assert abs(r.min_distance - dhat) < 1e-2 * dhat
    assert np.isfinite(r.energy_density) and r.relative_residual < 1e-6
    assert rays[-110.0].energy_density < r.energy_density < rays[-120.0].energy_density


def test_scales_closer_than_dhat_at_rest_are_refused():
    """IPC's barrier is active below dhat: a dhat larger than the rest gap would pre-stress the
    flat cell (psi(0) != 0, which no energy density with a stress-free rest state can fit).
    The cell file is refused with the field and its valid range named (exit 2 in every
    command)."""
    import copy

    from fenics_hom.config import ConfigError, parse

    d = copy.deepcopy(CELL)
    d["contact"] = {"dhat": 0.9e-3}            # the gaps are 0.6 mm
    with pytest.raises(ConfigError, match=r"dhat.*0.0006") as exc:
        parse(d, "scaled-test.toml")
    assert "scaled-test.toml" in str(exc.value)


def test_a_step_that_collision_detection_must_cut(capsys):
    """From the open state at -110 1/m straight to -150 1/m (no intermediate samples): the
    first full Newton steps would push the scales through each other; continuous collision
    detection cuts them, Newton still converges, and the scales stay apart."""
    import copy

    from fenics_hom.config import parse
    from fenics_hom.probe import Probe

    p = Probe(parse(copy.deepcopy(CELL), "scaled-test.toml"), verbose=True)
    p.bend(-110.0, 0.0)
    x = p.state()
    capsys.readouterr()
    r = p.bend(-150.0, 0.0, x)
    err = capsys.readouterr().err
    assert "step bounded by collision detection" in err
    assert r.contact_pairs > 0 and r.min_distance > 0 and np.isfinite(r.energy_density)
    assert r.relative_residual < 1e-6


@pytest.mark.parametrize("checks", ["both", "state only", "none"])
def test_a_load_step_never_carries_scales_through_each_other(closing_ray, checks):
    """The states at -100 and -110 1/m carried straight to -150 1/m (a coarse continuation's
    extrapolated guess): the new curvature moves every mapped point before Newton's first
    step, which collision detection, bounding Newton's steps at a fixed load, does not see.
    With neither of the probe's checks ("none") Newton converges to a state whose scales
    intersect: the case the checks exist for.  With both, the load path's check reaches
    -150 1/m through cut steps; with only the converged state's check, the intersecting state
    is refused and the step bisection recovers.  Either way: a converged state, no
    intersection."""
    _, _, states = closing_ray
    p = probe()
    if checks != "both":
        p._load_path_free = lambda *args: 1.0
    if checks == "none":
        p._refuse_intersections = lambda *args: None
    p.bend(-110.0, 0.0, states[-110.0])
    guess = states[-110.0] + 4.0 * (states[-110.0] - states[-100.0])
    r = p.bend(-150.0, 0.0, guess)
    if checks == "none":
        assert p.scales_intersect()
        return
    assert not p.scales_intersect()
    assert r.relative_residual < 1e-6 and r.min_distance > 0 and np.isfinite(r.energy_density)
    if checks == "both":
        assert p.timers["load_path_cuts"] > 0


def test_a_ray_continued_after_another_directions_solve(closing_ray):
    """A caller that solves another direction between a ray's steps (a study continuing a
    ray's states sideways) names the state its guess continues (`continues`): the load path
    is then checked from there, and the crossing step of the test above is cut along the ray
    to a converged, clean state.  Without it the probe can only compare with its last solve,
    of another direction, and must refuse the step.  (Not compared with the energy reached
    without the interleaved solve: from this 4x extrapolated guess into full contact the
    jammed scales have many equilibria, and start states that differ at round-off were seen
    to reach different ones.)"""
    from fenics_hom.solve import ConvergenceError

    _, _, states = closing_ray
    guess = states[-110.0] + 4.0 * (states[-110.0] - states[-100.0])
    p = probe()
    for named in (False, True):
        p.bend(-110.0, 0.0, states[-110.0])
        p.bend(-110.0, 0.02, p.state())     # another direction, solved in between
        if not named:
            with pytest.raises(ConvergenceError, match="another direction"):
                p.bend(-150.0, 0.0, guess)
            continue
        cuts = p.timers["load_path_cuts"]
        r = p.bend(-150.0, 0.0, guess, continues=(-110.0, states[-110.0]))
        assert p.timers["load_path_cuts"] > cuts and not p.scales_intersect()
        assert r.relative_residual < 1e-6 and r.min_distance > 0
        assert np.isfinite(r.energy_density)


def test_periodic_weights_keep_the_barrier_continuous_across_a_shared_edge():
    """A vertex passing over the edge two faces share, as a periodic cell sees it: the central
    scale's vertex over an image's faces, and its translate, the image's vertex over the
    central faces.  ipctk merges a vertex's two vertex-face pairs into one vertex-edge
    collision of weight 2 over the edge; the central share must multiply that weight, or the
    barrier jumps there (found at full contact in the scaled sweep: +1.3e-7 J within a
    Newton step of 1e-4)."""
    import ipctk

    from fenics_hom.contact import central_share

    quad = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float) * 1e-3
    far = np.array([5e-3, 0.0, 0.0])     # the translate, beyond the barrier's reach
    V = np.vstack([quad, [[0, 0, 0]], quad + far, [far]])
    F = np.array([[0, 1, 2], [1, 3, 2], [5, 6, 7], [6, 8, 7]], np.int32)
    E = ipctk.edges(F)
    mesh = ipctk.CollisionMesh(V, E, F)
    # vertices 0-3 an image's faces, 4 the central vertex; 5-8 the central faces, 9 the
    # image's vertex
    central = np.array([False] * 4 + [True] + [True] * 4 + [False])
    dhat = 1e-5
    barrier = ipctk.BarrierPotential(dhat, 1.0)
    energies = []
    for dx in (-1e-10, 0.0, 1e-10):     # over the shared edge's midpoint, and either side
        X = V.copy()
        X[4] = [0.5e-3 + dx, 0.5e-3, 1e-6]
        X[9] = X[4] + far
        col = ipctk.NormalCollisions()
        col.build(mesh, np.asfortranarray(X), dhat)
        central_share(col, central, E, F)
        energies.append(barrier(col, mesh, np.asfortranarray(X)))
    assert energies[1] > 0
    assert max(energies) - min(energies) < 1e-6 * energies[1]
