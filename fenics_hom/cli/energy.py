"""fenics-hom energy MODEL_DIR --curvature K11 K22 TWO_K12 [--json]: Phi, dPhi/dkappa, Hessian."""
from __future__ import annotations

import sys

import numpy as np

from ._util import print_json


def add_args(p):
    p.add_argument("model", help="model directory written by fenics-hom train")
    p.add_argument("--curvature", nargs=3, type=float, required=True,
                   metavar=("K11", "K22", "TWO_K12"), help="Voigt curvature, 1/m")
    p.add_argument("--json", action="store_true")
    p.add_argument("--strict", action="store_true", help="refuse curvatures outside the range "
                   "the model was trained on (default: warn)")


def principal_magnitude(kappa) -> float:
    from ..nn.data import principal_curvatures_max

    return float(principal_curvatures_max(kappa))


def run(args) -> int:
    from ..config import ConfigError
    from ..nn.model import evaluate
    from ..nn.train import load_model

    model, meta = load_model(args.model)
    kmax = meta["training_range"]["max_principal_curvature"]
    kp = principal_magnitude(args.curvature)
    inside = kp <= kmax * (1 + 1e-12)
    if not inside:
        msg = (f"{args.model}: --curvature has principal curvature {kp:g} 1/m outside the "
               f"trained range |k| <= {kmax:g} 1/m")
        if args.strict:
            raise ConfigError(msg)
        print(f"fenics-hom energy: warning: {msg}; extrapolating", file=sys.stderr)
    phi, m, H = evaluate(model, np.array(args.curvature))
    out = {"energy_density": float(phi[0]), "moment": m[0].tolist(), "hessian": H[0].tolist(),
           "curvature": list(args.curvature), "in_training_range": bool(inside),
           "variant": meta["variant"]}
    if args.json:
        print_json(out)
    else:
        print(f"Phi = {out['energy_density']:.8e} J/m^2\nm = {out['moment']} N\n"
              f"Hessian = {out['hessian']} N m")
    return 0
