"""Periodic prolongation: full displacement dofs = P @ (master dofs, macro stretch h).

For a node i on a far side with master j and lattice offset D = X_i - X_j (in-plane),

    u_i = u_j + H D  (in-plane),   u3_i = u3_j,    H = F - I = [[h0, h1], [h1, h2]],

which is the first-displace-then-map periodicity with a symmetric macro F.  In-plane rigid
translations are removed by pinning one master node on the mid-surface.  Nodes may carry more
than the three displacement components (``block``; rods: three more for the rotation, which is
periodic as it stands since the macro rotation lives in the map): those are copied from the
master and never pinned.

The normal component needs more than a pin: a uniform normal shift c of the cell moves it to
the parallel cylinder of radius 1/k + c, whose curvature is lower, and together with a
contraction of the macro F it lowers the energy without bound (c -> infinity).  A pinned node
holds this back only by the local stiffness around it (a point constraint, weaker the finer
the mesh: the cell then bends less than k, and F contracts).  The fluctuation's normal
component therefore has zero mean instead, int u3 dV = 0: u = (I - s w^T) P z, with s the
indicator of the u3 dofs and w their integration weights over the volume.  The reduced Hessian
is then P^T K P plus a symmetric rank-2 term, solved through the factorization of P^T K P
(with the pin, which keeps it regular) by the Woodbury identity (MeanFreeSolver).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .meshes.lattice import master_of


@dataclass
class Prolongation:
    P: sp.csr_matrix        # (n_full, n_reduced + 3): last three columns are h0, h1, h2
    n_reduced: int          # master columns (without h)
    master: np.ndarray      # master node of every node
    shift: np.ndarray       # lattice shift of every node
    pinned: int             # pinned node
    coords: np.ndarray      # node coordinates (n, 3)
    block: int = 3          # unknowns per node; the first three are the displacement
    column: np.ndarray | None = None   # (n, block): reduced column of (master, component), -1

    def petsc(self, free_macro: bool):
        """PETSc AIJ of the columns that are unknowns (masters, plus h if free)."""
        from petsc4py import PETSc

        ncols = self.n_reduced + (3 if free_macro else 0)
        P_free = self.P[:, :ncols].tocsr()
        P_free.sort_indices()
        return PETSc.Mat().createAIJ(size=P_free.shape, csr=(P_free.indptr.astype(PETSc.IntType),
                                     P_free.indices.astype(PETSc.IntType), P_free.data),
                                     comm=PETSc.COMM_SELF)


def pin_node(coords: np.ndarray, master: np.ndarray, lattice: np.ndarray) -> int:
    """A master node on the mid-surface, nearest to the cell's centre."""
    centre = 0.5 * (lattice[0] + lattice[1])
    z = np.abs(coords[:, 2])
    cand = np.flatnonzero((z <= z.min() + 1e-12 * max(1.0, np.abs(coords).max()))
                          & (master == np.arange(len(coords))))
    d = np.linalg.norm(coords[cand, :2] - centre, axis=1)
    return int(cand[np.argmin(d)])


def build_prolongation(coords: np.ndarray, lattice: np.ndarray, tol: float, *,
                       wrap: bool = False, block: int = 3) -> Prolongation:
    """wrap: nodes beyond the far sides (a shell cell's ghost layer) map to interior masters.
    block: unknowns per node (dof layout node-major, as dolfinx's blocked spaces)."""
    coords = np.asarray(coords, float)
    lattice = np.asarray(lattice, float)
    n = len(coords)
    master, shift = master_of(coords, lattice, tol, wrap=wrap)
    pinned = pin_node(coords, master, lattice)
    free = np.zeros((n, block), bool)
    free[master == np.arange(n)] = True
    free[pinned, :3] = False                  # the pin holds the translations only
    column = -np.ones((n, block), int)
    column[free] = np.arange(int(free.sum()))
    nm = int(free.sum())

    mcol = column[master]                     # (n, block) column of every dof's master dof
    has = mcol >= 0
    node, comp = np.nonzero(has)
    rows, cols, vals = [block * node + comp], [mcol[has]], [np.ones(len(node))]
    D = shift @ lattice                       # in-plane offsets to the master
    slave = np.flatnonzero(shift.any(axis=1))
    # u0 += h0 D0 + h1 D1 ; u1 += h1 D0 + h2 D1
    for c, col, dd in ((0, 0, D[slave, 0]), (0, 1, D[slave, 1]),
                       (1, 1, D[slave, 0]), (1, 2, D[slave, 1])):
        rows.append(block * slave + c)
        cols.append(np.full(len(slave), nm + col))
        vals.append(dd)
    P = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(block * n, nm + 3)).tocsr()
    P.sum_duplicates()
    return Prolongation(P, nm, master, shift, pinned, coords, block, column)


