"""Native-scale samples (the cell tiled over the sheet, 10-node tets), distributed runs, the
minimizing Newton, and scenes with network membrane energies.

References: geometry (a rectangle of whole periods holds whole cells' worth of wall), serial
against distributed runs of the same problem, and a two-unknown energy with a known saddle.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from fenics_hom.config import ConfigError, load
from fenics_hom.macro.scene import parse

from .mpi import run_result

ROOT = Path(__file__).parents[1]
T1 = 10.746e-3          # |t1| of the structured cell (m); 2 t2 - t1 = (18.612 mm, 0)


def test_rectangle_of_whole_periods_holds_whole_cells_of_wall():
    """IH16 lattice: t1 = (0, -10.746) mm, 2 t2 - t1 = (18.612, 0) mm, so an 18.612 x 10.746 mm
    rectangle is two cells: its walls must have twice the cell's wall area (the cell's solid
    fraction, 0.306, measured on the periodic parallelogram)."""
    from shapely.geometry import box

    from fenics_hom.meshes.tiling import tiling_lattice, wall_polygons

    cell = load(ROOT / "cells/structured.toml").cell
    t1, t2 = (np.array(t) for t in tiling_lattice(cell.tiling, cell.tiling_parameters,
                                                  cell.area))
    w = 2 * t2 - t1
    assert abs(w[1]) < 1e-12 and abs(np.linalg.norm(t1) - T1) < 1e-5
    one = wall_polygons(cell.tiling, cell.tiling_parameters, cell.area, cell.wall_width)
    for shift in (0.0, 0.37e-3):          # any placement of the rectangle
        rect = box(shift, shift, shift + w[0], shift + np.linalg.norm(t1))
        two = wall_polygons(cell.tiling, cell.tiling_parameters, cell.area,
                            cell.wall_width, region=rect)
        assert abs(two.area - 2 * one.area) < 1e-9 * one.area
    assert 0.29 < one.area / cell.area < 0.32


def test_structured_sample_mesh_is_one_connected_solid():
    """Wall pieces cut off by the sample's sides would float (a singular stiffness): the
    sample keeps the connected sheet, and loses almost nothing."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from fenics_hom.macro.native import structured_mesh2d

    cell = load(ROOT / "cells/structured.toml").cell
    Lx, Ly = 0.04, 2 * T1
    pts, tris = structured_mesh2d(cell, (Lx, Ly), 0.002)
    n = len(pts)
    e = np.vstack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    ncomp, _ = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])),
                                               shape=(n, n)))
    assert ncomp == 1
    p = pts[tris]
    area = 0.5 * np.abs((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                        - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1])).sum()
    assert 0.29 < area / (Lx * Ly) < 0.32
    assert pts[:, 0].min() > -1e-12 and pts[:, 0].max() < Lx + 1e-12


class _DoubleWell:
    """f(x, y) = (x^2 - 1)^2 + y^2: a saddle at x = 0 (Hessian diag(-4, 2)), minima x = +-1."""

    def __init__(self):
        self.x = np.zeros(2)

    def update(self, x):
        self.x = np.array(x, float)

    def energy(self):
        return (self.x[0] ** 2 - 1) ** 2 + self.x[1] ** 2

    def gradient(self):
        return np.array([4 * self.x[0] * (self.x[0] ** 2 - 1), 2 * self.x[1]])

    def hessian(self):
        from petsc4py import PETSc

        A = PETSc.Mat().createAIJ([2, 2], nnz=1, comm=PETSc.COMM_SELF)
        A.setValue(0, 0, 12 * self.x[0] ** 2 - 4)
        A.setValue(1, 1, 2.0)
        A.assemble()
        return A


def test_minimizing_newton_leaves_the_saddle_plain_newton_finds():
    from fenics_hom.solve import LinearSolver, newton

    x0 = np.array([0.05, 0.3])
    plain = newton(_DoubleWell(), x0, 1.0, rtol=1e-12, linear=LinearSolver(prefix="dw_plain_"))
    assert abs(plain.x[0]) < 1e-8                 # converged onto the saddle
    mini = newton(_DoubleWell(), x0, 1.0, rtol=1e-12, linear=LinearSolver(prefix="dw_min_"),
                  minimize=True)
    assert abs(abs(mini.x[0]) - 1) < 1e-10 and abs(mini.x[1]) < 1e-10
    # quadratic at the end, where the Hessian is positive definite again
    h = np.array(mini.history)
    assert h[-1] < 1e-12 and h[-2] < 1e-3


_DISTRIBUTED = """
import json, sys
from mpi4py import MPI
from fenics_hom.experiments.compression import fit_curvatures
from fenics_hom.macro.native import native_plate
from fenics_hom.macro.scene import parse
d = {"scene": {"effects": ["membrane", "bending"]},
     "geometry": {"size": [0.06, 0.02], "mesh_size": 0.005},
     "material": {"thickness": 1e-3, "youngs_modulus": 1e6, "poisson_ratio": 0.3},
     "boundary": {"pinned": ["left", "right"]},
     "load": {"compression": 0.002, "imperfection": 0.001, "perturbation": 0.02, "steps": 1}}
sc = parse(d, "distributed.toml")
n = native_plate(sc, youngs_modulus=1e6, poisson_ratio=0.3, thickness=1e-3)
n.solve(log=lambda m: None)
fit = fit_curvatures(n.mid_surface(), sc.size, 0.002)
out = {"energy": n.energy(), "kappa1": fit["kappa1"], "kappa2": fit["kappa2"],
       "unknowns": n.n_unknowns(), "ranks": MPI.COMM_WORLD.size,
       "local": int(len(n.free))}
if MPI.COMM_WORLD.rank == 0:
    print("RESULT " + json.dumps(out))
"""


