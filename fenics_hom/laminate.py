r"""Classical laminate theory for a cell description: a quick estimate of what a layered (or
plate) cell's probe must give at small curvature, and the probe-side fit it is compared with.

Each ply's plane-stress stiffness comes from static condensation of its 3D stiffness
(sigma_33 = sigma_13 = sigma_23 = 0: invert the 6x6 stiffness, keep the in-plane block of the
compliance, invert back), rotated by the ply angle as a fourth-order tensor.  Then

    A, B, D = sum_k Q_k (dz, d(z^2)/2, d(z^3)/3),    D* = D - B A^-1 B,

in Voigt form m = D kappa with (m11, m22, m12) and (k11, k22, 2 k12); SI units.
"""
from __future__ import annotations

import math

import numpy as np

_VOIGT = ((0, 0), (1, 1), (0, 1))


def plane_stress(C6: np.ndarray) -> np.ndarray:
    """3x3 reduced stiffness (11, 22, 12 with engineering shear) in the material axes."""
    S = np.linalg.inv(C6)
    idx = [0, 1, 5]
    return np.linalg.inv(S[np.ix_(idx, idx)])


def rotate(Q: np.ndarray, angle: float) -> np.ndarray:
    """Q in sheet axes when the material axis 1 lies at `angle` from x."""
    T4 = np.zeros((2, 2, 2, 2))
    for a, (i, j) in enumerate(_VOIGT):
        for b, (k, l) in enumerate(_VOIGT):
            for (p, q) in {(i, j), (j, i)}:
                for (r, t) in {(k, l), (l, k)}:
                    T4[p, q, r, t] = Q[a, b]
    c, s = math.cos(angle), math.sin(angle)
    R = np.array([[c, -s], [s, c]])
    T4 = np.einsum("ip,jq,kr,ls,pqrs->ijkl", R, R, R, R, T4)
    return np.array([[T4[i, j, k, l] for (k, l) in _VOIGT] for (i, j) in _VOIGT])


def abd(config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, B, D of a layered cell (or a homogeneous plate cell)."""
    cell = config.cell
    plies = [(p.thickness, config.materials[p.material]) for p in cell.plies] or \
        [(cell.thickness, config.materials[cell.base])]
    H = sum(t for t, _ in plies)
    z0 = -0.5 * H
    A, B, D = (np.zeros((3, 3)) for _ in range(3))
    for t, mat in plies:
        Q = rotate(plane_stress(mat.stiffness), mat.angle)
        z1 = z0 + t
        A += Q * (z1 - z0)
        B += Q * (z1**2 - z0**2) / 2
        D += Q * (z1**3 - z0**3) / 3
        z0 = z1
    return A, B, D


def bending_stiffness(config, free_macro: bool = True) -> np.ndarray:
    """D* (in-plane force relaxed) or D (F = I)."""
    A, B, D = abd(config)
    return D - B @ np.linalg.solve(A, B) if free_macro else D


def probe_stiffness(probe, k: float = 0.5) -> np.ndarray:
    """3x3 bending stiffness fitted to a probe's moments at three curvature directions."""
    rows, rhs = [], []
    for theta in (0.0, math.pi / 2, math.pi / 4):
        r = probe.bend(k, theta)
        for i in range(3):
            rows.append(np.kron(np.eye(3)[i], r.curvature))
            rhs.append(r.moment[i])
    return np.linalg.solve(np.array(rows), np.array(rhs)).reshape(3, 3)
