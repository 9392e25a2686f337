"""Per-sample Jacobians of the bending loss's data residuals, by one forward and one reverse pass.

The LM polish (train.py, lm.py) needs J = dr/dp, one row per residual: the energy of a sample,
and its moments (or its slope along the ray).  Each row is one Taylor coefficient of the
network's g at one point and direction, of order 0 (the energy) or 1 (a directional
derivative, taylor.py):

    r = c * (g_o(z, v) - rest terms) + quadratic terms.

In a Taylor-mode pass, layer l maps the coefficients (h^0, h^1) of its input to
a^0 = W h^0 + b, a^1 = W h^1, so the row's derivative with respect to that layer's weights is

    dr/dW = sum_k (dr/da^k) (h^k)^T,    dr/db = dr/da^0,

and since every row has a point of its own, one reverse pass with the rows' factors c as
cotangents gives every row's adjoints dr/da^k at once.  The rows are then outer products
(cheap), where reverse mode vmapped over the rows (torch.func, the general path, still used
for the third-order rows and the input-convex network) builds each row through the whole
graph: both timed in one process in benchmarks/results/lm_step.md.

The rest-state terms g(0) + z . grad g(0) are the same function of the weights for every
row: their four rows (g(0) and the three components of grad g(0)) are built the same way and
combined; the quadratic term's six parameters enter through closed-form monomials.  Only the
plain SiLU network (model.EnergyMLP, not convex) is handled: `supported(model)`.
"""
from __future__ import annotations

import torch
from torch.nn import functional as F

from .taylor import _activate, input_coefficients

# the quadratic parameters (A11, A12, A13, A22, A23, A33): index pairs and the factor of
# z_i z_j in 1/2 z.A z (A symmetric: an off-diagonal entry appears twice)
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def supported(model) -> bool:
    """True for the networks these rows cover: the plain MLP of SiLU layers, with no
    parameters but its layers' and the quadratic term's (every column is written)."""
    from .model import EnergyMLP

    if not isinstance(model, EnergyMLP) or model.convex:
        return False
    layers = [i for i, m in model.net.named_children() if isinstance(m, torch.nn.Linear)]
    known = {f"net.{i}.{p}" for i in layers for p in ("weight", "bias")} | {"quad"}
    return {name for name, _ in model.named_parameters()} <= known


def _columns(model) -> dict:
    """{parameter name: (first column, last column + 1)} in model.parameters() order (a
    module's own parameters come before its children's)."""
    out, c = {}, 0
    for name, p in model.named_parameters():
        out[name] = (c, c + p.numel())
        c += p.numel()
    return out


def _layer_rows(model, z0, v, order, coef, J: torch.Tensor, columns: dict) -> None:
    """Write into J's network columns: row i is coef_i times d/dp of the order_i Taylor
    coefficient of g at z0_i along v_i (no rest or quadratic terms)."""
    with torch.enable_grad():
        x = input_coefficients(model, z0, v, 1)
        layers = [(i, m) for i, m in enumerate(model.net) if isinstance(m, torch.nn.Linear)]
        inputs, outputs = [], []
        h = [xi.detach() for xi in x]
        for n, (_, lin) in enumerate(layers):
            W, b = lin.weight.detach(), lin.bias.detach()
            inputs.append([hk.detach() for hk in h])
            a = [F.linear(h[0], W, b), F.linear(h[1], W)]
            if n == 0:          # the graph starts here: the inputs carry no parameters
                a = [ak.requires_grad_(True) for ak in a]
            outputs.append(a)
            h = _activate("silu", a) if n < len(layers) - 1 else a
        if model.output == "softplus":
            h = _activate("softplus", h)
        y = torch.where(order == 0, h[0][:, 0], h[1][:, 0])
        grads = torch.autograd.grad((coef * y).sum(), [ak for a in outputs for ak in a],
                                    allow_unused=True, materialize_grads=True)
    rows = len(y)
    for (i, lin), (h0, h1), g0, g1 in zip(layers, inputs, grads[0::2], grads[1::2]):
        c0, c1 = columns[f"net.{i}.weight"]
        # written in place: the rows are the polish's largest array, and each pass over it
        # costs more than the products
        dW = J[:, c0:c1].view(rows, *lin.weight.shape)
        torch.mul(g0[:, :, None], h0[:, None, :], out=dW)
        dW.addcmul_(g1[:, :, None], h1[:, None, :])
        c0, c1 = columns[f"net.{i}.bias"]
        J[:, c0:c1] = g0


