"""Native samples tiled from a shell or laminate cell (macro/native.py: NativeTiled), driven
by the cell model's own forms at zero curvature.

References: geometry (the tiles cover the rectangle once, seams merged), closed-form energies
of fields the elements represent exactly (an affine stretch; a quadratic bend, whose slopes are
continuous so the interior-penalty terms vanish) summed over the materials' areas and plies,
the inextensible half-sine of a buckled strip, and serial against distributed runs.
"""
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fenics_hom.config import load
from fenics_hom.macro.scene import parse

from .mpi import run_result

ROOT = Path(__file__).parents[1]
BIMATERIAL = ROOT / "cells/bimaterial.toml"


def _scene(size, compression=0.0, steps=1, perturbation=0.0):
    return parse({"scene": {"effects": ["membrane", "bending"]},
                  "geometry": {"size": list(size), "mesh_size": 0.005},
                  "material": {"thickness": 5e-4, "youngs_modulus": 1e6},
                  "boundary": {"pinned": ["left", "right"]},
                  "load": {"compression": compression, "imperfection": 0.0005,
                           "perturbation": perturbation, "steps": steps}}, "tiled-test.toml")


def _coarse(cfg, h=0.001):
    return replace(cfg, mesh=replace(cfg.mesh, size=h))


def _areas(pts, tris):
    p = pts[tris]
    return 0.5 * np.abs((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                        - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1]))


