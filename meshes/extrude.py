"""Extrusion of a periodic triangle mesh through the thickness into tetrahedra.

Each prism between two layers is split into three tets.  The diagonal of every quad face runs
from the lower to the higher vertex of its edge in a *periodic* vertex order (the master's
index), so neighbouring prisms, and prisms on opposite periodic sides, split their shared faces
the same way: the 3D mesh is conforming and periodic by construction.  Layers below the
mid-plane use the mirrored split, so a mid-plane-symmetric cell gets a mirror-symmetric mesh and
m(-k) = -m(k) holds to solver precision.

Prisms (wedges) need no split: a triangle times a layer, vertices in basix's order (the lower
triangle, counter-clockwise, then the upper one).  They are conforming, periodic and
mirror-symmetric as they stand.
"""
from __future__ import annotations

import numpy as np


def layer_levels(thickness: float, layers: int) -> np.ndarray:
    """z-levels from -h/2 to h/2, symmetric, so z = 0 is a level for even layer counts."""
    return np.linspace(-0.5 * thickness, 0.5 * thickness, layers + 1)


def extrude_tets(points2d, tris, order_key, z_levels):
    """Tetrahedra (vertex indices) and 3D points.  order_key[i]: periodic rank of 2D node i."""
    n2 = len(points2d)
    nl = len(z_levels)
    pts = np.empty((n2 * nl, 3))
    for k, z in enumerate(z_levels):
        pts[k * n2:(k + 1) * n2, :2] = points2d
        pts[k * n2:(k + 1) * n2, 2] = z
    key = np.asarray(order_key, float) * (n2 + 1) + np.arange(n2)  # ties broken by own index
    srt = np.argsort(key[tris], axis=1)
    abc = np.take_along_axis(tris, srt, axis=1)
    a, b, c = abc[:, 0], abc[:, 1], abc[:, 2]
    tets = []
    zmid = 0.5 * (z_levels[0] + z_levels[-1])
    for k in range(nl - 1):
        lo, hi = k * n2, (k + 1) * n2
        if 0.5 * (z_levels[k] + z_levels[k + 1]) < zmid:
            lo, hi = hi, lo   # mirror image of the top half: the mesh is symmetric in z
        tets.append(np.stack([a + lo, b + lo, c + lo, c + hi], axis=1))
        tets.append(np.stack([a + lo, b + lo, b + hi, c + hi], axis=1))
        tets.append(np.stack([a + lo, a + hi, b + hi, c + hi], axis=1))
    return pts, np.concatenate(tets)


def extrude_prisms(points2d, tris, z_levels):
    """Wedges (6 vertex indices, layer by layer) and 3D points of a triangle mesh extruded
    through z_levels."""
    n2 = len(points2d)
    pts = np.empty((n2 * len(z_levels), 3))
    for k, z in enumerate(z_levels):
        pts[k * n2:(k + 1) * n2, :2] = points2d
        pts[k * n2:(k + 1) * n2, 2] = z
    tris = np.array(tris, copy=True)
    p = points2d[tris]
    cw = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
          - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1])) < 0
    tris[cw] = tris[cw][:, [0, 2, 1]]
    return pts, np.concatenate([np.hstack([tris + k * n2, tris + (k + 1) * n2])
                                for k in range(len(z_levels) - 1)])
