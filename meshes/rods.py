"""A periodic planar rod network -> nodes and two-node segments (pure numpy).

Rods are polylines in the cell's plane.  Points that coincide (within ``tol``) are one node: a
rigid joint, since the rod elements meeting there share its position and rotation unknowns.
Points on the cell's far sides join their periodic partners through the prolongation
(periodic.py), so a rod ending on a side meets the rod that starts at the image point.

Refused, with the offending rods named: points outside the periodic parallelogram, repeated
points, and any two straight pieces (also across the periodic seam) that touch anywhere but at
a point both list: crossings, T-junctions at an unlisted point and overlaps would otherwise
leave rods passing through each other without interacting.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .lattice import lattice_coordinates


class NetworkError(ValueError):
    """Invalid rod geometry; the message names the rods and the point."""


@dataclass
class Network:
    points: np.ndarray     # (n, 3) node coordinates, z = 0
    segments: np.ndarray   # (m, 2) node indices
    rod_of: np.ndarray     # (m,) rod index of every segment
    joints: int            # nodes shared by more than one segment end pair of a rod
    length: float          # total rod length in the cell (m)


def _pieces(rods, lattice, tol):
    """Straight pieces (rod, p, q) with endpoints in cell coordinates, checked."""
    out = []
    atol = tol / np.linalg.norm(lattice, axis=1)
    for i, pts in enumerate(rods):
        pts = np.asarray(pts, float)
        a = lattice_coordinates(pts, lattice)
        if np.any(a < -atol) or np.any(a > 1 + atol):
            j = int(np.flatnonzero(((a < -atol) | (a > 1 + atol)).any(axis=1))[0])
            raise NetworkError(f"rod {i}: point {pts[j].tolist()} lies outside the periodic "
                               "parallelogram spanned by the lattice (0 <= a1, a2 <= 1)")
        for j in range(len(pts) - 1):
            if np.linalg.norm(pts[j + 1] - pts[j]) <= tol:
                raise NetworkError(f"rod {i}: points {j} and {j + 1} coincide "
                                   f"({pts[j].tolist()})")
            out.append((i, pts[j], pts[j + 1]))
    return out


def _touch(p, q, r, s, tol):
    """Closest-approach parameters (t on pq, u on rs) if the segments come within tol, else
    None; collinear overlaps return the string 'overlap'."""
    d1, d2 = q - p, s - r
    cross = d1[0] * d2[1] - d1[1] * d2[0]
    L1, L2 = np.linalg.norm(d1), np.linalg.norm(d2)
    if abs(cross) <= 1e-12 * L1 * L2:      # parallel
        n = np.array([-d1[1], d1[0]]) / L1
        if abs((r - p) @ n) > tol:
            return None
        t0, t1 = sorted(((r - p) @ d1 / L1**2, (s - p) @ d1 / L1**2))
        lo, hi = max(t0, 0.0), min(t1, 1.0)
        if hi - lo > tol / L1:
            return "overlap"
        if hi < lo - tol / L1:
            return None
        t = 0.5 * (lo + hi)
        x = p + t * d1
        return t, float(np.clip((x - r) @ d2 / L2**2, 0, 1))
    t = ((r[0] - p[0]) * d2[1] - (r[1] - p[1]) * d2[0]) / cross
    u = ((r[0] - p[0]) * d1[1] - (r[1] - p[1]) * d1[0]) / cross
    if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
        return float(t), float(u)
    # no proper intersection: the closest approach is at an endpoint of one of them
    best = None
    for x, (a, b), on_first in ((p, (r, s), False), (q, (r, s), False),
                                (r, (p, q), True), (s, (p, q), True)):
        w = float(np.clip((x - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0))
        dist = float(np.linalg.norm(a + w * (b - a) - x))
        if dist <= tol and (best is None or dist < best[0]):
            end = 0.0 if (x is p or x is r) else 1.0
            best = (dist, (w, end) if on_first else (end, w))
    return None if best is None else best[1]


def check_crossings(pieces, lattice, tol):
    """Every contact between two pieces (or a piece and a periodic image of another) must be
    at an endpoint of both."""
    shifts = [np.array([i, j]) @ lattice for i in (-1, 0, 1) for j in (-1, 0, 1)]
    for ia, (ra, p, q) in enumerate(pieces):
        La = np.linalg.norm(q - p)
        for ib in range(len(pieces)):
            rb, r0, s0 = pieces[ib]
            for sh in shifts:
                if ib == ia and not sh.any():
                    continue
                if ib < ia and not sh.any():
                    continue
                r, s = r0 + sh, s0 + sh
                hit = _touch(p, q, r, s, tol)
                if hit is None:
                    continue
                where = "" if not sh.any() else " (periodic image)"
                if hit == "overlap":
                    raise NetworkError(f"rods {ra} and {rb}{where} overlap along a straight "
                                       f"piece near {p.tolist()}; give each rod once")
                t, u = hit
                end_a = min(t, 1 - t) * La <= tol
                end_b = min(u, 1 - u) * np.linalg.norm(s - r) <= tol
                if not (end_a and end_b):
                    x = (p + t * (q - p)).tolist()
                    raise NetworkError(
                        f"rods {ra} and {rb}{where} touch at {np.round(x, 9).tolist()} without "
                        "sharing a point there: crossing rods must meet at a listed point of "
                        "both (add the point to both rods to make it a joint)")


def _end_nodes(pieces, tol):
    """Node coordinates of the pieces' ends, ends within tol merged (hashed on a tol grid), and
    the (start, end) node of every piece."""
    key_of: dict = {}
    coords: list[np.ndarray] = []

    def node(x):
        key = tuple(np.round(x / tol).astype(np.int64))
        for dk in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
            k2 = (key[0] + dk[0], key[1] + dk[1])
            if k2 in key_of and np.linalg.norm(coords[key_of[k2]] - x) <= tol:
                return key_of[k2]
        key_of[key] = len(coords)
        coords.append(np.asarray(x, float))
        return key_of[key]

    return coords, [(node(p), node(q)) for _, p, q in pieces]


def _split(pieces, ends, coords, size):
    """Points (n, 3) and segments of the pieces, each split into ceil(L / size) segments."""
    nodes = list(coords)
    segs, rod_of = [], []
    for (rod, p, q), (a, b) in zip(pieces, ends):
        n = max(1, math.ceil(float(np.linalg.norm(q - p)) / size - 1e-9))
        chain = [a] + [len(nodes) + j for j in range(n - 1)] + [b]
        nodes.extend(p + (q - p) * (j + 1) / n for j in range(n - 1))
        segs += [(chain[j], chain[j + 1]) for j in range(n)]
        rod_of += [rod] * n
    pts = np.zeros((len(nodes), 3))
    pts[:, :2] = np.asarray(nodes)
    return pts, np.asarray(segs, np.int64), np.asarray(rod_of)


def build_network(rods, lattice, size: float, tol: float) -> Network:
    """Nodes and segments of the network, each straight piece split into ceil(L / size)."""
    lattice = np.asarray(lattice, float)
    pieces = _pieces(rods, lattice, tol)
    check_crossings(pieces, lattice, tol)
    coords, ends = _end_nodes(pieces, tol)
    pts, segs, rod_of = _split(pieces, ends, coords, size)
    degree = np.bincount(np.asarray(ends).ravel(), minlength=len(coords))
    total = sum(float(np.linalg.norm(q - p)) for _, p, q in pieces)
    return Network(pts, segs, rod_of, int((degree > 2).sum()), total)


def _clip(p, q, lo, hi):
    """The part of segment pq inside the box [lo, hi] (Liang-Barsky), or None."""
    d = q - p
    t0, t1 = 0.0, 1.0
    for i in (0, 1):
        for num, den in ((p[i] - lo[i], -d[i]), (hi[i] - p[i], d[i])):
            if den == 0.0:
                if num < 0:
                    return None
                continue
            t = num / den
            if den < 0:
                t0 = max(t0, t)
            else:
                t1 = min(t1, t)
    if t1 <= t0:
        return None
    return p + t0 * d, p + t1 * d


def tile_network(rods, lattice, box, size: float, tol: float) -> Network:
    """The cell's rods repeated over the lattice and cut to the rectangle box = (Lx, Ly), as
    one non-periodic network (joints across cells shared); bits cut off from the largest
    connected piece are dropped (they would float free)."""
    lattice = np.asarray(lattice, float)
    Lx, Ly = box
    pieces = _pieces(rods, lattice, tol)
    corners = np.array([[0, 0], [Lx, 0], [0, Ly], [Lx, Ly]], float)
    a = lattice_coordinates(corners, lattice)
    ranges = [range(int(np.floor(a[:, i].min())) - 1, int(np.ceil(a[:, i].max())) + 1)
              for i in (0, 1)]
    lo, hi = np.zeros(2), np.array([Lx, Ly], float)
    tiled = []
    for i in ranges[0]:
        for j in ranges[1]:
            sh = i * lattice[0] + j * lattice[1]
            for rod, p, q in pieces:
                cut = _clip(p + sh, q + sh, lo, hi)
                if cut is not None and np.linalg.norm(cut[1] - cut[0]) > tol:
                    tiled.append((rod, cut[0], cut[1]))
    coords, ends = _end_nodes(tiled, tol)
    # the largest connected piece (union-find over the pieces' ends)
    parent = list(range(len(coords)))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a_, b_ in ends:
        parent[find(a_)] = find(b_)
    roots = np.array([find(a_) for a_, _ in ends])
    lengths = np.array([np.linalg.norm(q - p) for _, p, q in tiled])
    best = max(set(roots.tolist()), key=lambda r: lengths[roots == r].sum())
    keep = [k for k in range(len(tiled)) if roots[k] == best]
    pts, segs, rod_of = _split([tiled[k] for k in keep], [ends[k] for k in keep], coords, size)
    used = np.unique(segs.ravel())
    renum = -np.ones(len(pts), np.int64)
    renum[used] = np.arange(len(used))
    return Network(pts[used], renum[segs], rod_of, 0, float(lengths[keep].sum()))
