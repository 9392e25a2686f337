"""Unit cell -> periodic dolfinx mesh (tets or wedges) with material tags (serial, one cell a
rank)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import CellConfig, ConfigError
from .meshes.extrude import extrude_prisms, extrude_tets, layer_levels
from .meshes.lattice import master_of


@dataclass
class CellMesh:
    mesh: object                    # dolfinx.mesh.Mesh (geometry affine, P1)
    cell_tags: object               # dolfinx.mesh.MeshTags: material index + 1 per cell
    material_names: tuple[str, ...]  # index -> material name
    lattice: np.ndarray             # rows t1, t2 (m)
    thickness: float
    area: float                     # in-plane area of the periodic parallelogram (m^2)
    stats: dict
    facet_tags: object = None       # shells: interior facets carrying bending terms (tag 1)
    cell_material: object = None    # shells: material index of every local cell, ghosts too
    contact_surface: object = None  # scaled cells: (points (n, 3), triangles (m, 3)) of the
                                    # scale's exposed faces, tet vertices at rest


def _pieces(config: CellConfig):
    """Non-overlapping (polygon, material index) pieces covering the cell's solid region."""
    from shapely.geometry import MultiPolygon, Polygon

    cell = config.cell
    names = list(config.materials)
    t1, t2 = np.array(cell.lattice[0]), np.array(cell.lattice[1])
    para = Polygon([(0, 0), tuple(t1), tuple(t1 + t2), tuple(t2)])
    if cell.type == "structured":
        from .meshes.tiling import wall_polygons

        solid = wall_polygons(cell.tiling, cell.tiling_parameters, cell.area, cell.wall_width)
    else:
        solid = para
    parts = [(solid, names.index(cell.base))]
    for i, r in enumerate(cell.regions):
        poly = Polygon(_snap(np.array(r.polygon, float), np.array([t1, t2])))
        if not poly.is_valid or poly.area <= 0:
            raise ConfigError(f"{config.source}: [cell.regions[{i}]] polygon is not a simple "
                              "polygon with positive area")
        poly = poly.intersection(solid)
        parts = [(g.difference(poly), m) for g, m in parts] + [(poly, names.index(r.material))]
    pieces = []
    for g, m in parts:
        geoms = g.geoms if isinstance(g, MultiPolygon) else [g] if isinstance(g, Polygon) else \
            [x for x in getattr(g, "geoms", []) if isinstance(x, Polygon)]
        for p in geoms:
            if p.area <= 1e-12 * cell.area:
                continue
            width = 2.0 * p.area / p.length
            if width < 0.05 * config.mesh.size:
                raise ConfigError(
                    f"{config.source}: a region piece of material '{names[m]}' is a sliver "
                    f"(mean width {width:.3g} m) far thinner than [mesh] size = "
                    f"{config.mesh.size:g} m; refine the mesh or remove the sliver")
            pieces.append((p, m))
    return pieces


def _snap(xy: np.ndarray, lattice: np.ndarray, rel: float = 1e-7) -> np.ndarray:
    """Vertices within rel of a cell side (in lattice coordinates) moved onto it: coordinates
    written with a few digits in TOML must not leave slivers along the periodic sides."""
    from .meshes.lattice import lattice_coordinates

    a = lattice_coordinates(xy, lattice)
    for target in (0.0, 1.0):
        a[np.abs(a - target) < rel] = target
    return a @ lattice


