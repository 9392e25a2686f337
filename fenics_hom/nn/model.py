"""Neural energy density Phi(kappa) (or Phi(E) for membranes): an MLP in float64.

    z = kappa / input_scale                     (Voigt (k11, k22, 2 k12); one number for all
                                                 three, so directions are not distorted)
    g(z) = out(net(z))                          net: depth x Linear(width) + SiLU, Linear(1)
    Phi(kappa) = energy_scale * g(z)                                   rest = False
    Phi(kappa) = energy_scale * (g(z) - g(0) - grad g(0) . z)          rest = True
               (+ energy_scale * 1/2 z . A z with quadratic = True, A symmetric, learned)

With `even` (a cell symmetric about its mid-plane: psi(-kappa) = psi(kappa), e.g. a plate, a
symmetric laminate, a planar rod network) the network's inputs are the six quadratic monomials
of z instead of z (the entries of z z^T): Phi is even by construction, with no capacity spent
on learning the symmetry from the data.  A smooth even function is a smooth function of these
monomials (G. W. Schwarz, "Smooth functions invariant under the action of a compact Lie
group", Topology 14, 1975), the way material symmetry enters a hyperelastic network through
invariants (Linden et al. 2023, Sec. 2).

With `symmetry` (a cell whose motif has in-plane symmetries: a square's mirror and quarter
turn, or a mirror) the inputs are invariants of that group instead (nn/invariants.py), so Phi
has the cell's symmetry by construction; `kink` > 0 lets those inputs follow a corner of the
energy on the mirror lines.

With `convex` the network is input-convex (Amos, Xu & Kolter, "Input convex neural networks",
ICML 2017): every hidden layer adds non-negative combinations of the previous layer's
softplus outputs to an affine map of z, so g is convex in z by construction (softplus is
convex and non-decreasing), and the quadratic term's A is a Cholesky product L L^T.  Phi's
Hessian is then positive semi-definite everywhere, not only where the data are (the paper's
Sec. 5.1 names the lost convexity of fitted energies as a cause of unstable macro solves).

`out` is softplus (the paper's Sec. 3.3: Phi > 0) or the identity.  With `rest` the energy and
the moments vanish at kappa = 0 by construction (the normalization of Linden et al. 2023,
"Neural networks meet hyperelasticity", Sec. 3): the small-curvature response is then set by
the network's Hessian at 0, a smooth quantity, instead of by cancellation in softplus near 0.
The quadratic term carries a material's linear response exactly, so the network only learns
the nonlinear remainder (and the third-order loss can drive that to zero for a plate).
Moments and Hessians come from autograd: m = dPhi/dkappa is work-conjugate to the curvature.
"""
from __future__ import annotations

import torch
from torch import nn


def blas_threads(n: int) -> None:
    """OpenBLAS's own thread count (torch.set_num_threads does not reach it); the LM polish's
    dense products take `fenics-hom train --threads` of them."""
    import ctypes

    for name in ("libopenblas.so.0", "libblas.so.3"):
        try:
            lib = ctypes.CDLL(name)
        except OSError:
            continue
        setter = getattr(lib, "openblas_set_num_threads", None)
        if setter is not None:
            setter(int(n))
            return


def one_thread() -> None:
    """One thread for torch and for the BLAS under it.  The network's matrices are tiny (32 x
    32): measured with Debian's torch 2.6 on OpenBLAS (pthread build) here, two BLAS threads
    per process made a 4096 x 32 by 32 x 32 product 40x slower (11.7 ms vs 0.28 ms) as soon as
    a second process ran; torch.set_num_threads does not reach OpenBLAS's own pool."""
    torch.set_num_threads(1)
    blas_threads(1)


class ConvexNet(nn.Module):
    """g(z) = W_d h_d + U_d z + b_d with h_1 = softplus(U_0 z + b_0) and h_(l+1) =
    softplus(W_l h_l + U_l z + b_l), W_l = softplus(V_l) >= 0 entrywise: convex in z."""

    def __init__(self, n_in: int, width: int, depth: int):
        super().__init__()
        self.inputs = nn.ModuleList([nn.Linear(n_in, width) for _ in range(depth)]
                                    + [nn.Linear(n_in, 1)])
        # raw weights of the hidden-to-hidden maps, initialized so that softplus(V) is
        # uniform on (0, 2 / width): each layer's sum over its inputs stays of order one
        w0 = [torch.rand(width, width) * (2.0 / width) for _ in range(depth - 1)]
        w0.append(torch.rand(1, width) * (2.0 / width))
        self.hidden = nn.ParameterList([nn.Parameter(torch.log(torch.expm1(w.clamp_min(1e-6))))
                                        for w in w0])

    def weights(self) -> list[torch.Tensor]:
        return [nn.functional.softplus(v) for v in self.hidden]

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        h = nn.functional.softplus(self.inputs[0](z))
        last = len(self.hidden) - 1
        for i, (U, W) in enumerate(zip(self.inputs[1:], self.weights())):
            h = nn.functional.linear(h, W) + U(z)
            if i < last:
                h = nn.functional.softplus(h)
        return h


