"""fenics-hom synthetic --out DATA.h5: a bending dataset from a closed-form energy."""
from __future__ import annotations

import numpy as np

from ._util import finite


def add_args(p):
    p.add_argument("--out", required=True)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--isotropic", nargs=3, type=finite, metavar=("E", "NU", "H"),
                   default=(1e6, 0.4, 4e-3), help="D of an isotropic plate (default 1e6 0.4 4e-3)")
    g.add_argument("--D", nargs=6, type=finite, metavar=("D11", "D12", "D22", "D13", "D23", "D33"),
                   help="a general symmetric D in Voigt form (N m)")
    p.add_argument("--gamma", type=finite, default=0.0, help="nonlinearity (0: linear)")
    p.add_argument("--angles", type=int, default=25)
    p.add_argument("--max-curvature", type=finite, default=150.0)
    p.add_argument("--steps", type=int, default=15)


def _check(args):
    from ..config import ConfigError

    def bad(flag, value, valid):
        raise ConfigError(f"{flag} = {value}: {valid}")

    if not args.D:
        E, nu, h = args.isotropic
        if not E > 0:
            bad("--isotropic E", E, "must be > 0 (Pa)")
        if not -1.0 < nu < 0.5:
            bad("--isotropic NU", nu, "must be in (-1, 0.5)")
        if not h > 0:
            bad("--isotropic H", h, "must be > 0 (m)")
    if not args.gamma >= 0:
        bad("--gamma", args.gamma, "must be >= 0 (a stiffening closed form)")
    if args.angles < 1 or args.steps < 1:
        bad("--angles/--steps", (args.angles, args.steps), "must be >= 1")
    if not args.max_curvature > 0:
        bad("--max-curvature", args.max_curvature, "must be > 0 (1/m)")


def run(args) -> int:
    from ..config import ConfigError
    from ..nn.synthetic import isotropic_D, make_dataset

    _check(args)
    if args.D:
        d11, d12, d22, d13, d23, d33 = args.D
        D = np.array([[d11, d12, d13], [d12, d22, d23], [d13, d23, d33]])
    else:
        D = isotropic_D(*args.isotropic)
    if not np.linalg.eigvalsh(D).min() > 0:
        raise ConfigError(f"--D = {args.D}: must be positive definite "
                          f"(smallest eigenvalue {np.linalg.eigvalsh(D).min():.3g} N m)")
    make_dataset(args.out, D, args.gamma, args.angles, args.max_curvature, args.steps)
    return 0
