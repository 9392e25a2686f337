r"""Macro-scale thin sheet: a Kirchhoff-Love shell on a flat triangle mesh (P2 displacement,
C0 interior penalty), assembled from the effects a scene declares and nothing else.

Kinematics (x = X + u, X = (X1, X2, 0)): tangents t_a = e_a + u_,a, normal n = t1 x t2/|.|,
Green strain eps = sym(H) + 1/2 H^T H (in-plane block), curvature kappa_ab = -n . u_,ab
(forms/shell.py with k = 0; kappa > 0 bends towards -z, as the probe).  The energy of the
declared effects is macro/energy.py's; undeclared ones are not built, compiled or assembled,
and without the membrane effect the sheet is in-plane rigid: its in-plane dofs are dropped.
Network energies are evaluated exactly at the quadrature points, so Newton converges
quadratically (tests/test_macro.py).
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..forms import jit
from ..solve import LinearSolver
from .energy import SheetEnergy
from .problem import DirichletProblem


class Sheet(DirichletProblem):
    """Build once per scene; ``solve()`` runs load steps with cutting."""

    def __init__(self, scene, *, verbose: bool = False, comm=None):
        from mpi4py import MPI

        import dolfinx.mesh
        import ufl
        from dolfinx import default_scalar_type, fem

        tic = time.perf_counter()
        self.scene, self.verbose = scene, verbose
        comm = MPI.COMM_SELF if comm is None else comm
        Lx, Ly = scene.size
        nx, ny = (max(1, math.ceil(L / scene.mesh_size)) for L in (Lx, Ly))
        self.mesh = mesh = dolfinx.mesh.create_rectangle(
            comm, [[0.0, 0.0], [Lx, Ly]], [nx, ny], dolfinx.mesh.CellType.triangle,
            diagonal=dolfinx.mesh.DiagonalType.crossed)
        self.V = V = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
        self.u = u = fem.Function(V, name="u")
        v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
        mat, eff = scene.material, set(scene.effects)
        self.load_factor = fem.Constant(mesh, default_scalar_type(0.0))
        self.model = SheetEnergy(mesh, u, u, v, du, mat, eff, scene.gravity, self.load_factor,
                                 scene.perturbation, Lx, scene.quadrature_degree)
        self.terms, self.network = self.model.terms, self.model.network
        Pi, R, J = self.model.Pi, self.model.R, self.model.J
        self.forms = [jit.form(f) for f in (Pi, R, J)]
        self._free_dofs(eff)
        self.setup_time = time.perf_counter() - tic
        self.lu = LinearSolver(prefix=f"fenics_hom_sheet_{id(self)}_", comm=comm)

    # --------------------------------------------------------------- dofs and constraints
    def _free_dofs(self, eff):
        X = self.V.tabulate_dof_coordinates()
        fixed = self._pin_edges(X, np.ones(len(X), bool))
        self.X = X
        if "membrane" not in eff:       # in-plane rigid: the in-plane dofs are not unknowns
            fixed[:, :2] = True
        self._set_free(fixed)

    # hooks of DirichletProblem: the load factor is a fem.Constant, the network follows u
    def set_load(self, lam: float):
        self.load_factor.value = lam

    @property
    def load(self) -> float:
        return float(self.load_factor.value)

    def _after_update(self):
        # the networks are evaluated when an energy or gradient is asked for, not at every
        # state update (a load step's bookkeeping moves the state without assembling there)
        self._networks_current = not self.model.networks

    def _current_networks(self):
        if not getattr(self, "_networks_current", True):
            self.model.update_network()
            self._networks_current = True

    def energy(self):
        self._current_networks()
        return super().energy()

    def gradient(self):
        self._current_networks()
        return super().gradient()

    def _before_hessian(self):
        if self.model.networks:
            self.model.update_network(hessian=True)
            self._networks_current = True

    def displacement_at(self, points):
        """u at points (n, 2) (serial; via dolfinx geometry search)."""
        import dolfinx.geometry as geo

        pts = np.zeros((len(points), 3))
        pts[:, :2] = points
        tree = geo.bb_tree(self.mesh, 2)
        cand = geo.compute_collisions_points(tree, pts)
        cells = geo.compute_colliding_cells(self.mesh, cand, pts)
        idx = [cells.links(i)[0] for i in range(len(pts))]
        return self.u.eval(pts, np.array(idx, np.int32)).reshape(len(pts), 3)