class EnergyMLP(nn.Module):
    def __init__(self, width: int = 32, depth: int = 4, input_scale: float = 1.0,
                 energy_scale: float = 1.0, output: str = "softplus", rest: bool = False,
                 quadratic: bool = False, even: bool = False, convex: bool = False,
                 symmetry: str | None = None, kink: float = 0.0, squares: str = "rounded"):
        from .invariants import InvariantInputs

        super().__init__()
        if output not in ("softplus", "linear"):
            raise ValueError(f"output {output!r}: 'softplus' or 'linear'")
        if convex and (even or symmetry):
            # convex in the monomials z z^T (or in invariants) is not convex in z
            raise ValueError("an input-convex network takes z, not its even monomials or "
                             "invariants")
        if even and symmetry:
            raise ValueError("an even network's inputs with a lattice's invariants: the "
                             "invariants of the combined group are not built")
        self.symmetry, self.kink = symmetry, float(kink) if symmetry else 0.0
        self.squares = squares if symmetry else "rounded"
        self.invariants = InvariantInputs(symmetry, kink, squares) if symmetry else None
        layers, n_in = [], 6 if even else 3
        if self.invariants is not None:
            n_in = self.invariants.n_out
        self.net: nn.Module
        if convex:
            self.net = ConvexNet(n_in, width, depth).double()
        else:
            for _ in range(depth):
                layers += [nn.Linear(n_in, width), nn.SiLU()]
                n_in = width
            layers.append(nn.Linear(n_in, 1))
            self.net = nn.Sequential(*layers).double()
        self.convex = convex
        self.register_buffer("input_scale", torch.tensor(float(input_scale), dtype=torch.float64))
        self.register_buffer("energy_scale", torch.tensor(float(energy_scale),
                                                          dtype=torch.float64))
        self.width, self.depth, self.output, self.rest = width, depth, output, rest
        self.quadratic, self.even = quadratic, even
        self.input_scale: torch.Tensor      # the buffers above (typed for the checker)
        self.energy_scale: torch.Tensor
        if quadratic:   # upper triangle of A: (A11, A12, A13, A22, A23, A33); convex: of L^T
            self.quad = nn.Parameter(torch.zeros(6, dtype=torch.float64))

    def quad_matrix(self) -> torch.Tensor:
        a = self.quad
        if self.invariants is not None:     # its group average: invariant like the inputs
            a = self.invariants.quadratic_projection().to(a.dtype) @ a
        if self.convex:
            zero = a[0] * 0.0
            Lt = torch.stack([torch.stack([a[0], a[1], a[2]]), torch.stack([zero, a[3], a[4]]),
                              torch.stack([zero, zero, a[5]])])
            return Lt.T @ Lt
        return torch.stack([torch.stack([a[0], a[1], a[2]]), torch.stack([a[1], a[3], a[4]]),
                            torch.stack([a[2], a[4], a[5]])])

    def set_quadratic(self, upper) -> None:
        """Set A from its upper triangle (A11, A12, A13, A22, A23, A33); a convex network
        takes the Cholesky factor of A with its negative eigenvalues raised to a thousandth of
        the largest (a convex energy cannot hold them)."""
        import numpy as np

        a = np.asarray(upper, float)
        if self.convex:
            A = np.array([[a[0], a[1], a[2]], [a[1], a[3], a[4]], [a[2], a[4], a[5]]])
            w, Q = np.linalg.eigh(A)
            w = np.maximum(w, 1e-3 * max(w.max(), 1e-300))
            Lt = np.linalg.cholesky((Q * w) @ Q.T).T
            a = Lt[np.triu_indices(3)]
        with torch.no_grad():
            self.quad.copy_(torch.as_tensor(a, dtype=torch.float64))

    def inputs(self, z: torch.Tensor) -> torch.Tensor:
        """The net's input: z, its even monomials or the lattice's invariants."""
        if self.even:
            return quadratic_monomials(z)
        return z if self.invariants is None else self.invariants(z)

    def g(self, z: torch.Tensor) -> torch.Tensor:
        y = self.net(self.inputs(z)).squeeze(-1)
        return nn.functional.softplus(y) if self.output == "softplus" else y

    def rest_terms(self):
        """(g(0), grad g(0)) as differentiable tensors (zeros without `rest`).  Where no
        gradient can flow to the weights (no grad mode, or frozen weights: the macro sheet's
        evaluations) they are constants of the weights, kept with a copy of the weights they
        belong to and recomputed when any weight differs (comparing the copy costs far less
        than the Taylor terms; a version counter would not do: vector_to_parameters, as the
        LM polish sets weights, assigns .data without bumping it).  Recomputed at every
        evaluation they cost 12 % of a homogenized sheet's solve (benchmarks/profile_sheet.py)."""
        from .taylor import directional

        if not self.rest:
            return torch.zeros((), dtype=torch.float64), torch.zeros(3, dtype=torch.float64)
        params = list(self.parameters())
        constant = not torch.is_grad_enabled() or not any(p.requires_grad for p in params)
        if constant:
            weights = torch.cat([p.detach().reshape(-1) for p in params])
            cached = getattr(self, "_rest_cache", None)
            if cached is not None and torch.equal(cached[0], weights):
                return cached[1]
        z = torch.zeros(3, 3, dtype=torch.float64)
        f = directional(self, z, torch.eye(3, dtype=torch.float64), order=1)
        out = f[0][0], f[1]
        if constant:
            self._rest_cache = (weights.clone(), (out[0].detach(), out[1].detach()))
        return out

    def forward(self, kappa: torch.Tensor) -> torch.Tensor:
        """Phi at curvatures (n, 3) in SI units -> (n,) in J/m^2."""
        z = kappa / self.input_scale
        f = self.g(z)
        if self.rest:
            g0, c = self.rest_terms()
            f = f - g0 - z @ c
        if self.quadratic:
            f = f + 0.5 * ((z @ self.quad_matrix()) * z).sum(-1)
        return self.energy_scale * f