def build_cell_mesh(config: CellConfig, comm=None, *, verbose: bool = False) -> CellMesh:
    """Periodic tet mesh of the cell; mid-surface at z = 0 (a node layer)."""
    from mpi4py import MPI

    import basix.ufl
    import dolfinx.mesh
    import ufl

    from .meshes.planar import mesh_pieces

    comm = MPI.COMM_SELF if comm is None else comm
    if config.cell.type == "shell":
        return build_shell_mesh(config, comm, verbose=verbose)
    if config.cell.type == "rods":
        return build_rod_mesh(config, comm)
    if config.cell.type == "scaled":
        return build_scaled_mesh(config, comm, verbose=verbose)
    cell, msh = config.cell, config.mesh
    lattice = np.array(cell.lattice, float)
    pts2, tris, mats = mesh_pieces(_pieces(config), lattice, msh.size, verbose=verbose)
    L = math.sqrt(cell.area)
    master, _ = master_of(pts2, lattice, 1e-6 * L)
    if cell.plies:
        z, layer_mat = ply_levels(cell.plies, msh.layers_per_ply, list(config.materials))
        layers = len(z) - 1
    else:
        layers = msh.layers or max(2, 2 * math.ceil(0.5 * cell.thickness / msh.size))
        z = layer_levels(cell.thickness, layers)
    shape = msh.cell_shape
    if shape == "prism":
        pts3, tets = extrude_prisms(pts2, tris, z)
        per_layer = 1
    else:
        pts3, tets = extrude_tets(pts2, tris, master, z)
        per_layer = 3
    if cell.plies:   # cells are ordered layer by layer, per_layer blocks of triangles each
        tet_mat = np.repeat(layer_mat, per_layer * len(tris))
    else:
        tet_mat = np.tile(mats, per_layer * layers)

    domain = ufl.Mesh(basix.ufl.element("Lagrange", shape, 1, shape=(3,)))
    mesh = dolfinx.mesh.create_mesh(comm, tets.astype(np.int64), pts3, domain)
    tdim = mesh.topology.dim
    if shape == "prism":
        mesh.topology.create_entities(2)   # dolfinx 0.9: P2 spaces on wedges need the faces
    orig = mesh.topology.original_cell_index
    n_local = mesh.topology.index_map(tdim).size_local
    cells = np.arange(n_local, dtype=np.int32)
    tags = dolfinx.mesh.meshtags(mesh, tdim, cells, (tet_mat[orig[:n_local]] + 1).astype(np.int32))

    stats = {"triangles_2d": int(len(tris)), "nodes_2d": int(len(pts2)), "layers": int(layers),
             "cells": int(len(tets)), "cell_shape": shape, "vertices": int(len(pts3)),
             "solid_fraction": float(_area(pts2, tris) / cell.area),
             "mean_edge_2d": float(np.mean(np.linalg.norm(
                 pts2[tris] - pts2[np.roll(tris, 1, axis=1)], axis=2)))}
    if shape == "tetrahedron":
        stats["tetrahedra"] = stats["cells"]     # the key earlier releases printed
    return CellMesh(mesh, tags, tuple(config.materials), lattice, cell.thickness, cell.area, stats)


def with_ghost_layer(pts2, tris, lattice, tol):
    """Append copies of the cells along the near sides (a_i = 0), shifted by t_i, so that every
    far-side facet (a_i = 1) becomes interior: bending terms then couple across the seam
    exactly as inside.  Returns points, triangles and, per triangle, the original triangle it
    copies (itself for the cell's own)."""
    from scipy.spatial import cKDTree

    from .meshes.lattice import lattice_coordinates

    a = lattice_coordinates(pts2, lattice)
    atol = tol / np.linalg.norm(lattice, axis=1)
    pts, new_tris, sources = list(pts2), [], [np.arange(len(tris))]
    for i in (0, 1):
        on_side = np.abs(a[:, i]) <= atol[i]
        sel = tris[on_side[tris].sum(axis=1) >= 2]
        # ghosts of the two sides meet only at the corner t1 + t2, an original vertex, so
        # matching against the points so far (one tree per side) finds every duplicate
        tree = cKDTree(np.asarray(pts))
        vmap = {}
        for v in np.unique(sel):
            q = pts2[v] + lattice[i]
            d, j = tree.query(q)
            if d <= tol:
                vmap[v] = int(j)
            else:
                vmap[v] = len(pts)
                pts.append(q)
        new_tris.append(np.array([[vmap[v] for v in t] for t in sel], int).reshape(-1, 3))
        sources.append(np.flatnonzero(on_side[tris].sum(axis=1) >= 2))
    return np.asarray(pts), np.concatenate([tris] + new_tris), np.concatenate(sources)


