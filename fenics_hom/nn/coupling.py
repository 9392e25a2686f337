"""The relaxed strain map g(kappa) of a bending sweep: a small smooth network fitted to the
mid-surface strain eps*(kappa) at which the bending probe's free macro stretch relaxed.

The macro sheet's membrane network evaluated at eps - g(kappa) (macro/energy.py, [material]
membrane_coupling = "relaxed") then gives, with the bending network Phi,

    W(eps, kappa) = Psi(eps - g(kappa)) + Phi(kappa),

which reproduces both sweeps exactly where they were measured: at kappa = 0 it is the stretch
data's Psi(eps) (g(0) = 0), and at the relaxed strain eps = g(kappa) = eps*(kappa) it is the
bending data's Phi(kappa) with zero membrane stress and moment dPhi/dkappa.  The linear map
C kappa (nn/data.py relaxed_strain_map, `membrane_coupling = true`) is its tangent at rest; a
scaled sheet's eps* leaves that tangent where its scales touch (closing side of a lattice
axis: 0.44 C kappa before contact, 5.6 C kappa at -25 1/m; benchmarks/results/
scaled_midplane.md), which is the membrane-bending coupling the paper's Sec. 5.1 names as not
modelled.

g is a 3 - w - w - 3 tanh network on kappa / max|k| with outputs in units of max|eps*|,
g(kappa) = s_e (net(kappa / s_k) - net(0)), fitted by Levenberg-Marquardt (nn/lm.py) on every
sample's strain in float64 from a fixed seed: the same sweep gives the same map, on every
rank.  Its Jacobian G = dg/dkappa and, for the sheet's exact tangent, the contraction
T = sum_i n_i d2g_i/dkappa2 with the membrane stress n come from autograd.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

WIDTH = 16            # hidden units per layer
ITERATIONS = 150      # LM Jacobians at most (measured on the scaled sweep: rms error 5e-5 at 200)
SEED = 0


@dataclass
class RelaxedStrainMap:
    """g(kappa) (Voigt in and out: kappa = (k11, k22, 2 k12) in 1/m, eps = (E11, E22, 2 E12))
    with its fit's quality on the sweep it was fitted to (`fit_report`)."""
    params: np.ndarray          # the network's weights, flat (torch's parameter order)
    width: int
    kappa_scale: float          # 1/m
    strain_scale: float         # 1
    fit_report: dict

    def _net(self):
        import torch

        torch.manual_seed(SEED)
        net = _network(self.width)
        torch.nn.utils.vector_to_parameters(torch.as_tensor(self.params), net.parameters())
        net.requires_grad_(False)
        return net

    @functools.cached_property
    def _module(self):
        return self._net()

    def _g(self, k):
        import torch

        z = k / self.kappa_scale
        return self.strain_scale * (self._module(z) - self._module(torch.zeros(1, 3,
                                                                               dtype=z.dtype)))

    def __call__(self, kappa: np.ndarray, stress: np.ndarray | None = None):
        """g (n, 3) and G = dg/dkappa (n, 3, 3) at the curvatures (n, 3); with the membrane
        stress n (n, 3) also T = sum_i n_i d2g_i/dkappa2 (n, 3, 3), else None."""
        import torch

        k = torch.as_tensor(np.asarray(kappa, float).reshape(-1, 3)).clone()
        k.requires_grad_(True)
        g = self._g(k)
        G = torch.stack([torch.autograd.grad(g[:, i].sum(), k, create_graph=stress is not None,
                                             retain_graph=True)[0] for i in range(3)], dim=1)
        T = None
        if stress is not None:
            n = torch.as_tensor(np.asarray(stress, float).reshape(-1, 3))
            s = (n[:, :, None] * G).sum(1)           # (G^T n): gradient of n . g
            T = torch.stack([torch.autograd.grad(s[:, j].sum(), k, retain_graph=j < 2)[0]
                             for j in range(3)], dim=1).detach().numpy()
            T = 0.5 * (T + T.transpose(0, 2, 1))
        return g.detach().numpy(), G.detach().numpy(), T

    def tangent0(self) -> np.ndarray:
        """G at rest (3 x 3): the linear coupling this map starts from."""
        return self(np.zeros((1, 3)))[1][0]


def _network(width: int):
    import torch

    return torch.nn.Sequential(torch.nn.Linear(3, width), torch.nn.Tanh(),
                               torch.nn.Linear(width, width), torch.nn.Tanh(),
                               torch.nn.Linear(width, 3)).double()


