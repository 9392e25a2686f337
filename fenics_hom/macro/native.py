r"""Native-scale samples: the sheet as a 3D solid (10-node tets), no periodicity, same scene.

A homogeneous plate of thickness h over [0, Lx] x [0, Ly], meshed as the probe's cells are
(a 2D triangle mesh extruded through the thickness into tets, mid-plane a node layer), P2
displacements, the neo-Hookean energy of forms/materials.py written in the Green strain:

    Pi(u) = int W(E(u)) dV,   E = sym(grad u) + 1/2 grad u^T grad u.

Boundary conditions follow the sheet scene's: the mid-plane nodes of a pinned edge are held
(u = 0, or the prescribed compression along x for the left and right edges), which supports
the edge on its mid-line and leaves it free to rotate, as the sheet's pinned edges.  Newton with
MUMPS (serial; the mesh is built on one rank), load stepping with cuts as the sheet.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..solve import LUSolver
from .sheet import DirichletProblem


class NativePlate(DirichletProblem):
    def __init__(self, scene, *, youngs_modulus, poisson_ratio, thickness, layers=2,
                 model="neo-hookean", verbose=False):
        import basix.ufl
        import dolfinx.mesh
        import ufl
        from dolfinx import default_scalar_type, fem
        from mpi4py import MPI

        from ..forms.materials import ENERGIES
        from ..meshes.extrude import extrude_tets, layer_levels

        tic = time.perf_counter()
        self.scene, self.verbose = scene, verbose
        Lx, Ly = scene.size
        nx, ny = (max(1, math.ceil(L / scene.mesh_size)) for L in (Lx, Ly))
        xs, ys = np.linspace(0, Lx, nx + 1), np.linspace(0, Ly, ny + 1)
        P2d = np.array([[x, y] for y in ys for x in xs])
        tris = []
        for j in range(ny):
            for i in range(nx):
                a, b = j * (nx + 1) + i, j * (nx + 1) + i + 1
                c, d = a + nx + 1, b + nx + 1
                tris += [[a, b, d], [a, d, c]]
        z = layer_levels(thickness, layers)
        pts, tets = extrude_tets(P2d, np.array(tris), np.arange(len(P2d)), z)
        domain = ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
        self.mesh = mesh = dolfinx.mesh.create_mesh(MPI.COMM_SELF, tets.astype(np.int64), pts,
                                                    domain)
        self.V = V = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
        self.u = u = fem.Function(V)
        v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
        E, nu = youngs_modulus, poisson_ratio
        lam = fem.Constant(mesh, default_scalar_type(E * nu / ((1 + nu) * (1 - 2 * nu))))
        mu = fem.Constant(mesh, default_scalar_type(E / (2 * (1 + nu))))
        H = ufl.grad(u)
        Eg = ufl.variable(ufl.sym(H) + 0.5 * H.T * H)
        dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 2})
        Pi = ENERGIES[model](Eg, lam, mu) * dx
        R = ufl.derivative(Pi, u, v)
        self.forms = [fem.form(f) for f in (Pi, R, ufl.derivative(R, u, du))]
        X = V.tabulate_dof_coordinates()
        self.X = X
        tol = 1e-9 * max(Lx, Ly)
        mid = np.abs(X[:, 2]) < 1e-9 * thickness + 1e-15
        on = {"left": np.abs(X[:, 0]) < tol, "right": np.abs(X[:, 0] - Lx) < tol,
              "bottom": np.abs(X[:, 1]) < tol, "top": np.abs(X[:, 1] - Ly) < tol}
        fixed = np.zeros((len(X), 3), bool)
        for edge in scene.pinned:
            fixed[on[edge] & mid] = True
        if not fixed.any():
            raise ValueError("native plate: no pinned edge, the solid floats")
        self.u_bc = np.zeros((len(X), 3))
        self.u_bc[on["left"] & mid, 0] = 0.5 * scene.compression
        self.u_bc[on["right"] & mid, 0] = -0.5 * scene.compression
        self.u_bc = self.u_bc.ravel()
        self.free = np.flatnonzero(~fixed.ravel()).astype(np.int32)
        self.mid_mask = mid
        self.lu = LUSolver(prefix=f"fenics_hom_native_{id(self)}_")
        self.setup_time = time.perf_counter() - tic
