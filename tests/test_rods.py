"""Rod network cells (forms/rods.py) against slender-rod theory and energy-moment consistency.

Closed form (straight rods, small curvature): a straight rod of direction t on the bent sheet
follows a geodesic of the mapped plane, with normal curvature t.kappa.t and geodesic torsion
d1.kappa.t (d1 = e3 x t), so the cell's energy density is

    psi = (1/A) sum_rods l/2 [B (t.kappa.t)^2 + beta (d1.kappa.t)^2],

B = E pi a b^3/4, beta = G pi a^3 b^3/(a^2 + b^2) (circular: E pi r^4/4, G pi r^4/2).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

E, NU = 2.0e6, 0.4
G = E / (2 * (1 + NU))


def rods_dict(rods, lattice, section=None, size=0.001, **extra):
    d = {"cell": {"type": "rods", "lattice": lattice, "rods": [{"points": p} for p in rods],
                  "cross_section": section or {"radius": 5e-4}},
         "material": {"youngs_modulus": E, "poisson_ratio": NU},
         "mesh": {"size": size}}
    for key, val in extra.items():
        sec, name = key.split("__")
        d.setdefault(sec, {})[name] = val
    return d


def probe(d, **kw):
    from fenics_hom.config import parse
    from fenics_hom.probe import Probe

    return Probe(parse(d, "rods-test.toml"), **kw)


def closed_form(rods, lattice, a, b, kappa_voigt):
    """psi and d psi / d kappa (Voigt: conjugate to k11, k22, 2 k12) of straight rods."""
    B = E * math.pi * a * b**3 / 4
    beta = G * math.pi * a**3 * b**3 / (a**2 + b**2)
    k11, k22, k12 = kappa_voigt[0], kappa_voigt[1], 0.5 * kappa_voigt[2]
    K = np.array([[k11, k12], [k12, k22]])
    area = abs(np.linalg.det(np.array(lattice)))
    psi, grad = 0.0, np.zeros(3)
    for pts in rods:
        pts = np.asarray(pts, float)
        for p, q in zip(pts[:-1], pts[1:]):
            L = np.linalg.norm(q - p)
            t = (q - p) / L
            d1 = np.array([-t[1], t[0]])
            kn, tg = t @ K @ t, d1 @ K @ t
            psi += L / area * 0.5 * (B * kn**2 + beta * tg**2)
            dkn = np.array([t[0]**2, t[1]**2, t[0] * t[1]])
            dtg = np.array([d1[0] * t[0], d1[1] * t[1], 0.5 * (d1[0] * t[1] + d1[1] * t[0])])
            grad += L / area * (B * kn * dkn + beta * tg * dtg)
    return psi, grad


L = 0.01
SQUARE = [[L, 0.0], [0.0, L]]
CROSS = [[[0.0, 0.5 * L], [0.5 * L, 0.5 * L], [L, 0.5 * L]],
         [[0.5 * L, 0.0], [0.5 * L, 0.5 * L], [0.5 * L, L]]]
# an oblique lattice (60 degrees) with rods along both lattice vectors, meeting at the corner
OBLIQUE = [[L, 0.0], [0.5 * L, 0.5 * math.sqrt(3) * L]]
OBLIQUE_RODS = [[[0.0, 0.0], [L, 0.0]], [[0.0, 0.0], [0.5 * L, 0.5 * math.sqrt(3) * L]]]


@pytest.mark.parametrize("rods, lattice, section", [
    (CROSS, SQUARE, {"radius": 5e-4}),
    (CROSS, SQUARE, {"semi_axes": [8e-4, 4e-4]}),
    (OBLIQUE_RODS, OBLIQUE, {"radius": 5e-4}),
    (OBLIQUE_RODS, OBLIQUE, {"semi_axes": [4e-4, 7e-4]}),
])
def test_straight_grids_match_slender_rod_theory(rods, lattice, section):
    from fenics_hom.probe import voigt_curvature

    p = probe(rods_dict(rods, lattice, section))
    a, b = section.get("semi_axes", [section.get("radius")] * 2)
    k = 0.2
    for theta in (0.0, 0.4, 1.1, 2.3):
        r = p.bend(k, theta)
        psi, grad = closed_form(rods, lattice, a, b, voigt_curvature(k, theta))
        assert r.energy_density == pytest.approx(psi, rel=1e-2)
        scale = np.abs(grad).max()
        for got in (r.moment, r.moment_conjugate):
            assert np.abs(np.array(got) - grad).max() < 1e-2 * scale, (theta, got, grad)


def test_single_rod_per_cell_is_exact():
    """One rod along x per cell of height Ly: D11 = B / Ly, and psi = beta k12^2 / (2 Ly), so
    m12 (conjugate to 2 k12) = beta k12 / (2 Ly); nothing
    else couples (D22 = D12 = 0).  The macro F is held (fix_macro): parallel rods do not
    resist a macro stretch across them (a mechanism, refused as a singular Hessian)."""
    Ly = 0.004
    r = 5e-4
    cell = rods_dict([[[0.0, 0.0], [L, 0.0]]], [[L, 0.0], [0.0, Ly]], {"radius": r})
    p = probe(cell, fix_macro=True)
    B, beta = E * math.pi * r**4 / 4, G * math.pi * r**4 / 2
    k = 1e-3
    res = p.bend(k, 0.0)
    assert res.moment[0] == pytest.approx(B / Ly * k, rel=1e-6)
    assert res.energy_density == pytest.approx(0.5 * B / Ly * k**2, rel=1e-6)
    res = p.bend(k, math.pi / 4)             # k12 = k / 2, k11 = k22 = k / 2
    assert res.moment[2] == pytest.approx(beta / Ly * (k / 2) / 2, rel=1e-6)
    assert res.moment[0] == pytest.approx(B / Ly * k / 2, rel=1e-6)
    assert abs(res.moment[1]) < 1e-9 * res.moment[0]
    from fenics_hom.solve import ConvergenceError

    with pytest.raises(ConvergenceError, match="singular"):
        probe(cell).bend(k, 0.3)


# a skewed honeycomb: rods meet at three-rod joints at 20-degree inclined walls
def honeycomb(wall=0.004, h=0.005, angle=math.radians(20.0)):
    c, s = wall * math.cos(angle), wall * math.sin(angle)
    W, H = 2 * c, 2 * (s + h)
    rods = [[[0.0, s], [0.0, s + h]], [[0.0, s + h], [c, 2 * s + h]],
            [[W, s + h], [c, 2 * s + h]], [[c, 2 * s + h], [c, H]],
            [[0.0, s], [c, 0.0]], [[W, s], [c, 0.0]]]
    return rods, [[W, 0.0], [0.0, H]]


def test_energy_moment_consistency_by_finite_differences():
    """moment_conjugate . d kappa/dk = d psi/dk (and its theta part) on a network with
    bending-dominated joints, at a moderate and a large curvature."""
    from fenics_hom.probe import voigt_curvature

    rods, lat = honeycomb()
    p = probe(rods_dict(rods, lat, {"radius": 4e-4}, size=0.001))
    for k, theta in ((20.0, 0.3), (120.0, 1.0)):
        r0 = p.bend(k, theta)
        x0 = p.state()
        hk, ht = 1e-4 * k, 1e-4
        ep = p.bend(k + hk, theta, x0).energy_density
        em = p.bend(k - hk, theta, x0).energy_density
        dk = (ep - em) / (2 * hk)
        tp = p.bend(k, theta + ht, x0).energy_density
        tm = p.bend(k, theta - ht, x0).energy_density
        dt = (tp - tm) / (2 * ht)
        c = np.array(r0.moment_conjugate)
        dkap_dk = voigt_curvature(1.0, theta)
        dkap_dt = (voigt_curvature(k, theta + 1e-7) - voigt_curvature(k, theta - 1e-7)) / 2e-7
        assert c @ dkap_dk == pytest.approx(dk, rel=1e-4)
        assert r0.dpsi_dk == pytest.approx(dk, rel=1e-4)
        assert c @ dkap_dt == pytest.approx(dt, rel=1e-4, abs=1e-6 * abs(dk) * k)


def test_paper_moment_matches_conjugate_at_small_curvature():
    """Eq. 10-12 from the section's curvature and twist equals d psi/d kappa to O(k)."""
    rods, lat = honeycomb()
    p = probe(rods_dict(rods, lat, {"semi_axes": [5e-4, 3e-4]}))
    r = p.bend(0.5, 0.7)
    m, c = np.array(r.moment), np.array(r.moment_conjugate)
    assert np.abs(m - c).max() < 1e-3 * np.abs(c).max()


