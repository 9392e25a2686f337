"""fenics-hom train (not yet implemented)."""


def add_args(p):
    pass


def run(args) -> int:
    raise SystemExit("fenics-hom train: not implemented yet")
