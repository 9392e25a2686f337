r"""Native-scale samples: the sheet as a 3D solid (10-node tets), no periodicity, same scene.

The sample's in-plane region [0, Lx] x [0, Ly] is a 2D triangle mesh (a homogeneous plate: a
uniform grid; a structured sheet: the cell's walls tiled over the rectangle, cut by its sides,
meshed with gmsh), extruded through the thickness into tets as the probe's cells are (mid-plane
a node layer).  P2 displacements and the cell material's energy in the Green strain:

    Pi(u) = int W(E(u)) dV,   E = sym(grad u) + 1/2 grad u^T grad u.

Boundary conditions follow the sheet scene's: the mid-plane nodes of a pinned edge are held
(u = 0, or the prescribed compression along x for the left and right edges), which supports
the edge on its mid-line and leaves it free to rotate, as the sheet's pinned edges.

The mesh is built on rank 0 and distributed by dolfinx (``mpirun -n N``); the unknowns are each
rank's owned free dofs.  Linear solver: MUMPS (Cholesky, default) or GMRES + GAMG with the
rigid-body near-nullspace (``solver = "gamg"``), see benchmarks/native_solver.py.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ..forms import jit
from ..solve import LinearSolver
from .problem import DirichletProblem, perturbation_load

SOLVERS = {
    "mumps": {},
    "gamg": {"ksp_type": "gmres", "ksp_rtol": 1e-6, "ksp_atol": 0.0, "ksp_max_it": 3000,
             "ksp_gmres_restart": 100, "pc_type": "gamg", "pc_gamg_threshold": 0.01,
             "mg_levels_ksp_type": "chebyshev", "mg_levels_pc_type": "jacobi"},
}


def plate_mesh2d(Lx: float, Ly: float, h: float):
    """Uniform right-triangle grid of the rectangle (points, triangles)."""
    from ..meshing import rectangle_grid

    return rectangle_grid(Lx, Ly, h)


def structured_mesh2d(cell, size, h: float):
    """The structured cell's walls over the rectangle (not periodic), meshed with gmsh."""
    from shapely.geometry import MultiPolygon, box

    from ..meshes.planar import mesh_pieces
    from ..meshes.tiling import wall_polygons

    walls = wall_polygons(cell.tiling, cell.tiling_parameters, cell.area, cell.wall_width,
                          region=box(0.0, 0.0, *size))
    polys = walls.geoms if isinstance(walls, MultiPolygon) else [walls]
    # wall pieces cut off by the sample's sides float free (a singular stiffness): keep the
    # connected sheet, the largest piece
    main = max(polys, key=lambda p: p.area)
    pts, tris, _ = mesh_pieces([(main, 0)], None, h)
    return pts, tris


