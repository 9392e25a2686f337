"""fenics-hom energy (not yet implemented)."""


def add_args(p):
    pass


def run(args) -> int:
    raise SystemExit("fenics-hom energy: not implemented yet")
