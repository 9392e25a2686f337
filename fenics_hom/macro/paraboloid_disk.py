r"""The paraboloid disk (paper Eq. 15, Figs. 4-5): a disk whose mid-surface is held on
z = A x^2 + B y^2 + C x y, A prescribed, (in-plane positions, B, C) free:

    min_{u1, u2, B, C}  E(u)   with   U = (u1, u2, A x^2 + B y^2 + C x y),  (x, y) = X + (u1, u2),

i.e. every point of the surface (not only the vertices) lies on the paraboloid.  B and C are
carried by two DG0 fields slaved to one value each by a prolongation P (as the probe's macro
stretch), so the reduced Hessian P^T K P has two dense rows, which MUMPS handles as such.
Rigid in-plane motion is removed by pinning (u1, u2) at the centre and u2 at (R, 0).
Small disks (R^2 A << h) bend membrane-free, B -> -nu A for an isotropic plate (D11 B + D12 A
= 0); large disks cannot afford the Gaussian curvature 4 A B - C^2 and B -> 0.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..forms import jit
from ..solve import LinearSolver, newton
from .energy import SheetEnergy


def disk_mesh(diameter: float, mesh_size: float, comm=None):
    from mpi4py import MPI

    import gmsh
    from dolfinx.io import gmshio

    comm = MPI.COMM_SELF if comm is None else comm
    gmsh.initialize(["-noenv"])
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("disk")
        s = gmsh.model.occ.addDisk(0, 0, 0, diameter / 2, diameter / 2)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(2, [s], 1)
        gmsh.option.setNumber("Mesh.MeshSizeMax", mesh_size)
        gmsh.option.setNumber("Mesh.MeshSizeMin", 0.5 * mesh_size)
        gmsh.model.mesh.generate(2)
        mesh, _, _ = gmshio.model_to_mesh(gmsh.model, comm, 0, gdim=2)
    finally:
        gmsh.finalize()
    return mesh


class ParaboloidDisk:
    def __init__(self, diameter: float, mesh_size: float, material, *, verbose=False):
        import basix.ufl
        import ufl
        from dolfinx import default_scalar_type, fem

        tic = time.perf_counter()
        self.verbose = verbose
        self.mesh = mesh = disk_mesh(diameter, mesh_size)
        el = basix.ufl.mixed_element([
            basix.ufl.element("Lagrange", "triangle", 2, shape=(2,)),
            basix.ufl.element("DG", "triangle", 0), basix.ufl.element("DG", "triangle", 0)])
        self.W = W = fem.functionspace(mesh, el)
        self.w = w = fem.Function(W)
        uin, b, cc = ufl.split(w)
        self.A = fem.Constant(mesh, default_scalar_type(0.0))
        X = ufl.SpatialCoordinate(mesh)
        x, y = X[0] + uin[0], X[1] + uin[1]
        U = ufl.as_vector([uin[0], uin[1], self.A * x**2 + b * y**2 + cc * x * y])
        self.model = SheetEnergy(mesh, U, w, ufl.TestFunction(W), ufl.TrialFunction(W),
                                 material, {"membrane", "bending"}, (0.0, 0.0, 0.0),
                                 fem.Constant(mesh, default_scalar_type(0.0)))
        self.forms = [jit.form(f) for f in (self.model.Pi, self.model.R, self.model.J)]
        self.P = self._prolongation(diameter)
        from petsc4py import PETSc

        Pc = self.P.tocsr()
        self.Pp = PETSc.Mat().createAIJ(size=Pc.shape, csr=(
            Pc.indptr.astype(PETSc.IntType), Pc.indices.astype(PETSc.IntType), Pc.data),
            comm=PETSc.COMM_SELF)
        self.K = self.Kr = None
        self.lu = LinearSolver(prefix=f"fenics_hom_paraboloid_{id(self)}_")
        self.setup_time = time.perf_counter() - tic

    def _prolongation(self, diameter):
        """Full mixed dofs = P (free in-plane dofs, B, C)."""
        n_full = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        V0, map0 = self.W.sub(0).collapse()
        X = V0.tabulate_dof_coordinates()
        map0 = np.asarray(map0).reshape(-1, 2)        # node -> (u1 dof, u2 dof) in W
        r = np.linalg.norm(X[:, :2], axis=1)
        centre = int(np.argmin(r))
        rim = int(np.argmin(np.linalg.norm(X[:, :2] - [diameter / 2, 0.0], axis=1)))
        fixed = {int(map0[centre, 0]), int(map0[centre, 1]), int(map0[rim, 1])}
        free = [int(d) for d in map0.ravel() if int(d) not in fixed]
        rows, cols = list(free), list(range(len(free)))
        for j, sub in enumerate((1, 2)):
            dofs = np.asarray(self.W.sub(sub).collapse()[1])
            rows += dofs.tolist()
            cols += [len(free) + j] * len(dofs)
        self.n_free = len(free) + 2
        return sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_full, self.n_free))

    # ------------------------------------------------------------------ problem protocol
    def update(self, z):
        self.z = np.asarray(z, float)
        self.w.x.array[:] = self.P @ self.z
        self.w.x.scatter_forward()
        if self.model.networks:
            self.model.update_network()

    def energy(self):
        from dolfinx import fem

        return float(fem.assemble_scalar(self.forms[0]))

    def gradient(self):
        from dolfinx.fem.petsc import assemble_vector

        b = assemble_vector(self.forms[1])
        g = self.P.T @ b.array
        b.destroy()
        return g

    def hessian(self):
        from dolfinx.fem.petsc import assemble_matrix

        if self.model.networks:
            self.model.update_network(hessian=True)
        if self.K is None:
            self.K = assemble_matrix(self.forms[2])
        else:
            self.K.zeroEntries()
            assemble_matrix(self.K, self.forms[2])
        self.K.assemble()
        self.Kr = self.K.PtAP(self.Pp) if self.Kr is None else self.K.PtAP(self.Pp, self.Kr)
        return self.Kr

    def solve(self, A: float, z0=None, rtol=1e-9, max_iterations=30):
        """Equilibrium at curvature parameter A (1/m); returns (B, C, Newton result)."""
        self.A.value = A
        z0 = np.zeros(self.n_free) if z0 is None else z0
        self.update(np.zeros(self.n_free))
        ref = float(np.linalg.norm(self.gradient())) or 1.0
        res = newton(self, z0, ref, rtol=rtol, max_iterations=max_iterations, linear=self.lu,
                     verbose=self.verbose, label=f"A={A:g}")
        self.update(res.x)
        return float(res.x[-2]), float(res.x[-1]), res