def build_shell_mesh(config: CellConfig, comm, *, verbose: bool = False) -> CellMesh:
    """Flat periodic triangle mesh of a shell cell plus one ghost layer beyond the far sides.
    Cell tags: material index + 1, ghosts 0 (excluded from every cell integral)."""
    import basix.ufl
    import dolfinx.mesh
    import ufl

    from .meshes.planar import mesh_pieces

    cell, msh = config.cell, config.mesh
    lattice = np.array(cell.lattice, float)
    pts2, tris, mats = mesh_pieces(_pieces(config), lattice, msh.size, verbose=verbose)
    tol = 1e-6 * math.sqrt(cell.area)
    master_of(pts2, lattice, tol)            # refuses a non-periodic mesh with a clear message
    pts, all_tris, source = with_ghost_layer(pts2, tris, lattice, tol)
    ghost = np.arange(len(all_tris)) >= len(tris)
    tags_all = np.where(ghost, 0, mats[source] + 1).astype(np.int32)
    domain = ufl.Mesh(basix.ufl.element("Lagrange", "triangle", 1, shape=(2,)))
    mesh = dolfinx.mesh.create_mesh(comm, all_tris.astype(np.int64), pts, domain)
    orig = mesh.topology.original_cell_index
    n_local = mesh.topology.index_map(2).size_local
    cells = np.arange(n_local, dtype=np.int32)
    cell_vals = tags_all[orig[:n_local]]
    ctags = dolfinx.mesh.meshtags(mesh, 2, cells, cell_vals)
    mesh.topology.create_connectivity(1, 2)
    f2c = mesh.topology.connectivity(1, 2)
    nf = mesh.topology.index_map(1).size_local
    marked = [f for f in range(nf) if len(f2c.links(f)) == 2
              and (cell_vals[f2c.links(f)] > 0).any()]
    ftags = dolfinx.mesh.meshtags(mesh, 1, np.array(marked, np.int32),
                                  np.ones(len(marked), np.int32))
    stats = {"triangles_2d": int(len(tris)), "ghost_triangles": int(ghost.sum()),
             "nodes_2d": int(len(pts2)), "cells": int(len(tris)), "cell_shape": "triangle",
             "bending_facets": len(marked),
             "solid_fraction": float(_area(pts2, tris) / cell.area),
             "mean_edge_2d": float(np.mean(np.linalg.norm(
                 pts2[tris] - pts2[np.roll(tris, 1, axis=1)], axis=2)))}
    return CellMesh(mesh, ctags, tuple(config.materials), lattice, cell.thickness, cell.area,
                    stats, ftags, mats[source][orig[:n_local]])


def build_rod_mesh(config: CellConfig, comm) -> CellMesh:
    """The rod network as a mesh of intervals in 3D (z = 0); cell tags: material index + 1."""
    import basix.ufl
    import dolfinx.mesh
    import ufl

    from .meshes.rods import NetworkError, build_network

    cell = config.cell
    if cell.section is None:
        raise ValueError(f"{config.source}: a rod cell without its cross-section")
    lattice = np.array(cell.lattice, float)
    tol = 1e-6 * math.sqrt(cell.area)
    try:
        net = build_network([r.points for r in cell.rods], lattice, config.mesh.size, tol)
        master_of(net.points, lattice, tol)     # every rod end on a far side has a partner
    except (NetworkError, ValueError) as exc:
        raise ConfigError(f"{config.source}: [[cell.rods]] {exc}") from None
    names = list(config.materials)
    seg_mat = np.array([names.index(cell.rods[i].material) for i in net.rod_of], np.int32)
    domain = ufl.Mesh(basix.ufl.element("Lagrange", "interval", 1, shape=(3,)))
    mesh = dolfinx.mesh.create_mesh(comm, net.segments, net.points, domain)
    orig = mesh.topology.original_cell_index
    n_local = mesh.topology.index_map(1).size_local
    cells = np.arange(n_local, dtype=np.int32)
    tags = dolfinx.mesh.meshtags(mesh, 1, cells, seg_mat[orig[:n_local]] + 1)
    lengths = np.linalg.norm(net.points[net.segments[:, 1]] - net.points[net.segments[:, 0]],
                             axis=1)
    stats = {"cells": int(len(net.segments)), "cell_shape": "interval",
             "nodes": int(len(net.points)), "rods": len(cell.rods), "joints": net.joints,
             "rod_length": net.length, "mean_segment": float(lengths.mean()),
             "solid_fraction": float(net.length * 2 * cell.section.semi_axes[0] / cell.area)}
    return CellMesh(mesh, tags, tuple(config.materials), lattice, cell.thickness, cell.area,
                    stats, cell_material=seg_mat[orig[:n_local]])