class NativeSolid(DirichletProblem):
    """A sample of a 2D mesh (pts2, tris) extruded to z_levels, one isotropic material."""

    def __init__(self, scene, pts2, tris, z_levels, *, youngs_modulus, poisson_ratio,
                 model="neo-hookean", solver="mumps", verbose=False, comm=None,
                 quadrature_degree=2, frozen=False):
        from mpi4py import MPI

        import basix.ufl
        import dolfinx.mesh
        import ufl
        from dolfinx import default_scalar_type, fem

        from ..forms.elastic import lame
        from ..forms.materials import ENERGIES
        from ..meshes.extrude import extrude_tets

        if solver not in SOLVERS:
            raise ValueError(f"native solver {solver!r}: one of {sorted(SOLVERS)}")
        tic = time.perf_counter()
        comm = MPI.COMM_WORLD if comm is None else comm
        self.scene, self.verbose, self.solver = scene, verbose, solver
        Lx, Ly = scene.size
        thickness = float(z_levels[-1] - z_levels[0])
        if comm.rank == 0:
            pts, tets = extrude_tets(pts2, np.asarray(tris), np.arange(len(pts2)), z_levels)
        else:
            pts, tets = np.zeros((0, 3)), np.zeros((0, 4), np.int64)
        domain = ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
        self.mesh = mesh = dolfinx.mesh.create_mesh(comm, tets.astype(np.int64), pts, domain)
        self.V = V = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
        self.u = u = fem.Function(V, name="u")
        v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
        E, nu = youngs_modulus, poisson_ratio
        lam, mu = (fem.Constant(mesh, default_scalar_type(x)) for x in lame(E, nu))
        H = ufl.grad(u)
        Eg = ufl.variable(ufl.sym(H) + 0.5 * H.T * H)
        dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": quadrature_degree})
        Pi = ENERGIES[model](Eg, lam, mu) * dx
        if scene.perturbation:
            # the sheet's lateral pressure as a body force over the solid: the same total force
            # on the sample (the solid fills a fraction of the box for structured sheets)

            one = fem.Constant(mesh, default_scalar_type(1.0))
            vol = comm.allreduce(fem.assemble_scalar(jit.form(one * dx)))
            Pi += -(Lx * Ly / vol) * perturbation_load(mesh, scene.perturbation, Lx) * u[2] * dx
        R = ufl.derivative(Pi, u, v)
        self.forms = [jit.form(f) for f in (Pi, R, ufl.derivative(R, u, du))]
        X = V.tabulate_dof_coordinates()
        self.X = X
        mid = np.abs(X[:, 2] - 0.5 * (z_levels[0] + z_levels[-1])) < 1e-9 * thickness
        self._support_on(mid)                  # held on the mid-plane
        # frozen: modified Newton (refactor only when the residual contracts slowly)
        self.lu = LinearSolver(prefix=f"fenics_hom_native_{id(self)}_",
                               options=SOLVERS[solver], comm=comm, frozen=frozen)
        self.stats = {"cells": int(comm.allreduce(mesh.topology.index_map(3).size_local)),
                      "nodes": int(V.dofmap.index_map.size_global),
                      "unknowns": self.n_unknowns(), "ranks": comm.size,
                      "solver": solver}
        self.setup_time = time.perf_counter() - tic

    def _after_hessian(self, A):
        if self.solver != "gamg":
            return
        from petsc4py import PETSc

        # rigid-body modes of the free dofs (three translations, three rotations)
        Xf = self.X.reshape(-1, 3)
        blk, comp = self.free // 3, self.free % 3
        x = Xf[blk]
        modes = np.zeros((6, len(self.free)))
        for c in range(3):
            modes[c, comp == c] = 1.0
        for r, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
            modes[3 + r, comp == i] = -x[comp == i, j]
            modes[3 + r, comp == j] = x[comp == j, i]
        vecs = []
        for m in modes:
            vec = A.createVecLeft()
            vec.array[:] = m
            vecs.append(vec)
        basis = _orthonormal(vecs)
        A.setNearNullSpace(PETSc.NullSpace().create(vectors=basis, comm=A.comm))


def _orthonormal(vecs):
    """Modified Gram-Schmidt on PETSc vectors (a near-nullspace must be orthonormal)."""
    out = []
    for v in vecs:
        for q in out:
            v.axpy(-v.dot(q), q)
        v.scale(1.0 / v.norm())
        out.append(v)
    return out


def native_plate(scene, *, youngs_modulus, poisson_ratio, thickness, layers=2, **kw):
    """The homogeneous plate of a sheet scene as a native 3D sample."""
    from ..meshes.extrude import layer_levels

    pts2, tris = plate_mesh2d(*scene.size, scene.mesh_size)
    return NativeSolid(scene, pts2, tris, layer_levels(thickness, layers),
                       youngs_modulus=youngs_modulus, poisson_ratio=poisson_ratio, **kw)


