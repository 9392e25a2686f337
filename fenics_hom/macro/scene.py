"""Scenes: a macro-scale experiment as a TOML file (frozen dataclasses, validated on load).

Schema (keys not listed are refused; SI units)::

    [scene]
    name = "strip"
    effects = ["bending", "gravity"]     # subset of EFFECTS; only these are assembled
    [geometry]
    shape = "rectangle"                  # a [0, Lx] x [0, Ly] sheet
    size = [0.1, 0.01]                   # m
    mesh_size = 0.005                    # target edge length, m
    quadrature_degree = 4                # of the energy (a network is evaluated at its
                                         # points: 2 takes 3 per triangle, 4 takes 6)
    [material]                           # closed-form isotropic sheet (plane-stress SVK) ...
    thickness = 0.0005                   # m
    youngs_modulus = 1.0e6               # Pa
    poisson_ratio = 0.0
    density = 1000.0                     # kg/m^3 (gravity)
    # ... or trained energies (then youngs_modulus may be left out if both are networks):
    # bending_model = "models/structured-moment"
    # membrane_model = "models/structured-membrane"   (a stretch-sweep model)
    # membrane_coupling = false          # true: the membrane network at eps - C kappa, C the
                                         # bending sweep's relaxed strain (macro/energy.py);
                                         # "relaxed": at eps - g(kappa), g fitted to that
                                         # strain itself (nn/coupling.py)
    [boundary]
    pinned = ["left", "right"]           # edges with u = 0 (free rotation: simply supported)
    pinned_span = 0.0107                 # m: only this much of each pinned edge, centred on
                                         # the edge's midpoint, is held (default: all of it;
                                         # paper Fig. 7 holds the central tile of each end)
    pinned_depth = 0.0107                # m: hold a footprint, not a line: every point within
                                         # this distance of the edge (and within the span),
                                         # through the thickness, moves with the edge; both
                                         # models then clamp the same area (paper Fig. 7 fixes
                                         # the central tile).  Default: the edge line only
    [load]
    gravity = [0.0, 0.0, -9.81]          # m/s^2, ramped over the steps
    compression = 0.0                    # m: the left and right edges move together by this
                                         # (each by half; they are held at z = 0, u2 = 0)
    imperfection = 0.0                   # m: amplitude of a sin(pi x / Lx) bump in the first
                                         # guess (the way past the first bifurcation)
    perturbation = 0.0                   # Pa: a lateral pressure q sin(pi x / Lx), held at
                                         # every step: makes the bifurcation imperfect, so the
                                         # flat state is no equilibrium Newton can land on
    steps = 4
    [solver]
    rtol = 1e-9
    max_iterations = 25
    min_step = 0.01                      # smallest load-step fraction before giving up
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..config import ConfigError, TableChecks

EFFECTS = ("membrane", "bending", "gravity")
EDGES = ("left", "right", "bottom", "top")


@dataclass(frozen=True)
class SheetMaterial:
    thickness: float
    youngs_modulus: float | None      # None: every declared energy is a network
    poisson_ratio: float
    density: float = 0.0
    bending_model: str | None = None
    membrane_model: str | None = None
    # a laminate's closed-form stiffnesses (A, B, D), Voigt 3x3 each in (e11, e22, 2 e12) and
    # (k11, k22, 2 k12): replaces the isotropic membrane and bending energies (set by the
    # compression experiment's "laminate:CELL.toml" models, not by a scene's [material])
    laminate: tuple | None = None
    # the membrane network evaluated at eps - C kappa (True; C the bending sweep's relaxed
    # strain map, nn.data.relaxed_strain_map: membrane-bending coupling to first order) or at
    # eps - g(kappa) ("relaxed"; g fitted to the relaxed strain itself, nn/coupling.py)
    membrane_coupling: bool | str = False


@dataclass(frozen=True)
class Scene:
    name: str
    effects: tuple[str, ...]
    size: tuple[float, float]
    mesh_size: float
    material: SheetMaterial
    pinned: tuple[str, ...] = ()
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    steps: int = 1
    rtol: float = 1e-9
    max_iterations: int = 25
    min_step: float = 0.01
    source: str = "<memory>"
    compression: float = 0.0
    imperfection: float = 0.0
    perturbation: float = 0.0
    pinned_span: float | None = None
    pinned_depth: float | None = None   # m: the held footprint's depth (None: the edge line)
    quadrature_degree: int = 4          # of the sheet's energy (its network's sample points)


def _keys(src, sec, t, allowed):
    TableChecks(src).keys(sec, t, set(allowed))


def _num(src, sec, t, key, default=None, lo=None, hi=None, required=False):
    return TableChecks(src).number(sec, t, key, default, lo=lo, hi=hi, required=required)


def parse(d: dict, source: str = "<memory>", *, bending_network: bool = False) -> Scene:
    """bending_network: the bending energy will be a network given elsewhere (the compression
    experiment's [models]), so a closed-form modulus is not needed for it."""
    _keys(source, "top level", d, {"scene", "geometry", "material", "boundary", "load",
                                   "solver"})
    s = d.get("scene", {})
    _keys(source, "scene", s, {"name", "effects", "experiment"})
    if s.get("experiment", "sheet") != "sheet":
        raise ConfigError(f"{source}: [scene] experiment = {s['experiment']!r}: this loader "
                          "reads 'sheet' scenes ('paraboloid', 'compression': "
                          "fenics_hom.experiments)")
    effects = s.get("effects")
    if not isinstance(effects, list) or not effects or any(e not in EFFECTS for e in effects):
        raise ConfigError(f"{source}: [scene] effects = {effects!r}: must be a non-empty list "
                          f"from {list(EFFECTS)}")
    g = d.get("geometry", {})
    _keys(source, "geometry", g, {"shape", "size", "mesh_size", "quadrature_degree"})
    if g.get("shape", "rectangle") != "rectangle":
        raise ConfigError(f"{source}: [geometry] shape = {g.get('shape')!r}: must be "
                          "'rectangle'")
    size = g.get("size")
    if (not isinstance(size, list) or len(size) != 2
            or not all(isinstance(x, (int, float)) and x > 0 for x in size)):
        raise ConfigError(f"{source}: [geometry] size = {size!r}: must be [Lx, Ly] > 0 (m)")
    h = _num(source, "geometry", g, "mesh_size", required=True, lo=0.0)
    qd = g.get("quadrature_degree", 4)
    if isinstance(qd, bool) or not isinstance(qd, int) or not 1 <= qd <= 8:
        raise ConfigError(f"{source}: [geometry] quadrature_degree = {qd!r}: must be an "
                          "integer in [1, 8]")
    m = d.get("material", {})
    _keys(source, "material", m, {"thickness", "youngs_modulus", "poisson_ratio", "density",
                                  "bending_model", "membrane_model", "membrane_coupling"})
    networks_only = (("membrane" not in effects or m.get("membrane_model"))
                     and ("bending" not in effects or m.get("bending_model") or bending_network))
    mat = SheetMaterial(_num(source, "material", m, "thickness", required=True, lo=0.0),
                        _num(source, "material", m, "youngs_modulus", None, lo=0.0,
                             required=not networks_only),
                        _num(source, "material", m, "poisson_ratio", 0.0, lo=-1.0, hi=0.5),
                        _num(source, "material", m, "density", 0.0, lo=-1e-300),
                        m.get("bending_model"), m.get("membrane_model"),
                        membrane_coupling=_coupling(source, m))
    for key, eff in (("bending_model", "bending"), ("membrane_model", "membrane")):
        model = getattr(mat, key)
        if model is not None and eff not in effects:
            raise ConfigError(f"{source}: [material] {key} given but '{eff}' is not in "
                              "[scene] effects")
        if model is not None:
            check_model_dir(f"{source}: [material] {key}", model, eff)
    if mat.membrane_coupling and not (mat.membrane_model and (mat.bending_model
                                                              or bending_network)):
        raise ConfigError(f"{source}: [material] membrane_coupling needs both a "
                          "membrane_model and a bending network (it shifts the one by the "
                          "other's relaxed strain)")
    if "gravity" in effects and mat.density <= 0:
        raise ConfigError(f"{source}: [material] density must be > 0 (kg/m^3) for the "
                          "'gravity' effect")
    b = d.get("boundary", {})
    _keys(source, "boundary", b, {"pinned", "pinned_span", "pinned_depth"})
    pinned = b.get("pinned", [])
    if any(e not in EDGES for e in pinned):
        raise ConfigError(f"{source}: [boundary] pinned = {pinned!r}: edges from {list(EDGES)}")
    span = (None if "pinned_span" not in b else
            _num(source, "boundary", b, "pinned_span", lo=1e-300, hi=float(max(size))))
    # a footprint reaching half across the sheet would meet the opposite end's
    across = [float(size[0] if e in ("left", "right") else size[1]) for e in pinned]
    depth = (None if "pinned_depth" not in b else
             _num(source, "boundary", b, "pinned_depth", lo=1e-300,
                  hi=0.5 * min(across or [0.0])))
    ld = d.get("load", {})
    _keys(source, "load", ld, {"gravity", "steps", "compression", "imperfection",
                               "perturbation"})
    comp = _num(source, "load", ld, "compression", 0.0, lo=-1e-300, hi=float(size[0]))
    imp = _num(source, "load", ld, "imperfection", 0.0)
    pert = _num(source, "load", ld, "perturbation", 0.0)
    if comp > 0 and not {"left", "right"} <= set(pinned):
        raise ConfigError(f"{source}: [load] compression needs [boundary] pinned to include "
                          "'left' and 'right' (the edges that move)")
    g = ld.get("gravity", [0.0, 0.0, -9.81])
    if not (isinstance(g, list) and len(g) == 3 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in g)):
        raise ConfigError(f"{source}: [load] gravity = {g!r}: must be [gx, gy, gz] (m/s^2)")
    grav = (float(g[0]), float(g[1]), float(g[2]))
    steps = TableChecks(source).integer("load", ld, "steps", 1, lo=1)
    sv = d.get("solver", {})
    _keys(source, "solver", sv, {"rtol", "max_iterations", "min_step"})
    return Scene(str(s.get("name", Path(source).stem)), tuple(effects),
                 (float(size[0]), float(size[1])), h, mat, tuple(pinned), grav, steps,
                 _num(source, "solver", sv, "rtol", 1e-9, lo=0.0, hi=1.0),
                 TableChecks(source).integer("solver", sv, "max_iterations", 25, lo=1),
                 _num(source, "solver", sv, "min_step", 0.01, lo=0.0, hi=1.0 + 1e-12),
                 source, compression=comp, imperfection=imp, perturbation=pert,
                 pinned_span=span, pinned_depth=depth, quadrature_degree=qd)


