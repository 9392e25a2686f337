"""fenics-hom synthetic (not yet implemented)."""


def add_args(p):
    pass


def run(args) -> int:
    raise SystemExit("fenics-hom synthetic: not implemented yet")