def test_convergence_with_segment_length():
    """The honeycomb's energy converges as the segments shrink (P2 rods: the error falls
    at least fourfold per halving)."""
    rods, lat = honeycomb()
    es = []
    for size in (0.004, 0.002, 0.001, 0.0005):
        p = probe(rods_dict(rods, lat, {"radius": 4e-4}, size=size))
        es.append(p.bend(60.0, 0.5).energy_density)
    err = [abs(e - es[-1]) for e in es[:-1]]
    assert err[1] < err[0] / 4 and err[1] < 1e-3 * es[-1]


def test_unshearable_limit_is_stiffer_by_the_shear_compliance():
    """Kirchhoff rods (no shear) store more energy than Cosserat rods at the same curvature,
    by the shear compliance ~ (r / l)^2 between joints: 0 < ratio - 1 < 10 (r / l)^2."""
    rods, lat = honeycomb()
    sec = {"radius": 4e-4}
    e1 = probe(rods_dict(rods, lat, sec)).bend(1.0, 0.5).energy_density
    e2 = probe(rods_dict(rods, lat, {**sec, "shear": "unshearable"})).bend(1.0, 0.5).energy_density
    assert 0.0 < e2 / e1 - 1.0 < 10 * (4e-4 / 0.004) ** 2


@pytest.mark.parametrize("k", [0.0, 1e-9])
def test_zero_and_tiny_curvature(k):
    rods, lat = honeycomb()
    r = probe(rods_dict(rods, lat)).bend(k, 0.3)
    assert np.isfinite(r.energy_density) and np.all(np.isfinite(r.moment))
    assert r.energy_density <= 1e-12 * max(k, 1e-300) ** 2 * 1e12 + 1e-30
    if k:
        # linear regime: psi / k^2 equals the small-curvature stiffness
        r1 = probe(rods_dict(rods, lat)).bend(1e-3, 0.3)
        assert r.energy_density / k**2 == pytest.approx(r1.energy_density / 1e-6, rel=1e-5)


