"""fenics-hom simulate SCENE.toml --out DIR: a macro-scale scene (groundwork: rectangular sheets,
closed-form or network bending energy, membrane, gravity, pinned edges)."""
from __future__ import annotations

from ._util import print_json, stdout_to_stderr


def add_args(p):
    p.add_argument("scene", help="scene description (TOML, see fenics_hom/macro/scene.py)")
    p.add_argument("--out", required=True, help="directory for steps.json and sheet.xdmf")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.add_argument("-v", "--verbose", action="store_true", help="Newton residuals on stderr")


def run(args) -> int:
    import json
    from pathlib import Path

    from ..macro.scene import load
    from ..solve import ConvergenceError

    from ..macro.scene import read_toml

    kind = read_toml(args.scene).get("scene", {}).get("experiment")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if kind in ("paraboloid", "compression"):
        import importlib

        exp = importlib.import_module(f"..experiments.{kind}", __package__)
        with stdout_to_stderr(args.json):
            rows = exp.run(args.scene, out)
        if args.json:
            print_json({"experiment": kind, "rows": rows})
        return 0
    scene = load(args.scene)
    with stdout_to_stderr(args.json):
        from dolfinx import fem, io

        from ..macro.sheet import Sheet

        sheet = Sheet(scene, verbose=args.verbose)
        try:
            records = sheet.solve()
        except ConvergenceError as exc:
            print(f"fenics-hom simulate: {exc}")
            if args.json:
                print_json({"error": str(exc), "converged": False})
            return 3
        summary = {"scene": scene.name, "effects": sheet.terms, "dofs": len(sheet.free),
                   "setup_time_s": sheet.setup_time, "steps": records, "converged": True}
        (out / "steps.json").write_text(json.dumps(summary, indent=1))
        V1 = fem.functionspace(sheet.mesh, ("Lagrange", 1, (3,)))
        u1 = fem.Function(V1, name="u")
        u1.interpolate(sheet.u)
        with io.XDMFFile(sheet.mesh.comm, str(out / "sheet.xdmf"), "w") as f:
            f.write_mesh(sheet.mesh)
            f.write_function(u1, 1.0)
    if args.json:
        print_json(summary)
    return 0
