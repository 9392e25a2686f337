"""fenics-hom train DATA.h5 --out MODEL_DIR [--preset default|paper] [--variant ...]: fit a
neural energy density.  Every flag left out keeps the preset's value (fenics_hom/nn/train.py)."""
from __future__ import annotations

import math
import os

from ._util import finite, input_errors

# flag -> (type, help); the TrainSettings field is the flag's name with '_' for '-'
_OVERRIDES = {
    "epochs": (int, "Adam epochs at --lr"),
    "epochs-fine": (int, "Adam epochs at --lr-fine"),
    "lr": (finite, "Adam learning rate"),
    "lr-fine": (finite, "Adam learning rate of the fine stage"),
    "batch-size": (int, "Adam mini-batch size"),
    "polish-iterations": (int, "full-batch polish after Adam: Jacobians (lm) or loss "
                          "evaluations (lbfgs); 0: none"),
    "polish-points": (int, "fixed regularization points of the polish"),
    "minimax-rounds": (int, "lm: Lawson reweighting rounds after the polish, towards the "
                       "minimax (max-error) fit (default 12); 0: none"),
    "minimax-iterations": (int, "lm: Jacobians per Lawson round"),
    "minimax-step": (finite, "lm: the power of its error by which a Lawson round multiplies "
                     "a sample's weight (0 < p <= 1; default 0.5; 1: Lawson's update)"),
    "minimax-holdout": (finite, "lm: share of the training samples held out of the Lawson "
                        "reweighting, on which the round kept is chosen (0 <= f < 1, default "
                        "0.1; 0: by the training max)"),
    "width": (int, "neurons per hidden layer"),
    "depth": (int, "hidden layers"),
    "weight-moment": (finite, "weight of the moment loss"),
    "weight-third": (finite, "weight of the third-order (as-quadratic-as-possible) loss"),
    "weight-convex": (finite, "weight of the convexity loss (negative Hessian eigenvalues)"),
    "third-points": (int, "random regularization points per Adam step"),
    "validation": (finite, "validation fraction (0 < f < 1)"),
    "seed": (int, "random seed (split, initialization, regularization points)"),
    "log-every": (int, "log and record every N epochs / iterations"),
}


def add_args(p):
    from ..nn.invariants import SQUARES
    from ..nn.train import PRESETS, VARIANTS

    p.add_argument("data", help="bending sweep (HDF5); a stretch sweep trains the membrane "
                   "energy on (E11, E22, 2 E12) with the membrane stress as gradient target")
    p.add_argument("--out", required=True, help="model directory to write")
    p.add_argument("--preset", choices=sorted(PRESETS), default="default",
                   help="'default': dimensionless from the data, Adam + Levenberg-Marquardt "
                   "polish; "
                   "'paper': the authors' protocol (Adam 1000 + 500 epochs, batch 16, raw units)")
    p.add_argument("--variant", choices=VARIANTS, default="moment")
    p.add_argument("--moment-key", choices=("auto", "moment", "moment_conjugate"),
                   default="auto", help="moment targets: the paper's int S z ('moment') or the "
                   "exact conjugate (default when present)")
    for flag, (typ, text) in _OVERRIDES.items():
        p.add_argument(f"--{flag}", type=typ, help=text)
    p.add_argument("--third-units", choices=("reference", "dimensionless"))
    p.add_argument("--parity", choices=("auto", "even", "none"),
                   help="an energy even in the curvature by construction: auto (default: when "
                   "the data are, a cell symmetric about its mid-plane), even, none")
    p.add_argument("--symmetry", choices=("auto", "square", "mirror", "none"),
                   help="inputs invariant under the cell's in-plane symmetries: auto (default: "
                   "those a symmetrized sweep records, fenics-hom symmetrize), square (mirror "
                   "and quarter turn), mirror, none")
    p.add_argument("--kink", type=finite,
                   help="with invariant inputs: round their squares to sqrt(l^2 + kink^2) - "
                   "kink (network input units, >= 0; default 0.02; 0: plain squares), so the "
                   "energy may turn a corner on a mirror line")
    p.add_argument("--squares", choices=SQUARES,
                   help="with a kink: rounded (default) replaces each even invariant by its "
                   "rounded square, both gives the network the square and the rounded one")
    p.add_argument("--convex", choices=("icnn", "none"),
                   help="icnn: an input-convex network, a positive semi-definite Hessian "
                   "everywhere by construction (not with --parity even); none: the plain MLP")
    p.add_argument("--polish", choices=("lm", "lbfgs"),
                   help="polish method: Levenberg-Marquardt (default) or L-BFGS")
    p.add_argument("--threads", type=int, default=None,
                   help="threads of the polish's dense algebra (J J^T, Cholesky); the rest "
                   "runs on one (small nets: one is fastest).  Default: the cores this "
                   "process may run on (give 1 when other jobs share them)")