def test_range_end_and_slender_rods_converge():
    """150 1/m on the honeycomb (about 1.5 rad of bending across a cell), and rods a thousand
    times thinner than the cell: converged, finite."""
    rods, lat = honeycomb()
    r = probe(rods_dict(rods, lat, {"radius": 4e-4})).bend(150.0, 0.8)
    assert r.relative_residual < 1e-8 and np.isfinite(r.energy_density)
    thin = probe(rods_dict(rods, lat, {"radius": 4e-6}))
    r = thin.bend(150.0, 0.8)
    assert r.relative_residual < 1e-8
    B = E * math.pi * 4e-6**4 / 4
    assert 0 < r.energy_density < 10 * B * 150.0**2 * 0.03 / (lat[0][0] * lat[1][1])


def test_many_rods_at_one_joint():
    """Six rods meeting at the cell's centre, plus the sides: the joint is rigid (closed form
    of straight rods holds through it)."""
    from fenics_hom.probe import voigt_curvature

    c = [0.5 * L, 0.5 * L]
    rods = [[[0.0, 0.5 * L], c], [c, [L, 0.5 * L]], [[0.5 * L, 0.0], c], [c, [0.5 * L, L]],
            [[0.0, 0.0], c], [c, [L, L]]]
    p = probe(rods_dict(rods, SQUARE, {"radius": 3e-4}))
    r = p.bend(0.1, 0.6)
    psi, grad = closed_form(rods, SQUARE, 3e-4, 3e-4, voigt_curvature(0.1, 0.6))
    assert r.energy_density == pytest.approx(psi, rel=1e-2)


def test_in_plane_buckling_converges_or_fails_clearly():
    """A stretch probe compressing a square grid past its rods' Euler load: a converged state
    (buckled or not) or a ConvergenceError, never NaN."""
    from fenics_hom.solve import ConvergenceError

    p = probe(rods_dict(CROSS, SQUARE, {"radius": 2e-4}), fix_macro=True)
    for h in (-0.001, -0.01, -0.05):
        try:
            r = p.stretch(np.array([h, 0.0, 0.0]))
        except ConvergenceError as exc:
            assert "Newton" in str(exc) or "linear" in str(exc)
            continue
        assert np.isfinite(r.energy_density) and r.relative_residual < 1e-8