def _coupling(source, m) -> bool | str:
    v = m.get("membrane_coupling", False)
    if isinstance(v, bool) or v == "relaxed":
        return v
    raise ConfigError(f"{source}: [material] membrane_coupling = {v!r}: must be false, true "
                      "(linear, eps - C kappa) or \"relaxed\" (eps - g(kappa))")


def check_model_dir(where: str, model, kind: str) -> None:
    """`model` names a directory written by `fenics-hom train` holding a `kind` energy
    (bending or membrane); `where` (the file and the key) starts every message."""
    import json

    f = Path(model) / "model.json"
    if not f.exists():
        raise ConfigError(f"{where} = {model!r}: no model.json there (a directory written by "
                          "`fenics-hom train`)")
    try:
        got = json.loads(f.read_text()).get("kind", "bending")
    except ValueError as exc:
        raise ConfigError(f"{where}: {f}: {exc}") from None
    if got != kind:
        sweep = "stretch" if kind == "membrane" else "bending"
        raise ConfigError(f"{where} = {model!r} is a {got} model; it takes a {kind} model "
                          f"(trained on a {sweep} sweep)")


def read_toml(path) -> dict:
    """A scene file's tables; a missing or malformed file is a ConfigError naming it."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def load(path) -> Scene:
    return parse(read_toml(path), str(path))
