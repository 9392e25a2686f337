"""UFL forms of the cell models.  Every model module has ``build_cell(cell_mesh, config)``
returning a ``solid.CellForms`` (energy, residual, Hessian, moments, output): the probe
drives any of them the same way."""

MODELS = {"plate": "solid", "structured": "solid", "layered": "solid", "shell": "shell",
          "rods": "rods", "scaled": "solid"}


def build_cell(cell_mesh, config):
    """The forms of the cell model of ``config.cell.type``."""
    from importlib import import_module

    return import_module(f"{__name__}.{MODELS[config.cell.type]}").build_cell(cell_mesh, config)