@pytest.mark.parametrize("change, field", [
    (lambda d: d["cell"]["rods"].append({"points": [[0.0, 0.002], [L, 0.002]]}), "touch"),
    (lambda d: d["cell"]["rods"].append({"points": [[0.0, 0.0], [2 * L, 0.0]]}), "outside"),
    (lambda d: d["cell"].pop("cross_section"), "cross_section"),
    (lambda d: d["material"].update(model="neo-hookean"), "model"),
    (lambda d: d["mesh"].update(element="tet10"), "element"),
    (lambda d: d["cell"]["cross_section"].update(radius=0.006), "radius"),
])
def test_bad_rod_cells_are_refused(change, field):
    from fenics_hom.config import ConfigError, parse
    from fenics_hom.meshing import build_cell_mesh

    d = rods_dict(CROSS, SQUARE)
    change(d)
    with pytest.raises(ConfigError, match=field):
        build_cell_mesh(parse(d, "bad-rods.toml"))


ROD_TOML = """
[cell]
type = "rods"
size = [0.01, 0.01]
[[cell.rods]]
points = [[0.0, 0.005], [0.005, 0.005], [0.01, 0.005]]
[[cell.rods]]
points = [[0.005, 0.0], [0.005, 0.005], [0.005, 0.01]]
[cell.cross_section]
radius = 0.0005
[material]
youngs_modulus = 2.0e6
poisson_ratio = 0.4
[mesh]
element = "rod"
size = 0.001
"""