class NativeRods(DirichletProblem):
    """A rod network cell tiled over the scene's rectangle: the probe's rods (forms/rods.py,
    the same strains and energy, no map), rod ends on the pinned edges held in position and
    free to rotate.  Unknowns per node: displacement and the Gibbs vector of the rotation."""

    block = 6

    def __init__(self, scene, cell_config, *, mesh_size=None, solver="mumps", verbose=False,
                 comm=None, frozen=False, quadrature_degree=None):
        from mpi4py import MPI

        import basix.ufl
        import dolfinx.mesh
        import ufl
        from dolfinx import default_scalar_type, fem

        from ..forms.rods import rest_frame, rod_energy, rod_strains, section_fields
        from ..meshes.rods import tile_network

        if solver != "mumps":
            raise ValueError("native rod samples: solver = 'mumps' only")
        tic = time.perf_counter()
        comm = MPI.COMM_WORLD if comm is None else comm
        self.scene, self.verbose, self.solver = scene, verbose, solver
        cell, msh = cell_config.cell, cell_config.mesh
        names = list(cell_config.materials)
        tol = 1e-6 * math.sqrt(cell.area)
        net = tile_network([r.points for r in cell.rods], cell.lattice, scene.size,
                           mesh_size or msh.size, tol)
        if comm.rank == 0:
            pts, segs = net.points, net.segments
            seg_mat = np.array([names.index(cell.rods[i].material) for i in net.rod_of])
        else:
            pts, segs, seg_mat = np.zeros((0, 3)), np.zeros((0, 2), np.int64), np.zeros(0, int)
        domain = ufl.Mesh(basix.ufl.element("Lagrange", "interval", 1, shape=(3,)))
        self.mesh = mesh = dolfinx.mesh.create_mesh(comm, segs, pts, domain)
        # material index of the local cells (by their original index, known on rank 0 only)
        all_mat = comm.bcast(seg_mat if comm.rank == 0 else None, root=0)
        n_local = mesh.topology.index_map(1).size_local + mesh.topology.index_map(1).num_ghosts
        cell_material = all_mat[mesh.topology.original_cell_index[:n_local]]
        self.V = V = fem.functionspace(mesh, ("Lagrange", 2, (6,)))
        self.u = U = fem.Function(V, name="u")
        v, dU = ufl.TestFunction(V), ufl.TrialFunction(V)
        S = section_fields(mesh, cell_material, cell_config.materials, tuple(names),
                           cell.section)
        t0, R0 = rest_frame(mesh)
        G = ufl.grad(U)
        u = ufl.as_vector([U[i] for i in range(3)])
        c = ufl.as_vector([U[3 + i] for i in range(3)])
        du_s = ufl.as_vector([ufl.dot(ufl.as_vector([G[i, j] for j in range(3)]), t0)
                              for i in range(3)])
        c_s = ufl.as_vector([ufl.dot(ufl.as_vector([G[3 + i, j] for j in range(3)]), t0)
                             for i in range(3)])
        Gamma, kappa, _ = rod_strains(t0, du_s, u[2], c, c_s, R0, ufl.as_matrix([[0.0] * 3] * 3))
        qd = quadrature_degree or msh.quadrature_degree
        dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": qd})
        Pi = rod_energy(Gamma, kappa, S) * dx
        if scene.perturbation:
            # the sheet's lateral pressure as a line load: the same total force on the sample

            Lx, Ly = scene.size
            one = fem.Constant(mesh, default_scalar_type(1.0))
            length = comm.allreduce(fem.assemble_scalar(jit.form(one * dx)))
            Pi += -(Lx * Ly / length) * perturbation_load(mesh, scene.perturbation, Lx) * u[2] * dx
        R = ufl.derivative(Pi, U, v)
        self.forms = [jit.form(f) for f in (Pi, R, ufl.derivative(R, U, dU))]
        self.X = X = V.tabulate_dof_coordinates()
        fixed = self._pin_edges(X, np.ones(len(X), bool))
        if not comm.allreduce(int(fixed.sum())):
            raise ValueError("native rod sample: no rod reaches a pinned edge, it floats")
        self._set_free(fixed)
        self.lu = LinearSolver(prefix=f"fenics_hom_native_rods_{id(self)}_", comm=comm,
                               frozen=frozen)
        self.stats = {"cells": int(comm.allreduce(mesh.topology.index_map(1).size_local)),
                      "nodes": int(V.dofmap.index_map.size_global),
                      "unknowns": self.n_unknowns(), "ranks": comm.size, "solver": solver,
                      "rod_length": net.length}
        self.setup_time = time.perf_counter() - tic

    def initial_guess(self):
        """The scene's sin(pi x / Lx) bump with the sections turned to follow it (rotation
        -atan(f') about y): a bump of the centreline alone would be pure shear strain, which
        Newton removes first, straightening the rod back onto the compressed saddle."""
        Lx = self.scene.size[0]
        u = np.zeros((len(self.X), 6))
        arg = np.pi * self.X[:, 0] / Lx
        u[:, 2] = self.scene.imperfection * np.sin(arg)
        slope = self.scene.imperfection * np.pi / Lx * np.cos(arg)
        u[:, 4] = np.tan(-0.5 * np.arctan(slope))    # Gibbs vector: tan(angle / 2) axis
        return u.ravel()[self.free]


