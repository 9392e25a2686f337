"""Training data from sweep datasets (HDF5, the probe's schema), without dolfinx."""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np


@dataclass
class BendingData:
    curvature: np.ndarray       # (n, 3) Voigt, 1/m
    moment: np.ndarray          # (n, 3), N
    energy: np.ndarray          # (n,), J/m^2
    angle: np.ndarray           # (n,)
    k: np.ndarray               # signed magnitude along the ray
    ray: np.ndarray
    fd_slope: np.ndarray        # d psi / d k by finite differences along each ray (N-HYLC)
    moment_key: str
    sha256: str
    path: str
    # the in-plane symmetry operations the sweep was made consistent with (fenics-hom
    # symmetrize: its samples are then exactly invariant under them), () if none
    symmetry: tuple = ()

    def __len__(self):
        return len(self.energy)

    @property
    def max_curvature(self) -> float:
        return float(np.abs(self.k).max())


def principal_curvatures_max(kappa) -> np.ndarray:
    """max |principal curvature| of Voigt curvatures (..., 3) = (k11, k22, 2 k12): the
    quantity a network's training range bounds (its rays are uniaxial, so there the principal
    curvature is the ray's |k|; the Voigt components overstate a twist by 2)."""
    k = np.asarray(kappa, float)
    mean = 0.5 * (k[..., 0] + k[..., 1])
    radius = np.hypot(0.5 * (k[..., 0] - k[..., 1]), 0.5 * k[..., 2])
    return np.abs(mean) + radius