PAIRS = ([0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2])     # lists: advanced indexing


def quadratic_monomials(z: torch.Tensor) -> torch.Tensor:
    """(z1^2, z2^2, z3^2, z1 z2, z1 z3, z2 z3) of (n, 3) inputs: the invariants of z -> -z."""
    i, j = PAIRS
    return z[..., i] * z[..., j]


def energy_and_moment(model: EnergyMLP, kappa: torch.Tensor, create_graph: bool = False):
    """(Phi, dPhi/dkappa) at (n, 3) curvatures; create_graph to train through the moment."""
    kappa = kappa.detach().requires_grad_(True)
    phi = model(kappa)
    (m,) = torch.autograd.grad(phi.sum(), kappa, create_graph=create_graph)
    return phi, m


def _silu_derivatives(h: torch.Tensor):
    """SiLU h s(h) (s the logistic function) and its first two derivatives."""
    s = torch.sigmoid(h)
    return h * s, s * (1 + h * (1 - s)), s * (1 - s) * (2 + h * (1 - 2 * s))


def _first_layer_input(model: EnergyMLP, z: torch.Tensor):
    """The net's input x(z) (n, k), dx/dz as (n, 3, k) (None: the identity) and a function
    of the adjoint dg/dx (n, k) giving its term sum_p dg/dx_p d2x_p/dz2 (n, 3, 3) of the
    Hessian (None: x linear in z)."""
    if model.invariants is not None:
        x, dx, d2 = model.invariants.derivatives(z)
        return x, dx, lambda adj: model.invariants.curvature(adj * d2)
    if not model.even:
        return z, None, None
    i, j = PAIRS
    eye = torch.eye(3, dtype=z.dtype)
    # x_p = z_i z_j:  dx_p / dz_a = delta_ia z_j + delta_ja z_i
    dx = eye[:, i][None] * z[:, j][:, None, :] + eye[:, j][None] * z[:, i][:, None, :]
    n = len(z)
    return z[:, i] * z[:, j], dx, lambda adj: (adj @ _monomial_curvature(z.dtype)).reshape(n, 3, 3)


def _monomial_curvature(dtype) -> torch.Tensor:
    """(6, 9): d2x_p / dz_a dz_b = delta_ia delta_jb + delta_ib delta_ja of x_p = z_i z_j."""
    i, j = PAIRS
    eye = torch.eye(3, dtype=dtype)
    return (eye[i][:, :, None] * eye[j][:, None, :]
            + eye[j][:, :, None] * eye[i][:, None, :]).reshape(6, 9)


