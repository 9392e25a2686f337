"""fenics-hom energy MODEL_DIR (--curvature K11 K22 TWO_K12 | --strain E11 E22 TWO_E12) [--json]:
the energy density, its gradient (moments of a bending model, stresses of a membrane model)
and Hessian at one Voigt point."""
from __future__ import annotations

import sys

import numpy as np

from ._util import finite, load_model_checked, print_json

# per model kind: its input flag and quantity, the gradient's JSON key, the printout's
# symbols (energy density, gradient) and units (input, gradient, Hessian)
KINDS = {"bending": ("--curvature", "curvature", "moment", ("Phi", "m"), ("1/m", "N", "N m")),
         "membrane": ("--strain", "strain", "stress", ("Psi", "n"), ("", "N/m", "N/m"))}


def add_args(p):
    p.add_argument("model", help="model directory written by fenics-hom train")
    at = p.add_mutually_exclusive_group(required=True)
    at.add_argument("--curvature", nargs=3, type=finite, metavar=("K11", "K22", "TWO_K12"),
                    help="Voigt curvature, 1/m (a bending model)")
    at.add_argument("--strain", nargs=3, type=finite, metavar=("E11", "E22", "TWO_E12"),
                    help="Voigt Green-Lagrange strain (a membrane model)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--strict", action="store_true", help="refuse a point outside the range "
                   "the model was trained on (default: warn)")


def principal_magnitude(kappa) -> float:
    from ..nn.data import principal_curvatures_max

    return float(principal_curvatures_max(kappa))


def run(args) -> int:
    from ..config import ConfigError
    from ..nn.model import evaluate

    model, meta = load_model_checked(args.model)
    kind = meta.get("kind", "bending")
    flag, quantity, gradient, (name, symbol), (unit, gunit, hunit) = KINDS[kind]
    point = args.curvature if args.curvature is not None else args.strain
    given = "--curvature" if args.curvature is not None else "--strain"
    if given != flag:
        raise ConfigError(f"{args.model}: a {kind} model takes {flag}, not {given}")
    # the largest principal value of the training samples' curvatures (or strains)
    kmax = meta["training_range"]["max_principal_curvature"]
    kp = principal_magnitude(point)
    inside = kp <= kmax * (1 + 1e-12)
    if not inside:
        u = f" {unit}" if unit else ""      # strains have none
        msg = (f"{args.model}: {flag} has principal {quantity} {kp:g}{u} outside the trained "
               f"range <= {kmax:g}{u}")
        if args.strict:
            raise ConfigError(msg)
        print(f"fenics-hom energy: warning: {msg}; extrapolating", file=sys.stderr)
    phi, g, H = evaluate(model, np.array(point))
    out = {"energy_density": float(phi[0]), gradient: g[0].tolist(), "hessian": H[0].tolist(),
           quantity: list(point), "in_training_range": bool(inside),
           "variant": meta["variant"], "kind": kind}
    if args.json:
        print_json(out)
    else:
        print(f"{name} = {out['energy_density']:.8e} J/m^2\n{symbol} = {out[gradient]} "
              f"{gunit}\nHessian = {out['hessian']} {hunit}")
    return 0
