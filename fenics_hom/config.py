"""Cell descriptions: a frozen dataclass schema loaded from TOML and validated.

Every value is SI (m, Pa, rad). Errors name the file, the field and the valid range, e.g.
``plate.toml: [material] poisson_ratio = 0.5: must satisfy -1 < nu < 0.5``.

Schema (keys not listed here are refused)::

    [cell]
    type = "plate" | "structured" | "layered" | "shell"
    size = [Lx, Ly]            # plate: periodic lengths (m); or lattice = [[t1x, t1y], [t2x, t2y]]
    thickness = 0.001          # plate: m
    base = "name"              # material where no region applies (default: [material])
    [[cell.regions]]           # plate: polygons (m) in cell coordinates, later ones win
    material = "name"
    polygon = [[x, y], ...]
    # structured only (defaults: the paper's thick structured sheet)
    tiling = 16                # isohedral type (tactile)
    tiling_parameters = [0.11]
    area = 1.0e-4              # m^2, area of the periodic parallelogram
    wall_width = 0.001         # m
    height = 0.004             # m (the sheet's thickness)

    # shell: as plate (size or lattice, thickness, base, regions), meshed with [mesh]
    # element = "kirchhoff" (Kirchhoff-Love shell, forms/shell.py); isotropic
    # saint-venant-kirchhoff materials (plane stress)

    # layered only: plies bottom to top (thickness m, material name); size or lattice as plate
    # ([[cell.layers]], the earlier name, is still read; [mesh] layers are element layers)
    [[cell.plies]]
    thickness = 0.0003
    material = "face"

    [material]                 # or [materials.NAME] for several
    model = "neo-hookean" | "saint-venant-kirchhoff"
    youngs_modulus = 1.0e6     # Pa, > 0
    poisson_ratio = 0.3        # -1 < nu < 0.5
    # or an orthotropic material (forms/materials.py: orthotropic Saint Venant-Kirchhoff)
    model = "orthotropic"
    youngs_moduli = [E1, E2, E3]          # Pa; axes 1, 2 in-plane, 3 the sheet normal
    poisson_ratios = [nu12, nu13, nu23]   # nu_ij = -eps_j / eps_i under sigma_i
    shear_moduli = [G12, G13, G23]        # Pa; optional, default Huber's estimate
                                          # G_ij = sqrt(E_i E_j) / (2 (1 + sqrt(nu_ij nu_ji)))
    angle = 0.0                           # rad, material axis 1 measured from x

    # rods: a planar network of elastic rods (forms/rods.py), size or lattice as plate
    [[cell.rods]]              # a rod through these points (m), straight between them; points
    points = [[x0, y0], [x1, y1]]   # shared by rods (modulo the lattice) are rigid joints
    material = "name"          # optional (default: base)
    [cell.cross_section]
    radius = 0.001             # circular (m); or semi_axes = [a, b]: a in the sheet's plane,
                               # b along its normal (the sheet's thickness is 2 b)
    shear = "cowper"           # shear stiffness k G A with Cowper's k (default), or
                               # "unshearable": the Kirchhoff (discrete elastic rods) limit
    # rod materials: youngs_modulus, poisson_ratio; model omitted or "linear" (the linear rod
    # law in the material strains of a geometrically exact rod)

    [mesh]
    element = "tet10" | "tet4" | "prism18" | "prism6"   # P2/P1 tets, P2/P1 wedges
              | "rod"              # rod cells: P2 Simo-Reissner rod elements
              | "kirchhoff"        # shell cells: P2 triangles, C0 interior penalty
    penalty = 10.0             # kirchhoff: interior-penalty factor alpha (> 0)
    size = 0.0005              # largest in-plane edge length (rods: segment length), m
                               # (gmsh MeshSizeMax; features
                               # and gmsh's boundary sizing may refine further: see the
                               # mesh statistics, mean_edge_2d)
    layers = 4                 # element layers through the thickness (even; default from size)
    quadrature_degree = 2      # of the energy and of the moments
    layers_per_ply = 2         # layered cells: element layers per ply

    [solver]
    rtol = 1e-8                # residual relative to the load's own reference residual
    max_iterations = 30
    verbose = false
    linear = "frozen"          # "lu": refactor every Newton step; "reuse": the last factor
                               # preconditions GMRES; "frozen": modified Newton
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

import numpy as np


class ConfigError(ValueError):
    """Invalid cell description; the message names file, field and valid range."""


STABILITY = ("off", "report", "leave")
MATERIAL_MODELS = ("neo-hookean", "saint-venant-kirchhoff", "orthotropic", "linear")
CELL_TYPES = ("plate", "structured", "layered", "shell", "rods", "scaled")
ELEMENTS = {"tet10": ("tetrahedron", 2), "tet4": ("tetrahedron", 1),
            "prism18": ("prism", 2), "prism6": ("prism", 1), "kirchhoff": ("triangle", 2),
            "rod": ("interval", 2)}
SHEAR_MODELS = ("cowper", "unshearable")


@dataclass(frozen=True)
class Material:
    name: str
    model: str
    youngs_modulus: float = 0.0     # isotropic models
    poisson_ratio: float = 0.0
    youngs_moduli: tuple[float, ...] = ()    # orthotropic: E1, E2, E3
    poisson_ratios: tuple[float, ...] = ()   # nu12, nu13, nu23
    shear_moduli: tuple[float, ...] = ()     # G12, G13, G23 (defaulted when not given)
    angle: float = 0.0                       # rad, axis 1 from x

    @property
    def orthotropic(self) -> bool:
        return self.model == "orthotropic"

    @property
    def lame(self) -> tuple[float, float]:
        """(lambda, mu) of the 3D isotropic material."""
        from .forms.elastic import lame

        return lame(self.youngs_modulus, self.poisson_ratio)

    @property
    def stiffness(self) -> np.ndarray:
        """6x6 Voigt stiffness (11, 22, 33, 23, 13, 12; engineering shears) in the material
        axes: the inverse of the orthotropic compliance; the isotropic one for other models."""
        if not self.orthotropic:
            E, nu = self.youngs_modulus, self.poisson_ratio
            Es: tuple[float, ...] = (E, E, E)
            nus: tuple[float, ...] = (nu, nu, nu)
            G: tuple[float, ...] = (E / (2 * (1 + nu)),) * 3
        else:
            Es, nus, G = self.youngs_moduli, self.poisson_ratios, self.shear_moduli
        return orthotropic_stiffness(Es, nus, G)


def orthotropic_compliance_normal(Es, nus) -> np.ndarray:
    """3x3 normal block of the compliance: S_ii = 1/E_i, S_ij = -nu_ij / E_i (symmetric since
    nu_ji = nu_ij E_j / E_i).  nus = (nu12, nu13, nu23)."""
    (E1, E2, E3), (n12, n13, n23) = Es, nus
    return np.array([[1 / E1, -n12 / E1, -n13 / E1],
                     [-n12 / E1, 1 / E2, -n23 / E2],
                     [-n13 / E1, -n23 / E2, 1 / E3]])


def orthotropic_stiffness(Es, nus, Gs) -> np.ndarray:
    C = np.zeros((6, 6))
    C[:3, :3] = np.linalg.inv(orthotropic_compliance_normal(Es, nus))
    G12, G13, G23 = Gs
    C[3, 3], C[4, 4], C[5, 5] = G23, G13, G12
    return C


def huber_shear_moduli(Es, nus) -> tuple[float, ...]:
    """Huber's estimate G_ij = sqrt(E_i E_j) / (2 (1 + sqrt(nu_ij nu_ji))), nu_ji = nu_ij E_j/E_i;
    exact for an isotropic material.  Order (G12, G13, G23)."""
    out = []
    for i, j, nu in ((0, 1, nus[0]), (0, 2, nus[1]), (1, 2, nus[2])):
        nu_ji = nu * Es[j] / Es[i]
        out.append(math.sqrt(Es[i] * Es[j]) / (2 * (1 + math.sqrt(max(nu * nu_ji, 0.0)))))
    return tuple(out)


@dataclass(frozen=True)
class Region:
    material: str
    polygon: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class Ply:
    thickness: float
    material: str


@dataclass(frozen=True)
class Rod:
    points: tuple[tuple[float, float], ...]
    material: str


@dataclass(frozen=True)
class CrossSection:
    """Elliptical (a = b: circular) section of a rod; a in the sheet's plane, b normal."""
    semi_axes: tuple[float, float]
    shear: str = "cowper"


