r"""Kirchhoff-Love shell cells (P2 + C0 interior penalty, ghost layer at the seam) against
closed forms.

Homogeneous plate: m = D [[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu)/2]] kappa, D = E h^3/(12(1-nu^2)).

Striped plate, stripes parallel to y (material a on a fraction f of the width, b elsewhere),
thin-plate theory.  In a periodic cell the curvature fluctuation depends on x alone and
equilibrium (m_ab,ab = 0 with x-dependence only: m11'' = 0, periodic) makes m11 uniform, while
compatibility makes kappa22 and kappa12 uniform.  With m11 = D (kappa11 + nu kappa22) = M:
kappa11 = M / D - nu kappa22, and averaging, <kappa11> = M <1/D> - <nu> kappa22, so

    M = (<kappa11> + <nu> kappa22) / <1/D>,
    <m22> = <D (nu kappa11 + kappa22)> = M <nu> + kappa22 <D (1 - nu^2)>,
    <m12> = <D (1 - nu)> kappa12,

i.e. D11 = 1/<1/D> (series), D12 = <nu>/<1/D>, D22 = <nu>^2/<1/D> + <D (1 - nu^2)> (parallel for
nu = 0), D66 = <D (1 - nu)/2> (parallel), D16 = D26 = 0; <.> the area average over the stripes.
The exact solution is piecewise quadratic with kinks on the stripe boundaries, which the mesh
resolves, so P2 reproduces it up to the penalty's consistency.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from fenics_hom.config import ConfigError, parse
from fenics_hom.laminate import probe_stiffness
from fenics_hom.probe import Probe

L, H = 0.01, 5e-4


def svk(E, nu):
    return {"model": "saint-venant-kirchhoff", "youngs_modulus": E, "poisson_ratio": nu}


def shell(regions=(), materials=None, size=0.002, **mesh):
    materials = materials or {"soft": svk(1e6, 0.3)}
    return parse({"cell": {"type": "shell", "size": [L, L], "thickness": H, "base": "soft",
                           "regions": [{"material": m, "polygon": p} for m, p in regions]},
                  "materials": materials, "mesh": {"element": "kirchhoff", "size": size, **mesh}},
                 "shell.toml")


def plate_D(E, nu):
    return E * H**3 / (12 * (1 - nu**2)) * np.array([[1, nu, 0], [nu, 1, 0],
                                                      [0, 0, (1 - nu) / 2]])


def close(A, B, tol):
    return np.abs(A - B).max() <= tol * np.abs(B).max()


def test_homogeneous_plate_matches_closed_form():
    probe = Probe(shell())
    assert close(probe_stiffness(probe), plate_D(1e6, 0.3), 1e-5)
    r = probe.bend(1.0, 0.3)
    assert abs(r.energy_density - 0.5 * np.dot(r.curvature, r.moment)) < 1e-5 * r.energy_density


def stripes_D(f, a, b):
    na, nb = a[1], b[1]
    Da, Db = (E * H**3 / (12 * (1 - n**2)) for E, n in (a, b))
    avg = lambda xa, xb: f * xa + (1 - f) * xb     # noqa: E731
    inv = avg(1 / Da, 1 / Db)
    nu = avg(na, nb)
    return np.array([[1 / inv, nu / inv, 0],
                     [nu / inv, nu**2 / inv + avg(Da * (1 - na**2), Db * (1 - nb**2)), 0],
                     [0, 0, avg(Da * (1 - na) / 2, Db * (1 - nb) / 2)]])


@pytest.mark.parametrize("props", [((5e7, 0.0), (1e6, 0.0)),      # the issue's: ratio 50, nu 0
                                   ((2e7, 0.3), (1e6, 0.1)),      # unequal nu: D12 from <nu>
                                   ((1e10, 0.0), (1e6, 0.0))],    # hard case: ratio 1:10^4
                         ids=["ratio50-nu0", "unequal-nu", "ratio1e4"])
def test_striped_plate_matches_averaging(props):
    f = 0.4
    cfg = shell([("stiff", [[0, 0], [f * L, 0], [f * L, L], [0, L]])],
                {"stiff": svk(*props[0]), "soft": svk(*props[1])}, size=0.001)
    Dref = stripes_D(f, *props)
    Dp = probe_stiffness(Probe(cfg))
    assert np.isfinite(Dp).all()
    assert close(Dp, Dref, 1e-2), (Dp, Dref)


SQUARE = 0.4 * L


def inclusion(shift):
    """A stiff square inclusion, its centre moved by `shift` (a multiple of L/4): the seam cuts
    it when shift != 0.  Pieces are wrapped into the cell."""
    from shapely.geometry import box

    c = 0.5 * L + shift
    sq = box(c - SQUARE / 2, c - SQUARE / 2, c + SQUARE / 2, c + SQUARE / 2)
    regions = []
    for i in (-1, 0):
        for j in (-1, 0):
            piece = sq.intersection(box(0, 0, L, L).__class__(
                [(-i * L, -j * L), ((1 - i) * L, -j * L), ((1 - i) * L, (1 - j) * L),
                 (-i * L, (1 - j) * L)]))
            if piece.area > 0:
                xy = np.array(piece.exterior.coords)[:-1] + [i * L, j * L]
                regions.append(("stiff", xy.tolist()))
    return shell(regions, {"stiff": svk(2e7, 0.3), "soft": svk(1e6, 0.3)}, size=0.001)


def test_seam_position_does_not_matter():
    """The same pattern with the seam through the inclusion (ghost facets carry its bending
    terms) and away from it give the same stiffness, to discretisation accuracy (the meshes
    differ; at 1 mm D11 moves by ~1 % under refinement, see below).  Without the ghost facets
    the seam is a free hinge and D collapses to ~1e-7 of this (tried by hand)."""
    D0 = probe_stiffness(Probe(inclusion(0.0)))
    D1 = probe_stiffness(Probe(inclusion(0.5 * L)))
    D2 = probe_stiffness(Probe(inclusion(0.25 * L)))
    assert D0[0, 0] > 1.3 * plate_D(1e6, 0.3)[0, 0]        # the inclusion matters
    assert close(D1, D0, 2e-2), (D1, D0)
    assert close(D2, D0, 2e-2), (D2, D0)


def test_refinement_converges():
    """D11 of the inclusion cell under refinement (4x the triangles per step from 1 mm on):
    successive differences shrink.  The rate is about 1.2 here (the curvature is singular at
    the inclusion's corners); benchmarks/ has the full study."""
    vals = []
    for size in (0.001, 0.0005, 0.00025):
        cfg = inclusion(0.0)
        import dataclasses

        cfg = cfg.with_updates(mesh=dataclasses.replace(cfg.mesh, size=size))
        vals.append(Probe(cfg).bend(1.0, 0.0).moment[0])
    d1, d2 = abs(vals[1] - vals[0]), abs(vals[2] - vals[1])
    assert d2 < 0.6 * d1, vals
    assert d2 < 5e-3 * abs(vals[2])


def test_conjugate_moment_is_the_energy_derivative():
    """moment_conjugate against central differences of psi in the curvature magnitude k and the
    direction theta (kappa = k d d^T: dkappa/dk = d d^T, dkappa/dtheta = k (d' d^T + d d'^T)),
    to 1e-4 at small curvature and at the sweep range's end, membrane and facet terms
    included; the paper's Eq. 7 moment is the same at small curvature only."""
    probe = Probe(inclusion(0.25 * L))
    th = 0.7
    for k in (1.0, 150.0):
        r = probe.bend(k, th)
        assert r.relative_residual < 1e-6 and np.isfinite(r.moment_conjugate).all()
        c, s = math.cos(th), math.sin(th)
        M = np.array(r.moment_conjugate)
        hk, ht = 1e-3 * k, 1e-3
        dk = (probe.bend(k + hk, th).energy_density - probe.bend(k - hk, th).energy_density) / (
            2 * hk)
        dt = (probe.bend(k, th + ht).energy_density - probe.bend(k, th - ht).energy_density) / (
            2 * ht)
        along = M @ [c * c, s * s, 2 * c * s]
        turn = k * (M @ [-2 * s * c, 2 * s * c, 2 * (c * c - s * s)])
        assert abs(along - dk) < 1e-4 * abs(dk), (k, along, dk)
        assert abs(turn - dt) < 1e-4 * abs(M).max() * k, (k, turn, dt)
        assert abs(along - r.dpsi_dk) < 1e-9 * abs(dk)
        if k == 1.0:
            assert np.allclose(r.moment, M, rtol=0, atol=1e-3 * abs(M).max())


def test_shell_schema_errors():
    base = {"cell": {"type": "shell", "size": [L, L], "thickness": H},
            "material": svk(1e6, 0.3)}
    with pytest.raises(ConfigError, match=r'\[mesh\] element.*kirchhoff'):
        parse({**base, "mesh": {"element": "tet10"}}, "shell.toml")
    with pytest.raises(ConfigError, match=r"shell.toml: \[materials.default\] model"):
        parse({**base, "material": {"model": "neo-hookean", "youngs_modulus": 1e6,
                                    "poisson_ratio": 0.3}}, "shell.toml")
    with pytest.raises(ConfigError, match=r"thickness"):
        parse({**base, "cell": {**base["cell"], "thickness": -1e-3}}, "shell.toml")
    with pytest.raises(ConfigError, match=r"sliver"):
        Probe(shell([("stiff", [[0.003, 0], [0.003 + 1e-6, 0], [0.003 + 1e-6, L], [0.003, L]])],
                    {"stiff": svk(5e7, 0.0), "soft": svk(1e6, 0.0)}))


def test_bimaterial_sheet_has_negative_bending_poisson_ratio():
    """cells/bimaterial.toml (ratio 50, nu = 0 in both, stiff honeycomb walls): a uniaxial
    curvature draws an opposite-sign orthogonal moment, m22/m11 = D12/D11 < 0 (a homogeneous
    nu = 0 sheet gives exactly 0), stable under mesh refinement."""
    import dataclasses
    from pathlib import Path

    from fenics_hom.config import load

    cfg = load(Path(__file__).parents[1] / "cells" / "bimaterial.toml")
    ratios = []
    for size in (5e-4, 2.5e-4):
        cfg = cfg.with_updates(mesh=dataclasses.replace(cfg.mesh, size=size))
        D = probe_stiffness(Probe(cfg))
        ratios.append(D[0, 1] / D[1, 1])
    assert ratios[-1] < -0.05, ratios
    assert abs(ratios[1] - ratios[0]) < 0.1 * abs(ratios[1])


def test_shifted_cell_is_the_same_periodic_pattern():
    """benchmarks/shifted_cell.py cuts a shell cell half a period elsewhere: the shifted cell's
    regions, repeated over the lattice and moved back, cover exactly the original cell's
    walls (the same material, another unit cell), and every region is a simple polygon."""
    import importlib.util
    import tomllib

    from shapely.affinity import translate
    from shapely.geometry import Polygon, box
    from shapely.ops import unary_union

    spec = importlib.util.spec_from_file_location(
        "shifted_cell", Path(__file__).parents[1] / "benchmarks" / "shifted_cell.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    cell = tomllib.loads((Path(__file__).parents[1] / "cells" / "bimaterial.toml")
                         .read_text())["cell"]
    W, H = cell["size"]
    shifted = mod.shifted_regions(cell["regions"], W, H, 0.0, 0.5)
    assert all(Polygon(p).is_valid and not Polygon(p).interiors for _, p in shifted)
    original = unary_union([Polygon(r["polygon"]) for r in cell["regions"]])
    back = unary_union([translate(Polygon(p), i * W, j * H + 0.5 * H) for _, p in shifted
                        for i in (-1, 0, 1) for j in (-2, -1, 0, 1)]).intersection(
        box(0, 0, W, H))
    assert original.symmetric_difference(back).area < 1e-9 * W * H