class NativeScaled(DirichletProblem):
    """A scaled cell tiled over the scene's rectangle (whole cells): the substrate under all of
    it and one scale per cell, 10-node tets, the probe's solid energy (forms/solid.py at zero
    curvature: the same materials and strain), and the IPC barrier between all scales
    (contact.SampleBarrier) when the cell declares [contact].  Supported on the substrate's
    mid-plane along the pinned edges; Newton steps bounded by collision detection."""

    def __init__(self, scene, cell_config, *, mesh_size=None, solver="mumps", verbose=False,
                 comm=None, frozen=False, quadrature_degree=None):
        from mpi4py import MPI

        from shapely.geometry import box

        from ..forms.solid import build
        from ..meshes.planar import mesh_pieces
        from ..meshing import scale_footprints, scaled_cell_mesh, stack_scales

        if solver != "mumps":
            raise ValueError("native scaled samples: solver = 'mumps' only")
        tic = time.perf_counter()
        comm = MPI.COMM_WORLD if comm is None else comm
        self.scene, self.verbose, self.solver = scene, verbose, solver
        cell, msh = cell_config.cell, cell_config.mesh
        lat = np.array(cell.lattice, float)
        cx, cy = lat[0, 0], lat[1, 1]
        Lx, Ly = scene.size
        nx, ny = round(Lx / cx), round(Ly / cy)
        if min(nx, ny) < 1 or abs(nx * cx - Lx) > 1e-6 * Lx or abs(ny * cy - Ly) > 1e-6 * Ly:
            raise ValueError(f"{scene.source}: [geometry] size = [{Lx:g}, {Ly:g}] must be whole "
                             f"cells of {cell_config.source} ({cx:g} x {cy:g} m)")
        h = mesh_size or msh.size
        if comm.rank == 0:
            names = list(cell_config.materials)
            feet = scale_footprints(cell.scales.size, (cx, cy), nx, ny)
            pieces = [(box(0.0, 0.0, Lx, Ly).difference(feet), names.index(cell.base))]
            pieces += [(g, names.index(cell.scales.material)) for g in feet.geoms] \
                if hasattr(feet, "geoms") else [(feet, names.index(cell.scales.material))]
            pts2, tris, mats = mesh_pieces(pieces, None, h)
            solid = stack_scales(pts2, tris, mats, np.arange(len(pts2)), cell_config, size=h)
            solid["n2"] = (len(tris), len(pts2))
        else:
            solid = None
        solid = comm.bcast(solid, root=0)
        cm = scaled_cell_mesh(solid, cell_config, comm, None, Lx * Ly, *solid["n2"])
        self.mesh = cm.mesh
        qd = quadrature_degree or msh.quadrature_degree
        self.cell_forms = f = build(cm, cell_config.materials, msh.degree, qd)
        self.V, self.u = f.V, f.u
        if scene.perturbation:
            raise ValueError(f"{scene.source}: [load] perturbation is not built for native "
                             "scaled samples (use the imperfection)")
        self.forms = [f.energy, f.residual, f.jacobian]
        self.X = X = self.V.tabulate_dof_coordinates()
        mid = np.abs(X[:, 2]) < 1e-9 * cell.thickness     # the substrate's mid-plane
        self._support_on(mid)                  # held on the mid-plane
        self.barrier, self._had_contact = None, False
        if cell_config.contact is not None:
            from ..contact import SampleBarrier

            self.barrier = SampleBarrier(self, cm.contact_surface, cell_config.contact)
        self.lu = LinearSolver(prefix=f"fenics_hom_native_scaled_{id(self)}_", comm=comm,
                               frozen=frozen)
        self.stats = {"cells": int(comm.allreduce(self.mesh.topology.index_map(3).size_local)),
                      "nodes": int(self.V.dofmap.index_map.size_global),
                      "unknowns": self.n_unknowns(), "ranks": comm.size, "solver": solver,
                      "scales": int(nx * ny), "contact": self.barrier is not None}
        self.setup_time = time.perf_counter() - tic

    @property
    def fixed_pattern(self):           # the barrier's pairs add and drop nonzeros
        return self.barrier is None

    # the barrier joins the elastic energy, gradient and Hessian (a declared effect: a cell
    # without [contact] has no barrier and pays nothing)
    def energy(self):
        e = super().energy()
        return e + self.barrier.energy() if self.barrier is not None else e

    def gradient(self):
        g = super().gradient()
        if self.barrier is not None:
            self.barrier.add_gradient(g)
        return g

    def hessian(self):
        A = super().hessian()
        if self.barrier is not None:
            pairs = self.barrier.add_hessian(A)
            # contact adds and drops nonzeros: a factorization whose symbolic phase PETSc
            # would keep (it compares per-matrix counters, not patterns) must start afresh
            if pairs or self._had_contact:
                self.lu.ksp.reset()
            self._had_contact = pairs > 0
        return A

    def predictor(self) -> np.ndarray:
        """No predictor: a load step starts from the last state with only the edges moved.
        The affine field of the default predictor, and the linear response at rest, both
        compress the strip in its plane, past the bifurcations of the substrate between the
        scales (measured: 20-80 negative pivots at the first iterate); the buckled strip
        takes the shortening by turning its scales."""
        return np.zeros(len(self.free))

    def max_step(self, x: np.ndarray, dx: np.ndarray) -> float:
        """Largest fraction of the step dx free of intersections between scales."""
        if self.barrier is None:
            return 1.0
        self.update(x)
        a = self.barrier.positions()
        self.update(x + dx)
        b = self.barrier.positions()
        self.update(x)
        return self.barrier.max_step(a, b)

    def initial_guess(self):
        """The scene's sin(pi x / Lx) bump of the mid-plane with the sections rotated to follow
        it (u1 = -z f'(x)): a bump of u3 alone shears the stiff scales by the bump's slope,
        an energy Newton spends tens of iterations removing."""
        Lx = self.scene.size[0]
        u = np.zeros((len(self.X), self.block))
        arg = np.pi * self.X[:, 0] / Lx
        u[:, 2] = self.scene.imperfection * np.sin(arg)
        u[:, 0] = -self.X[:, 2] * self.scene.imperfection * np.pi / Lx * np.cos(arg)
        return u.ravel()[self.free]

    def contact_report(self) -> dict:
        return self.barrier.report() if self.barrier is not None else \
            {"min_distance": 0.0, "contact_pairs": 0}