@dataclass(frozen=True)
class Scales:
    """One box-shaped scale per cell on top of a substrate layer (mid-plane z = 0)."""
    substrate_thickness: float
    size: tuple[float, float]        # footprint (m), centred in the cell
    height: float                    # m, above the substrate
    material: str


@dataclass(frozen=True)
class Contact:
    """IPC barrier between scales (fenics_hom/contact.py)."""
    dhat: float          # m, activation distance of the barrier
    stiffness: float     # Pa/m: barrier energy = stiffness * sum of b(d^2, dhat^2) (m^4)


@dataclass(frozen=True)
class Cell:
    type: str
    lattice: tuple[tuple[float, float], tuple[float, float]]
    thickness: float
    base: str
    regions: tuple[Region, ...] = ()
    tiling: int = 16
    tiling_parameters: tuple[float, ...] = (0.11,)
    wall_width: float = 1.0e-3
    plies: tuple[Ply, ...] = ()      # layered cells, bottom to top
    rods: tuple[Rod, ...] = ()       # rod cells
    section: CrossSection | None = None
    scales: "Scales | None" = None    # scaled cells

    @property
    def area(self) -> float:
        (a, b), (c, d) = self.lattice
        return abs(a * d - b * c)


@dataclass(frozen=True)
class Mesh:
    element: str = "tet10"
    size: float = 5.0e-4
    layers: int = 0          # 0: derived from size
    quadrature_degree: int = 2
    layers_per_ply: int = 2  # layered cells
    penalty: float = 10.0    # kirchhoff shells: interior-penalty factor

    @property
    def degree(self) -> int:
        return ELEMENTS[self.element][1]

    @property
    def cell_shape(self) -> str:
        return ELEMENTS[self.element][0]