def build_scaled_mesh(config: CellConfig, comm, *, verbose: bool = False) -> CellMesh:
    """A substrate layer (mid-plane z = 0) over the whole cell and one box-shaped scale on it,
    centred, both extruded from one periodic triangle mesh (the scale's footprint a region of
    it), so substrate and scale share the interface's nodes; tets of the same periodic split."""
    from shapely.geometry import Polygon

    from .meshes.planar import mesh_pieces

    cell, msh, sc = config.cell, config.mesh, config.cell.scales
    if sc is None:
        raise ValueError(f"{config.source}: a scaled cell without its scales")
    lattice = np.array(cell.lattice, float)
    Lx, Ly = lattice[0, 0], lattice[1, 1]
    names = list(config.materials)
    sub, top = names.index(cell.base), names.index(sc.material)
    foot = scale_footprints(sc.size, (Lx, Ly), 1, 1)
    pieces = [(Polygon([(0, 0), (Lx, 0), (Lx, Ly), (0, Ly)]).difference(foot), sub), (foot, top)]
    pts2, tris, mats = mesh_pieces(pieces, lattice, msh.size, verbose=verbose)
    master, _ = master_of(pts2, lattice, 1e-6 * math.sqrt(cell.area))
    solid = stack_scales(pts2, tris, mats, master, config)
    return scaled_cell_mesh(solid, config, comm, lattice, cell.area, len(tris), len(pts2))


def scale_footprints(scale_size, cell_size, nx: int, ny: int):
    """The scales' footprints (one centred box per cell) of nx x ny cells from the origin."""
    from shapely.geometry import MultiPolygon, box

    (a, b), (Lx, Ly) = scale_size, cell_size
    boxes = [box((i + 0.5) * Lx - 0.5 * a, (j + 0.5) * Ly - 0.5 * b,
                 (i + 0.5) * Lx + 0.5 * a, (j + 0.5) * Ly + 0.5 * b)
             for j in range(ny) for i in range(nx)]
    return boxes[0] if len(boxes) == 1 else MultiPolygon(boxes)


