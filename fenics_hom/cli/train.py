"""fenics-hom train DATA.h5 --out MODEL_DIR [--variant ...]: fit a neural bending energy."""
from __future__ import annotations


def add_args(p):
    from ..nn.train import VARIANTS

    p.add_argument("data", help="bending sweep (HDF5); a stretch sweep trains the membrane "
                   "energy on (E11, E22, 2 E12) with the membrane stress as gradient target")
    p.add_argument("--out", required=True, help="model directory to write")
    p.add_argument("--variant", choices=VARIANTS, default="moment")
    p.add_argument("--moment-key", choices=("auto", "moment", "moment_conjugate"),
                   default="auto", help="moment targets: the paper's int S z ('moment') or the "
                   "exact conjugate (default when present)")
    p.add_argument("--epochs", type=int, help="epochs at --lr (1000)")
    p.add_argument("--epochs-fine", type=int, help="epochs at --lr-fine (500)")
    p.add_argument("--lr", type=float)
    p.add_argument("--lr-fine", type=float)
    p.add_argument("--batch-size", type=int)
    p.add_argument("--width", type=int)
    p.add_argument("--depth", type=int)
    p.add_argument("--weight-moment", type=float)
    p.add_argument("--weight-third", type=float)
    p.add_argument("--third-points", type=int)
    p.add_argument("--third-units", choices=("reference", "dimensionless"))
    p.add_argument("--validation", type=float)
    p.add_argument("--seed", type=int)
    p.add_argument("--log-every", type=int)
    p.add_argument("--threads", type=int, default=1, help="torch threads (small nets: 1 is fastest)")


def run(args) -> int:
    import torch

    from ..nn.data import load_any
    from ..nn.train import TrainSettings, save, train, with_overrides

    torch.set_num_threads(args.threads)
    s = with_overrides(TrainSettings(), variant=args.variant, epochs=args.epochs,
                       epochs_fine=args.epochs_fine, lr=args.lr, lr_fine=args.lr_fine,
                       batch_size=args.batch_size, width=args.width, depth=args.depth,
                       weight_moment=args.weight_moment, weight_third=args.weight_third,
                       third_points=args.third_points, third_units=args.third_units,
                       validation=args.validation,
                       seed=args.seed, log_every=args.log_every)
    data, kind = load_any(args.data, args.moment_key)
    if kind == "membrane":
        # stretch data: the dimensionless third-order term at 1e-3 by default.  Measured on the
        # structured cell: without it the fit wiggles between the 1 % strain steps (A22 = 3 A11
        # at 2 % stretch, A66 far from (A11 - A12)/2, a macro Newton needing 25+ iterations a
        # step); with it A11 = A22, A66 = (A11 - A12)/2 at rest, validation 0.45 % / 0.77 %.
        s = with_overrides(s, weight_third=args.weight_third if args.weight_third is not None
                           else 1e-3, third_units=args.third_units or "dimensionless",
                           variant="moment" if args.variant == "moment" else args.variant)
    model, hist, summary = train(data, s)
    save(args.out, model, s, data, hist, summary, kind)
    v = summary["validation"]
    print(f"validation: max rel. energy error {v['energy_max']:.3e}, moment {v['moment_max']:.3e}"
          f"; trained in {summary['train_time_s']:.0f} s -> {args.out}")
    return 0
