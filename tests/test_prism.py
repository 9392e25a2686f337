"""Quadratic wedges (prism18) and orthotropic plies against classical laminate theory.

References are independent of the probe: the plate's closed form D = E h^3 / (12 (1 - nu^2)) and
CLT (tests/clt.py) with each ply's plane-stress stiffness from its engineering constants.  Under
uniform curvature an infinite laminate is in exact plane stress with strains linear in z per
ply, so the 3D cell must reproduce CLT in the small-curvature limit: D* = D - B A^-1 B with the
macro stretch free, D with F = I.  Layups: symmetric cross-ply, unsymmetric cross-ply and the
paper's angle-ply sandwich (+pi/4 face, soft core, -pi/4 face), all with B != 0 except the first.
"""
import math

import numpy as np
import pytest

from fenics_hom.config import ConfigError, parse
from fenics_hom.laminate import bending_stiffness, probe_stiffness
from fenics_hom.probe import Probe

from .clt import laminate, q_material, q_rotated, reduced

# the paper's sandwich: 4 E1 = E2 = 4 E3, nu = 0.25, core 4 E = E3, nu = 0.45
FACE = dict(youngs_moduli=[2.0e6, 8.0e6, 2.0e6], poisson_ratios=[0.25, 0.25, 0.25])
CORE = dict(model="neo-hookean", youngs_modulus=5.0e5, poisson_ratio=0.45)


def huber(Ei, Ej, nu_ij):
    """G_ij = sqrt(E_i E_j) / (2 (1 + sqrt(nu_ij nu_ji))), nu_ji = nu_ij E_j / E_i."""
    return math.sqrt(Ei * Ej) / (2 * (1 + math.sqrt(nu_ij * nu_ij * Ej / Ei)))


def ortho(angle, **kw):
    return {"model": "orthotropic", **FACE, "angle": angle, **kw}


def q_of(mat):
    if mat.get("model") == "orthotropic":
        E1, E2, _ = mat["youngs_moduli"]
        nu12 = mat["poisson_ratios"][0]
        G12 = mat.get("shear_moduli", [huber(E1, E2, nu12)])[0]
        return q_rotated(q_material(E1, E2, nu12, G12), mat.get("angle", 0.0))
    E, nu = mat["youngs_modulus"], mat["poisson_ratio"]
    return q_material(E, E, nu, E / (2 * (1 + nu)))


def layered(layers, materials, size=0.004, element="prism18", mesh_size=0.001, **mesh):
    d = {"cell": {"type": "layered", "size": [size, size],
                  "layers": [{"thickness": t, "material": m} for t, m in layers]},
         "materials": materials,
         "mesh": {"element": element, "size": mesh_size, "layers_per_ply": 2, **mesh}}
    return parse(d, "laminate.toml")


def clt_of(layers, materials):
    return laminate([(t, q_of(materials[m])) for t, m in layers])


LAYUPS = {
    "symmetric-cross-ply": ([(3e-4, "a"), (4e-4, "b"), (3e-4, "a")],
                            {"a": ortho(0.0), "b": ortho(math.pi / 2)}),
    "unsymmetric-cross-ply": ([(4e-4, "a"), (6e-4, "b")],
                              {"a": ortho(0.0, shear_moduli=[1.5e6, 1.0e6, 1.0e6]),
                               "b": ortho(math.pi / 2, shear_moduli=[1.5e6, 1.0e6, 1.0e6])}),
    "angle-ply-sandwich": ([(3e-4, "fb"), (1e-3, "core"), (3e-4, "ft")],
                           {"fb": ortho(math.pi / 4), "core": CORE, "ft": ortho(-math.pi / 4)}),
}


def close(Dp, Dref, tol=1e-2):
    return np.abs(Dp - Dref).max() <= tol * np.abs(Dref).max()