class MeanFreeNormal:
    """u3 with zero mean: full = P z - s (r . z), r = P^T w; gradient P^T b - r (s . b)."""

    def __init__(self, weights: np.ndarray, P: sp.csr_matrix, block: int = 3):
        w = np.asarray(weights, float)
        self.block = block
        self.w = w / w[2::block].sum()
        self.r = np.asarray(P.T @ self.w).ravel()

    def prolong(self, u: np.ndarray, z: np.ndarray) -> np.ndarray:
        u[2::self.block] -= float(self.r[: len(z)] @ z)
        return u

    def restrict(self, g: np.ndarray, b: np.ndarray) -> np.ndarray:
        return g - self.r[: len(g)] * b[2::self.block].sum()


class MeanFreeSolver:
    """Linear solves with K' = P'^T K P' = Kr - r a^T - a r^T + beta r r^T (a = P_free^T K s,
    beta = s^T K s), by Woodbury on the sparse Kr's factorization; two extra back-substitutions
    a factorization.  Same interface as solve.LinearSolver for newton()."""

    def __init__(self, linear, constraint: MeanFreeNormal, probe):
        self.linear, self.c, self.probe = linear, constraint, probe
        # the rank-2 correction's factors (Woodbury), set at each refactorization
        self.U: np.ndarray = np.zeros((0, 2))
        self.Cinv: np.ndarray = np.zeros((2, 2))
        self.Y: np.ndarray | None = None

    @property
    def frozen(self):
        return getattr(self.linear, "frozen", False)

    @property
    def has_factor(self):
        return self.linear.has_factor and self.Y is not None

    def __getattr__(self, name):          # counters etc. of the wrapped solver
        return getattr(self.__dict__["linear"], name)

    def _rank2(self):
        K, P_free = self.probe.A, self.probe.P_free
        s, Ks = K.createVecs()
        s.set(0.0)
        s.array[2::self.c.block] = 1.0
        K.mult(s, Ks)
        a = P_free.createVecRight()
        P_free.multTranspose(Ks, a)
        beta = float(Ks.array[2::self.c.block].sum())
        r = self.c.r[: a.getSize()]
        # effects beyond the forms (contact) add their own K s and s^T K s
        b_extra, g_extra = getattr(self.probe, "rank2_extra", (0.0, 0.0))
        beta += g_extra
        self.U = np.stack([r, a.array + b_extra], axis=1)
        # K' = Kr + U C U^T with C = [[beta, -1], [-1, 0]]
        self.Cinv = np.array([[0.0, -1.0], [-1.0, -beta]])

    def negative_pivots(self) -> int | None:
        """Negative eigenvalues of K' (not of the factored Kr): by Haynsworth's inertia
        additivity on [[Kr, U], [U^T, -C^-1]], neg(K') = neg(Kr) + pos(C^-1 + U^T Kr^-1 U)
        - neg(-C^-1), and -C^-1 = -[[0, -1], [-1, -beta]] has one negative eigenvalue."""
        neg = self.linear.negative_pivots()
        if neg is None or self.Y is None:
            return neg
        S = self._capacitance()
        return int(neg) + int((np.linalg.eigvalsh(0.5 * (S + S.T)) > 0).sum()) - 1

    def _capacitance(self) -> np.ndarray:
        """S = C^-1 + U^T Kr^-1 U, Woodbury's 2 x 2 matrix on the current factorization."""
        return self.Cinv + self.U.T @ self.Y

    def _woodbury(self, y: np.ndarray) -> np.ndarray:
        """K'^-1 b from y = Kr^-1 b; NaN where S is singular (a mechanism: newton() says so)."""
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            try:
                return y - self.Y @ np.linalg.solve(self._capacitance(), self.U.T @ y)
            except np.linalg.LinAlgError:
                return np.full_like(y, np.nan)

    def factor(self, A) -> None:
        """Factor K' at A now (stability.negative_modes), whatever the refactor policy."""
        self._rank2()
        self.linear.factor(A)
        self.operator = A
        self.Y = np.stack([self.linear.resolve(self.U[:, j]) for j in (0, 1)], axis=1)

    def reduced_mult(self, A, x: np.ndarray) -> np.ndarray:
        """K' x = A x + U C U^T x, C = [[beta, -1], [-1, 0]] (the inverse of Cinv)."""
        v, w = A.createVecs()
        v.array[:] = x
        A.mult(v, w)
        out = w.array.copy() + self.U @ (np.linalg.inv(self.Cinv) @ (self.U.T @ x))
        v.destroy()
        w.destroy()
        return out

    def resolve(self, b: np.ndarray) -> np.ndarray:
        """K'^-1 b on the last factorization (Woodbury), no refactoring."""
        return self._woodbury(self.linear.resolve(b))

    def solve(self, A, b: np.ndarray) -> np.ndarray:
        if A is not None:
            self._rank2()
            y = self.linear.solve(A, b)
            self.Y = np.stack([self.linear.resolve(self.U[:, j]) for j in (0, 1)], axis=1)
        else:
            y = self.linear.solve(None, b)
        if self.Y is None:      # has_factor is False until a first solve(A, b)
            raise RuntimeError("MeanFreeSolver.solve(None, b) before any factorization")
        return self._woodbury(y)
