r"""Contact between a cell's scale and its periodic images: the Incremental Potential Contact
barrier (Li et al. 2020) of the IPC Toolkit (`ipctk`), chained through the probe's map.

Collision mesh: the scale's exposed faces (tet vertices) in the cell and in its eight
neighbours.  A neighbour's vertex sits at w = X + s + u(X) + H s in flat coordinates (s the
lattice shift: the fluctuation is periodic and the macro stretch H moves the image), and the
barrier acts on the mapped positions x = Phi(w) (first displace, then map):

    B(z) = kappa_B sum_c omega_c b(d_c(x(z)), dhat),

b IPC's log barrier, d_c the distance of collision c (vertex-face, edge-edge, ...).  Every
physical pair appears once per cell: a collision's weight omega_c is the fraction of its
vertices that belong to the central copy, which sums to one over the pair's periodic
translates inside the 3 x 3 window (pairs reach only neighbouring cells).  With J = dx/dz
(the map's Jacobian on the prolongation's rows, the zero-mean normal correction included),

    grad B = J^T grad_x B,   Hess B = J^T Hess_x B J + sum_v (grad_x B)_v . d^2 Phi(w_v)[W, W].

Newton's line search never crosses a contact: continuous collision detection bounds every
step (`max_step`).  Declared effect: a cell without [contact] builds none of this.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp


def cylinder_map(w: np.ndarray, k: float, theta: float, second: bool = False):
    """x = Phi(w) for points w (n, 3) on the probe's cylinder (curvature k along theta), its
    Jacobian (n, 3, 3), and with `second` its second derivatives (n, 3, 3, 3) and dx/dk."""
    c, s = math.cos(theta), math.sin(theta)
    R = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])   # w -> bending frame
    wf = w @ R.T
    w1, w2, w3 = wf.T
    a = k * w1
    r = 1.0 + k * w3
    S = w1 * np.sinc(a / np.pi)                         # sin(a) / k
    C = -0.5 * k * w1**2 * np.sinc(a / (2 * np.pi))**2  # (cos(a) - 1) / k
    ca, sa = np.cos(a), np.sin(a)
    xf = np.stack([r * S, w2, w3 + r * C], axis=1)
    n = len(w)
    Jf = np.zeros((n, 3, 3))
    Jf[:, 0, 0], Jf[:, 0, 2] = r * ca, sa
    Jf[:, 1, 1] = 1.0
    Jf[:, 2, 0], Jf[:, 2, 2] = -r * sa, ca
    x = xf @ R
    J = np.einsum("ai,nab,bj->nij", R, Jf, R)
    if not second:
        return x, J
    Hf = np.zeros((n, 3, 3, 3))
    Hf[:, 0, 0, 0] = -r * k * sa
    Hf[:, 0, 0, 2] = Hf[:, 0, 2, 0] = k * ca
    Hf[:, 2, 0, 0] = -r * k * ca
    Hf[:, 2, 0, 2] = Hf[:, 2, 2, 0] = -k * sa
    H = np.einsum("ai,nabc,bj,ck->nijk", R, Hf, R, R)
    # d/dk of S and C, by series where a is small (no 1/k)
    small = np.abs(a) < 1e-3
    a_ = np.where(small, 1.0, a)
    dS = np.where(small, -w1**2 * (a / 3 - a**3 / 30), w1**2 * (a_ * ca - sa) / a_**2)
    dC = np.where(small, w1**2 * (-0.5 + a**2 / 8), w1**2 * (1 - ca - a_ * sa) / a_**2)
    dxf = np.stack([w3 * S + r * dS, np.zeros(n), w3 * C + r * dC], axis=1)
    return x, J, H, dxf @ R


def central_share(col, is_central: np.ndarray, edges, faces) -> None:
    """Scale each collision's weight by the central copy's share of the pair.  A collision
    pairs two primitives (vertex-face, vertex-edge, vertex-vertex: the vertex first;
    edge-edge), each within one copy of the scales.  A contact between the central scale and
    an image is found twice, once from each side (the central vertex on the image's face, and
    the image's vertex on the central face, its periodic translate), so each counts 1/2;
    pairs within the central copy count once, pairs between images not at all.  The share
    depends on the primitives' copies only, not on the collision's type: ipctk's own weight,
    which it multiplies, is the number of vertex-face pairs a collision stands for (a vertex
    over an edge two faces share counts twice, which keeps the barrier continuous as the
    closest feature moves from a face onto the edge), and round-off can merge one side's
    pairs a step before its translate's.  (A share by the mean over the collision's vertices
    instead, 1/4 + 3/4 for vertex-face and 1/3 + 2/3 for vertex-edge, made the barrier jump
    at such merges: found at full contact in the scaled sweep.)"""
    for i in range(len(col)):
        ids = col[i].vertex_ids(edges, faces)
        second = ids[2] if col.is_edge_edge(i) else ids[1]
        col[i].weight = col[i].weight * 0.5 * float(is_central[ids[0]] + is_central[second])


class PeriodicBarrier:
    """The IPC barrier of a probe's scaled cell; adds to the probe's energy, gradient and
    Hessian in its reduced unknowns."""

    def __init__(self, probe, contact):
        import ipctk
        from scipy.spatial import cKDTree

        self.probe, self.dhat = probe, contact.dhat
        self.barrier = ipctk.BarrierPotential(contact.dhat, contact.stiffness)
        pts, tris = probe.cell.contact_surface
        lat = probe.cell.lattice
        nv = len(pts)
        self.shifts = np.array([i * lat[0] + j * lat[1] for i in (-1, 0, 1) for j in (-1, 0, 1)])
        ncopy = len(self.shifts)
        self.central_copy = 4
        rest = np.vstack([pts + np.r_[sh, 0.0] for sh in self.shifts])
        faces = np.vstack([tris + c * nv for c in range(ncopy)]).astype(np.int32)
        edges = ipctk.edges(faces)
        self.mesh = ipctk.CollisionMesh(np.asfortranarray(rest), edges, faces)
        self.edges, self.faces = edges, faces
        self.is_central = np.repeat(np.arange(ncopy) == self.central_copy, nv)
        self.copy_of = np.repeat(np.arange(ncopy), nv)
        # each surface vertex's node in the probe's dof layout
        d, node = cKDTree(probe.prolongation.coords).query(pts)
        if np.any(d > 1e-9 * math.sqrt(probe.cell.area)):
            raise ValueError("contact surface vertices are not dof points of the cell")
        self.X = rest                       # rest positions, shifts included
        self.node = np.tile(node, ncopy)
        self.W = self._w_jacobian()

    def _w_jacobian(self) -> sp.csr_matrix:
        """dw/dz (3 n_c x n_free) without the zero-mean normal correction (which the probe's
        Woodbury solve carries, as for the elastic Hessian): the prolongation's rows of each
        vertex's displacement, plus d(H s)/dh for the images."""
        pr = self.probe
        bs, n_free = pr.forms.block, pr.n_free
        rows = (bs * self.node[:, None] + np.arange(3)).ravel()
        W = pr.prolongation.P[:, :n_free].tocsr()[rows]
        if pr.free_macro:
            # u0 += h0 s0 + h1 s1, u1 += h1 s0 + h2 s1
            sh = self.shifts[self.copy_of]
            n = len(sh)
            r = np.concatenate([3 * np.arange(n)] * 2 + [3 * np.arange(n) + 1] * 2)
            c = np.concatenate([np.full(n, pr.n_fluct), np.full(n, pr.n_fluct + 1),
                                np.full(n, pr.n_fluct + 1), np.full(n, pr.n_fluct + 2)])
            v = np.concatenate([sh[:, 0], sh[:, 1], sh[:, 0], sh[:, 1]])
            W = W + sp.csr_matrix((v, (r, c)), shape=W.shape)
        return W.tocsr()

    # ------------------------------------------------------------------ state
    def flat_positions(self) -> np.ndarray:
        pr = self.probe
        u = pr.forms.u.x.array.reshape(-1, pr.forms.block)[self.node, :3]
        h = pr.z[pr.n_fluct:]
        H = np.array([[h[0], h[1]], [h[1], h[2]]])
        w = self.X + u
        w[:, :2] += self.shifts[self.copy_of] @ H.T
        return w

    def _load(self):
        return float(self.probe.forms.k.value), math.atan2(*self.probe.forms.cs.value[::-1])

    def positions(self) -> np.ndarray:
        k, th = self._load()
        return cylinder_map(self.flat_positions(), k, th)[0]

    def _collisions(self, x):
        import ipctk

        col = ipctk.NormalCollisions()
        col.build(self.mesh, np.asfortranarray(x), self.dhat)
        central_share(col, self.is_central, self.edges, self.faces)
        return col

    def energy(self) -> float:
        x = self.positions()
        return float(self.barrier(self._collisions(x), self.mesh, np.asfortranarray(x)))

    def gradient(self) -> np.ndarray:
        """d B / d z, the zero-mean normal correction included (as MeanFreeNormal.restrict)."""
        k, th = self._load()
        x, J = cylinder_map(self.flat_positions(), k, th)
        gx = self.barrier.gradient(self._collisions(x), self.mesh, np.asfortranarray(x))
        gw = np.einsum("nij,ni->nj", J, gx.reshape(-1, 3))
        r = self.probe.mean_free.r[: self.probe.n_free]
        return self.W.T @ gw.ravel() - r * gw[:, 2].sum()

    def hessian(self):
        """(W^T M W, W^T M s, s^T M s): M the barrier's Hessian in the flat positions w and s
        a uniform normal shift of them; the last two join the probe's rank-2 correction."""
        k, th = self._load()
        x, J, H, _ = cylinder_map(self.flat_positions(), k, th, second=True)
        xf = np.asfortranarray(x)
        col = self._collisions(x)
        gx = self.barrier.gradient(col, self.mesh, xf).reshape(-1, 3)
        Hx = self.barrier.hessian(col, self.mesh, xf)
        Jb = sp.block_diag(list(J), format="csr")
        G = sp.block_diag(list(np.einsum("ni,nijk->njk", gx, H)), format="csr")
        M = (Jb.T @ Hx @ Jb + G).tocsr()
        shift = np.zeros(M.shape[0])
        shift[2::3] = 1.0
        Ms = M @ shift
        return (self.W.T @ M @ self.W).tocsr(), self.W.T @ Ms, float(shift @ Ms)

    def dofs(self) -> np.ndarray:
        """Reduced unknowns the barrier can couple (its Hessian's pattern is within them)."""
        return np.unique(self.W.indices)

    def _mapped_gradient(self):
        """(k, theta, flat positions w, mapped x, dx/dk, collisions, dB/dx) of the state."""
        k, th = self._load()
        w = self.flat_positions()
        x, _, _, dxdk = cylinder_map(w, k, th, second=True)
        col = self._collisions(x)
        return k, th, w, x, dxdk, col, self.barrier.gradient(col, self.mesh,
                                                               np.asfortranarray(x))

    def dB_dk(self) -> float:
        *_, dxdk, _, gx = self._mapped_gradient()
        return float(gx @ dxdk.ravel())

    def map_theta_derivative(self, w: np.ndarray, k: float, th: float) -> np.ndarray:
        """dx/dtheta of the cylinder map at fixed flat positions (central difference of the
        map alone, step 1e-6 rad: O(1e-12) relative, no solve involved)."""
        h = 1e-6
        return (cylinder_map(w, k, th + h)[0] - cylinder_map(w, k, th - h)[0]) / (2 * h)

    def moment_conjugate(self) -> np.ndarray:
        """dB/dkappa (J; Voigt (d/dk11, d/dk22, d/d(2 k12))), the barrier's part of the
        conjugate moment.  In the uniaxial span it is exact: along the ray m : d d^T = dB/dk
        and across it m : (d d'^T + d' d) = (1/k) dB/dtheta, both by the chain rule through
        the map.  The transverse component m : d' d'^T (double curvature, which no periodic
        map realizes) takes the parallel-surface model that the elastic conjugate uses (the
        metric (I + w3 kappa)^2): near collision c, a point at in-plane offset s from the
        collision's centre and height w3 moves by (w3 dkappa s, -1/2 s.dkappa s) in the local
        frame (our sign: kappa > 0 bends towards -z), so its share is sum_v g_v . R_c dx_v.
        The model's error is first order in k s (tests/test_contact.py checks it against the
        exact uniaxial components)."""
        k, th, w, x, dxdk, col, gx = self._mapped_gradient()
        c, s = math.cos(th), math.sin(th)
        d, e = np.array([c, s]), np.array([-s, c])
        transverse = 0.0
        for i in range(len(col)):
            if col[i].weight == 0.0:
                continue
            ids = [j for j in col[i].vertex_ids(self.edges, self.faces) if j >= 0]
            g = np.asarray(self.barrier.gradient(col[i], x[ids].ravel())).reshape(-1, 3)
            centre = np.r_[w[ids, :2].mean(axis=0), 0.0]
            R = cylinder_map(centre[None], k, th)[1][0]     # the map's rotation there
            gl = g @ R                                      # gradient in the local frame
            off = (w[ids, :2] - centre[:2]) @ e             # offset along d'
            z = w[ids, 2]
            transverse += float((z * off * (gl[:, :2] @ e) - 0.5 * off**2 * gl[:, 2]).sum())
        along = float(gx @ dxdk.ravel())
        across = float(gx @ self.map_theta_derivative(w, k, th).ravel()) / k if k else 0.0
        # m . voigt(T) = m11 T11 + m22 T22 + 2 m12 T12 for the three basis tensors
        basis = [np.outer(d, d), np.outer(d, e) + np.outer(e, d), np.outer(e, e)]
        A = np.array([[T[0, 0], T[1, 1], 2 * T[0, 1]] for T in basis])
        return np.linalg.solve(A, np.array([along, across, transverse]))

    def max_step(self, x_from: np.ndarray, x_to: np.ndarray) -> float:
        """The largest fraction of the step between two mapped states free of intersections
        (continuous collision detection on the straight path)."""
        import ipctk

        return float(ipctk.compute_collision_free_stepsize(
            self.mesh, np.asfortranarray(x_from), np.asfortranarray(x_to)))

    def report(self) -> dict:
        """min_distance (m): the smallest distance between the cell's scale and another scale
        at the state (exact for pairs within 10 dhat; beyond, the smallest vertex-vertex
        distance, an upper bound); contact_pairs: active barrier pairs."""
        import ipctk
        from scipy.spatial import cKDTree

        x = np.asfortranarray(self.positions())
        col = self._collisions(x)
        active = sum(1 for i in range(len(col)) if col[i].weight > 0)
        near = ipctk.NormalCollisions()
        near.build(self.mesh, x, 10 * self.dhat)
        best = math.inf
        for i in range(len(near)):
            ids = [j for j in near[i].vertex_ids(self.edges, self.faces) if j >= 0]
            copies = set(self.copy_of[ids].tolist())
            if self.central_copy in copies and len(copies) > 1:    # two different scales
                best = min(best, math.sqrt(near[i].compute_distance(x[ids].ravel())))
        if not math.isfinite(best):
            best = float(cKDTree(x[~self.is_central]).query(x[self.is_central])[0].min())
        return {"min_distance": float(best), "contact_pairs": int(active)}


