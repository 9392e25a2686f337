"""Planar wall patterns for multi-material shell cells (polygons in cell coordinates, m).

honeycomb: walls of width t along the centre lines of hexagons with vertical ribs of length h
and inclined ribs of length l at angle theta (theta > 0 the regular honeycomb, theta < 0 the
re-entrant one).  One period: W = 2 l cos(theta), H = 2 h + 2 l sin(theta).

In bending, intuition from in-plane auxetics misleads: by the Airy-function duality the plate
cell problem of D(x) is the in-plane problem of a dual compliance.  With nu = 0 in both
materials, stiff *regular* honeycomb walls in a soft sheet give a negative bending Poisson ratio
(D12 < 0; tests/test_shell.py, cells/bimaterial.toml).
"""
from __future__ import annotations

import math


def honeycomb_centrelines(l: float, h: float, theta: float):
    a, s = l * math.cos(theta), l * math.sin(theta)
    segs = [((0, 0), (0, h)), ((0, h), (a, h + s)), ((0, h), (-a, h + s)),
            ((a, h + s), (a, 2 * h + s)), ((a, 2 * h + s), (0, 2 * h + 2 * s)),
            ((a, 2 * h + s), (2 * a, 2 * h + 2 * s))]
    return segs, (2 * a, 2 * h + 2 * s)


def honeycomb(l: float, h: float, theta: float, t: float):
    """(polygons as coordinate lists, (W, H)): the walls clipped to [0, W] x [0, H],
    periodic because every wall is buffered together with its lattice translates."""
    from shapely.geometry import LineString, MultiPolygon, box
    from shapely.ops import unary_union

    segs, (W, H) = honeycomb_centrelines(l, h, theta)
    if H <= 0:
        raise ValueError("a re-entrant honeycomb needs h > l |sin(theta)|")
    lines = [LineString([(p[0] + i * W, p[1] + j * H), (q[0] + i * W, q[1] + j * H)])
             for p, q in segs for i in (-1, 0, 1) for j in (-1, 0, 1)]
    # round caps: ribs meeting at an angle leave no notch at the joint
    walls = unary_union([ln.buffer(0.5 * t, quad_segs=4) for ln in lines]).intersection(
        box(0, 0, W, H))
    geoms = walls.geoms if isinstance(walls, MultiPolygon) else [walls]
    out = []
    for g in geoms:
        if g.area <= 0 or g.interiors:
            out.extend(_split_holes(g))
            continue
        out.append([list(map(float, c)) for c in list(g.exterior.coords)[:-1]])
    return out, (W, H)


def _split_holes(g):
    """Region polygons must be simple: return the pieces of g cut by a vertical line through
    each hole's centroid (rarely needed for wall patterns)."""
    from shapely.geometry import LineString
    from shapely.ops import split

    pieces = [g]
    for hole in g.interiors:
        x = hole.centroid.x
        cut = LineString([(x, g.bounds[1] - 1), (x, g.bounds[3] + 1)])
        pieces = [q for p in pieces for q in split(p, cut).geoms]
    return [[list(map(float, c)) for c in list(p.exterior.coords)[:-1]] for p in pieces
            if p.area > 0]
