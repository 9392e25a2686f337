"""Periodic constraints: slaves follow masters plus (F - I) offset; a free F relaxes the force."""

import numpy as np
import pytest

from fenics_hom.config import load
from fenics_hom.probe import Probe


@pytest.fixture(scope="module")
def structured_probe():
    return Probe(load("cells/structured.toml"))


def test_mesh_is_periodic_with_parallelogram_lattice(structured_probe):
    prolongation = structured_probe.prolongation
    n = len(prolongation.coords)
    slaves = np.flatnonzero(prolongation.master != np.arange(n))
    assert len(slaves) > 0
    # corners and edges: every slave maps to a master in one step, at exactly a lattice offset
    lattice = structured_probe.cell.lattice
    coords, masters = prolongation.coords, prolongation.master[slaves]
    off = coords[slaves, :2] - coords[masters, :2]
    assert np.allclose(off, prolongation.shift[slaves] @ lattice, atol=1e-12)
    assert np.allclose(coords[slaves, 2], coords[masters, 2], atol=1e-15)
    assert (prolongation.shift.sum(axis=1) == 2).any(), "corner nodes (two shifts) must be present"


def test_slaves_equal_master_plus_macro_offset(structured_probe):
    p = structured_probe
    p.bend(60.0, 0.9)
    u = p.forms.u.x.array.reshape(-1, 3)
    F = p.macro_F()
    assert not np.allclose(F, np.eye(2), atol=1e-6), "the test needs a non-trivial macro F"
    prolongation = p.prolongation
    slaves = np.flatnonzero(prolongation.master != np.arange(len(prolongation.coords)))
    D = prolongation.shift[slaves] @ p.cell.lattice
    expect = u[prolongation.master[slaves], :2] + D @ (F - np.eye(2)).T
    assert np.allclose(u[slaves, :2], expect, rtol=0, atol=1e-14)
    assert np.allclose(u[slaves, 2], u[prolongation.master[slaves], 2], rtol=0, atol=1e-15)


def test_free_macro_carries_zero_average_membrane_force(structured_probe):
    free = structured_probe.bend(60.0, 0.4)
    fixed = Probe(load("cells/structured.toml"), fix_macro=True).bend(60.0, 0.4)
    scale = np.abs(fixed.membrane_force).max()
    assert scale > 0
    assert np.abs(free.membrane_force).max() < 1e-7 * scale
    # relaxing F can only lower the energy
    assert free.energy_density < fixed.energy_density
