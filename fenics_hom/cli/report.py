"""fenics-hom report MODEL_DIR DATA.h5 [--out DIR]: Table-1 errors, plots, stability."""
from __future__ import annotations


def add_args(p):
    p.add_argument("model", help="model directory written by fenics-hom train")
    p.add_argument("data", help="bending sweep (HDF5)")
    p.add_argument("--out", help="report directory (default MODEL_DIR/report)")


def run(args) -> int:
    import sys
    from pathlib import Path

    from ..nn.model import one_thread
    from ..nn.report import write_report
    from ._util import load_bending_checked, load_model_checked

    one_thread()
    model, meta = load_model_checked(args.model)
    data = load_bending_checked(args.data, meta["data"]["moment_key"])
    if data.sha256 != meta["data"]["sha256"]:
        print(f"fenics-hom report: note: {args.data} is not the sweep {args.model} was trained "
              f"on ({meta['data'].get('path')}): its errors are over all of its samples",
              file=sys.stderr)
    out = Path(args.out or Path(args.model) / "report")
    rep = write_report(out, model, meta, data)
    v = rep["validation"]
    print(f"validation ({v['n']} samples): max rel. energy error {100 * v['energy_max']:.3f} %, "
          f"moment {100 * v['moment_max']:.3f} % -> {out / 'report.md'}")
    return 0