def _run(ranks):
    return run_result(_DISTRIBUTED, ranks)


def test_native_sample_distributed_matches_serial():
    """The same native sample past its bifurcation on one rank and on two (mesh partitioned
    by dolfinx, the unknowns split): same unknowns, energy and curvatures."""
    one, two = _run(1), _run(2)
    assert two["ranks"] == 2 and two["unknowns"] == one["unknowns"]
    assert two["local"] < one["local"]
    assert abs(two["energy"] - one["energy"]) < 1e-7 * abs(one["energy"])
    for k in ("kappa1", "kappa2"):
        assert abs(two[k] - one[k]) < 1e-5 * abs(one["kappa1"]), (one, two)
    L, dL = 0.06, 0.002        # and it buckled: the inextensible half-sine, within 10 %
    expect = (2 / math.pi) * math.sqrt(dL * L) * (math.pi / (L - dL)) ** 2
    assert abs(abs(one["kappa1"]) - expect) < 0.1 * expect, (one, expect)


def test_scene_refuses_a_model_of_the_wrong_kind():
    base = {"scene": {"effects": ["membrane", "bending"]},
            "geometry": {"size": [0.05, 0.02], "mesh_size": 0.005},
            "material": {"thickness": 4e-3}}
    with pytest.raises(ConfigError, match=r"bending_model = .*structured-membrane.* is a "
                                          r"membrane model"):
        parse({**base, "material": {"thickness": 4e-3, "bending_model":
                                    str(ROOT / "models/structured-membrane"),
                                    "membrane_model": str(ROOT / "models/structured-membrane")}},
              "s.toml")
    with pytest.raises(ConfigError, match=r"membrane_model = .* is a bending model"):
        parse({**base, "material": {"thickness": 4e-3, "bending_model":
                                    str(ROOT / "models/structured-moment"),
                                    "membrane_model": str(ROOT / "models/structured-moment")}},
              "s.toml")
    with pytest.raises(ConfigError, match=r"s.toml: \[material\] youngs_modulus is required"):
        parse({**base, "material": {"thickness": 4e-3, "bending_model":
                                    str(ROOT / "models/structured-moment")}}, "s.toml")
    with pytest.raises(ConfigError, match=r"no model.json"):
        parse({**base, "material": {"thickness": 4e-3, "membrane_model": "models/none",
                                    "youngs_modulus": 1e6}}, "s.toml")


def test_sheet_with_network_membrane_and_bending_buckles_and_converges():
    """The structured sheet with both networks (membrane from the stretch sweep) compressed
    past its bifurcation: the buckle is the inextensible half-sine within 15 %, the transverse
    curvature is anticlastic (the cell's D12 > 0), and the last Newton iterations contract
    quadratically (the network tangents are exact)."""
    from fenics_hom.experiments.compression import fit_curvatures
    from fenics_hom.macro.sheet import Sheet

    d = {"scene": {"effects": ["membrane", "bending"]},
         "geometry": {"size": [0.09306, 2 * T1], "mesh_size": 0.006},
         "material": {"thickness": 4e-3,
                      "bending_model": str(ROOT / "models/structured-moment"),
                      "membrane_model": str(ROOT / "models/structured-membrane")},
         "boundary": {"pinned": ["left", "right"]},
         "load": {"compression": 0.002, "imperfection": 0.002, "perturbation": 0.05,
                  "steps": 1},
         "solver": {"max_iterations": 80}}
    sc = parse(d, "structured.toml")
    s = Sheet(sc)
    rec = s.solve(log=lambda m: None)
    assert rec[-1]["load_factor"] == 1.0 and np.isfinite(s.u.x.array).all()
    fit = fit_curvatures(s.mid_surface(), sc.size, 0.002)
    L, dL = sc.size[0], 0.002
    expect = (2 / math.pi) * math.sqrt(dL * L) * (math.pi / (L - dL)) ** 2
    assert abs(abs(fit["kappa1"]) - expect) < 0.15 * expect, (fit, expect)
    assert fit["kappa1"] * fit["kappa2"] < 0
    h = np.array(rec[-1]["residual_history"]) / rec[-1]["residual_history"][0]
    # quadratic at the end, judged on the last iterate above round-off: a rest-normalized
    # network, Phi = s (g(z) - g(0) - grad g(0) . z), loses ~1e-16 / |z|^2 of relative
    # precision to cancellation at small strains, a residual floor near 1e-12 here
    above = h[h > 1e-11]
    assert h[-1] < 1e-8 and above[-1] < 100 * above[-2] ** 2 + 1e-13, h
