"""Taylor-mode (forward) directional derivatives of the MLP, up to third order.

For f(z) = softplus(net(z)) and a direction v, propagate the Taylor coefficients
(z, z', z'', z''') of z + t v through each layer: linear layers map all orders linearly (bias
on order 0 only); a scalar activation a applies Faa di Bruno,

    y' = a' z',  y'' = a'' z'^2 + a' z'',  y''' = a''' z'^3 + 3 a'' z' z'' + a' z''',

with SiLU a = z s (s the logistic): a' = s + z s1, a'' = 2 s1 + z s2, a''' = 3 s2 + z s3, and
s1 = s(1-s), s2 = s1 (1-2s), s3 = s1 (1 - 6s + 6s^2); softplus' = s, '' = s1, ''' = s2.
One batched forward pass gives what three nested autograd calls would, at a fraction of the
cost, and stays differentiable for training.
"""
from __future__ import annotations

import torch

from .model import PAIRS


def _logistic_derivs(z):
    s = torch.sigmoid(z)
    s1 = s * (1 - s)
    return s, s1, s1 * (1 - 2 * s), s1 * (1 - 6 * s + 6 * s * s)


def _activate(kind, z):
    s, s1, s2, s3 = _logistic_derivs(z[0])
    if kind == "silu":
        a = (z[0] * s, s + z[0] * s1, 2 * s1 + z[0] * s2, 3 * s2 + z[0] * s3)
    else:  # softplus
        a = (torch.nn.functional.softplus(z[0]), s, s1, s2)
    out = [a[0]]
    if len(z) > 1:
        out.append(a[1] * z[1])
    if len(z) > 2:
        out.append(a[2] * z[1] ** 2 + a[1] * z[2])
    if len(z) > 3:
        out.append(a[3] * z[1] ** 3 + 3 * a[2] * z[1] * z[2] + a[1] * z[3])
    return out


def _linear(layer, z):
    # F.linear, not zi @ W.T: Debian's torch 2.6 runs the latter ~10x slower
    return [layer(z[0])] + [torch.nn.functional.linear(zi, layer.weight) for zi in z[1:]]


def _convex_net(net, z):
    """Taylor coefficients through model.ConvexNet: the input's reach every layer."""
    h = _activate("softplus", _linear(net.inputs[0], z))
    weights = net.weights()
    for i, (U, W) in enumerate(zip(net.inputs[1:], weights)):
        h = [torch.nn.functional.linear(hi, W) + ui for hi, ui in zip(h, _linear(U, z))]
        if i < len(weights) - 1:
            h = _activate("softplus", h)
    return h


def _monomials(z0, v, order):
    """Derivatives in t of the quadratic monomials q_ij(z0 + t v): q_ij(z0),
    z0_i v_j + v_i z0_j, 2 v_i v_j, 0."""
    i, j = PAIRS
    q = z0[..., i] * z0[..., j]
    out = [q, z0[..., i] * v[..., j] + v[..., i] * z0[..., j], 2 * v[..., i] * v[..., j],
           torch.zeros_like(q)]
    return out[:order + 1]


def input_coefficients(model, z0: torch.Tensor, v: torch.Tensor, order: int):
    """The derivatives in t of the net's input x(z0 + t v) to `order`: z itself, its even
    monomials or the lattice's invariants (model.EnergyMLP.inputs)."""
    if getattr(model, "even", False):
        return _monomials(z0, v, order)
    if getattr(model, "invariants", None) is not None:
        return model.invariants.taylor(z0, v, order)
    return [z0, v] + [torch.zeros_like(v)] * (order - 1)


def directional(model, z0: torch.Tensor, v: torch.Tensor, order: int = 3):
    """[g, D g[v], D^2 g[v, v], D^3 g[v, v, v]] (each (n,)) of the network's g(z) =
    out(net(z)) in its scaled input z = kappa / input_scale (no rest-state terms)."""
    z = input_coefficients(model, z0, v, order)
    if getattr(model, "convex", False):
        z = _convex_net(model.net, z)
    else:
        for layer in model.net:
            if isinstance(layer, torch.nn.Linear):
                z = _linear(layer, z)
            else:
                z = _activate("silu", z)
    if getattr(model, "output", "softplus") == "linear":
        return [x.squeeze(-1) for x in z]
    return [x.squeeze(-1) for x in _activate("softplus", z)]


def energy_directional(model, z0: torch.Tensor, v: torch.Tensor, order: int = 3):
    """The same for h(z) = Phi / energy_scale: with the rest-state terms of a `rest` model
    subtracted (orders 0 and 1) and the quadratic term added (orders 0 to 2)."""
    f = directional(model, z0, v, order)
    if model.rest:
        g0, c = model.rest_terms()
        f[0] = f[0] - g0 - z0 @ c
        f[1] = f[1] - v @ c
    if getattr(model, "quadratic", False):
        A = model.quad_matrix()
        Az, Av = z0 @ A, v @ A
        f[0] = f[0] + 0.5 * (Az * z0).sum(-1)
        if len(f) > 1:
            f[1] = f[1] + (Az * v).sum(-1)
        if len(f) > 2:
            f[2] = f[2] + (Av * v).sum(-1)
    return f


def moments(model, kappa: torch.Tensor):
    """(Phi, dPhi/dkappa) in SI units by one forward pass over the three coordinate directions."""
    n = len(kappa)
    z0 = (kappa / model.input_scale).repeat(3, 1)
    v = torch.eye(3, dtype=kappa.dtype).repeat_interleave(n, dim=0)
    f, f1 = energy_directional(model, z0, v, order=1)
    phi = model.energy_scale * f[:n]
    grad = (model.energy_scale / model.input_scale) * f1.reshape(3, n).T
    return phi, grad


def principal_third_derivatives(model, x: torch.Tensor, a: torch.Tensor, b: torch.Tensor):
    """(f_111, f_112, f_122, f_222) of f(x1, x2) = softplus(net(x1 a + x2 b)) by polarization
    of pure third derivatives along a, b, a + b and a - b."""
    n = len(x)
    z0 = (x[:, :1] * a + x[:, 1:] * b).repeat(4, 1)
    v = torch.cat([a, b, a + b, a - b])
    return polarize(energy_directional(model, z0, v, order=3)[3].reshape(4, n))


def polarize(d3):
    """Mixed third derivatives from pure ones along a, b, a + b, a - b (rows of d3):
    (a+b)^3 +- (a-b)^3 = 2 (aaa + 3 abb) and 2 (3 aab + bbb)."""
    faaa, fbbb, fp, fm = d3
    return faaa, (fp - fm - 2 * fbbb) / 6, (fp + fm - 2 * faaa) / 6, fbbb
