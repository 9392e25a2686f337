"""Synthetic bending datasets in the sweep schema, from closed-form energies (for tests and
benchmarks of the trainer: the double-curvature truth is known).

linear:     psi = 1/2 kappa . D kappa,                    m = D kappa
nonlinear:  psi = 1/2 q (1 + gamma q / q_ref),  q = kappa . D kappa,
            m = D kappa (1 + 2 gamma q / q_ref)
with q_ref = D11 k_max^2.  kappa is Voigt (k11, k22, 2 k12) and m = dpsi/dkappa exactly.
"""
from __future__ import annotations

import numpy as np

from ..sweep import bending_plan


def isotropic_D(E: float, nu: float, h: float) -> np.ndarray:
    D = E * h**3 / (12 * (1 - nu**2))
    return D * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, 0.5 * (1 - nu)]])


def closed_form(D: np.ndarray, gamma: float = 0.0, k_max: float = 150.0):
    D = np.asarray(D, float)
    q_ref = D[0, 0] * k_max**2

    def energy(kappa):
        kappa = np.atleast_2d(kappa)
        q = np.einsum("ni,ij,nj->n", kappa, D, kappa)
        psi = 0.5 * q * (1 + gamma * q / q_ref)
        m = (kappa @ D.T) * (1 + 2 * gamma * q / q_ref)[:, None]
        return psi, m

    return energy


def closed_form_columns(D, gamma: float = 0.0, angles: int = 25, max_curvature: float = 150.0,
                        steps: int = 15, angle_offset: float = 0.0):
    """(columns in the sweep schema, plan) of the closed form on the sweep's uniaxial rays."""
    plan = bending_plan(angles, max_curvature, steps, angle_offset)
    energy = closed_form(D, gamma, max_curvature)
    rows = []
    for ray in plan.rays:
        c, s = np.cos(ray.angle), np.sin(ray.angle)
        for step, k in ray.loads:
            kap = k * np.array([c * c, s * s, 2 * c * s])
            rows.append((ray.index, step, k, ray.angle, kap))
    kap = np.array([r[4] for r in rows])
    psi, m = energy(kap)
    u = np.stack([np.cos(np.array([r[3] for r in rows])) ** 2,
                  np.sin(np.array([r[3] for r in rows])) ** 2,
                  np.sin(2 * np.array([r[3] for r in rows]))], axis=1)
    cols = {"curvature": kap, "curvature_magnitude": np.array([r[2] for r in rows]),
            "angle": np.array([r[3] for r in rows]), "moment": m, "moment_conjugate": m,
            "energy_density": psi, "dpsi_dk": (m * u).sum(1),
            "ray": np.array([r[0] for r in rows]), "step": np.array([r[1] for r in rows])}
    return cols, plan


def make_dataset(path, D, gamma: float = 0.0, angles: int = 25, max_curvature: float = 150.0,
                 steps: int = 15) -> None:
    from ..io import write_dataset

    cols, plan = closed_form_columns(D, gamma, angles, max_curvature, steps)
    attrs = {"mode": "bending", "complete": True, "planned_samples": plan.n_samples,
             "sweep": {"mode": "bending", "plan": plan.settings},
             "synthetic": {"D": np.asarray(D).tolist(), "gamma": gamma}}
    write_dataset(path, cols, attrs)