class SampleBarrier:
    """The IPC barrier between all scales of a native (non-periodic, possibly distributed)
    sample: positions x = X + u of the scales' exposed vertices, no map.  Every rank holds the
    whole collision mesh (the scales' surfaces are a small part of the sample) and evaluates
    the barrier redundantly; each adds the gradient and Hessian rows of the free dofs it owns.

    problem: a DirichletProblem (V, u, free, comm) with a `free_offset` (its first free dof in
    the global numbering of the free-dof submatrix); surface: (points, triangles) at rest."""

    def __init__(self, problem, surface, contact):
        from mpi4py import MPI

        import ipctk
        from scipy.spatial import cKDTree

        self.problem, self.dhat = problem, contact.dhat
        self.barrier = ipctk.BarrierPotential(contact.dhat, contact.stiffness)
        pts, tris = surface
        faces = np.asarray(tris, np.int32)
        self.edges, self.faces = ipctk.edges(faces), faces
        self.rest = np.asarray(pts, float)
        self.mesh = ipctk.CollisionMesh(np.asfortranarray(self.rest), self.edges, faces)
        V, comm = problem.V, problem.comm
        X = V.tabulate_dof_coordinates()
        n_owned = V.dofmap.index_map.size_local
        d, node = cKDTree(X[:n_owned]).query(self.rest)
        L = float(np.ptp(self.rest[:, :2], axis=0).max())
        self.owned = d < 1e-9 * L                  # surface vertices this rank owns
        if comm.allreduce(self.owned.astype(int)).min() != 1:
            raise ValueError("contact surface vertices are not owned dof points of the sample")
        self.node = np.where(self.owned, node, -1)
        # the free-dof number (global, in the submatrix's numbering) of every vertex component
        bs = problem.block
        pos = -np.ones(bs * len(X), np.int64)
        pos[problem.free] = np.arange(len(problem.free)) + problem.free_offset
        own_pos = pos[(bs * node[self.owned, None] + np.arange(3)).ravel()]
        mine = np.full((len(self.rest), 3), -1, np.int64)
        mine[self.owned] = own_pos.reshape(-1, 3)
        comm.Allreduce(MPI.IN_PLACE, mine, op=MPI.MAX)
        self.gid = mine.ravel()
        self.local_rows = np.flatnonzero(np.repeat(self.owned, 3) & (self.gid >= 0))
        # local free position of each owned vertex component (negative: fixed), for the gradient
        self.local_pos = own_pos - problem.free_offset

    def positions(self) -> np.ndarray:
        pr = self.problem
        u = np.zeros((len(self.rest), 3))
        u[self.owned] = pr.u.x.array.reshape(-1, pr.block)[self.node[self.owned], :3]
        return self.rest + pr.comm.allreduce(u)

    def _collisions(self, x):
        import ipctk

        col = ipctk.NormalCollisions()
        col.build(self.mesh, np.asfortranarray(x), self.dhat)
        return col

    def energy(self) -> float:
        x = self.positions()
        return float(self.barrier(self._collisions(x), self.mesh, np.asfortranarray(x)))

    def add_gradient(self, g: np.ndarray) -> None:
        """g (this rank's free dofs) += dB/du of the owned free vertex components."""
        x = self.positions()
        gx = self.barrier.gradient(self._collisions(x), self.mesh, np.asfortranarray(x))
        own = gx.reshape(-1, 3)[self.owned].ravel()
        ok = self.local_pos >= 0
        np.add.at(g, self.local_pos[ok], own[ok])

    def add_hessian(self, A) -> int:
        """A (the free-dof submatrix, assembled) += the barrier's Hessian rows this rank owns;
        returns the number of active collisions.  New nonzeros (pairs of scales that touch)
        are allowed: PETSc redoes the factorization's symbolic phase when the pattern grows."""
        from petsc4py import PETSc

        x = self.positions()
        col = self._collisions(x)
        if len(col) == 0:
            return 0
        H = self.barrier.hessian(col, self.mesh, np.asfortranarray(x)).tocsr()
        A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        for r in self.local_rows:
            lo, hi = H.indptr[r], H.indptr[r + 1]
            cols = self.gid[H.indices[lo:hi]]
            keep = cols >= 0
            if keep.any():
                A.setValues([int(self.gid[r])], cols[keep].astype(PETSc.IntType),
                            H.data[lo:hi][keep], addv=PETSc.InsertMode.ADD_VALUES)
        A.assemble()
        return len(col)

    def max_step(self, x_from: np.ndarray, x_to: np.ndarray) -> float:
        import ipctk

        return float(ipctk.compute_collision_free_stepsize(
            self.mesh, np.asfortranarray(x_from), np.asfortranarray(x_to)))

    def report(self) -> dict:
        """min_distance (m, over vertex pairs of different scales within 10 dhat; else the
        smallest distance found by a wider search) and active contact_pairs at the state."""
        import ipctk

        x = np.asfortranarray(self.positions())
        active = len(self._collisions(x))
        near = ipctk.NormalCollisions()
        near.build(self.mesh, x, 10 * self.dhat)
        dist = [math.sqrt(near[i].compute_distance(
            x[[j for j in near[i].vertex_ids(self.edges, self.faces) if j >= 0]].ravel()))
            for i in range(len(near))]
        return {"min_distance": float(min(dist)) if dist else float("inf"),
                "contact_pairs": int(active)}