def _jacobian(params: dict, Z, scale: float = 1.0):
    """scale * d g / d params of g(z) = net(z) - net(0) at the samples Z (n, 3), as rows
    (3 n, P) in torch's parameter order, by the chain rule through the two tanh layers
    (vectorized over samples, written into one array: a generic per-sample autograd Jacobian
    costs several times more here)."""
    import torch

    W1, b1, W2, b2, W3 = (params[k] for k in ("0.weight", "0.bias", "2.weight", "2.bias",
                                              "4.weight"))
    n, w = len(Z), len(b1)

    def signals(z):
        h1 = torch.tanh(z @ W1.T + b1)
        h2 = torch.tanh(h1 @ W2.T + b2)
        d2 = scale * W3[None] * (1 - h2**2)[:, None, :]          # dy_i/da2: (n, 3, w)
        d1 = (d2 @ W2) * (1 - h1**2)[:, None, :]                  # dy_i/da1: (n, 3, w)
        return h1, h2, d1, d2

    h1, h2, d1, d2 = signals(Z)
    r1, r2, e1, e2 = signals(torch.zeros(1, 3, dtype=Z.dtype))    # the rest state's, subtracted
    J = torch.zeros(n, 3, 3 * w + w + w * w + w + 3 * w + 3, dtype=Z.dtype)
    i = 0
    J[:, :, i:i + 3 * w].view(n, 3, w, 3)[:] = d1[..., None] * Z[:, None, None, :]  # W1
    i += 3 * w
    J[:, :, i:i + w] = d1 - e1
    i += w
    J[:, :, i:i + w * w].view(n, 3, w, w)[:] = (d2[..., None] * h1[:, None, None, :]
                                                 - e2[..., None] * r1[:, None, None, :])
    i += w * w
    J[:, :, i:i + w] = d2 - e2
    i += w
    for k in range(3):                                           # W3 (3, w): output k's row
        J[:, k, i + k * w:i + (k + 1) * w] = scale * (h2 - r2)
    return J.reshape(3 * n, -1)


def fit(kappa: np.ndarray, strain: np.ndarray, width: int = WIDTH,
        iterations: int = ITERATIONS) -> RelaxedStrainMap:
    """Least-squares fit of g to the samples (kappa (n, 3), strain (n, 3)); deterministic."""
    import torch
    from torch.func import functional_call
    from torch.nn.utils import parameters_to_vector

    from .lm import levenberg_marquardt

    kappa, strain = np.asarray(kappa, float), np.asarray(strain, float)
    ks = float(np.abs(kappa).max()) or 1.0
    es = float(np.abs(strain).max()) or 1.0
    torch.manual_seed(SEED)
    net = _network(width)
    names = [n for n, _ in net.named_parameters()]
    shapes = [p.shape for _, p in net.named_parameters()]
    Z = torch.as_tensor(kappa / ks)
    Y = torch.as_tensor(strain / es)
    zero = torch.zeros(1, 3, dtype=torch.float64)
    w = 1.0 / np.sqrt(len(Z))

    def unflat(flat):
        out, i = {}, 0
        for n, sh in zip(names, shapes):
            out[n] = flat[i:i + sh.numel()].reshape(sh)
            i += sh.numel()
        return out

    def residual(flat):
        p = unflat(flat)
        g = functional_call(net, p, (Z,)) - functional_call(net, p, (zero,))
        return (w * (g - Y)).reshape(-1)

    def jacobian(flat):
        return _jacobian(unflat(flat), Z, w)

    p0 = parameters_to_vector(net.parameters()).detach()
    p, loss, its = levenberg_marquardt(residual, jacobian, p0, iterations)
    m = RelaxedStrainMap(p.numpy().copy(), width, ks, es, {})
    err = np.abs(m(kappa)[0] - strain)
    m.fit_report = {"samples": int(len(Z)), "iterations": int(its),
                    "rms_error": float(np.sqrt(np.mean(err**2))),
                    "max_error": [float(x) for x in err.max(0)],
                    "max_strain": [float(x) for x in np.abs(strain).max(0)]}
    return m


@functools.lru_cache(maxsize=8)
def from_sweep(path: str, sha256: str | None = None) -> RelaxedStrainMap:
    """The map fitted to a bending sweep's /samples/green_strain (cached per process and
    file content: a scene's widths share one fit)."""
    import h5py

    with h5py.File(path, "r") as f:
        if "green_strain" not in f["samples"]:
            raise ValueError(f"{path}: no /samples/green_strain (not a bending sweep of "
                             "fenics-hom)")
        kap, E = f["samples"]["curvature"][()], f["samples"]["green_strain"][()]
    return fit(kap, E)