def stack_scales(pts2, tris, mats, order_key, config: CellConfig, size=None) -> dict:
    """Substrate tets through its thickness (mid-plane z = 0) under the whole triangle mesh and
    the scales' tets on the triangles of the scale material, sharing the interface's nodes.
    Returns points, tets, tet material, and the scales' exposed faces ("surface", vertex
    indices into points).  size: element size (default the cell's [mesh] size)."""
    cell, msh, sc = config.cell, config.mesh, config.cell.scales
    assert sc is not None, "stack_scales: a scaled cell"
    h = size or msh.size
    names = list(config.materials)
    sub, top = names.index(cell.base), names.index(sc.material)
    t = sc.substrate_thickness
    n_sub = msh.layers or max(2, 2 * math.ceil(0.5 * t / h))
    p_sub, tet_sub = extrude_tets(pts2, tris, order_key, layer_levels(t, n_sub))
    n_top = max(1, math.ceil(sc.height / h))
    z_top = 0.5 * t + np.linspace(0.0, sc.height, n_top + 1)
    p_top, tet_top = extrude_tets(pts2, tris[mats == top], order_key, z_top)
    # the scale's bottom level is the substrate's top level: share those nodes
    n2 = len(pts2)
    ids = np.arange(len(p_top)) + len(p_sub) - n2
    ids[:n2] = n_sub * n2 + np.arange(n2)          # the substrate's top level
    pts = np.vstack([p_sub, p_top[n2:]])
    tets = np.vstack([tet_sub, ids[tet_top]])
    mat = np.concatenate([np.full(len(tet_sub), sub), np.full(len(tet_top), top)])
    used = np.unique(tets)
    renum = -np.ones(len(pts), np.int64)
    renum[used] = np.arange(len(used))
    pts, tets = pts[used], renum[tets]
    # exposed faces of the scales: faces of scale tets not shared with any other tet
    faces = np.sort(np.concatenate([tets[:, [0, 1, 2]], tets[:, [0, 1, 3]], tets[:, [0, 2, 3]],
                                    tets[:, [1, 2, 3]]]), axis=1)
    owner = np.tile(mat, 4)
    _, inv, count = np.unique(faces, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    surf = faces[(count[inv] == 1) & (owner == top)]
    return {"points": pts, "tets": tets, "material": mat, "surface": surf,
            "substrate_layers": int(n_sub), "scale_layers": int(n_top)}


def scaled_cell_mesh(solid: dict, config: CellConfig, comm, lattice, area: float,
                     n_tris: int, n_nodes2: int) -> CellMesh:
    """The dolfinx mesh of stack_scales' solid, material tags, and the contact surface."""
    import basix.ufl
    import dolfinx.mesh
    import ufl

    pts, tets, mat, surf = solid["points"], solid["tets"], solid["material"], solid["surface"]
    sv = np.unique(surf)
    local = -np.ones(len(pts), np.int64)
    local[sv] = np.arange(len(sv))
    domain = ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
    if comm.rank == 0:
        cells_in, pts_in = tets.astype(np.int64), pts
    else:
        cells_in, pts_in = np.zeros((0, 4), np.int64), np.zeros((0, 3))
    mesh = dolfinx.mesh.create_mesh(comm, cells_in, pts_in, domain)
    orig = mesh.topology.original_cell_index
    n_local = mesh.topology.index_map(3).size_local
    cells = np.arange(n_local, dtype=np.int32)
    ctags = dolfinx.mesh.meshtags(mesh, 3, cells, (mat[orig[:n_local]] + 1).astype(np.int32))
    stats = {"triangles_2d": int(n_tris), "nodes_2d": int(n_nodes2), "cells": int(len(tets)),
             "cell_shape": "tetrahedron", "tetrahedra": int(len(tets)), "vertices": len(pts),
             "substrate_layers": solid["substrate_layers"],
             "scale_layers": solid["scale_layers"],
             "contact_triangles": int(len(surf)), "contact_vertices": int(len(sv))}
    return CellMesh(mesh, ctags, tuple(config.materials), lattice, config.cell.thickness, area,
                    stats, contact_surface=(pts[sv], local[surf]))


def ply_levels(plies, per_ply: int, names: list[str]):
    """z-levels through a laminate (mid-surface z = 0 always a level, inserted if it falls
    inside a ply) and the material index of every element layer."""
    bounds = np.concatenate([[0.0], np.cumsum([p.thickness for p in plies])])
    bounds -= 0.5 * bounds[-1]
    z = np.unique(np.concatenate([np.linspace(bounds[i], bounds[i + 1], per_ply + 1)
                                  for i in range(len(plies))] + [[0.0]]))
    z = z[np.concatenate([[True], np.diff(z) > 1e-12 * (bounds[-1] - bounds[0])])]
    mids = 0.5 * (z[:-1] + z[1:])
    ply_of = np.searchsorted(bounds, mids) - 1
    return z, np.array([names.index(plies[i].material) for i in ply_of])


def _area(p, t):
    a = p[t]
    return 0.5 * np.abs((a[:, 1, 0] - a[:, 0, 0]) * (a[:, 2, 1] - a[:, 0, 1])
                        - (a[:, 2, 0] - a[:, 0, 0]) * (a[:, 1, 1] - a[:, 0, 1])).sum()


def rectangle_grid(Lx: float, Ly: float, h: float):
    """Uniform right-triangle grid of [0, Lx] x [0, Ly], edges <= h (points, triangles)."""
    nx, ny = (max(1, math.ceil(L / h)) for L in (Lx, Ly))
    xs, ys = np.linspace(0, Lx, nx + 1), np.linspace(0, Ly, ny + 1)
    pts = np.array([[x, y] for y in ys for x in xs])
    tris = []
    for j in range(ny):
        for i in range(nx):
            a, b = j * (nx + 1) + i, j * (nx + 1) + i + 1
            c, d = a + nx + 1, b + nx + 1
            tris += [[a, b, d], [a, d, c]]
    return pts, np.array(tris)


def tile_cell_2d(pts2, tris, mats, lattice, size, source: str):
    """A periodic 2D cell mesh repeated over the rectangle [0, Lx] x [0, Ly] (whole cells of a
    rectangular lattice), coincident nodes of neighbouring copies merged: a conforming,
    non-periodic mesh of the sample with the cell's own triangles."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    lattice = np.asarray(lattice, float)
    cx, cy = lattice[0, 0], lattice[1, 1]
    Lx, Ly = size
    if abs(lattice[0, 1]) > 1e-9 * cx or abs(lattice[1, 0]) > 1e-9 * cy:
        raise ValueError(f"{source}: a tiled sample needs a rectangular lattice "
                         f"(t1 = (a, 0), t2 = (0, b)), not {lattice.tolist()}")
    nx, ny = round(Lx / cx), round(Ly / cy)
    if min(nx, ny) < 1 or abs(nx * cx - Lx) > 1e-6 * Lx or abs(ny * cy - Ly) > 1e-6 * Ly:
        raise ValueError(f"{source}: [geometry] size = [{Lx:g}, {Ly:g}] must be whole cells "
                         f"({cx:g} x {cy:g} m)")
    shifts = [(i * cx, j * cy) for j in range(ny) for i in range(nx)]
    P = np.vstack([pts2 + s for s in shifts])
    T = np.vstack([tris + c * len(pts2) for c in range(len(shifts))])
    pairs = cKDTree(P).query_pairs(1e-7 * min(cx, cy), output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(P),) * 2)
    _, label = connected_components(graph, directed=False)
    first = np.full(label.max() + 1, -1)
    first[label[::-1]] = np.arange(len(P))[::-1]          # the first node of every group
    keep = np.unique(first)
    index = np.searchsorted(keep, first[label])
    return P[keep], index[T], np.tile(mats, len(shifts)), (nx, ny)


def tiled_cell_mesh(config: CellConfig, size, mesh_size: float, comm) -> CellMesh:
    """A native-scale sample over the rectangle `size` with the probe's discretization
    (shell cells: the cell meshed at mesh_size and tiled, its material regions, every interior
    facet carrying the bending terms; layered cells, uniform in-plane: a uniform grid at
    mesh_size extruded through their plies).  Built on rank 0, distributed with shared
    facets (the shells' facet integrals need both neighbours)."""
    from dataclasses import replace

    import basix.ufl
    import dolfinx.mesh
    import ufl

    from .meshes.planar import mesh_pieces

    cell = config.cell
    if cell.type not in ("shell", "layered"):
        raise ValueError(f"{config.source}: tiled samples of '{cell.type}' cells are not built")
    lattice = np.array(cell.lattice, float)
    cfg = replace(config, mesh=replace(config.mesh, size=mesh_size))
    if comm.rank == 0:
        if cell.type == "shell":
            pts2, tris, mats = mesh_pieces(_pieces(cfg), lattice, mesh_size)
            pts2, tris, mats, tiles = tile_cell_2d(pts2, tris, mats, lattice, size,
                                                   config.source)
            pts, cells, cell_mat, shape = pts2, tris, mats, "triangle"
            layout: dict[str, object] = {"tiles": list(tiles)}
        else:
            # a laminate is uniform in-plane: a uniform grid at mesh_size (the cell's own
            # mesh is graded towards its corners, finer than mesh_size whatever it is)
            pts2, tris = rectangle_grid(size[0], size[1], mesh_size)
            z, layer_mat = ply_levels(cell.plies, config.mesh.layers_per_ply,
                                      list(config.materials))
            pts, cells = extrude_prisms(pts2, tris, z)
            cell_mat, shape = np.repeat(layer_mat, len(tris)), "prism"
            layout = {"element_layers": int(len(z) - 1)}
        stats = {"triangles_2d": int(len(tris)), "nodes_2d": int(len(pts2)),
                 "cells": int(len(cells)), "cell_shape": shape, **layout}
    else:
        pts = cells = cell_mat = stats = None
    stats = comm.bcast(stats, root=0)
    assert stats is not None
    shape = str(stats["cell_shape"])
    gdim = 2 if shape == "triangle" else 3
    if comm.rank != 0:
        pts, cells = np.zeros((0, gdim)), np.zeros((0, 3 if gdim == 2 else 6), np.int64)
    # material of every input cell, known on every rank (create_mesh reorders the cells)
    cell_mat = comm.bcast(cell_mat, root=0)
    domain = ufl.Mesh(basix.ufl.element("Lagrange", shape, 1, shape=(gdim,)))
    part = dolfinx.mesh.create_cell_partitioner(dolfinx.mesh.GhostMode.shared_facet)
    mesh = dolfinx.mesh.create_mesh(comm, np.asarray(cells, np.int64), pts, domain,
                                    partitioner=part)
    tdim = mesh.topology.dim
    if shape == "prism":
        mesh.topology.create_entities(2)   # dolfinx 0.9: P2 spaces on wedges need the faces
    imap = mesh.topology.index_map(tdim)
    n_local, n_all = imap.size_local, imap.size_local + imap.num_ghosts
    orig = np.asarray(mesh.topology.original_cell_index)
    mat_all = np.asarray(cell_mat)[orig[:n_all]]
    ctags = dolfinx.mesh.meshtags(mesh, tdim, np.arange(n_local, dtype=np.int32),
                                  (mat_all[:n_local] + 1).astype(np.int32))
    ftags = None
    if shape == "triangle":
        mesh.topology.create_connectivity(1, 2)
        f2c = mesh.topology.connectivity(1, 2)
        nf = mesh.topology.index_map(1).size_local
        interior = np.array([f for f in range(nf) if len(f2c.links(f)) == 2], np.int32)
        ftags = dolfinx.mesh.meshtags(mesh, 1, interior, np.ones(len(interior), np.int32))
        stats["bending_facets"] = int(comm.allreduce(len(interior)))
    Lx, Ly = size
    return CellMesh(mesh, ctags, tuple(config.materials), lattice, cell.thickness, Lx * Ly,
                    stats, ftags, mat_all if shape == "triangle" else None)
