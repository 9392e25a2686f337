"""Periodic matching of points on a lattice (pure numpy/scipy).

A point whose lattice coordinate a_i (X = a_1 t1 + a_2 t2) is 1 lies on a *slave* side: it is
the image of the point at X - t_i.  Reducing every coordinate that equals 1 maps edges and
corners of a doubly periodic cell to their master in one step, so chains (corner -> edge ->
corner) need no special handling.  With ``wrap`` (shell cells, whose ghost layer lies up to one
cell beyond the far sides) the shift is floor(a), so ghost points map to interior masters too.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


class PeriodicityError(ValueError):
    """The mesh's opposite faces do not match."""


def lattice_coordinates(xy: np.ndarray, lattice: np.ndarray) -> np.ndarray:
    """a with xy = a @ lattice (lattice rows t1, t2)."""
    return np.linalg.solve(np.asarray(lattice, float).T, np.asarray(xy, float).T).T


def master_of(points: np.ndarray, lattice, tol: float, *, wrap: bool = False
              ) -> tuple[np.ndarray, np.ndarray]:
    """For points (n, 2 or 3) return (master index, lattice shift k) with
    points[i, :2] = points[master[i], :2] + k[i] @ lattice and equal further coordinates.
    Raises PeriodicityError if a slave has no partner within tol."""
    points = np.asarray(points, float)
    lattice = np.asarray(lattice, float)
    a = lattice_coordinates(points[:, :2], lattice)
    scale = np.linalg.norm(lattice, axis=1)
    atol = tol / scale
    if np.any(a < -atol) or np.any(a > (2 if wrap else 1) + atol):
        raise PeriodicityError("mesh has points outside the periodic parallelogram")
    if wrap:
        shift = np.floor(a + atol).astype(int)
    else:
        shift = (np.abs(a - 1.0) <= atol).astype(int)
    target = points.copy()
    target[:, :2] -= shift @ lattice
    tree = cKDTree(points)
    dist, idx = tree.query(target)
    is_slave = shift.any(axis=1)
    bad = is_slave & (dist > tol)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise PeriodicityError(
            f"mesh is not periodic: {int(bad.sum())} point(s) on the far sides have no partner "
            f"on the opposite side (e.g. {points[i].tolist()} -> nearest {dist[i]:.3g} m away, "
            f"tolerance {tol:.3g} m)")
    master = np.where(is_slave, idx, np.arange(len(points)))
    if np.any(shift[master].any(axis=1)):
        raise PeriodicityError("periodic matching produced a slave-of-slave chain")
    return master, shift
