"""fenics-hom report (not yet implemented)."""


def add_args(p):
    pass


def run(args) -> int:
    raise SystemExit("fenics-hom report: not implemented yet")
