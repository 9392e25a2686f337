"""Layered cells against classical laminate theory (isotropic plies, tets).

CLT (plane stress): Q = E/(1 - nu^2) [[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu)/2]] per ply,
A, B, D = sum_k Q_k (dz, d(z^2)/2, d(z^3)/3), z from the laminate's mid-plane.  With the macro
stretch free the in-plane force relaxes to zero and the cell's bending stiffness is
D* = D - B A^-1 B; with F = I it is D.  An unsymmetric laminate (B != 0) tells the two apart.
For uniform bending the exact 3D fields are piecewise quadratic displacements through the
plies, so P2 tets with ply interfaces on element faces reproduce CLT closely.
"""

import numpy as np
import pytest

from fenics_hom.config import parse
from fenics_hom.laminate import probe_stiffness
from fenics_hom.probe import Probe

from .clt import laminate, q_material

PLIES = [(4e-4, 1.0e7, 0.3), (6e-4, 1.0e6, 0.3)]   # bottom stiff, top soft: B != 0


def clt(plies):
    """(A, B, D) of isotropic plies (thickness, E, nu), bottom to top (tests/clt.py)."""
    return laminate([(t, q_material(E, E, nu, E / (2 * (1 + nu)))) for t, E, nu in plies])


@pytest.fixture(scope="module")
def config():
    d = {"cell": {"type": "layered", "size": [0.004, 0.004],
                  "layers": [{"thickness": t, "material": f"m{i}"} for i, (t, _, _) in
                             enumerate(PLIES)]},
         "materials": {f"m{i}": {"model": "saint-venant-kirchhoff", "youngs_modulus": E,
                                 "poisson_ratio": nu} for i, (_, E, nu) in enumerate(PLIES)},
         "mesh": {"element": "tet10", "size": 0.001, "layers_per_ply": 2}}
    return parse(d, "laminate.toml")


def test_unsymmetric_laminate_free_macro_gives_reduced_stiffness(config):
    A, B, D = clt(PLIES)
    Dstar = D - B @ np.linalg.solve(A, B)
    assert np.abs(D - Dstar).max() > 0.05 * np.abs(D).max()   # the relaxation matters here
    Dp = probe_stiffness(Probe(config))
    assert np.allclose(Dp, Dstar, rtol=0, atol=1e-2 * np.abs(Dstar).max())


def test_unsymmetric_laminate_fixed_macro_gives_D(config):
    _, _, D = clt(PLIES)
    Dp = probe_stiffness(Probe(config, fix_macro=True))
    assert np.allclose(Dp, D, rtol=0, atol=1e-2 * np.abs(D).max())


def test_layered_schema_errors():
    from fenics_hom.config import ConfigError

    for key in ("plies", "layers"):         # the name, and the earlier one still read
        with pytest.raises(ConfigError, match=rf"cell.{key}\[0\]\] material"):
            parse({"cell": {"type": "layered", "size": [0.004, 0.004],
                            key: [{"thickness": 1e-3, "material": "nope"}]},
                   "material": {"youngs_modulus": 1e6, "poisson_ratio": 0.3}}, "lam.toml")
    ply = {"thickness": 1e-3, "material": "default"}
    with pytest.raises(ConfigError, match="once"):
        parse({"cell": {"type": "layered", "size": [0.004, 0.004], "plies": [ply],
                        "layers": [ply]},
               "material": {"youngs_modulus": 1e6, "poisson_ratio": 0.3}}, "lam.toml")
    same = [parse({"cell": {"type": "layered", "size": [0.004, 0.004], key: [ply, ply]},
                   "material": {"youngs_modulus": 1e6, "poisson_ratio": 0.3}}).cell
            for key in ("plies", "layers")]
    assert same[0] == same[1] and len(same[0].plies) == 2
    with pytest.raises(ConfigError, match="thickness"):
        parse({"cell": {"type": "layered", "size": [0.004, 0.004],
                        "layers": [{"thickness": -1e-3, "material": "default"}]},
               "material": {"youngs_modulus": 1e6, "poisson_ratio": 0.3}}, "lam.toml")