def file_hash(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def is_even(data: BendingData, rtol: float = 1e-6) -> bool:
    """Whether the data show psi(-kappa) = psi(kappa) and m(-kappa) = -m(kappa): every sample
    has a mirror sample at -kappa (the sweep's rays come in opposite pairs) with the same
    energy and the opposite moment to rtol (the probe's Newton tolerance is 1e-9 relative;
    a cell that is not symmetric about its mid-plane differs at percent level)."""
    k = np.asarray(data.curvature, float)
    if len(k) == 0:
        return False
    key = {tuple(np.round(row / data.max_curvature, 9)): i for i, row in enumerate(k)}
    for i, row in enumerate(k):
        j = key.get(tuple(np.round(-row / data.max_curvature, 9)))
        if j is None:
            return False
        m, n = data.moment[i], data.moment[j]
        if (abs(data.energy[i] - data.energy[j]) > rtol * abs(data.energy[i])
                or np.linalg.norm(m + n) > rtol * max(float(np.linalg.norm(m)), 1e-300)):
            return False
    return True


def ray_slopes(k: np.ndarray, psi: np.ndarray, ray: np.ndarray) -> np.ndarray:
    """dpsi/dk along each ray by finite differences (second order, the ray's own points plus
    psi(0) = 0), as N-HYLC estimates gradients from energy data."""
    out = np.zeros_like(psi)
    for r in np.unique(ray):
        idx = np.flatnonzero(ray == r)
        order = idx[np.argsort(np.abs(k[idx]))]
        kk = np.concatenate([[0.0], k[order]])
        pp = np.concatenate([[0.0], psi[order]])
        out[order] = np.gradient(pp, kk, edge_order=2)[1:]
    return out


def load_bending(path, moment_key: str = "auto", min_energy: float = 1e-12) -> BendingData:
    """Read a bending sweep.  moment_key: 'moment' (paper: int S z), 'moment_conjugate' (exact
    d psi/d kappa) or 'auto' (conjugate when present).  Samples with psi <= min_energy * max psi
    are dropped (the relative energy loss is undefined there)."""
    import h5py

    with h5py.File(path, "r") as f:
        mode = f.attrs.get("mode", "bending")
        if isinstance(mode, bytes):
            mode = mode.decode()
        if mode != "bending":
            raise ValueError(f"{path}: a {mode} dataset, not a bending sweep")
        g = f["samples"]
        if moment_key == "auto":
            moment_key = "moment_conjugate" if "moment_conjugate" in g else "moment"
        if moment_key not in g:
            raise ValueError(f"{path}: no /samples/{moment_key}")
        kap, m, psi = g["curvature"][()], g[moment_key][()], g["energy_density"][()]
        k, ang, ray = g["curvature_magnitude"][()], g["angle"][()], g["ray"][()]
        sym = f.attrs.get("symmetrized")
    symmetry = tuple(json.loads(sym).get("operations", ())) if sym is not None else ()
    if len(psi) == 0:
        raise ValueError(f"{path}: no samples")
    slopes = ray_slopes(k, psi, ray)
    keep = psi > min_energy * psi.max()
    return BendingData(kap[keep], m[keep], psi[keep], ang[keep], k[keep], ray[keep],
                       slopes[keep], moment_key, file_hash(path), str(path), symmetry)


def relaxed_strain_map(path, share: float = 0.25) -> np.ndarray:
    """C (3 x 3) of the bending sweep's relaxed mid-surface strain eps*(kappa) = C kappa + ...
    (Voigt: eps = (E11, E22, 2 E12), kappa = (k11, k22, 2 k12)): the tangent at rest, fitted
    by least squares with the quadratic monomials beside it (which absorb the even part) on
    the samples within `share` of the largest |k|.  The bending probe leaves the macro stretch
    free, so eps* is where the membrane relaxes under a curvature: -A^-1 B kappa in classical
    lamination theory, zero for a cell symmetric about its mid-plane."""
    import h5py

    with h5py.File(path, "r") as f:
        if "green_strain" not in f["samples"]:
            raise ValueError(f"{path}: no /samples/green_strain (not a bending sweep of "
                             "fenics-hom)")
        g = f["samples"]
        kap, E, k = g["curvature"][()], g["green_strain"][()], g["curvature_magnitude"][()]
    sel = np.abs(k) <= share * np.abs(k).max() + 1e-300
    if sel.sum() < 9:
        raise ValueError(f"{path}: too few samples within {share:g} of the largest curvature "
                         "to fit the relaxed strain")
    i, j = [0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]
    K = kap[sel]
    coef, *_ = np.linalg.lstsq(np.hstack([K, K[:, i] * K[:, j]]), E[sel], rcond=None)
    return np.ascontiguousarray(coef[:3].T)


def conjugate_stress(F: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The macro second Piola-Kirchhoff stress S = d psi / d E, Voigt (S11, S22, S12), from
    the average first Piola-Kirchhoff stress p = sym(d psi / d F) (Voigt p11, p22, p12) at a
    symmetric macro F: d psi = p : dF = S : dE with dE = sym(F^T dF), so sym(F S) = p, a 3x3
    linear system per sample.  Exact for periodic fluctuations (Hill-Mandel), unlike the
    average of the local S, which equals it only as F -> I."""
    F = np.asarray(F, float)
    p = np.asarray(p, float)
    basis = np.array([[[1.0, 0.0], [0.0, 0.0]], [[0.0, 0.0], [0.0, 1.0]],
                      [[0.0, 1.0], [1.0, 0.0]]])
    FB = np.einsum("nij,bjk->nbik", F, basis)
    sym = 0.5 * (FB + np.swapaxes(FB, -1, -2))
    A = np.stack([sym[..., 0, 0], sym[..., 1, 1], sym[..., 0, 1]], axis=-2)   # (n, 3, 3)
    return np.linalg.solve(A, p[..., None])[..., 0]


def load_membrane(path, min_energy: float = 1e-12) -> BendingData:
    """A stretch sweep as training data for the membrane energy: inputs the macro Green strain
    (E11, E22, 2 E12), gradient targets the macro stress d psi / d E (conjugate_stress of the
    stored membrane_force and macro_F).  Measured on the stretch sweeps: the average of the
    local S (membrane_stress) misses d psi along the rays by a median 0.15 % (structured
    sheet) and 6.5 % (rod network, whose section forces are not a 2nd Piola-Kirchhoff
    stress), the conjugate stress by 0.013-0.017 % (the finite difference's own error).
    Returned in the same container as bending data (field names aside) so that one trainer
    serves both; `k` holds |E| so that input scaling uses the largest strain."""
    import h5py

    with h5py.File(path, "r") as f:
        mode = f.attrs.get("mode", "")
        mode = mode.decode() if isinstance(mode, bytes) else mode
        if mode != "stretch":
            raise ValueError(f"{path}: a {mode or 'non-stretch'} dataset, not a stretch sweep")
        g = f["samples"]
        E, psi = g["green_strain"][()], g["energy_density"][()]
        n = conjugate_stress(g["macro_F"][()], g["membrane_force"][()])
        ray = g["ray"][()]
    keep = psi > min_energy * psi.max()
    mag = np.linalg.norm(E, axis=1)
    return BendingData(E[keep], n[keep], psi[keep], np.zeros(keep.sum()), mag[keep], ray[keep],
                       np.zeros(keep.sum()), "membrane_conjugate", file_hash(path), str(path))


def load_any(path, moment_key: str = "auto"):
    """(data, kind) for a bending or stretch sweep."""
    import h5py

    with h5py.File(path, "r") as f:
        mode = f.attrs.get("mode", "bending")
        mode = mode.decode() if isinstance(mode, bytes) else mode
    if mode == "stretch":
        return load_membrane(path), "membrane"
    return load_bending(path, moment_key), "bending"


def split(n: int, validation: float, seed: int):
    """Deterministic random split: (train indices, validation indices)."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(n)
    n_val = max(1, int(round(validation * n)))
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])
