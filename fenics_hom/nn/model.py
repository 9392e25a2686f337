"""Neural energy density Phi(kappa) (or Phi(E) for membranes): an MLP in float64.

Inputs are Voigt vectors (k11, k22, 2 k12) scaled by one number (so directions are not
distorted); the output is softplus(.) times an energy scale, so Phi > 0.  Moments and Hessians
come from autograd: m = dPhi/dkappa is work-conjugate to the Voigt curvature.
"""
from __future__ import annotations

import torch
from torch import nn


class EnergyMLP(nn.Module):
    def __init__(self, width: int = 32, depth: int = 4, input_scale: float = 1.0,
                 energy_scale: float = 1.0):
        super().__init__()
        layers, n_in = [], 3
        for _ in range(depth):
            layers += [nn.Linear(n_in, width), nn.SiLU()]
            n_in = width
        layers.append(nn.Linear(n_in, 1))
        self.net = nn.Sequential(*layers).double()
        self.register_buffer("input_scale", torch.tensor(float(input_scale), dtype=torch.float64))
        self.register_buffer("energy_scale", torch.tensor(float(energy_scale),
                                                          dtype=torch.float64))
        self.width, self.depth = width, depth

    def forward(self, kappa: torch.Tensor) -> torch.Tensor:
        """Phi at curvatures (n, 3) in SI units -> (n,) in J/m^2."""
        y = self.net(kappa / self.input_scale)
        return self.energy_scale * nn.functional.softplus(y).squeeze(-1)


def energy_and_moment(model: EnergyMLP, kappa: torch.Tensor, create_graph: bool = False):
    """(Phi, dPhi/dkappa) at (n, 3) curvatures; create_graph to train through the moment."""
    kappa = kappa.detach().requires_grad_(True)
    phi = model(kappa)
    (m,) = torch.autograd.grad(phi.sum(), kappa, create_graph=create_graph)
    return phi, m


def evaluate(model: EnergyMLP, kappa, hessian: bool = True, batch: int = 65536):
    """Batched Phi, moments (n, 3) and Hessians (n, 3, 3) as numpy arrays (for the macro scale:
    one backward pass per Hessian column for the whole batch)."""
    import numpy as np

    kappa = torch.as_tensor(np.asarray(kappa, float).reshape(-1, 3), dtype=torch.float64)
    out_phi, out_m, out_h = [], [], []
    for i in range(0, len(kappa), batch):
        k = kappa[i:i + batch].clone().requires_grad_(True)
        phi = model(k)
        (m,) = torch.autograd.grad(phi.sum(), k, create_graph=hessian)
        if hessian:
            cols = [torch.autograd.grad(m[:, j].sum(), k, retain_graph=j < 2)[0] for j in range(3)]
            out_h.append(torch.stack(cols, dim=2).detach())
        out_phi.append(phi.detach())
        out_m.append(m.detach())
    phi = torch.cat(out_phi).numpy()
    m = torch.cat(out_m).numpy()
    H = torch.cat(out_h).numpy() if hessian else None
    return phi, m, H
