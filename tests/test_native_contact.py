"""The IPC barrier between the scales of a native (tiled, non-periodic) scaled sample
(contact.SampleBarrier in macro/native.NativeScaled): derivatives by finite differences with
pairs active, collision detection cutting a step that would interpenetrate, and nothing built
when contact is not declared.

Two cells of the contact tests' 4 mm scaled cell side by side (8 x 4 mm); the scales are
brought within dhat of each other by bending the flat sample onto a cylinder (the map the
probe uses), closing the gap at their top edges.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from tests.test_contact import CELL

SCENE = {"scene": {"name": "two-scales", "effects": ["membrane", "bending"]},
         "geometry": {"shape": "rectangle", "size": [0.008, 0.004], "mesh_size": 0.002},
         "material": {"thickness": 0.0014, "youngs_modulus": 1e6, "poisson_ratio": 0.4},
         "boundary": {"pinned": ["left", "right"]},
         "load": {"compression": 1e-4, "steps": 1}}


def sample(contact=True):
    from fenics_hom.config import parse
    from fenics_hom.macro.native import native_cell_sample
    from fenics_hom.macro.scene import parse as parse_scene

    d = copy.deepcopy(CELL)
    if not contact:
        d.pop("contact")
    return native_cell_sample(parse_scene(copy.deepcopy(SCENE), "two-scales.toml",
                                          bending_network=True), parse(d, "scaled-test.toml"))


def bend(p, k):
    """Free dofs of the sample bent to curvature k along x about its centre (k < 0 closes the
    gaps): the substrate on the probe's cylinder map, each scale turned rigidly with the
    mid-plane under its centre (a map of the whole solid would shorten the scales' tops with
    the gaps, and close them only by the factor 1 + k z)."""
    from fenics_hom.contact import cylinder_map

    X = p.X.copy()
    X[:, 0] -= 0.004
    x = cylinder_map(X, k, 0.0)[0]
    t, L = CELL["cell"]["substrate_thickness"], CELL["cell"]["size"][0]
    scale = X[:, 2] > 0.5 * t - 1e-9
    centre = (np.floor(X[scale, 0] / L) + 0.5) * L
    base = np.stack([centre, X[scale, 1], np.zeros(scale.sum())], axis=1)
    mid, J = cylinder_map(base, k, 0.0)
    x[scale] = mid + np.einsum("nij,nj->ni", J, X[scale] - base)
    u = np.zeros((len(X), p.block))
    u[:, :3] = x - X
    return u.ravel()[p.free]


@pytest.fixture(scope="module")
def in_contact():
    """The sample bent until the scales are within dhat / 2 (pairs active; the distance falls
    steadily on the way, so they have not passed through each other)."""
    p = sample()
    last = np.inf
    for k in np.arange(-120.0, -200.0, -0.5):
        x = bend(p, k)
        p.update(x)
        rep = p.contact_report()
        assert rep["min_distance"] < last
        last = rep["min_distance"]
        if rep["min_distance"] < 0.5 * p.barrier.dhat:
            assert rep["contact_pairs"] > 0 and rep["min_distance"] > 0.0
            # off the aligned configuration of two box meshes (vertices facing triangle edges
            # exactly, where the distance's Hessian jumps between point-triangle and
            # point-edge): a random shake of 1 % of dhat
            x = x + np.random.default_rng(1).standard_normal(len(x)) * 0.01 * p.barrier.dhat
            p.update(x)
            assert 0.0 < p.contact_report()["min_distance"] < 0.6 * p.barrier.dhat
            return p, x
    pytest.fail("the scales never came within dhat / 2")


def test_undeclared_contact_builds_nothing():
    p = sample(contact=False)
    assert p.barrier is None and p.contact_report()["contact_pairs"] == 0
    assert p.max_step(np.zeros(len(p.free)), np.ones(len(p.free))) == 1.0


def _mult(A, v):
    from petsc4py import PETSc

    y = A.createVecLeft()
    A.mult(PETSc.Vec().createWithArray(v.copy()), y)
    return y.array.copy()


def test_barrier_gradient_and_hessian_by_finite_differences(in_contact):
    """Central differences along a random direction (steps of 1e-4 dhat; the barrier is
    more than 1e-3 of the total change): the total gradient, the barrier's own gradient, and
    the barrier's Hessian (the sample's minus that of the same sample without contact)
    against differences of the barrier gradient."""
    p, x = in_contact
    assert p.barrier.energy() > 0.0
    rng = np.random.default_rng(0)
    v = rng.standard_normal(len(x))
    v *= 1e-4 * p.barrier.dhat / np.abs(v).max()

    def at(y, f):
        p.update(y)
        return f()

    def barrier_gradient():
        g = np.zeros(len(x))
        p.barrier.add_gradient(g)
        return g

    g, gb = at(x, p.gradient), at(x, barrier_gradient)
    assert abs(gb @ v) > 1e-3 * abs(g @ v)          # the barrier matters in this state
    # the total by Richardson's extrapolation of two central differences (fourth order: the
    # elastic energy's third derivatives are large in this bent state)
    d1, d2 = ((at(x + h, p.energy) - at(x - h, p.energy)) / 2 for h in (v, 0.5 * v))
    assert g @ v == pytest.approx((8 * d2 - d1) / 3, rel=1e-6)
    fd_b = (at(x + v, p.barrier.energy) - at(x - v, p.barrier.energy)) / 2
    assert gb @ v == pytest.approx(fd_b, rel=1e-5)

    plain = sample(contact=False)
    assert np.array_equal(plain.free, p.free)
    plain.update(x)
    hb = _mult(at(x, p.hessian), v) - _mult(plain.hessian(), v)
    fd_hb = (at(x + v, barrier_gradient) - at(x - v, barrier_gradient)) / 2
    assert np.linalg.norm(hb - fd_hb) < 1e-6 * np.linalg.norm(fd_hb)


def test_collision_detection_cuts_an_interpenetrating_step(in_contact):
    """A step that bends the scales far through each other is cut to a fraction in (0, 1);
    the state at 0.9 of it (as the line search takes) is intersection-free."""
    p, x = in_contact
    dx = bend(p, -400.0) - x
    frac = p.max_step(x, dx)
    assert 0.0 < frac < 1.0
    p.update(x + 0.9 * frac * dx)
    assert p.contact_report()["min_distance"] > 0.0 and np.isfinite(p.energy())
