"""fenics-hom simulate SCENE.toml --out DIR: a macro-scale scene (rectangular sheets, closed-form
or network membrane and bending energies, gravity, pinned edges; or an experiment scene:
paraboloid, compression).  Writes DIR/steps.json and DIR/sheet.xdmf (one time stamp per load
step)."""
from __future__ import annotations

from ._util import print_json, stdout_to_stderr


def add_args(p):
    p.add_argument("scene", help="scene description (TOML, see fenics_hom/macro/scene.py)")
    p.add_argument("--out", required=True, help="directory for steps.json and sheet.xdmf")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.add_argument("-v", "--verbose", action="store_true", help="Newton residuals on stderr")
    p.add_argument("--model", action="append", default=[], metavar="LABEL=DIR",
                   help="compression scenes: add or replace a [models] entry (repeatable)")
    p.add_argument("--membrane-model", metavar="DIR",
                   help="compression scenes: replace [material] membrane_model")
    p.add_argument("--only", nargs="+", metavar="LABEL",
                   help="compression scenes: run only these [models] entries (the others' "
                        "finished cases are still reported)")


def run(args) -> int:
    import json
    from pathlib import Path

    from ..config import ConfigError
    from ..io import atomic_write_text
    from ..macro.scene import load, read_toml
    from ..solve import ConvergenceError

    kind = read_toml(args.scene).get("scene", {}).get("experiment")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if kind in ("paraboloid", "compression"):
        import importlib

        exp = importlib.import_module(f"..experiments.{kind}", __package__)
        extra = {}
        if kind == "compression":
            bad = [m for m in args.model if "=" not in m]
            if bad:
                raise ConfigError(f"{args.scene}: --model {bad[0]!r}: use LABEL=DIR")
            extra = {"models": dict(m.split("=", 1) for m in args.model),
                     "membrane_model": args.membrane_model, "verbose": args.verbose,
                     "only": args.only}
        elif args.model or args.membrane_model or args.only:
            raise ConfigError(f"{args.scene}: --model/--membrane-model/--only are for "
                              f"compression scenes (this scene's experiment: {kind})")
        with stdout_to_stderr(args.json):
            rows = exp.run(args.scene, out, **extra)
        if args.json:
            print_json({"experiment": kind, "rows": rows})
        return 0
    scene = load(args.scene)
    with stdout_to_stderr(args.json):
        from ..macro.output import StepWriter
        from ..macro.sheet import Sheet

        sheet = Sheet(scene, verbose=args.verbose)
        try:
            with StepWriter(sheet, out / "sheet.xdmf") as writer:   # one time stamp per step
                records = sheet.solve(on_step=lambda rec: writer.write(rec["load_factor"]))
        except ConvergenceError as exc:
            print(f"fenics-hom simulate: {exc}")
            if args.json:
                print_json({"error": str(exc), "converged": False})
            return 3
        summary = {"scene": scene.name, "effects": sheet.terms, "dofs": sheet.n_unknowns(),
                   "setup_time_s": sheet.setup_time, "steps": records, "converged": True}
        atomic_write_text(out / "steps.json", json.dumps(summary, indent=1))
    if args.json:
        print_json(summary)
    return 0