@torch.no_grad()
def forward_derivatives(model: EnergyMLP, kappa: torch.Tensor, hessian: bool = True):
    """Phi, dPhi/dkappa (n, 3) and d2Phi/dkappa2 (n, 3, 3, or None) of a SiLU network without
    an autograd graph.  A forward sweep keeps each layer's pre-activation h_l (and, for the
    Hessian, its Jacobian J_l = dh_l/dz); a backward sweep carries the adjoints
    d_l = dg/da_l, which give the gradient, and
        d2g/dz2 = sum_l J_l^T diag(d_l silu''(h_l)) J_l  (+ the output's softplus'' term and
                  the inputs' own second derivatives times their adjoint: even monomials,
                  invariants),
    the chain rule for a composition of layers: no second derivatives pass through the weight
    matrices.  The same values as autograd's to round-off (tested), at less cost."""
    z = kappa / model.input_scale
    n = len(z)
    x, dx0, input_curvature = _first_layer_input(model, z)
    mods: list = list(model.net.children())
    hidden, out = mods[:-1:2], mods[-1]
    saved = []
    J_in = dx0 if dx0 is not None else torch.eye(3, dtype=z.dtype).expand(n, 3, 3)
    for lin in hidden:
        h = x @ lin.weight.T + lin.bias
        x, d1, d2 = _silu_derivatives(h)
        J = None
        if hessian:
            J = J_in @ lin.weight.T
            J_in = d1[:, None, :] * J
        saved.append((lin.weight, d1, d2, J))
    y = (x @ out.weight.T + out.bias)[:, 0]
    dy = torch.ones_like(y)
    H = torch.zeros(n, 3, 3, dtype=z.dtype) if hessian else None
    if model.output == "softplus":
        s = torch.sigmoid(y)
        if H is not None:
            yJ = (J_in @ out.weight.T)[..., 0]
            H += (s * (1 - s))[:, None, None] * yJ[:, :, None] * yJ[:, None, :]
        y, dy = nn.functional.softplus(y), s
    adj = dy[:, None] * out.weight[0]                   # dg/da of the last hidden layer
    for W, d1, d2, J in reversed(saved):
        if H is not None and J is not None:
            H += torch.bmm(J * (adj * d2)[:, None, :], J.transpose(1, 2))
        adj = (adj * d1) @ W                            # dg/da of the layer below (or x)
    gJ = adj if dx0 is None else torch.bmm(dx0, adj[:, :, None])[..., 0]
    if H is not None and input_curvature is not None:
        H += input_curvature(adj)
    if model.rest:
        g0, c0 = model.rest_terms()
        y, gJ = y - g0 - z @ c0, gJ - c0
    if model.quadratic:
        A = model.quad_matrix()
        y, gJ = y + 0.5 * ((z @ A) * z).sum(-1), gJ + z @ A
        if H is not None:
            H += A
    e, si = model.energy_scale, model.input_scale
    return e * y, (e / si) * gJ, None if H is None else (e / si**2) * H


def evaluate(model: EnergyMLP, kappa, hessian: bool = True, batch: int = 65536,
             method: str = "auto"):
    """Batched Phi, moments (n, 3) and Hessians (n, 3, 3) as numpy arrays (for the macro scale).
    method "forward": forward_derivatives (the SiLU network),
    "autograd": one backward pass per Hessian column for the whole batch (any network);
    "auto" takes forward_derivatives for the SiLU network's Hessians, else autograd (any
    torch module mapping (n, 3) to (n,) is accepted)."""
    import numpy as np

    if method not in ("auto", "forward", "autograd"):
        raise ValueError(f"method {method!r}: 'auto', 'forward' or 'autograd'")
    silu = isinstance(model, EnergyMLP) and not model.convex
    if method == "forward" and not silu:
        raise ValueError("forward_derivatives handles EnergyMLP's SiLU network only")
    kappa = torch.as_tensor(np.asarray(kappa, float).reshape(-1, 3), dtype=torch.float64)
    # autograd's one reverse pass is the cheaper gradient; the forward sweep the cheaper
    # Hessian (benchmarks/results/nn_throughput.md)
    if method == "forward" or (method == "auto" and hessian and silu):
        outs = [forward_derivatives(model, kappa[i:i + batch], hessian)
                for i in range(0, len(kappa), batch)]
        return (torch.cat([o[0] for o in outs]).numpy(), torch.cat([o[1] for o in outs]).numpy(),
                torch.cat([o[2] for o in outs]).numpy() if hessian else None)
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
    return (torch.cat(out_phi).numpy(), torch.cat(out_m).numpy(),
            torch.cat(out_h).numpy() if hessian else None)