@pytest.mark.parametrize("name", list(LAYUPS))
def test_layup_free_macro_gives_reduced_stiffness(name):
    layers, mats = LAYUPS[name]
    A, B, D = clt_of(layers, mats)
    Dstar = reduced(A, B, D)
    Dp = probe_stiffness(Probe(layered(layers, mats)))
    assert close(Dp, Dstar), (Dp, Dstar)
    if name != "symmetric-cross-ply":      # here the relaxation is what makes the difference
        assert not close(Dp, D, 0.03)


@pytest.mark.parametrize("name", ["unsymmetric-cross-ply", "angle-ply-sandwich"])
def test_layup_fixed_macro_gives_D(name):
    layers, mats = LAYUPS[name]
    _, _, D = clt_of(layers, mats)
    Dp = probe_stiffness(Probe(layered(layers, mats), fix_macro=True))
    assert close(Dp, D), (Dp, D)


def test_sandwich_is_anticlastic_and_twist_coupled():
    """The angle-ply sandwich: a uniaxial curvature draws a same-sign orthogonal moment (m22/m11
    > 0, so with m22 = 0 the sheet bends into a saddle) as CLT's D*12 / D*11 predicts."""
    layers, mats = LAYUPS["angle-ply-sandwich"]
    Dstar = reduced(*clt_of(layers, mats))
    r = Probe(layered(layers, mats)).bend(0.5, 0.0)
    ratio = r.moment[1] / r.moment[0]
    assert ratio > 0
    assert abs(ratio - Dstar[1, 0] / Dstar[0, 0]) < 0.01 * abs(Dstar[1, 0] / Dstar[0, 0]) + 1e-3


def plate(element, **mesh):
    return parse({"cell": {"type": "plate", "size": [0.004, 0.004], "thickness": 1e-3},
                  "material": {"model": "neo-hookean", "youngs_modulus": 1e6,
                               "poisson_ratio": 0.3},
                  "mesh": {"element": element, "size": 0.001, "layers": 2, **mesh}}, "plate")


def test_prism_and_tet_plates_agree_with_closed_form():
    E, nu, h = 1e6, 0.3, 1e-3
    D = E * h**3 / (12 * (1 - nu**2))
    m = {}
    for element in ("prism18", "tet10"):
        r = Probe(plate(element)).bend(1.0, 0.0)
        m[element] = np.array(r.moment)
        assert abs(r.moment[0] - D) < 1e-3 * D
        assert abs(r.moment[1] / r.moment[0] - nu) < 1e-3 * nu
    assert np.abs(m["prism18"] - m["tet10"]).max() < 1e-3 * D


def test_orthotropic_single_ply_on_tets_and_prisms():
    """[materials.*] orthotropic works for plate cells too (tets and wedges alike)."""
    mat = ortho(0.3, shear_moduli=[1.5e6, 1.0e6, 1.0e6])
    h = 1e-3
    D = q_of(mat) * h**3 / 12
    for element in ("tet10", "prism18"):
        cfg = parse({"cell": {"type": "plate", "size": [0.004, 0.004], "thickness": h},
                     "material": mat,
                     "mesh": {"element": element, "size": 0.001, "layers": 2}}, "ply.toml")
        assert close(probe_stiffness(Probe(cfg)), D)


# ------------------------------------------------------------------------------- hard cases
HARD = {
    "face-core-ratio-1000": ([(3e-4, "fb"), (1e-3, "core"), (3e-4, "ft")],
                             {"fb": ortho(math.pi / 4), "ft": ortho(-math.pi / 4),
                              "core": dict(CORE, youngs_modulus=2.0e6 / 1000)}),
    "core-nu-0.49": ([(3e-4, "fb"), (1e-3, "core"), (3e-4, "ft")],
                     {"fb": ortho(math.pi / 4), "ft": ortho(-math.pi / 4),
                      "core": dict(CORE, poisson_ratio=0.49)}),
    # 20x thinner than the cell is wide: 0.2 mm sandwich on a 4 mm cell
    "thin-sandwich": ([(3.75e-5, "fb"), (1.25e-4, "core"), (3.75e-5, "ft")],
                      {"fb": ortho(math.pi / 4), "core": CORE, "ft": ortho(-math.pi / 4)}),
}