def test_tiles_cover_the_rectangle_once_with_merged_seams():
    from fenics_hom.meshes.planar import mesh_pieces
    from fenics_hom.meshing import _pieces, tile_cell_2d

    cfg = _coarse(load(BIMATERIAL))
    lat = np.array(cfg.cell.lattice)
    p1, t1, m1 = mesh_pieces(_pieces(cfg), lat, cfg.mesh.size)
    size = (3 * lat[0, 0], 2 * lat[1, 1])
    pts, tris, mats, tiles = tile_cell_2d(p1, t1, m1, lat, size, "test")
    assert tiles == (3, 2)
    a = _areas(pts, tris)
    assert abs(a.sum() - size[0] * size[1]) < 1e-12 * size[0] * size[1]
    for m in np.unique(m1):      # six cells' worth of every material
        assert abs(a[mats == m].sum() - 6 * _areas(p1, t1)[m1 == m].sum()) < 1e-15
    # seams merged: every edge with one triangle lies on the rectangle's sides
    e = np.sort(np.vstack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    edges, count = np.unique(e, axis=0, return_counts=True)
    assert count.max() == 2
    mid = pts[edges[count == 1]].mean(axis=1)
    tol = 1e-9
    on_side = ((np.abs(mid[:, 0]) < tol) | (np.abs(mid[:, 0] - size[0]) < tol)
               | (np.abs(mid[:, 1]) < tol) | (np.abs(mid[:, 1] - size[1]) < tol))
    assert on_side.all()
    from scipy.spatial import cKDTree
    assert not cKDTree(pts).query_pairs(1e-7 * lat[0, 0])     # no duplicate nodes left


def test_sample_must_be_whole_cells():
    from fenics_hom.macro.native import native_cell_sample

    cfg = _coarse(load(BIMATERIAL))
    with pytest.raises(ValueError, match="whole cells"):
        native_cell_sample(_scene((0.012, 0.012)), cfg)


def test_native_layers_are_refused_where_the_cell_sets_them():
    from fenics_hom.macro.native import native_cell_sample

    cfg = _coarse(load(BIMATERIAL))
    lat = np.array(cfg.cell.lattice)
    with pytest.raises(ValueError, match=r"\[native\] layers = 4 applies to solid samples"):
        native_cell_sample(_scene((lat[0, 0], lat[1, 1])), cfg, layers=4)


def test_tiled_shell_energies_are_the_closed_form_over_the_material_areas():
    """E(u) of the tiled bi-material shell for u = H X (membrane: h/2 eps:C:eps, eps the
    Green strain of H) and for u3 = -1/2 X.K X with a tiny K (bending: h^3/24 K:C:K), each
    material's plane-stress law times its area."""
    from fenics_hom.macro.native import native_cell_sample

    cfg = _coarse(load(BIMATERIAL))
    lat = np.array(cfg.cell.lattice)
    sample = native_cell_sample(_scene((2 * lat[0, 0], 2 * lat[1, 1])), cfg)
    import ufl
    from dolfinx import fem

    one = fem.Constant(sample.mesh, 1.0)
    tags = sample.cell_forms.dx.subdomain_data()
    names = list(cfg.materials)
    h = cfg.cell.thickness

    def law(mat, e):
        E, nu = mat.youngs_modulus, mat.poisson_ratio
        lam, mu = E * nu / (1 - nu**2), E / (2 * (1 + nu))
        return lam * np.trace(e) ** 2 + 2 * mu * np.sum(e * e)

    areas = {n: fem.assemble_scalar(fem.form(one * ufl.Measure("dx", sample.mesh,
                                                               subdomain_data=tags)(i + 1)))
             for i, n in enumerate(names)}
    H = np.array([[2e-3, -1e-3], [0.5e-3, -1.5e-3]])
    eps = 0.5 * (H + H.T) + 0.5 * H.T @ H
    sample.u.interpolate(lambda x: np.vstack([H[0, 0] * x[0] + H[0, 1] * x[1],
                                              H[1, 0] * x[0] + H[1, 1] * x[1], 0 * x[0]]))
    expect = sum(areas[n] * 0.5 * h * law(cfg.materials[n], eps) for n in names)
    assert abs(sample.energy() - expect) < 1e-10 * expect
    K = np.array([[3e-3, 1e-3], [1e-3, -2e-3]])     # 1/m
    sample.u.interpolate(lambda x: np.vstack([0 * x[0], 0 * x[0], -0.5 * (
        K[0, 0] * x[0]**2 + 2 * K[0, 1] * x[0] * x[1] + K[1, 1] * x[1]**2)]))
    expect = sum(areas[n] * h**3 / 24 * law(cfg.materials[n], K) for n in names)
    assert abs(sample.energy() - expect) < 1e-6 * expect


_PLIES = """
[cell]
type = "layered"
size = [0.004, 0.004]
[[cell.plies]]
thickness = 0.0004
material = "a"
[[cell.plies]]
thickness = 0.0008
material = "b"
[materials.a]
model = "saint-venant-kirchhoff"
youngs_modulus = 2.0e6
poisson_ratio = 0.3
[materials.b]
model = "saint-venant-kirchhoff"
youngs_modulus = 5.0e5
poisson_ratio = 0.45
[mesh]
element = "prism18"
size = 0.002
layers_per_ply = 2
"""


def test_tiled_laminate_energy_is_the_sum_over_its_plies(tmp_path):
    """A two-ply SVK laminate (prism18) under an affine 3D field u = G X: uniform Green strain
    E, energy sum_p t_p A (lambda_p/2 tr(E)^2 + mu_p E:E)."""
    from fenics_hom.macro.native import native_cell_sample

    path = tmp_path / "plies.toml"
    path.write_text(_PLIES)
    cfg = load(path)
    sample = native_cell_sample(_scene((0.008, 0.004)), cfg)
    G = np.array([[1e-3, 2e-3, 0.0], [-1e-3, 3e-3, 0.0], [4e-3, 0.0, -2e-3]])
    sample.u.interpolate(lambda x: G @ x)
    E = 0.5 * (G + G.T) + 0.5 * G.T @ G
    expect = 0.0
    for ply in cfg.cell.plies:
        m = cfg.materials[ply.material]
        lam = m.youngs_modulus * m.poisson_ratio / ((1 + m.poisson_ratio)
                                                    * (1 - 2 * m.poisson_ratio))
        mu = m.youngs_modulus / (2 * (1 + m.poisson_ratio))
        expect += ply.thickness * 0.008 * 0.004 * (0.5 * lam * np.trace(E)**2
                                                   + mu * np.sum(E * E))
    assert abs(sample.energy() - expect) < 1e-10 * expect
    # a uniform 2 mm grid (4 x 2 squares, 16 triangles) through 2 + 2 element layers and
    # the mid-plane's level, which falls inside the thick ply: 5 layers
    assert sample.stats["cell_shape"] == "prism" and sample.stats["cells"] == 16 * 5


_DISTRIBUTED = """
import json, sys
from dataclasses import replace
from mpi4py import MPI
from fenics_hom.config import load
from fenics_hom.experiments.compression import fit_curvatures
from fenics_hom.macro.native import native_cell_sample
from fenics_hom.macro.scene import parse
cfg = load(sys.argv[1])
cfg = replace(cfg, mesh=replace(cfg.mesh, size=0.001))
a, b = cfg.cell.lattice[0][0], cfg.cell.lattice[1][1]
d = {"scene": {"effects": ["membrane", "bending"]},
     "geometry": {"size": [6 * a, 2 * b], "mesh_size": 0.005},
     "material": {"thickness": 5e-4, "youngs_modulus": 1e6},
     "boundary": {"pinned": ["left", "right"]},
     "load": {"compression": 0.001, "imperfection": 0.0005, "perturbation": 0.02, "steps": 1}}
sc = parse(d, "distributed.toml")
n = native_cell_sample(sc, cfg)
n.solve(log=lambda m: None)
fit = fit_curvatures(n.mid_surface(), sc.size, 0.001)
out = {"energy": n.energy(), "kappa1": fit["kappa1"], "kappa2": fit["kappa2"],
       "unknowns": n.n_unknowns(), "ranks": MPI.COMM_WORLD.size, "local": int(len(n.free)),
       "L": sc.size[0]}
if MPI.COMM_WORLD.rank == 0:
    print("RESULT " + json.dumps(out))
"""


def _run(ranks):
    return run_result(_DISTRIBUTED, ranks, str(BIMATERIAL), timeout=900)


def test_tiled_shell_buckles_to_the_half_sine_serial_and_distributed():
    """The tiled bi-material strip past its bifurcation on one rank and on two (the facet
    terms across the partition need both neighbours: shared-facet ghosts): same unknowns,
    energy and curvatures; and kappa1 is the inextensible half-sine's within 10 %."""
    one, two = _run(1), _run(2)
    assert two["ranks"] == 2 and two["unknowns"] == one["unknowns"]
    assert two["local"] < one["local"]
    assert abs(two["energy"] - one["energy"]) < 1e-7 * abs(one["energy"])
    for k in ("kappa1", "kappa2"):
        assert abs(two[k] - one[k]) < 1e-5 * abs(one["kappa1"]), (one, two)
    L, dL = one["L"], 0.001
    expect = (2 / math.pi) * math.sqrt(dL * L) * (math.pi / (L - dL)) ** 2
    assert abs(abs(one["kappa1"]) - expect) < 0.1 * expect, (one, expect)