def _quadratic_rows(z0, v, order, coef) -> torch.Tensor:
    """(rows, 6): d/dA of 1/2 z.A z (order 0) or z.A v (order 1), times coef."""
    cols = []
    for i, j in _UPPER:
        if i == j:
            e, d = 0.5 * z0[:, i] ** 2, z0[:, i] * v[:, i]
        else:
            e, d = z0[:, i] * z0[:, j], z0[:, i] * v[:, j] + z0[:, j] * v[:, i]
        cols.append(torch.where(order == 0, e, d))
    return coef[:, None] * torch.stack(cols, dim=1)


def taylor_rows(model, z0: torch.Tensor, v: torch.Tensor, order: torch.Tensor,
                coef: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
    """(rows, all parameters in model.parameters() order): row i = coef_i d/dp of the
    order_i (0 or 1) Taylor coefficient at z0_i along v_i of h(z) = Phi / energy_scale
    (taylor.energy_directional: rest terms subtracted, quadratic term added); written into
    `out` if given."""
    columns = _columns(model)
    n_params = max(c1 for _, c1 in columns.values())
    # every column is written below (no zero fill: it would be one more pass over the array)
    J = torch.empty(len(z0), n_params, dtype=z0.dtype) if out is None else out
    _layer_rows(model, z0, v, order, coef, J, columns)
    if model.rest:
        # g(0) and D g(0)[e_j]: the rest terms' own rows, combined per row as
        # -(g(0) + z . grad g(0)) for the energy and -v . grad g(0) for a derivative
        zero = torch.zeros(4, 3, dtype=z0.dtype)
        eye = torch.eye(3, dtype=z0.dtype)
        rest = torch.zeros(4, n_params, dtype=z0.dtype)
        _layer_rows(model, zero, torch.cat([eye[:1], eye]), torch.tensor([0, 1, 1, 1]),
                    torch.ones(4, dtype=z0.dtype), rest, columns)
        first = torch.where(order == 0, 1.0, 0.0).to(z0.dtype)
        lin = torch.where((order == 0)[:, None], z0, v)
        J.addmm_(torch.cat([first[:, None], lin], dim=1) * -coef[:, None], rest)
    if model.quadratic:
        c0, c1 = columns["quad"]
        rows_q = _quadratic_rows(z0, v, order, coef)
        if model.invariants is not None:    # A from P a (model.quad_matrix): d/da = rows P
            rows_q = rows_q @ model.invariants.quadratic_projection().to(rows_q.dtype)
        J[:, c0:c1] = rows_q
    return J


def data_rows(model, variant: str, kap, m, psi, u, slope, scales, row_factors=None,
              out: torch.Tensor | None = None) -> torch.Tensor:
    """The Jacobian of train._Residuals' "data" rows (sample by sample: energy, then the
    moments or the slope) for curvatures kap (n, 3).  scales: the loss's weights of the
    energy and moment rows (their squares' factors); row_factors: (n, rows per sample)
    factors of the rows (the Lawson weights) or None; out: where to write it."""
    n = len(kap)
    es, si = model.energy_scale, model.input_scale
    z = (kap / si).detach()
    eye = torch.eye(3, dtype=z.dtype)
    if variant in ("moment", "no-third-order"):
        dirs = [torch.zeros_like(z)] + [eye[j].expand(n, 3) for j in range(3)]
        c1 = (es / si) / m.norm(dim=1)
    elif variant == "nhylc":
        dirs = [torch.zeros_like(z), u]
        c1 = (es / si) / slope.abs().clamp_min(1e-300)
    else:
        dirs = [torch.zeros_like(z)]
        c1 = torch.zeros(n, dtype=z.dtype)
    per = len(dirs)
    v = torch.stack(dirs, dim=1).reshape(-1, 3)
    order = torch.tensor([0] + [1] * (per - 1)).repeat(n)
    coef = torch.stack([es / psi * scales[0] ** 0.5]
                       + [c1 * scales[1] ** 0.5] * (per - 1), dim=1)
    if row_factors is not None:
        coef = coef * row_factors
    return taylor_rows(model, z.repeat_interleave(per, dim=0), v, order, coef.reshape(-1), out)