# Largest curvature each must reach.  With a 1000x softer core the compressed face wrinkles
# (a real instability: several equilibria exist beyond about k = 30 1/m, and full and modified
# Newton find different ones), so that sandwich is held to the range before it.
K_MAX = {"face-core-ratio-1000": 25.0, "core-nu-0.49": 100.0, "thin-sandwich": 100.0}


@pytest.mark.parametrize("name", list(HARD))
def test_hard_sandwiches_stable_and_accurate(name):
    layers, mats = HARD[name]
    A, B, D = clt_of(layers, mats)
    Dstar = reduced(A, B, D)
    probe = Probe(layered(layers, mats))
    Dp = probe_stiffness(probe)
    assert np.isfinite(Dp).all()
    assert close(Dp, Dstar), (Dp, Dstar)
    r = probe.bend(K_MAX[name], 0.3)     # large curvature: converges, finite
    assert r.relative_residual < 1e-6 and np.isfinite(r.moment).all()


# ------------------------------------------------------------------------------- schema
def test_orthotropic_schema_errors():
    base = {"cell": {"type": "plate", "size": [0.004, 0.004], "thickness": 1e-3}}
    with pytest.raises(ConfigError, match=r"ply.toml: \[material\] poisson_ratios .*nu12"):
        parse({**base, "material": ortho(0.0, poisson_ratios=[2.5, 0.25, 0.25])}, "ply.toml")
    with pytest.raises(ConfigError, match=r"youngs_moduli .*> 0"):
        parse({**base, "material": ortho(0.0, youngs_moduli=[1e6, -1e6, 1e6])}, "ply.toml")
    with pytest.raises(ConfigError, match=r"shear_moduli .*3 finite"):
        parse({**base, "material": ortho(0.0, shear_moduli=[1e6, 1e6])}, "ply.toml")
    with pytest.raises(ConfigError, match=r"unknown key.*youngs_modulus"):
        parse({**base, "material": ortho(0.0, youngs_modulus=1e6)}, "ply.toml")
    with pytest.raises(ConfigError, match=r"\[mesh\] element"):
        parse({**base, "material": CORE, "mesh": {"element": "prism15"}}, "ply.toml")


@pytest.mark.parametrize("name", list(LAYUPS))
def test_package_clt_estimate_matches_independent_clt(name):
    """fenics_hom.laminate (static condensation + tensor rotation) against the tests' CLT
    (compliance inversion + unit-strain rotation): two routes to the same D and D*."""
    layers, mats = LAYUPS[name]
    cfg = layered(layers, mats)
    A, B, D = clt_of(layers, mats)
    assert np.allclose(bending_stiffness(cfg, free_macro=False), D, rtol=1e-10, atol=0)
    assert np.allclose(bending_stiffness(cfg), reduced(A, B, D), rtol=1e-10,
                       atol=1e-12 * np.abs(D).max())


def test_sandwich_cell_file_matches_laminate_theory():
    """cells/sandwich.toml, as the sweep runs it (prism18, 0.5 mm, 2 layers per ply, Huber shear
    moduli): full D* within 1 % of CLT, D12 > 0 (anticlastic) and D16 = 0 (an antisymmetric
    angle-ply: its +-pi/4 faces couple stretch to twist through B16, B26, not D16)."""
    from pathlib import Path

    from fenics_hom.config import load

    cfg = load(Path(__file__).parents[1] / "cells" / "sandwich.toml")
    mats = {"fb": ortho(math.pi / 4), "core": CORE, "ft": ortho(-math.pi / 4)}
    Dstar = reduced(*clt_of([(3e-4, "fb"), (1e-3, "core"), (3e-4, "ft")], mats))
    Dp = probe_stiffness(Probe(cfg))
    assert close(Dp, Dstar), (Dp, Dstar)
    assert Dp[0, 1] > 0.1 * Dp[0, 0]
    assert abs(Dp[0, 2]) < 1e-3 * Dp[0, 0] and abs(Dstar[0, 2]) < 1e-12 * Dp[0, 0]
