"""fenics-hom symmetrize DATA.h5 --out SYM.h5: a bending sweep made consistent with the cell's
in-plane symmetries (each orbit's lowest branch, group-averaged; fenics_hom.symmetry)."""
from __future__ import annotations

from pathlib import Path

from ._util import finite, input_errors


def add_args(p):
    p.add_argument("data", help="a bending sweep (HDF5) of a cell with in-plane symmetries")
    p.add_argument("--out", required=True, help="the symmetrized dataset (HDF5, same schema)")
    p.add_argument("--operations", nargs="+", default=["mirror", "quarter"],
                   help="generators of the cell's symmetry group: mirror (y -> -y), quarter "
                        "(a quarter turn); default both (a square motif)")
    p.add_argument("--branch-tolerance", type=finite, default=None,
                   help="relative energy above an orbit's lowest up to which images count as "
                        "one branch (default: the largest gap between images before contact)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args) -> int:
    import math

    from ..config import ConfigError
    from ..io import read_dataset, write_dataset
    from ..nn.data import file_hash
    from ..symmetry import GENERATORS, symmetrize
    from ._util import print_json

    src = Path(args.data)
    if not src.is_file():
        raise ConfigError(f"{src}: no such dataset")
    bad = [op for op in args.operations if op not in GENERATORS]
    if bad:
        raise ConfigError(f"--operations {' '.join(bad)}: valid {', '.join(GENERATORS)}")
    tol = args.branch_tolerance
    if tol is not None and not 0.0 <= tol < 1.0:
        raise ConfigError(f"--branch-tolerance = {tol}: must be in [0, 1)")
    with input_errors(src, what="not a sweep dataset"):    # not HDF5, or another layout
        cols, attrs, failures = read_dataset(src)
    if attrs.get("mode", "bending") != "bending":
        raise ConfigError(f"{src}: a {attrs.get('mode')} dataset, not a bending sweep")
    try:
        out, summary = symmetrize(cols, args.operations, tol)
    except ValueError as exc:
        raise ConfigError(f"{src}: {exc}") from exc
    placed = {(round(math.degrees(a), 6), round(k, 9))
              for a, k in zip(out["angle"], out["curvature_magnitude"])}
    left = [f for f in failures
            if (round(math.degrees(f["angle"]), 6), round(f["curvature_magnitude"], 9))
            not in placed]
    summary.update(source=str(src), source_sha256=file_hash(src))
    attrs = {k: v for k, v in attrs.items() if k not in ("schema_version", "units")}
    attrs["symmetrized"] = summary
    write_dataset(args.out, out, attrs, left)
    if args.json:
        print_json(summary)
    else:
        g = summary["image_gaps"]
        print(f"{args.out}: {summary['samples_out']} samples ({summary['filled']} placed where "
              f"a solve had failed) from {summary['samples_in']}; images before contact differ "
              f"by a median {g['contact_free_median']:.2e} (max {g['contact_free_max']:.2e}) of "
              f"the energy, all by up to {g['max']:.2e}; {summary['orbits_with_branches']} "
              f"orbits kept only their lowest branch (tolerance "
              f"{summary['branch_tolerance']:.2e})")
    return 0