class NativeTiled(DirichletProblem):
    """A shell cell tiled over the scene's rectangle (whole cells), or a laminate's plies
    over it, driven by the cell model's own forms at zero curvature: the probe's energy,
    materials, elements and quadrature (shells: P2 Kirchhoff-Love with interior penalty and
    the cell's material regions; laminates: prism18 through the plies), without periodicity.
    Supported on the mid-plane along the pinned edges (shells: every node is on it), free to
    rotate."""

    def __init__(self, scene, cell_config, *, mesh_size=None, solver="mumps", verbose=False,
                 comm=None, frozen=False, quadrature_degree=None):
        from mpi4py import MPI

        import ufl

        from ..forms import build_cell
        from ..meshing import tiled_cell_mesh

        if solver != "mumps":
            raise ValueError("native tiled samples: solver = 'mumps' only")
        tic = time.perf_counter()
        comm = MPI.COMM_WORLD if comm is None else comm
        self.scene, self.verbose, self.solver = scene, verbose, solver
        cfg = cell_config
        if quadrature_degree:
            cfg = replace(cfg, mesh=replace(cfg.mesh, quadrature_degree=quadrature_degree))
        cm = tiled_cell_mesh(cfg, scene.size, mesh_size or cfg.mesh.size, comm)
        self.mesh = cm.mesh
        self.cell_forms = f = build_cell(cm, cfg)
        self.V, self.u = f.V, f.u
        self.forms = [f.energy, f.residual, f.jacobian]
        self._nudge = None
        if scene.perturbation:
            # the sheet's lateral pressure: per unit area on a shell, spread through the
            # laminate's thickness as a body force (the same total force)

            per_volume = 1.0 if cm.mesh.topology.dim == 2 else 1.0 / cm.thickness
            Pi_q = -per_volume * perturbation_load(self.mesh, scene.perturbation,
                                                   scene.size[0]) * f.u[2] * f.dx
            self._nudge = (jit.form(Pi_q), jit.form(ufl.derivative(Pi_q, f.u,
                                                                   ufl.TestFunction(f.V))))
        X = self.V.tabulate_dof_coordinates()
        self.X = X
        mid = np.abs(X[:, 2]) < 1e-9 * cm.thickness
        self._support_on(mid)                  # held on the mid-plane
        self._nudge_force = None
        if self._nudge is not None:
            from petsc4py import PETSc

            from dolfinx.fem.petsc import assemble_vector

            b = assemble_vector(self._nudge[1])      # constant: the load does not follow u
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            self._nudge_force = b.array[self.free].copy()
            b.destroy()
        self.lu = LinearSolver(prefix=f"fenics_hom_native_tiled_{id(self)}_", comm=comm,
                               frozen=frozen)
        self.stats = {**cm.stats, "nodes": int(self.V.dofmap.index_map.size_global),
                      "unknowns": self.n_unknowns(), "ranks": comm.size, "solver": solver}
        self.setup_time = time.perf_counter() - tic

    def energy(self):
        from dolfinx import fem

        e = super().energy()
        if self._nudge is None:
            return e
        return e + float(self.comm.allreduce(fem.assemble_scalar(self._nudge[0])))

    def gradient(self):
        g = super().gradient()
        return g if self._nudge_force is None else g + self._nudge_force


