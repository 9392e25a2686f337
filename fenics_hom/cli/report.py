"""fenics-hom report MODEL_DIR DATA.h5 [--out DIR]: Table-1 errors, plots, stability."""
from __future__ import annotations


def add_args(p):
    p.add_argument("model", help="model directory written by fenics-hom train")
    p.add_argument("data", help="bending sweep (HDF5)")
    p.add_argument("--out", help="report directory (default MODEL_DIR/report)")


def run(args) -> int:
    from pathlib import Path

    from ..nn.data import load_bending
    from ..nn.model import one_thread
    from ..nn.report import write_report
    from ..nn.train import load_model

    one_thread()
    model, meta = load_model(args.model)
    data = load_bending(args.data, meta["data"]["moment_key"])
    out = Path(args.out or Path(args.model) / "report")
    rep = write_report(out, model, meta, data)
    v = rep["validation"]
    print(f"validation ({v['n']} samples): max rel. energy error {100 * v['energy_max']:.3f} %, "
          f"moment {100 * v['moment_max']:.3f} % -> {out / 'report.md'}")
    return 0