def test_probe_cli_on_a_rod_cell(tmp_path):
    """Same JSON keys and signs as every cell; XDMF of the bent network with the section as
    fields; a crossing network exits 2 naming the file."""
    import json
    import subprocess
    import sys


    cell = tmp_path / "rods.toml"
    cell.write_text(ROD_TOML)
    exe = [sys.executable, "-m", "fenics_hom", "probe", str(cell), "--curvature", "3",
           "--angle", "0.25", "--json", "--xdmf", str(tmp_path / "x")]
    r = subprocess.run(exe, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ("energy_density", "moment", "moment_conjugate", "curvature", "macro_F",
                "dpsi_dk", "newton_iterations", "dofs", "mesh"):
        assert key in out
    assert out["moment"][0] > 0 and out["dpsi_dk"] > 0
    # the XDMF (ParaView), read back with meshio: line cells through the rods' vertices and
    # the fields of the rods
    import meshio

    with meshio.xdmf.TimeSeriesReader(tmp_path / "x" / "probe.xdmf") as rd:
        points, cells = rd.read_points_cells()
        _, pd, cd = rd.read_data(0)
    assert cells[0].type == "line" and len(points) == len(cells[0].data) + 1   # a tree
    assert {"mapped_displacement", "rotation"} <= set(pd)
    assert {"bending_moment", "torque", "semi_axis_a"} <= set(cd)
    bad = tmp_path / "bad.toml"
    bad.write_text(ROD_TOML.replace("[0.0, 0.005], [0.005, 0.005], [0.01, 0.005]",
                                    "[0.0, 0.005], [0.01, 0.005]"))
    r = subprocess.run(exe[:4] + [str(bad)] + exe[5:], capture_output=True, text=True)
    assert r.returncode == 2 and "bad.toml" in r.stderr and "cell.rods" in r.stderr


def test_native_rod_buckles_as_the_elastica():
    """A native sample of one straight rod (pinned-pinned: ends held, free to rotate, the
    spin about its own axis held at one end; elliptical, so it buckles out of the plane)
    compressed by dL past its Euler load: the midspan deflection of the extensible elastica
    (Love, Treatise, Sec. 263): a = L0 p / K(p) with 2 E(p)/K(p) - 1 = (Lr - dL) / L0, the
    centreline shortened by the thrust P = (2 K(p) / L0)^2 E I to L0 = Lr (1 - P / E A);
    to 0.2 % (shear compliance and discretization)."""
    from scipy.optimize import brentq
    from scipy.special import ellipe, ellipk

    from fenics_hom.config import parse
    from fenics_hom.macro.native import NativeRods
    from fenics_hom.macro.scene import Scene, SheetMaterial

    Lr, Ly, a, b = 0.05, 0.01, 1e-3, 5e-4
    cell = parse(rods_dict([[[0.0, 0.0], [0.01, 0.0]]], [[0.01, 0.0], [0.0, Ly]],
                           {"semi_axes": [a, b]}, size=0.0025), "rod.toml")
    area, inertia = math.pi * a * b, math.pi * a * b**3 / 4
    for dL in (0.5e-3, 2e-3):
        sc = Scene("elastica", ("membrane", "bending"), (Lr, Ly), 0.01,
                   SheetMaterial(2 * b, None, 0.0), pinned=("left", "right"), steps=4,
                   compression=dL, imperfection=1e-3, max_iterations=60)
        prob = NativeRods(sc, cell)
        X = prob.X
        fixed = ~np.isin(np.arange(len(X) * 6), prob.free).reshape(-1, 6)
        fixed[np.argmin(X[:, 0]), 3] = True          # spin of the left end
        prob._set_free(fixed)
        prob.solve()
        got = np.abs(prob.mid_surface()[:, 2]).max()
        p = 0.1
        for _ in range(30):                          # fixed point: thrust <-> modulus
            L0 = Lr * (1 - 4 * ellipk(p * p) ** 2 * inertia / (area * Lr**2))
            p = brentq(lambda p: 2 * ellipe(p * p) / ellipk(p * p) - 1 - (Lr - dL) / L0,
                       1e-6, 0.99)
        assert got == pytest.approx(L0 * p / ellipk(p * p), rel=2e-3), (dL, got)


def test_stretch_sweep_is_single_valued(tmp_path):
    """A stretch sweep of a honeycomb of stocky rods (no buckling within +-8 %: uniaxial rays
    and the biaxial grid, which reaches points from several sides): no failed sample, and
    samples at the same macro strain have the same energy (one branch, reached by
    continuation; one Newton solve per biaxial jump found branches 10-30x stiffer).  Slender
    rods (r = 0.4 mm here) buckle under compression, and two stable states can then be met
    at one strain from different paths: that is physics, not checked here."""
    from scipy.spatial import cKDTree

    from fenics_hom.config import parse
    from fenics_hom.nn.data import load_membrane
    from fenics_hom.sweep import run_sweep, stretch_plan

    rods, lat = honeycomb()
    cfg = parse(rods_dict(rods, lat, {"radius": 7e-4}), "honeycomb.toml")
    out = tmp_path / "stretch.h5"
    summary = run_sweep(cfg, str(out), stretch_plan(4, 0.01, 4, 2, 4), fix_macro=True)
    assert summary["failures"] == 0
    d = load_membrane(out)
    pairs = cKDTree(d.curvature).query_pairs(1e-9)
    assert pairs
    for i, j in pairs:
        assert d.energy[i] == pytest.approx(d.energy[j], rel=1e-6)


def test_macro_rod_output_is_readable_by_meshio(tmp_path):
    """A rod network's per-step XDMF (macro/output.py, as the compression experiment writes
    it): meshio reads its line cells and one displacement per time stamp."""
    from types import SimpleNamespace

    from mpi4py import MPI

    import basix.ufl
    import dolfinx.mesh
    import meshio
    import ufl
    from dolfinx import fem

    from fenics_hom.macro.output import StepWriter

    pts = np.array([[0.0, 0, 0], [1e-3, 0, 0], [2e-3, 1e-3, 0]])
    cells = np.array([[0, 1], [1, 2]], dtype=np.int64)
    domain = ufl.Mesh(basix.ufl.element("Lagrange", "interval", 1, shape=(3,)))
    mesh = dolfinx.mesh.create_mesh(MPI.COMM_SELF, cells, pts, domain)
    u = fem.Function(fem.functionspace(mesh, ("Lagrange", 2, (6,))))
    with StepWriter(SimpleNamespace(mesh=mesh, u=u, block=6), tmp_path / "rods.xdmf") as w:
        for t in (0.5, 1.0):
            u.interpolate(lambda x: np.vstack([t * x[0], 0 * x[0], x[1]] + [0 * x[0]] * 3))
            w.write(t)
    with meshio.xdmf.TimeSeriesReader(tmp_path / "rods.xdmf") as rd:
        points, cells_read = rd.read_points_cells()
        assert [c.type for c in cells_read] == ["line"] and len(cells_read[0].data) == 2
        steps = [rd.read_data(k) for k in range(rd.num_steps)]
    assert [t for t, _, _ in steps] == [0.5, 1.0]
    u_last = steps[-1][1]["u"]
    assert np.allclose(u_last[:, 0], points[:, 0]) and np.allclose(u_last[:, 2], points[:, 1])
    # a case that fails while writing leaves the earlier run's files as they were, and no
    # partial files behind
    before = {f.name: f.read_bytes() for f in tmp_path.iterdir()}
    with pytest.raises(RuntimeError):
        with StepWriter(SimpleNamespace(mesh=mesh, u=u, block=6), tmp_path / "rods.xdmf") as w:
            w.write(0.25)
            raise RuntimeError("the solve failed")
    assert {f.name: f.read_bytes() for f in tmp_path.iterdir()} == before