def _plate_mesh2d(cell, size, h: float):
    return plate_mesh2d(size[0], size[1], h)


# cell type -> how a native sample of it is built: a 2D mesh extruded into one material's
# solid (NativeSolid), or a sample class of its own
_SOLID_2D = {"plate": _plate_mesh2d, "structured": structured_mesh2d}
_SAMPLES = {"rods": NativeRods, "scaled": NativeScaled, "shell": NativeTiled,
            "layered": NativeTiled}


def native_cell_sample(scene, cell_config, *, mesh_size=None, layers=None, **kw):
    """A cell tiled over the scene's rectangle, its material and mesh settings (overridable:
    a native sample is often meshed more coarsely than the probe): plate and structured cells
    as one isotropic solid (NativeSolid), rod networks (NativeRods), scaled sheets
    (NativeScaled)."""
    from ..meshes.extrude import layer_levels

    cell, msh = cell_config.cell, cell_config.mesh
    if cell.type in _SAMPLES:
        if layers is not None:
            raise ValueError(f"{scene.source}: [native] layers = {layers} applies to solid "
                             f"samples (plate, structured cells); a {cell.type} sample takes "
                             f"its layers from {cell_config.source}")
        return _SAMPLES[cell.type](scene, cell_config, mesh_size=mesh_size, **kw)
    if cell.type not in _SOLID_2D:
        raise ValueError(f"{cell_config.source}: native samples of '{cell.type}' cells are not "
                         f"built ({', '.join(sorted({*_SOLID_2D, *_SAMPLES}))} cells only)")
    h = mesh_size or msh.size
    nl = layers or msh.layers or max(2, 2 * math.ceil(0.5 * cell.thickness / h))
    pts2, tris = _SOLID_2D[cell.type](cell, scene.size, h)
    if len(cell_config.materials) != 1:
        raise ValueError(f"{cell_config.source}: native samples take one material")
    (mat,) = cell_config.materials.values()
    if mat.model not in ("neo-hookean", "saint-venant-kirchhoff"):
        raise ValueError(f"{cell_config.source}: native samples take isotropic materials")
    return NativeSolid(scene, pts2, tris, layer_levels(cell.thickness, nl),
                       youngs_modulus=mat.youngs_modulus, poisson_ratio=mat.poisson_ratio,
                       model=mat.model, **kw)