def _check(s, data_path):
    from ..config import ConfigError

    positive = ("batch_size", "width", "depth", "third_points", "polish_points", "log_every",
                "minimax_iterations")
    for name in positive:
        if getattr(s, name) < 1:
            raise ConfigError(f"{data_path}: --{name.replace('_', '-')} = {getattr(s, name)}: "
                              "must be >= 1")
    for name in ("epochs", "epochs_fine", "polish_iterations", "minimax_rounds"):
        if getattr(s, name) < 0:
            raise ConfigError(f"{data_path}: --{name.replace('_', '-')} must be >= 0")
    if s.epochs + s.epochs_fine + s.polish_iterations == 0:
        raise ConfigError(f"{data_path}: no training (epochs and polish iterations all 0)")
    if not 0 <= s.minimax_holdout < 1:
        raise ConfigError(f"{data_path}: --minimax-holdout = {s.minimax_holdout}: must be in "
                          "[0, 1)")
    if not 0 < s.validation < 1:
        raise ConfigError(f"{data_path}: --validation = {s.validation}: must be in (0, 1)")
    for name in ("weight_moment", "weight_third", "weight_convex", "lr", "lr_fine"):
        if not getattr(s, name) >= 0:
            raise ConfigError(f"{data_path}: --{name.replace('_', '-')} must be >= 0")


def settings(args, kind: str):
    """The TrainSettings `fenics-hom train` runs with these arguments on a dataset of this
    kind ("bending" or "membrane"): the preset, the flags given, and the stretch data's own
    third-order term."""
    from ..nn.train import preset, with_overrides

    overrides = {flag.replace("-", "_"): getattr(args, flag.replace("-", "_"))
                 for flag in _OVERRIDES}
    s = preset(args.preset, variant=args.variant, third_units=args.third_units,
               polish=args.polish, parity=args.parity, convex=args.convex,
               symmetry=args.symmetry, kink=args.kink, squares=args.squares, **overrides)
    if kind == "membrane" and args.weight_third is None:
        # stretch data: a stiffer third-order term on all four derivatives (measured on the
        # structured cell's sweep: at the bending default, 1e-7 on the transverse pair, the fit
        # wiggles between the 1 % strain steps, third-order loss 2e3, energy loss 2e-3)
        s = with_overrides(s, weight_third=1e-3, third_terms="all")
    return s


def run(args) -> int:

    from ..config import ConfigError
    from ..nn.data import is_even, load_any
    from ..nn.model import one_thread
    from ..nn.train import save, train

    one_thread()
    if args.threads is None:        # the cores this process may use (affinity, cgroup cpuset)
        args.threads = len(os.sched_getaffinity(0))
    if args.threads < 1:
        raise ConfigError(f"{args.data}: --threads = {args.threads}: must be >= 1")
    if args.kink is not None and not args.kink >= 0:
        raise ConfigError(f"{args.data}: --kink = {args.kink}: must be >= 0")
    if args.minimax_step is not None and not 0 < args.minimax_step <= 1:
        raise ConfigError(f"{args.data}: --minimax-step = {args.minimax_step}: must be in "
                          "(0, 1]")
    s = settings(args, "bending")
    _check(s, args.data)
    if s.convex == "icnn" and s.parity == "even":
        raise ConfigError(f"{args.data}: --convex icnn with --parity even: an input-convex "
                          "network takes the curvature itself, not its even monomials")
    explicit = s.symmetry in ("square", "mirror")
    if s.convex == "icnn" and explicit:
        raise ConfigError(f"{args.data}: --convex icnn with --symmetry {s.symmetry}: an "
                          "input-convex network takes the curvature itself, not invariants")
    with input_errors(args.data):
        data, kind = load_any(args.data, args.moment_key)
    if explicit and (s.parity == "even" or (s.parity == "auto" and kind == "bending"
                                             and is_even(data))):
        raise ConfigError(f"{args.data}: --symmetry {s.symmetry} with an even network (the "
                          "data are even in the curvature, or --parity even): the invariants "
                          "of the combined group are not built; give --parity none")
    if kind == "membrane" and s.variant == "nhylc":
        # N-HYLC (Feng et al. 2024, the paper's Sec. 3) fits finite-difference slopes along
        # uniaxial bending rays; a stretch sweep's rays are not those (its fit came out NaN)
        raise ConfigError(f"{args.data}: --variant nhylc is a baseline for bending sweeps; a "
                          "stretch sweep trains with moment, energy-only or no-third-order")
    s = settings(args, kind)
    model, hist, summary = train(data, s, threads=args.threads)
    v = summary["validation"]
    if not all(math.isfinite(v[k]) for k in ("energy_max", "moment_max")):
        from ..solve import ConvergenceError

        # exit 3, nothing written: a network that is NaN somewhere is no model
        raise ConvergenceError(f"{args.data}: training gave non-finite validation errors "
                               f"(energy {v['energy_max']}, moment {v['moment_max']}); no "
                               f"model written to {args.out}", [])
    _save_whole(args.out, lambda d: save(d, model, s, data, hist, summary, kind))
    print(f"validation: max rel. energy error {v['energy_max']:.3e}, moment {v['moment_max']:.3e}"
          f"; trained in {summary['train_time_s']:.0f} s -> {args.out}")
    return 0


def _save_whole(out, write) -> None:
    """write(dir) into a fresh directory beside `out`, then its files moved into `out` one by
    one (each os.replace atomic), model.json last and the old one removed first: a killed
    training leaves the previous model, the new one, or a directory without model.json (which
    load_model refuses by name), never new weights under an old model.json.  Other files in
    `out` (a log, a report) stay."""
    import shutil
    from pathlib import Path

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.writing-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        write(tmp)
    except BaseException:       # a failed or interrupted write: the old model stays as it was
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    out.mkdir(exist_ok=True)
    (out / "model.json").unlink(missing_ok=True)
    names = sorted(f.name for f in tmp.iterdir() if f.name != "model.json") + ["model.json"]
    for name in names:
        os.replace(tmp / name, out / name)
    tmp.rmdir()
