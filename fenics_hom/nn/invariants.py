r"""Network inputs invariant under a cell's in-plane symmetries.

A cell whose motif is unchanged by an in-plane orthogonal map Q (a mirror y -> -y, a quarter
turn) has a homogenized energy with psi(Q kappa Q^T) = psi(kappa) (fenics_hom/symmetry.py).  In
the network's Voigt input z = (k11, k22, 2 k12) / s, write a = z1 + z2 (twice the mean
curvature, unchanged by any rotation), u = z1 - z2 and w = z3 (the deviator).  Then

    mirror y -> -y:   (a, u, w) -> (a, u, -w)
    quarter turn:     (a, u, w) -> (a, -u, -w)

so the square's group (both) changes the deviator's two components' signs independently, and a
mirror alone changes w's.  A smooth function invariant under independent sign changes is a
smooth function of the squares (H. Whitney, "Differentiable even functions", Duke Math. J. 10,
1943; G. W. Schwarz, Topology 14, 1975, for compact groups in general), so the network takes

    square (mirror and quarter turn):  (a, u^2, w^2)
    mirror:                            (z1, z2, w^2)

and is invariant by construction: no capacity is spent on learning the symmetry, and no sample
can pull the fit off it.  Each input is phi(c . z) of a linear form c, phi the identity or
the square.  With `kink` = delta > 0 the square is replaced by sqrt(l^2 + delta^2) - delta:
still even in l and smooth, but within |l| < delta it turns from l^2 / (2 delta) to |l|, so
the network can follow a corner of the energy on a mirror line (w = 0: bending along a lattice
axis; u = 0: along a diagonal), where two mirror-image branches of contact states cross and
the lower one (the homogenized energy, a minimum over the fluctuations) has a kink.
A rounded input alone makes a smooth energy's w^2 dependence away from the corner cost
capacity: the network has to cancel the input's 1/delta curvature at w = 0.  With
`squares` = "both" each even form enters twice, squared and rounded, so the network has the
smooth and the cornered invariant side by side (square group: five inputs).
Derivatives are given in t along z0 + t v to third order (the Taylor passes of taylor.py and
jacobian.py) and as value, Jacobian and Hessian terms (model.forward_derivatives).
"""
from __future__ import annotations

import torch

# linear forms (columns) and whether each input is the form itself or its square (even)
GROUPS: dict = {
    "square": (((1.0, 1.0, 0.0), (1.0, -1.0, 0.0), (0.0, 0.0, 1.0)), (False, True, True)),
    "mirror": (((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), (False, False, True)),
}
SQUARES = ("rounded", "both")


def group_name(operations) -> str:
    """The GROUPS entry of a set of symmetry operations (fenics_hom.symmetry.GENERATORS
    names); ValueError for a group whose invariants are not built here."""
    ops = frozenset(operations)
    if ops == {"mirror", "quarter"}:
        return "square"
    if ops == {"mirror"}:
        return "mirror"
    raise ValueError(f"symmetry {sorted(ops)}: invariant inputs are built for "
                     "['mirror', 'quarter'] (a square motif) and ['mirror']")


class InvariantInputs:
    """x(z) = (phi_p(c_p . z))_p for a GROUPS entry; no trainable parameters.  Each input is
    linear, a plain square or (kink > 0) a rounded square; `squares`: "rounded" replaces each
    even form's square by its rounded one, "both" keeps the square beside it."""

    LINEAR, SQUARE, ROUNDED = 0, 1, 2

    def __init__(self, group: str, kink: float = 0.0, squares: str = "rounded"):
        if group not in GROUPS:
            raise ValueError(f"symmetry group {group!r}: one of {sorted(GROUPS)}")
        if not kink >= 0.0:
            raise ValueError(f"kink = {kink}: must be >= 0")
        if squares not in SQUARES:
            raise ValueError(f"squares {squares!r}: one of {SQUARES}")
        forms, even = GROUPS[group]
        cols: list = []
        kinds: list[int] = []
        for c, e in zip(forms, even):
            if not e:
                each = [self.LINEAR]
            elif kink == 0:
                each = [self.SQUARE]
            else:
                each = [self.SQUARE, self.ROUNDED] if squares == "both" else [self.ROUNDED]
            cols += [c] * len(each)
            kinds += each
        self.group, self.kink, self.squares = group, float(kink), squares
        self.C = torch.tensor(cols, dtype=torch.float64).T          # (3, k): z @ C = forms
        self.kinds = torch.tensor(kinds)
        self.n_out = len(kinds)

    def _phi(self, s: torch.Tensor, order: int) -> list[torch.Tensor]:
        """phi and its derivatives to `order` at the forms' values s (n, k)."""
        one, zero = torch.ones_like(s), torch.zeros_like(s)
        square = [s * s, 2 * s, 2 * one, zero]
        rounded = square            # never selected without a kink (and finite: autograd)
        if self.kink > 0:
            d = self.kink
            r = torch.sqrt(s * s + d * d)
            rounded = [r - d, s / r, d * d / r**3, -3 * d * d * s / r**5]
        lin = [s, one, zero, zero]
        out = []
        for f, q, rd in zip(lin[:order + 1], square[:order + 1], rounded[:order + 1]):
            out.append(torch.where(self.kinds == self.ROUNDED, rd,
                                   torch.where(self.kinds == self.SQUARE, q, f)))
        return out

    def quadratic_projection(self) -> torch.Tensor:
        """(6, 6) P: the model's quadratic term 1/2 z.A z takes A from P a, a its upper
        triangle (A11, A12, A13, A22, A23, A33), the group average of A, so that the term is
        invariant too: both groups drop A13 and A23 (w -> -w), the square's quarter turn also
        swaps z1 and z2 (A11 = A22)."""
        P = torch.eye(6, dtype=torch.float64)
        P[2, 2] = P[4, 4] = 0.0
        if self.group == "square":
            P[0, 0] = P[0, 3] = P[3, 0] = P[3, 3] = 0.5
        return P

    def __call__(self, z: torch.Tensor) -> torch.Tensor:
        return self._phi(z @ self.C.to(z.dtype), 0)[0]

    def taylor(self, z0: torch.Tensor, v: torch.Tensor, order: int) -> list[torch.Tensor]:
        """[x, D x[v], D^2 x[v, v], D^3 x[v, v, v]] at z0 (to `order`): phi^(j)(c.z0) (c.v)^j."""
        C = self.C.to(z0.dtype)
        s1 = v @ C
        return [f * s1**j for j, f in enumerate(self._phi(z0 @ C, order))]

    def derivatives(self, z: torch.Tensor):
        """(x (n, k), dx/dz (n, 3 [z], k [x]), phi'' (n, k)): the Hessian of x_p is
        phi''_p c_p c_p^T (curvature())."""
        C = self.C.to(z.dtype)
        x, d1, d2 = self._phi(z @ C, 2)
        return x, C[None] * d1[:, None, :], d2

    def curvature(self, weights: torch.Tensor) -> torch.Tensor:
        """sum_p weights_p c_p c_p^T, (n, 3, 3), for weights (n, k) (an adjoint times phi'')."""
        C = self.C.to(weights.dtype)
        return torch.einsum("np,ap,bp->nab", weights, C, C)
