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


def wall_polygons(tiling_type: int, params: tuple[float, ...], area: float, wall_width: float):
    """Shapely geometry of the walls inside the parallelogram spanned by t1, t2 at the origin."""
    from shapely.geometry import Polygon
    from shapely.ops import unary_union

    t = _tiling(tiling_type, params)
    s = _scale(t, area)
    t1, t2 = s * np.array(t.t1), s * np.array(t.t2)
    verts = s * np.array([[p.x, p.y] for p in t.vertices])
    tiles = []
    for a, b, c, d, e, f in t.aspects:
        base = verts @ np.array([[a, b], [d, e]]).T + s * np.array([c, f])
        for i in range(-3, 4):
            for j in range(-3, 4):
                tiles.append(Polygon(base + i * t1 + j * t2).buffer(-0.5 * wall_width,
                                                                   join_style="mitre"))
    cell = Polygon([(0, 0), tuple(t1), tuple(t1 + t2), tuple(t2)])
    return cell.difference(unary_union(tiles))
