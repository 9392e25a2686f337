"""Periodic triangle meshes of planar cells with gmsh (OCC kernel).

The cell is given as non-overlapping polygon pieces (shapely), each with a material index.
Pieces are fragmented so that region boundaries are mesh edges (not staircased), and the
boundary curves on opposite sides of the periodic parallelogram are made periodic with
``gmsh.model.mesh.setPeriodic`` so that the two sides carry the same nodes.
"""
from __future__ import annotations

import numpy as np

from .lattice import lattice_coordinates


class MeshingError(RuntimeError):
    pass


def _ring(occ, coords, dedup):
    pts = np.asarray(coords)[:-1]
    keep = [0]
    for i in range(1, len(pts)):
        if np.linalg.norm(pts[i] - pts[keep[-1]]) > dedup:
            keep.append(i)
    if np.linalg.norm(pts[keep[-1]] - pts[keep[0]]) <= dedup:
        keep.pop()
    pts = pts[keep]
    tags = [occ.addPoint(float(x), float(y), 0.0) for x, y in pts]
    lines = [occ.addLine(tags[i], tags[(i + 1) % len(tags)]) for i in range(len(tags))]
    return occ.addCurveLoop(lines)


def _side_curves(gmsh, lattice, tol):
    """Curves on the four sides: {(axis, 0 or 1): [(tag, endpoint coords)]}."""
    sides: dict[tuple[int, int], list] = {(0, 0): [], (0, 1): [], (1, 0): [], (1, 1): []}
    scale = np.linalg.norm(lattice, axis=1)
    for _, tag in gmsh.model.getEntities(1):
        ends = [gmsh.model.getValue(0, p, []) for _, p in
                gmsh.model.getBoundary([(1, tag)], oriented=False)]
        xy = np.array([e[:2] for e in ends])
        a = lattice_coordinates(xy, lattice)
        for axis in (0, 1):
            for val in (0, 1):
                if np.all(np.abs(a[:, axis] - val) <= tol / scale[axis]):
                    sides[(axis, val)].append((tag, xy))
    return sides


def mesh_pieces(pieces, lattice, size: float, *, verbose: bool = False):
    """Mesh polygon pieces [(shapely Polygon, material index)] periodically (lattice rows
    t1, t2), or as they are with lattice = None (a finite sample).

    Returns points (n, 2), triangles (m, 3) counter-clockwise, and material index per triangle.
    """
    import gmsh

    if lattice is None:
        x0, y0, x1, y1 = np.array([p.bounds for p, _ in pieces]).T
        L = float(max(x1.max() - x0.min(), y1.max() - y0.min()))
    else:
        lattice = np.asarray(lattice, float)
        L = float(np.sqrt(abs(np.linalg.det(lattice))))
    tol = 1e-7 * L
    gmsh.initialize(["-noenv"] if hasattr(gmsh, "initialize") else [])
    try:
        gmsh.option.setNumber("General.Terminal", 1 if verbose else 0)
        gmsh.model.add("cell")
        occ = gmsh.model.occ
        surfaces = []
        for poly, mat in pieces:
            loops = [_ring(occ, poly.exterior.coords, 1e-9 * L)]
            loops += [_ring(occ, h.coords, 1e-9 * L) for h in poly.interiors]
            surfaces.append((occ.addPlaneSurface(loops), mat))
        if len(surfaces) > 1:
            _, out_map = occ.fragment([(2, s) for s, _ in surfaces], [])
            material_of = {}
            for (s, mat), outs in zip(surfaces, out_map):
                for dim, tag in outs:
                    material_of[tag] = mat
        else:
            material_of = {surfaces[0][0]: surfaces[0][1]}
        occ.synchronize()

        sides = _side_curves(gmsh, lattice, tol) if lattice is not None else {}
        for axis in (0, 1) if lattice is not None else ():
            t = lattice[axis]
            masters = sides[(axis, 0)]
            for tag, xy in sides[(axis, 1)]:
                shifted = xy - t
                match = [m for m, mxy in masters
                         if (np.allclose(mxy, shifted, atol=tol)
                             or np.allclose(mxy[::-1], shifted, atol=tol))]
                if not match:
                    raise MeshingError(f"boundary curve at {xy.tolist()} has no periodic partner")
                affine = [1, 0, 0, t[0], 0, 1, 0, t[1], 0, 0, 1, 0, 0, 0, 0, 1]
                gmsh.model.mesh.setPeriodic(1, [tag], [match[0]], affine)

        gmsh.option.setNumber("Mesh.MeshSizeMax", size)
        gmsh.option.setNumber("Mesh.MeshSizeMin", 0.05 * size)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 1)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        gmsh.model.mesh.generate(2)

        node_tags, coords, _ = gmsh.model.mesh.getNodes()
        index = {int(t): i for i, t in enumerate(node_tags)}
        points = coords.reshape(-1, 3)[:, :2].copy()
        tri_blocks: list[np.ndarray] = []
        mat_blocks: list[np.ndarray] = []
        for _, s in gmsh.model.getEntities(2):
            etypes, _, enodes = gmsh.model.mesh.getElements(2, s)
            for et, nodes in zip(etypes, enodes):
                if et != 2:
                    raise MeshingError(f"unexpected gmsh element type {et}")
                tri = np.array([index[int(n)] for n in nodes]).reshape(-1, 3)
                tri_blocks.append(tri)
                mat_blocks.append(np.full(len(tri), material_of[s]))
    finally:
        gmsh.finalize()

    tris = np.concatenate(tri_blocks)
    mats = np.concatenate(mat_blocks)
    # drop nodes not used by triangles (geometry points), renumber
    used = np.unique(tris)
    renum = -np.ones(len(points), int)
    renum[used] = np.arange(len(used))
    points, tris = points[used], renum[tris]
    p = points[tris]
    area2 = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
             - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1]))
    tris[area2 < 0] = tris[area2 < 0][:, [0, 2, 1]]
    return points, tris, mats
