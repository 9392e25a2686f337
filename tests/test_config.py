"""Bad cell descriptions stop with an error naming the file, the field and the valid range."""
import numpy as np
import pytest

from fenics_hom.config import ConfigError, load, parse
from fenics_hom.meshes.lattice import PeriodicityError, master_of

from .conftest import plate_dict


@pytest.mark.parametrize("overrides, words", [
    ({"material__poisson_ratio": 0.5}, ["poisson_ratio", "0.5", "-1 < nu < 0.5"]),
    ({"material__poisson_ratio": -1.0}, ["poisson_ratio", "-1 < nu < 0.5"]),
    ({"cell__thickness": -0.001}, ["thickness", "> 0"]),
    ({"cell__size": [0.004, 0.0]}, ["size", "> 0"]),
    ({"material__youngs_modulus": 0.0}, ["youngs_modulus", "> 0"]),
    ({"mesh__size": -1.0}, ["[mesh] size", "> 0"]),
    ({"mesh__element": "hex27"}, ["element", "tet10"]),
    ({"mesh__layers": 3}, ["layers", "even"]),
    ({"material__model": "mooney"}, ["model", "neo-hookean"]),
    ({"cell__colour": "red"}, ["unknown key", "colour"]),
])
def test_bad_input_names_file_field_and_range(overrides, words):
    with pytest.raises(ConfigError) as err:
        parse(plate_dict(**overrides), "bad-cell.toml")
    msg = str(err.value)
    assert "bad-cell.toml" in msg
    for w in words:
        assert w in msg, msg


def test_load_reports_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[cell\n")
    with pytest.raises(ConfigError, match="bad.toml: not valid TOML"):
        load(bad)


def test_shipped_cells_load():
    for name in ("plate", "structured"):
        cfg = load(f"cells/{name}.toml")
        assert cfg.cell.area > 0


def test_structured_defaults_match_reference_lattice():
    # the reference implementation's IH16(0.11) lattice scaled to 1 cm^2:
    # t1 = (0, -10.746) mm, t2 = (9.306, -5.373) mm
    cfg = load("cells/structured.toml")
    t1, t2 = np.array(cfg.cell.lattice) * 1e3
    assert np.allclose(t1, [0.0, -10.746], atol=1e-3)
    assert np.allclose(t2, [9.306, -5.373], atol=1e-3)
    assert cfg.cell.area == pytest.approx(1e-4, rel=1e-12)


def test_non_periodic_points_are_refused():
    lattice = np.array([[1.0, 0.0], [0.0, 1.0]])
    pts = np.array([[0.0, 0.3], [1.0, 0.3], [0.5, 0.5], [0.2, 0.0], [0.2, 1.0]])
    master, shift = master_of(pts, lattice, 1e-9)
    assert master[1] == 0 and master[4] == 3
    pts[1, 1] = 0.31   # far side no longer matches
    with pytest.raises(PeriodicityError, match="not periodic"):
        master_of(pts, lattice, 1e-9)


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d["solver"].update(verbose="false"), ["[solver] verbose", "boolean"]),
    (lambda d: d["solver"].update(max_iterations=2.5), ["max_iterations", "integer"]),
    (lambda d: d["solver"].update(stability=True), ["[solver] stability", "'report'", "'leave'"]),
    (lambda d: d.update(mesh=3), ["[mesh] must be a table"]),
    (lambda d: d.update(cell="plate"), ["[cell] must be a table"]),
    (lambda d: d.update(material=1.0), ["[material] must be a table"]),
    (lambda d: d.update(cell={"type": "structured", "tiling_parameters": [0.1, 0.2]}),
     ["tiling_parameters", "IH16", "1 parameter"]),
])
def test_types_are_checked_not_coerced(mutate, words):
    """A string where a boolean belongs is not True, a float is not truncated to an int, a
    section that is not a table and a wrong parameter count are ConfigErrors (exit 2)."""
    d = plate_dict()
    d["solver"] = {}
    mutate(d)
    with pytest.raises(ConfigError) as err:
        parse(d, "typed.toml")
    for w in ["typed.toml"] + words:
        assert w in str(err.value)
