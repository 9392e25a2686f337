"""Classical laminate theory, written independently of the probe (tests' reference).

Per ply the reduced (plane-stress) stiffness Q in the material axes is the inverse of the in-plane
block of the orthotropic compliance, [[1/E1, -nu12/E1, 0], [-nu12/E1, 1/E2, 0], [0, 0, 1/G12]]
(engineering shear strain).  Q_bar, in the sheet's axes, is found by rotating unit strains into
the material axes, applying Q and rotating the stress back.  Then

    A, B, D = sum_k Q_bar_k (z_k - z_{k-1}, (z_k^2 - z_{k-1}^2)/2, (z_k^3 - z_{k-1}^3)/3),

z from the laminate's mid-plane; the bending stiffness with free in-plane stretch is
D* = D - B A^-1 B.  m = D kappa in Voigt form (m11, m22, m12), (k11, k22, 2 k12).
"""
import math

import numpy as np


def q_material(E1, E2, nu12, G12):
    S = np.array([[1 / E1, -nu12 / E1, 0.0], [-nu12 / E1, 1 / E2, 0.0], [0.0, 0.0, 1 / G12]])
    return np.linalg.inv(S)


def q_rotated(Q, angle):
    c, s = math.cos(angle), math.sin(angle)
    R = np.array([[c, -s], [s, c]])      # columns: material axes in sheet coordinates
    out = np.zeros((3, 3))
    for j, (a, b) in enumerate(((0, 0), (1, 1), (0, 1))):
        eps = np.zeros((2, 2))
        eps[a, b] = eps[b, a] = 1.0 if a == b else 0.5   # unit Voigt strain (engineering shear)
        em = R.T @ eps @ R
        sm_v = Q @ np.array([em[0, 0], em[1, 1], 2 * em[0, 1]])
        sm = np.array([[sm_v[0], sm_v[2]], [sm_v[2], sm_v[1]]])
        sx = R @ sm @ R.T
        out[:, j] = (sx[0, 0], sx[1, 1], sx[0, 1])
    return out


def laminate(plies):
    """plies: bottom to top, (thickness, Q_bar).  Returns A, B, D."""
    H = sum(t for t, _ in plies)
    z0 = -H / 2
    A, B, D = (np.zeros((3, 3)) for _ in range(3))
    for t, Q in plies:
        z1 = z0 + t
        A += Q * (z1 - z0)
        B += Q * (z1**2 - z0**2) / 2
        D += Q * (z1**3 - z0**3) / 3
        z0 = z1
    return A, B, D


def reduced(A, B, D):
    return D - B @ np.linalg.solve(A, B)