@dataclass(frozen=True)
class Solver:
    rtol: float = 1e-8
    max_iterations: int = 30
    verbose: bool = False
    linear: str = "frozen"   # "lu": factor each Newton step; "reuse": old factor preconditions
    # GMRES; "frozen": modified Newton, refactoring when the residual contracts slowly (fastest)
    # stability of converged states (stability.py): "off"; "report": count the reduced
    # Hessian's negative eigenvalues (one more factorization per solve); "leave": also push
    # a saddle along its unstable mode and descend to a minimum
    stability: str = "off"


@dataclass(frozen=True)
class CellConfig:
    cell: Cell
    materials: dict[str, Material]
    mesh: Mesh = field(default_factory=Mesh)
    solver: Solver = field(default_factory=Solver)
    source: str = "<memory>"
    contact: Contact | None = None   # a declared effect: None assembles nothing of it

    def with_updates(self, **sections) -> "CellConfig":
        """A copy with some sections replaced (e.g. mesh=Mesh(size=...)) for studies."""
        return dataclasses.replace(self, **sections)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


# --------------------------------------------------------------------------- validation helpers
class TableChecks:
    """Checks of one input file's TOML tables: each refusal a ConfigError naming the file
    (`source`), the section, the key, the value and the valid range.  Used by the cell
    files here and by the scene files (macro/scene.py, experiments/)."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, section: str, key: str, value, rule: str) -> NoReturn:
        raise ConfigError(f"{self.source}: [{section}] {key} = {value!r}: {rule}")

    def keys(self, section: str, table: dict, allowed: set[str]):
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise ConfigError(f"{self.source}: [{section}] unknown key(s) {unknown}; "
                              f"allowed: {sorted(allowed)}")

    def number(self, section, table, key, default=None, *, lo=None, hi=None, lo_open=True,
               hi_open=True, required=False):
        if key not in table:
            if required:
                raise ConfigError(f"{self.source}: [{section}] {key} is required")
            return default
        v = table[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.fail(section, key, v, "must be a finite number")
        v = float(v)
        if lo is not None and (v <= lo if lo_open else v < lo):
            self.fail(section, key, v, f"must be {'>' if lo_open else '>='} {lo}")
        if hi is not None and (v >= hi if hi_open else v > hi):
            self.fail(section, key, v, f"must be {'<' if hi_open else '<='} {hi}")
        return v

    def integer(self, section, table, key, default, *, lo=None, hi=None):
        """An int (a float such as 2.5 is refused, not truncated)."""
        v = table.get(key, default)
        valid = ("must be an integer" + (f" in [{lo}, {hi}]" if lo is not None and hi is not None
                                         else f" >= {lo}" if lo is not None
                                         else f" <= {hi}" if hi is not None else ""))
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(section, key, v, valid)
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            self.fail(section, key, v, valid)
        return v

    def boolean(self, section, table, key, default):
        v = table.get(key, default)
        if not isinstance(v, bool):
            self.fail(section, key, v, "must be true or false (a TOML boolean, not a string)")
        return v

    def table(self, section, data, key):
        """A sub-table (default empty); anything else is refused by name."""
        v = data.get(key, {})
        if not isinstance(v, dict):
            raise ConfigError(f"{self.source}: [{section}] must be a table, got {v!r}")
        return v

    def choice(self, section, table, key, choices, default=None):
        v = table.get(key, default)
        if v not in choices:
            self.fail(section, key, v, f"must be one of {list(choices)}")
        return v


def _triple(ctx, section, t, key, required=True):
    v = t.get(key)
    if v is None:
        if required:
            raise ConfigError(f"{ctx.source}: [{section}] {key} is required (a list of 3 numbers)")
        return None
    if (not isinstance(v, list) or len(v) != 3 or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            for x in v)):
        ctx.fail(section, key, v, "must be a list of 3 finite numbers")
    return tuple(float(x) for x in v)


def _orthotropic(ctx: TableChecks, name: str, section: str, t: dict) -> Material:
    ctx.keys(section, t, {"model", "youngs_moduli", "poisson_ratios", "shear_moduli", "angle"})
    Es = _triple(ctx, section, t, "youngs_moduli")
    if min(Es) <= 0:
        ctx.fail(section, "youngs_moduli", list(Es), "all must be > 0 (Pa)")
    nus = _triple(ctx, section, t, "poisson_ratios")
    # positive definite compliance <=> |nu_ij| < sqrt(E_i / E_j) and det > 0
    for (i, j), nu, lab in (((0, 1), nus[0], "nu12"), ((0, 2), nus[1], "nu13"),
                            ((1, 2), nus[2], "nu23")):
        bound = math.sqrt(Es[i] / Es[j])
        if not abs(nu) < bound:
            ctx.fail(section, "poisson_ratios", list(nus),
                     f"{lab} = {nu:g} must satisfy |{lab}| < sqrt(E{i + 1}/E{j + 1}) = {bound:g}")
    S = orthotropic_compliance_normal(Es, nus)
    if np.linalg.eigvalsh(S).min() <= 0:
        ctx.fail(section, "poisson_ratios", list(nus), "the compliance must be positive "
                 "definite: 1 - nu12 nu21 - nu13 nu31 - nu23 nu32 - 2 nu21 nu32 nu13 > 0")
    Gs = _triple(ctx, section, t, "shear_moduli", required=False)
    if Gs is None:
        Gs = huber_shear_moduli(Es, nus)
    elif min(Gs) <= 0:
        ctx.fail(section, "shear_moduli", list(Gs), "all must be > 0 (Pa)")
    angle = ctx.number(section, t, "angle", 0.0)
    return Material(name, "orthotropic", youngs_moduli=Es, poisson_ratios=nus,
                    shear_moduli=tuple(Gs), angle=angle)


def _material(ctx: TableChecks, name: str, section: str, t: dict, rods: bool = False) -> Material:
    if not isinstance(t, dict):
        raise ConfigError(f"{ctx.source}: [{section}] must be a table, got {t!r}")
    model = ctx.choice(section, t, "model", MATERIAL_MODELS, "linear" if rods else "neo-hookean")
    if rods != (model == "linear"):
        ctx.fail(section, "model", model, 'rod cells take the linear rod law (omit model, or '
                 '"linear"), and "linear" is for rod cells only')
    if model == "orthotropic":
        return _orthotropic(ctx, name, section, t)
    ctx.keys(section, t, {"model", "youngs_modulus", "poisson_ratio"})
    E = ctx.number(section, t, "youngs_modulus", lo=0.0, required=True)
    nu = t.get("poisson_ratio")
    if nu is None:
        raise ConfigError(f"{ctx.source}: [{section}] poisson_ratio is required")
    if isinstance(nu, bool) or not isinstance(nu, (int, float)) or not (-1.0 < nu < 0.5):
        ctx.fail(section, "poisson_ratio", nu, "must satisfy -1 < nu < 0.5")
    return Material(name, model, E, float(nu))


def _pair(ctx, section, key, v):
    if (not isinstance(v, list) or len(v) != 2
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
        ctx.fail(section, key, v, "must be a pair of numbers")
    return float(v[0]), float(v[1])


def parse(data: dict, source: str = "<memory>") -> CellConfig:
    """A cell file's tables -> CellConfig; every bad value a ConfigError naming the file, the
    field and its valid range."""
    ctx = TableChecks(source)
    ctx.keys("top level", data, {"cell", "material", "materials", "mesh", "solver", "contact"})
    if "cell" not in data:
        raise ConfigError(f"{source}: [cell] section is required")
    c = ctx.table("cell", data, "cell")
    materials = _materials(ctx, data, rods=c.get("type") == "rods")
    cell = _cell(ctx, c, materials)
    mesh = _mesh(ctx, ctx.table("mesh", data, "mesh"), cell, materials)
    solver = _solver(ctx, ctx.table("solver", data, "solver"))
    contact = _contact(ctx, data.get("contact"), cell, materials)
    return CellConfig(cell, materials, mesh, solver, source, contact)


def _materials(ctx: TableChecks, data: dict, rods: bool) -> dict[str, Material]:
    materials: dict[str, Material] = {}
    if "material" in data:
        materials["default"] = _material(ctx, "default", "material", data["material"], rods)
    for name, t in ctx.table("materials", data, "materials").items():
        materials[name] = _material(ctx, name, f"materials.{name}", t, rods)
    if not materials:
        raise ConfigError(f"{ctx.source}: no [material] or [materials.NAME] section")
    return materials


# [cell] keys besides type and base, per cell type ("tiled": the isohedral tilings)
_CELL_KEYS = {
    "layered": {"size", "lattice", "plies", "layers"},
    "rods": {"size", "lattice", "rods", "cross_section"},
    "scaled": {"size", "lattice", "substrate_thickness", "scale_size", "scale_height",
               "scale_material"},
    "plate": {"size", "lattice", "thickness", "regions"},
    "shell": {"size", "lattice", "thickness", "regions"},
    "tiled": {"tiling", "tiling_parameters", "area", "wall_width", "height", "regions"},
}


def _cell(ctx: TableChecks, c: dict, materials: dict) -> Cell:
    ctype = ctx.choice("cell", c, "type", CELL_TYPES)
    ctx.keys("cell", c, {"type", "base"} | _CELL_KEYS.get(ctype, _CELL_KEYS["tiled"]))
    if ctype not in _CELL_KEYS:
        lattice, thickness, extra = _tiled(ctx, c)
    else:
        lattice = _lattice(ctx, c)
        if ctype == "rods":
            extra = _rods(ctx, c, materials, lattice)
            thickness = 2.0 * extra["section"].semi_axes[1]
        elif ctype == "scaled":
            extra = {"scales": _scales(ctx, c, materials, lattice)}
            thickness = extra["scales"].substrate_thickness + extra["scales"].height
        elif ctype == "layered":
            plies = _plies(ctx, c, materials)
            thickness = sum(p.thickness for p in plies)
            extra = {"plies": plies}
            c = {**c, "base": c.get("base", plies[0].material)}
        else:
            thickness = ctx.number("cell", c, "thickness", lo=0.0, required=True)
            extra = {}
    base = c.get("base", "default")
    if base not in materials:
        ctx.fail("cell", "base", base, f"must name a material: {sorted(materials)}")
    cell = Cell(type=ctype, lattice=lattice, thickness=thickness, base=base,
                regions=_regions(ctx, c, materials), **extra)
    if cell.area <= 0:
        ctx.fail("cell", "lattice", lattice, "lattice vectors must span a non-zero area")
    return cell


def _lattice(ctx: TableChecks, c: dict):
    if ("size" in c) == ("lattice" in c):
        raise ConfigError(f"{ctx.source}: [cell] give exactly one of size = [Lx, Ly] or lattice")
    if "size" in c:
        lx, ly = _pair(ctx, "cell", "size", c["size"])
        if lx <= 0 or ly <= 0:
            ctx.fail("cell", "size", c["size"], "both lengths must be > 0 (m)")
        return ((lx, 0.0), (0.0, ly))
    lat = c["lattice"]
    if not isinstance(lat, list) or len(lat) != 2:
        ctx.fail("cell", "lattice", lat, "must be [[t1x, t1y], [t2x, t2y]] (m)")
    return (_pair(ctx, "cell", "lattice", lat[0]), _pair(ctx, "cell", "lattice", lat[1]))


def _plies(ctx: TableChecks, c: dict, materials: dict) -> tuple[Ply, ...]:
    if "plies" in c and "layers" in c:
        raise ConfigError(f"{ctx.source}: [cell] give the plies once, as [[cell.plies]] "
                          "([[cell.layers]] is the earlier name of the same tables)")
    key = "layers" if "layers" in c else "plies"
    tables = c.get(key)
    if not isinstance(tables, list) or not tables:
        raise ConfigError(f"{ctx.source}: [cell] a layered cell needs [[cell.plies]] tables "
                          "(bottom to top) with thickness and material")
    plies = []
    for i, ply in enumerate(tables):
        sec = f"cell.{key}[{i}]"
        ctx.keys(sec, ply, {"thickness", "material"})
        t = ctx.number(sec, ply, "thickness", lo=0.0, required=True)
        if ply.get("material") not in materials:
            ctx.fail(sec, "material", ply.get("material"),
                     f"must name a material: {sorted(materials)}")
        plies.append(Ply(t, ply["material"]))
    return tuple(plies)


def _tiled(ctx: TableChecks, c: dict):
    """(lattice, height, extra Cell fields) of a structured sheet on an isohedral tiling."""
    tiling = ctx.integer("cell", c, "tiling", 16, lo=1, hi=93)
    params = c.get("tiling_parameters", [0.11])
    if not isinstance(params, list) or not all(
            isinstance(p, (int, float)) and not isinstance(p, bool) for p in params):
        ctx.fail("cell", "tiling_parameters", params, "must be a list of numbers")
    area = ctx.number("cell", c, "area", 1.0e-4, lo=0.0)
    wall = ctx.number("cell", c, "wall_width", 1.0e-3, lo=0.0)
    height = ctx.number("cell", c, "height", 4.0e-3, lo=0.0)
    from .meshes.tiling import tiling_lattice  # light: tactile only
    try:
        lattice = tiling_lattice(tiling, tuple(float(p) for p in params), area)
    except (ValueError, IndexError) as exc:
        ctx.fail("cell", "tiling_parameters", params,
                 f"not valid for isohedral tiling {tiling} ({exc})")
    if wall >= 0.5 * math.sqrt(area):
        ctx.fail("cell", "wall_width", wall, f"must be < {0.5 * math.sqrt(area):g} m "
                 "(half the cell's length scale)")
    return lattice, height, dict(tiling=tiling, tiling_parameters=tuple(float(p) for p in params),
                                 wall_width=wall)


def _regions(ctx: TableChecks, c: dict, materials: dict) -> tuple[Region, ...]:
    regions = []
    for i, r in enumerate(c.get("regions", [])):
        sec = f"cell.regions[{i}]"
        ctx.keys(sec, r, {"material", "polygon"})
        if r.get("material") not in materials:
            ctx.fail(sec, "material", r.get("material"),
                     f"must name a material: {sorted(materials)}")
        poly = r.get("polygon")
        if not isinstance(poly, list) or len(poly) < 3:
            ctx.fail(sec, "polygon", poly, "must list at least 3 [x, y] points (m)")
        regions.append(Region(r["material"], tuple(_pair(ctx, sec, "polygon", p) for p in poly)))
    return tuple(regions)


def _mesh(ctx: TableChecks, m: dict, cell: Cell, materials: dict) -> Mesh:
    ctx.keys("mesh", m, {"element", "size", "layers", "quadrature_degree", "layers_per_ply",
                         "penalty"})
    ctype = cell.type
    element = ctx.choice("mesh", m, "element", tuple(ELEMENTS),
                         {"shell": "kirchhoff", "rods": "rod"}.get(ctype, "tet10"))
    for kind, elem in (("shell", "kirchhoff"), ("rods", "rod")):
        if (ctype == kind) != (element == elem):
            ctx.fail("mesh", "element", element, f'{kind} cells need element = "{elem}", and '
                     f'"{elem}" needs [cell] type = "{kind}"')
    if ctype == "shell":
        for name, mat in materials.items():
            if mat.model != "saint-venant-kirchhoff":
                ctx.fail(f"materials.{name}", "model", mat.model, 'shell cells support '
                         '"saint-venant-kirchhoff" (isotropic, plane stress) only')
    size = ctx.number("mesh", m, "size", 5.0e-4, lo=0.0)
    if size > math.sqrt(cell.area):
        ctx.fail("mesh", "size", size, f"must be <= the cell's size {math.sqrt(cell.area):g} m")
    layers = m.get("layers", 0)
    if isinstance(layers, bool) or not isinstance(layers, int) or layers < 0:
        ctx.fail("mesh", "layers", layers, "must be an integer >= 1 (0: derived from size)")
    if layers % 2:
        ctx.fail("mesh", "layers", layers, "must be even, so that nodes lie on the mid-surface")
    qd = m.get("quadrature_degree", 2)
    if isinstance(qd, bool) or not isinstance(qd, int) or not 1 <= qd <= 10:
        ctx.fail("mesh", "quadrature_degree", qd, "must be an integer in [1, 10]")
    lpp = m.get("layers_per_ply", 2)
    if isinstance(lpp, bool) or not isinstance(lpp, int) or lpp < 1:
        ctx.fail("mesh", "layers_per_ply", lpp, "must be an integer >= 1")
    penalty = ctx.number("mesh", m, "penalty", 10.0, lo=0.0)
    return Mesh(element, size, layers, qd, lpp, penalty)


def _solver(ctx: TableChecks, s: dict) -> Solver:
    ctx.keys("solver", s, {"rtol", "max_iterations", "verbose", "linear", "stability"})
    return Solver(rtol=ctx.number("solver", s, "rtol", 1e-8, lo=0.0, hi=1.0),
                  max_iterations=ctx.integer("solver", s, "max_iterations", 30, lo=1),
                  verbose=ctx.boolean("solver", s, "verbose", False),
                  linear=ctx.choice("solver", s, "linear", ("lu", "reuse", "frozen"), "frozen"),
                  stability=ctx.choice("solver", s, "stability", STABILITY, "off"))


def _rods(ctx: TableChecks, c: dict, materials: dict, lattice) -> dict:
    """[[cell.rods]] and [cell.cross_section] of a rod cell (geometry checked when meshed)."""
    table = c.get("rods")
    if not isinstance(table, list) or not table:
        raise ConfigError(f"{ctx.source}: [cell] a rod cell needs [[cell.rods]] tables, each "
                          "with points = [[x0, y0], [x1, y1], ...] (m)")
    base = c.get("base", "default")
    rods = []
    for i, r in enumerate(table):
        sec = f"cell.rods[{i}]"
        if not isinstance(r, dict):
            raise ConfigError(f"{ctx.source}: [{sec}] must be a table with points")
        ctx.keys(sec, r, {"points", "material"})
        pts = r.get("points")
        if not isinstance(pts, list) or len(pts) < 2:
            ctx.fail(sec, "points", pts, "must list at least 2 [x, y] points (m)")
        points = tuple(_pair(ctx, sec, "points", p) for p in pts)
        if not all(math.isfinite(x) for p in points for x in p):
            ctx.fail(sec, "points", list(points), "must be finite")
        mat = r.get("material", base)
        if mat not in materials:
            ctx.fail(sec, "material", mat, f"must name a material: {sorted(materials)}")
        rods.append(Rod(points, mat))
    cs = c.get("cross_section")
    if not isinstance(cs, dict):
        raise ConfigError(f"{ctx.source}: [cell.cross_section] is required for rod cells: "
                          "radius = r or semi_axes = [a, b] (m)")
    ctx.keys("cell.cross_section", cs, {"radius", "semi_axes", "shear"})
    if ("radius" in cs) == ("semi_axes" in cs):
        raise ConfigError(f"{ctx.source}: [cell.cross_section] give exactly one of radius or "
                          "semi_axes = [a, b]")
    if "radius" in cs:
        r = ctx.number("cell.cross_section", cs, "radius", lo=0.0, required=True)
        axes = (r, r)
    else:
        axes = _pair(ctx, "cell.cross_section", "semi_axes", cs["semi_axes"])
        if min(axes) <= 0:
            ctx.fail("cell.cross_section", "semi_axes", list(axes), "both must be > 0 (m)")
    shear = ctx.choice("cell.cross_section", cs, "shear", SHEAR_MODELS, "cowper")
    span = min(math.hypot(*lattice[0]), math.hypot(*lattice[1]))
    if 2 * max(axes) >= span:
        ctx.fail("cell.cross_section", "semi_axes" if "semi_axes" in cs else "radius",
                 cs.get("semi_axes", cs.get("radius")),
                 f"the section's width must be < the shorter lattice vector {span:g} m")
    return {"rods": tuple(rods), "section": CrossSection(axes, shear)}


def _scales(ctx: TableChecks, c: dict, materials: dict, lattice) -> Scales:
    t = ctx.number("cell", c, "substrate_thickness", lo=0.0, required=True)
    h = ctx.number("cell", c, "scale_height", lo=0.0, required=True)
    if "scale_size" not in c:
        raise ConfigError(f"{ctx.source}: [cell] scale_size = [ax, ay] (m) is required")
    ax, ay = _pair(ctx, "cell", "scale_size", c["scale_size"])
    (l1x, l1y), (l2x, l2y) = lattice
    if l1y != 0.0 or l2x != 0.0:
        ctx.fail("cell", "lattice", [list(lattice[0]), list(lattice[1])],
                 "scaled cells take a rectangular cell (size = [Lx, Ly])")
    if not (0 < ax < l1x and 0 < ay < l2y):
        ctx.fail("cell", "scale_size", [ax, ay], f"must satisfy 0 < ax < {l1x:g} and "
                 f"0 < ay < {l2y:g} m (a gap to the neighbouring scales)")
    mat = c.get("scale_material")
    if not isinstance(mat, str) or mat not in materials:
        ctx.fail("cell", "scale_material", mat, f"must name a material: {sorted(materials)}")
    return Scales(t, (ax, ay), h, mat)


def _contact(ctx: TableChecks, t, cell: Cell, materials: dict) -> Contact | None:
    """[contact] (declared effect): defaults scaled to the geometry, dhat a tenth of the
    smallest gap between scales, stiffness E_substrate / dhat (Pa/m: IPC's barrier is in
    squared distances, m^4).  Measured on tests/test_contact.py's cell: with it the closing ray
    converges to 150 1/m in 5-10 Newton iterations a sample, distances staying near 0.8 dhat;
    1e-5 of it let distances fall to 1e-9 m and Newton crawl."""
    if t is None:
        return None
    if not isinstance(t, dict):
        raise ConfigError(f"{ctx.source}: [contact] must be a table (dhat, stiffness)")
    if cell.scales is None:
        raise ConfigError(f"{ctx.source}: [contact] is for scaled cells (type = \"scaled\"): "
                          "contact acts between scales")
    ctx.keys("contact", t, {"dhat", "stiffness"})
    (l1x, _), (_, l2y) = cell.lattice
    gap = min(l1x - cell.scales.size[0], l2y - cell.scales.size[1])
    dhat = ctx.number("contact", t, "dhat", 0.1 * gap, lo=0.0, hi=gap)
    mat = materials[cell.base]
    E = mat.youngs_modulus if not mat.orthotropic else min(mat.youngs_moduli)
    return Contact(dhat, ctx.number("contact", t, "stiffness", E / dhat, lo=0.0))


def load(path: str | Path) -> CellConfig:
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return parse(data, str(path))
