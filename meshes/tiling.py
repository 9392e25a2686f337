"""Thick structured sheet geometry: an isohedral tiling's edges thickened into walls.

The tiling comes from `tactile` (a port of Kaplan's isohedral-tiling library); tile edges are
kept straight.  Walls are what is left of the periodic parallelogram after every tile is shrunk
by half the wall width (mitred corners), so junctions are clean.
"""
from __future__ import annotations

import numpy as np


def _tiling(tiling_type: int, params: tuple[float, ...]):
    from tactile import IsohedralTiling

    t = IsohedralTiling(tiling_type)
    if len(params) != t.num_parameters:
        raise ValueError(f"tiling IH{tiling_type} takes {t.num_parameters} parameter(s), "
                         f"got {len(params)}")
    t.parameters = list(params)
    return t


def _scale(t, area: float) -> float:
    t1, t2 = np.array(t.t1), np.array(t.t2)
    return float(np.sqrt(area / abs(t1[0] * t2[1] - t1[1] * t2[0])))


def tiling_lattice(tiling_type: int, params: tuple[float, ...], area: float):
    """Translation vectors (m) of the tiling scaled to a parallelogram of the given area."""
    t = _tiling(tiling_type, params)
    s = _scale(t, area)
    return (tuple(s * np.array(t.t1)), tuple(s * np.array(t.t2)))


def wall_polygons(tiling_type: int, params: tuple[float, ...], area: float, wall_width: float,
                  region=None):
    """Shapely geometry of the walls inside ``region`` (a shapely polygon; by default the
    periodic parallelogram spanned by t1, t2 at the origin).  A larger region, e.g. a
    rectangular sample of many cells, gets the same walls as the periodic cell tiled over it."""
    from shapely.geometry import Polygon
    from shapely.ops import unary_union

    t = _tiling(tiling_type, params)
    s = _scale(t, area)
    t1, t2 = s * np.array(t.t1), s * np.array(t.t2)
    if region is None:
        region = Polygon([(0, 0), tuple(t1), tuple(t1 + t2), tuple(t2)])
    verts = s * np.array([[p.x, p.y] for p in t.vertices])
    # lattice translations whose tiles can reach the region (its corners' lattice coordinates,
    # padded by the extent of one period's tiles)
    x0, y0, x1, y1 = region.bounds
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    a = np.linalg.solve(np.array([t1, t2]).T, corners.T).T
    lo, hi = np.floor(a.min(axis=0)) - 3, np.ceil(a.max(axis=0)) + 3
    tiles = []
    for a_, b, c, d, e, f in t.aspects:
        base = verts @ np.array([[a_, b], [d, e]]).T + s * np.array([c, f])
        for i in range(int(lo[0]), int(hi[0]) + 1):
            for j in range(int(lo[1]), int(hi[1]) + 1):
                tiles.append(Polygon(base + i * t1 + j * t2).buffer(-0.5 * wall_width,
                                                                   join_style="mitre"))
    return region.difference(unary_union(tiles))
