"""Shared fixtures: small cells built from dictionaries (no files needed)."""
from __future__ import annotations

import copy

import pytest

PLATE = {
    "cell": {"type": "plate", "size": [0.004, 0.004], "thickness": 0.001},
    "material": {"model": "neo-hookean", "youngs_modulus": 1.0e6, "poisson_ratio": 0.3},
    "mesh": {"element": "tet10", "size": 0.001},
}


def plate_dict(**overrides) -> dict:
    """PLATE with overrides given as section__key=value, e.g. material__poisson_ratio=0.49."""
    d = copy.deepcopy(PLATE)
    for key, val in overrides.items():
        sec, name = key.split("__")
        d.setdefault(sec, {})[name] = val
    return d


@pytest.fixture
def plate_config():
    from fenics_hom.config import parse

    def make(**overrides):
        return parse(plate_dict(**overrides), "test-plate.toml")

    return make
