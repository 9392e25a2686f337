"""Macro-scale sheet (groundwork of the macro issue): effects, convergence, Newton, step cuts.

Closed form: a strip (nu = 0, so no anticlastic coupling) simply supported at both ends under
its own weight q = rho h g, small deflection: w(L/2) = 5 q L^4 / (384 D), D = E h^3 / 12.
"""
import numpy as np
import pytest

from fenics_hom.config import ConfigError
from fenics_hom.macro.scene import parse
from fenics_hom.macro.sheet import Sheet

E, H, RHO, L, W = 1e6, 5e-4, 1000.0, 0.1, 0.01


def strip(mesh_size, effects=("bending", "gravity"), g=-9.81e-3, **extra):
    d = {"scene": {"effects": list(effects)},
         "geometry": {"size": [L, W], "mesh_size": mesh_size},
         "material": {"thickness": H, "youngs_modulus": E, "poisson_ratio": 0.0,
                      "density": RHO},
         "boundary": {"pinned": ["left", "right"]},
         "load": {"gravity": [0.0, 0.0, g], "steps": 1}}
    for k, v in extra.items():
        d.setdefault(k, {}).update(v)
    return parse(d, "strip.toml")


def test_strip_converges_to_closed_form():
    wref = 5 * RHO * H * 9.81e-3 * L**4 / (384 * E * H**3 / 12)
    errs = []
    for ms in (0.02, 0.01, 0.005):
        s = Sheet(strip(ms))
        s.solve()
        w = -s.displacement_at(np.array([[L / 2, W / 2]]))[0, 2]
        errs.append(abs(w - wref) / wref)
    assert errs[2] < errs[1] < errs[0]
    assert errs[2] < 3e-3, errs
    assert np.log2(errs[1] / errs[2]) > 1.5        # at least second order here


def test_undeclared_effect_is_not_built():
    s = Sheet(strip(0.01))
    assert s.terms == ["bending", "gravity"]
    # no membrane: the in-plane dofs are not unknowns at all
    n_nodes = len(s.V.tabulate_dof_coordinates())
    assert len(s.free) < n_nodes
    s2 = Sheet(strip(0.01, effects=("membrane", "bending", "gravity")))
    assert s2.terms == ["membrane", "bending", "gravity"]
    assert len(s2.free) > 2.5 * len(s.free)


def test_scene_errors_name_file_and_field():
    with pytest.raises(ConfigError, match=r"strip.toml: \[scene\] effects"):
        strip(0.01, effects=("bending", "contact"))
    with pytest.raises(ConfigError, match=r"bending_model given but 'bending' is not"):
        strip(0.01, effects=("membrane", "gravity"),
              material={"bending_model": "models/structured-moment"})
    with pytest.raises(ConfigError, match=r"\[material\] poisson_ratio"):
        strip(0.01, material={"poisson_ratio": 0.5})
    with pytest.raises(ConfigError, match=r"\[geometry\] quadrature_degree = 0"):
        strip(0.01, geometry={"size": [0.1, 0.02], "quadrature_degree": 0})
    # counts are integers >= 1, shown as given (a 2.5 was truncated, a 0 printed as 0.0)
    for table, key, value in (("load", "steps", 0), ("load", "steps", 2.5),
                              ("solver", "max_iterations", 0)):
        with pytest.raises(ConfigError, match=rf"\[{table}\] {key} = {value!r}: must be an "
                           r"integer >= 1"):
            strip(0.01, **{table: {key: value}})


def test_newton_converges_quadratically_with_network_energy():
    """The structured sheet's trained bending energy at the quadrature points: the residual
    history ends quadratically (e_{k+1} <= C e_k^2 with a modest C, and round-off reached)."""
    sc = strip(0.01, g=-1.0, material={"thickness": 4e-3, "density": 300.0,
                                       "bending_model": "models/structured-moment"},
               geometry={"size": [0.1, 0.02]})
    s = Sheet(sc)
    rec = s.solve()
    hist = np.array(rec[-1]["residual_history"]) / rec[-1]["residual_history"][0]
    assert hist[-1] < 1e-9
    tail = hist[-3:]
    assert tail[2] < 100 * tail[1] ** 2 + 1e-13, hist
    assert s.model.max_curvature_seen < s.model.trained_range
    # a curvature beyond the network's training range warns (range read from model.json;
    # lowered here below what this load reaches)
    s.model.network.trained_range = 0.5 * s.model.max_curvature_seen
    log = []
    s.solve(log=log.append)
    assert any("beyond the network's training range" in line for line in log)


def test_unloaded_sheet_is_stable_with_a_twist_stiff_network():
    """A flat, unloaded sheet is a stable state: its Hessian is positive definite (no negative
    pivots).  The scaled sheet's network has a twist stiffness 42x its bending stiffnesses;
    with an interior penalty sized by D0's bending entries alone the consistency term
    dominated and the rest state had 568 negative pivots (the compression strip then ran off
    into negative energies).  The penalty's stiffness includes the twist; for the isotropic
    plate law it is the closed form's lambda_s + 2 mu."""
    from fenics_hom.forms.elastic import penalty_stiffness
    from fenics_hom.solve import LinearSolver

    lam, mu = 2.0, 3.0      # the plate law in Voigt form
    D = np.array([[lam + 2 * mu, lam, 0], [lam, lam + 2 * mu, 0], [0, 0, mu]])
    assert penalty_stiffness(D) == lam + 2 * mu
    assert penalty_stiffness(np.diag([1.0, 1.0, 40.0])) == 80.0
    for model in ("models/scaled-moment", "models/structured-moment"):
        sc = strip(0.004, effects=("bending",), material={"bending_model": model},
                   geometry={"size": [0.04, 0.02]})
        s = Sheet(sc)
        s.set_load(0.0)
        s.update(np.zeros(len(s.free)))
        A = s.hessian()
        lin = LinearSolver(prefix=f"test_rest_{model[7:].replace('-', '_')}_")
        lin.solve(A, np.ones(A.getSize()[0]))
        assert lin.negative_pivots() == 0, model


def test_failed_load_step_is_cut_and_retried():
    """A deflection of many thicknesses in one step with few Newton iterations allowed: the
    step is halved until it converges, then the load goes on to 1 (never skipped)."""
    sc = strip(0.01, effects=("membrane", "bending", "gravity"), g=-5.0,
               solver={"max_iterations": 5, "min_step": 0.001})
    s = Sheet(sc)
    log = []
    rec = s.solve(log=log.append)
    assert any("cut to" in line for line in log)
    assert len(rec) > 1 and rec[-1]["load_factor"] == 1.0
    assert np.isfinite(s.u.x.array).all()
    # every cut is a failed attempt on the record of the step that then converged, with its
    # iterations (at most the limit each, and at least one: none fails before iterating here)
    cuts = sum("cut to" in line for line in log)
    assert sum(r["failed_attempts"] for r in rec) == cuts
    for r in rec:
        assert r["failed_attempts"] <= r["failed_newton_iterations"] <= 5 * r["failed_attempts"]


def test_paraboloid_disk_closed_form_trend():
    """Closed-form plate sheet: a small disk bends membrane-free, B = -nu A (D11 B + D12 A = 0);
    a 4x larger one cannot afford the Gaussian curvature and |B/A| drops well below nu."""
    from fenics_hom.macro.paraboloid_disk import ParaboloidDisk
    from fenics_hom.macro.scene import SheetMaterial

    mat = SheetMaterial(1e-3, 1e6, 0.3)
    small = ParaboloidDisk(0.01, 0.01 / 8, mat)
    B, C, res = small.solve(0.5)
    assert abs(B / 0.5 + 0.3) < 2e-3 and abs(C) < 1e-6
    large = ParaboloidDisk(0.04, 0.04 / 8, mat)
    z = None
    for A in (5.0, 25.0):
        B, C, res = large.solve(A, z)
        z = res.x
    assert abs(B / 25.0) < 0.1 * 0.3


def test_paraboloid_disk_homogenized_plate_reproduces_trend():
    """The network trained with the default settings on the tet10 plate cell's uniaxial sweep
    (models/plate-moment), on the native sheet's disks: B within 3 % of the native sheet's at
    A >= 5 1/m on the small disk (membrane-free, -nu) and the large one (where |B| shrinks).
    The paraboloid's B is the double-curvature response that uniaxial tests alone do not fix
    (issue criterion: 3 %)."""
    from dataclasses import replace
    from pathlib import Path

    from fenics_hom.macro.paraboloid_disk import ParaboloidDisk
    from fenics_hom.macro.scene import SheetMaterial

    models = Path(__file__).parents[1] / "models"
    native = SheetMaterial(1e-3, 1e6, 0.3)
    mats = {"native": native,
            "moment": replace(native, bending_model=str(models / "plate-moment"))}
    ratios = {}
    for label, mat in mats.items():
        for D, A in ((0.01, 5.0), (0.04, 25.0)):
            disk = ParaboloidDisk(D, D / 8, mat)
            z = None
            for a in (A / 5, A):
                B, _, res = disk.solve(a, z)
                z = res.x
            ratios[label, D] = B / A
    assert abs(ratios["native", 0.01] + 0.3) < 0.01 * 0.3, ratios
    assert abs(ratios["moment", 0.01] - ratios["native", 0.01]) < 0.03 * abs(
        ratios["native", 0.01]), ratios
    assert abs(ratios["moment", 0.04] - ratios["native", 0.04]) < 0.03 * abs(
        ratios["native", 0.04]), ratios
    assert abs(ratios["moment", 0.04]) < 0.2 * abs(ratios["moment", 0.01]), ratios


def compressed_plate(compression, steps, mesh_size=0.01):
    """The 9 x 5 cm, 1 mm plate strip of the compression scenes (ends held at z = 0, a 1 mm
    bump, a 0.02 Pa nudge), compressed by `compression` (m) in `steps`."""
    d = {"scene": {"effects": ["membrane", "bending"]},
         "geometry": {"size": [0.09, 0.05], "mesh_size": mesh_size},
         "material": {"thickness": 1e-3, "youngs_modulus": 1e6, "poisson_ratio": 0.3},
         "boundary": {"pinned": ["left", "right"]},
         "load": {"compression": compression, "imperfection": 0.001, "perturbation": 0.02,
                  "steps": steps}}
    return parse(d, "compression.toml")


def solve_with_kappa1(sheet):
    """(step records, midpoint kappa1 by load factor) of a compression solve."""
    from fenics_hom.experiments.compression import fit_curvatures

    sc, k1 = sheet.scene, {}
    rec = sheet.solve(on_step=lambda r: k1.__setitem__(r["load_factor"], fit_curvatures(
        sheet.mid_surface(), sc.size, r["load_factor"] * sc.compression)["kappa1"]))
    return rec, k1


def half_sine_kappa1(dL, L=0.09):
    """Midpoint curvature of the inextensible half-sine a sin(pi x / L'), L' = L - dL, whose
    arc length is L: a = (2/pi) sqrt(dL L), kappa1 = a (pi/L')^2."""
    import math

    return (2 / math.pi) * math.sqrt(dL * L) * (math.pi / (L - dL)) ** 2


def test_compression_passes_the_bifurcation_smoothly():
    """A plate strip compressed end to end (ends held at z = 0) from a small bump: every step
    converges (no NaN), the buckle grows monotonically, and the first step's midpoint curvature
    matches the inextensible half-sine a (pi/L)^2, a = (2/pi) sqrt(dL L), within 10 %."""
    s = Sheet(compressed_plate(0.004, 2))
    rec, k1 = solve_with_kappa1(s)
    assert rec[-1]["load_factor"] == 1.0 and np.isfinite(s.u.x.array).all()
    assert 0.5 in k1                     # every scene step is reported (cuts add steps)
    k1 = [k1[0.5], k1[1.0]]
    expect = half_sine_kappa1(0.002)
    assert abs(abs(k1[0]) - expect) < 0.1 * expect, (k1, expect)
    assert abs(k1[1]) > abs(k1[0]) and abs(k1[1]) < 2 * abs(k1[0])


def test_native_solid_plate_buckles_like_the_sheet():
    """The native-scale sample (the plate as 10-node tets, mid-line supports) past the first
    bifurcation: its midpoint curvature matches the inextensible half-sine within 10 %, as the
    sheet's does (the two models share only the scene)."""

    from fenics_hom.experiments.compression import fit_curvatures
    from fenics_hom.macro.native import native_plate

    sc = compressed_plate(0.002, 1, mesh_size=0.015)
    n = native_plate(sc, youngs_modulus=1e6, poisson_ratio=0.3, thickness=1e-3)
    n.solve()
    k1 = fit_curvatures(n.mid_surface(), sc.size, 0.002)["kappa1"]
    expect = half_sine_kappa1(0.002)
    assert np.isfinite(n.u.x.array).all()
    assert abs(abs(k1) - expect) < 0.1 * expect, (k1, expect)


def test_buckled_load_steps_start_from_the_secant():
    """Past the first step, a load step starts from the secant of the last two states
    (problem.step_loads): the buckle's growth is carried along, so Newton starts close and needs
    few iterations (measured with the affine in-plane predictor instead: 24, 11, 9, 7 on the
    four steps here, each start compressed flat in its plane), and the states are the same minima:
    every step's midpoint curvature within 10 % of the inextensible half-sine's."""
    s = Sheet(compressed_plate(0.004, 4))
    rec, k1 = solve_with_kappa1(s)
    assert [r["load_factor"] for r in rec] == [0.25, 0.5, 0.75, 1.0]
    for lam, k in k1.items():
        expect = half_sine_kappa1(lam * s.scene.compression)
        assert abs(abs(k) - expect) < 0.1 * expect, (lam, k, expect)
    assert all(r["newton_iterations"] <= 5 for r in rec[2:]), [r["newton_iterations"]
                                                               for r in rec]


def _twisted_stretch_energy(A, B, D, a, t, size, n=12):
    """int 1/2 e.A.e + e.B.k + 1/2 k.D.k over [0, size]^2 for u = (a x, 0, -t x y), with the
    exact Green strain and curvature of that field (Gauss-Legendre, n x n points)."""
    g, w = np.polynomial.legendre.leggauss(n)
    x, wx = 0.5 * size * (g + 1), 0.5 * size * w
    X, Y = np.meshgrid(x, x, indexing="ij")
    W2 = np.outer(wx, wx)
    t1 = np.stack([np.full_like(X, 1 + a), 0 * X, -t * Y])      # x_,1
    t2 = np.stack([0 * X, np.ones_like(X), -t * X])             # x_,2
    nrm = np.cross(t1, t2, axis=0)
    n3 = nrm[2] / np.linalg.norm(nrm, axis=0)
    e = np.stack([(np.sum(t1 * t1, 0) - 1) / 2, (np.sum(t2 * t2, 0) - 1) / 2,
                  np.sum(t1 * t2, 0)])
    k = np.stack([0 * X, 0 * X, 2 * t * n3])                    # kappa_12 = -n . x_,12
    psi = (0.5 * np.einsum("i...,ij,j...", e, A, e) + np.einsum("i...,ij,j...", e, B, k)
           + 0.5 * np.einsum("i...,ij,j...", k, D, k))
    return float(np.sum(W2 * psi))


def test_laminate_sheet_energy_is_classical_lamination_theory():
    """The sandwich's closed-form sheet on the exactly represented field u = (a x, 0, -t x y)
    (a stretch and a twist): the energy against laminate theory's A, B, D
    (fenics_hom/laminate.py) integrated independently (_twisted_stretch_energy); E(t) - E(-t)
    is the coupling term alone (every other term is even in t), so the coupling's sign and
    factor are checked apart from the rest; the decoupled model (A, 0, D*) has no odd part."""
    from dataclasses import replace

    from fenics_hom.experiments.compression import laminate_stiffness

    a, t, size = 0.01, 0.5, 0.02
    base = strip(0.005, effects=("membrane", "bending"), geometry={"size": [size, size]})
    for coupled in (True, False):
        abd = laminate_stiffness("cells/sandwich.toml", coupled=coupled)
        A, B, D = (np.array(m) for m in abd)
        s = Sheet(replace(base, material=replace(base.material, laminate=abd)))
        got = {}
        for sign in (1, -1):
            s.u.interpolate(lambda x, tt=sign * t: np.stack(
                [a * x[0], 0 * x[0], -tt * x[0] * x[1]]))
            got[sign] = s.energy()
            assert got[sign] == pytest.approx(
                _twisted_stretch_energy(A, B, D, a, sign * t, size), rel=1e-6)
        odd = got[1] - got[-1]
        if coupled:
            assert abs(B[0, 2]) > 0.1          # the sandwich's +-45 faces: extension-twist
            assert odd == pytest.approx(_twisted_stretch_energy(A, B, D, a, t, size)
                                        - _twisted_stretch_energy(A, B, D, a, -t, size),
                                        rel=1e-6)
            # the coupling is far above the tolerance: a wrong sign or factor fails
            assert abs(odd) > 1e-3 * abs(got[1])
            Dfull = D
        else:
            assert not B.any() and abs(odd) < 1e-9 * abs(got[1])
            assert D[2, 2] < 0.9 * Dfull[2, 2]  # relaxing the membrane softens the twist


def test_relaxed_strain_map_is_lamination_theory():
    """The sandwich's bending sweep leaves the macro stretch free; the strain it relaxes to is
    eps* = -A^-1 B kappa by classical lamination theory (the +-45 faces couple twist to
    stretch and bending to shear); symmetric cells relax nothing at first order."""
    from fenics_hom.experiments.compression import laminate_stiffness
    from fenics_hom.nn.data import relaxed_strain_map

    A, B, _ = (np.array(m) for m in laminate_stiffness("cells/sandwich.toml"))
    C_clt = -np.linalg.solve(A, B)
    C = relaxed_strain_map("data/sandwich_bending.h5")
    scale = np.abs(C_clt).max()
    assert np.abs(C - C_clt).max() < 0.02 * scale, (C, C_clt)
    for name in ("structured", "bimaterial"):
        assert np.abs(relaxed_strain_map(f"data/{name}_bending.h5")).max() < 1e-3 * scale


def odd_twist_energy(s, a, t) -> float:
    """E(t) - E(-t) of a network sheet on u = (a x, 0, -t x y): the stretch-twist coupling's
    part of its energy (every other term is even in t)."""
    e = []
    for tt in (t, -t):
        s.u.interpolate(lambda x, tt=tt: np.stack([a * x[0], 0 * x[0], -tt * x[0] * x[1]]))
        s.u.x.scatter_forward()
        s.model.update_network()
        e.append(s.energy())
    return e[0] - e[1]


def test_coupled_networks_recover_the_laminate_coupling():
    """The sandwich's bending and membrane networks on u = (a x, 0, -t x y): separately they
    have no stretch-twist coupling (E(t) - E(-t) ~ 0), with the membrane network shifted by
    the relaxed strain ([material] membrane_coupling) their odd part is laminate theory's
    2 int e.B.k (_twisted_stretch_energy) within 3 %, the networks' own small-strain error."""
    from dataclasses import replace

    from fenics_hom.experiments.compression import laminate_stiffness

    a, t, size = 0.01, 0.5, 0.02
    A, B, D = (np.array(m) for m in laminate_stiffness("cells/sandwich.toml"))
    clt = (_twisted_stretch_energy(A, B, D, a, t, size)
           - _twisted_stretch_energy(A, B, D, a, -t, size))
    base = strip(0.005, effects=("membrane", "bending"), geometry={"size": [size, size]},
                 material={"bending_model": "models/sandwich-moment",
                           "membrane_model": "models/sandwich-membrane"})
    odd = {}
    s = Sheet(replace(base, material=replace(base.material, membrane_coupling=True)))
    C = s.model.coupling_constant.value.copy()
    for coupled in (False, True):
        # C = 0 is the uncoupled sheet (one compiled form for both; on this smooth field the
        # facet terms, where C also enters, vanish)
        s.model.coupling_constant.value[:] = C if coupled else 0.0
        odd[coupled] = odd_twist_energy(s, a, t)
    assert abs(odd[False]) < 0.1 * abs(clt)
    assert odd[True] == pytest.approx(clt, rel=0.03)


def test_sheet_reports_its_largest_principal_curvature_and_strain():
    """What compression rows compare with the networks' training ranges: on a pure stretch
    u = (a x, 0, 0) the Green strain is a + a^2/2 exactly and the curvature zero; on a twist
    u3 = -t x y (kappa12 = t, Voigt 2t) the principal curvatures are +-t, so the largest is t,
    not the Voigt entry 2t."""
    s = Sheet(strip(0.005, effects=("membrane", "bending"), geometry={"size": [0.02, 0.02]},
                    material={"bending_model": "models/sandwich-moment",
                              "membrane_model": "models/sandwich-membrane"}))
    a, t = 0.01, 0.5
    s.u.interpolate(lambda x: np.stack([a * x[0], 0 * x[0], 0 * x[0]]))
    s.u.x.scatter_forward()
    s.model.update_network()
    assert s.model.max_strain_seen == pytest.approx(a + a * a / 2, rel=1e-9)
    assert s.model.max_curvature_seen < 1e-9
    s.u.interpolate(lambda x: np.stack([0 * x[0], 0 * x[0], -t * x[0] * x[1]]))
    s.u.x.scatter_forward()
    s.model.update_network()
    # the deformed surface's curvature: t to the slopes' order (|t x| <= 1e-2 here)
    assert s.model.max_curvature_seen == pytest.approx(t, rel=1e-3)


def test_lazy_network_passes_never_leave_stale_energies():
    """The sheet evaluates its networks only when an energy, gradient or Hessian is asked for,
    and skips a pass whose inputs equal the last one's: energies and gradients must still be
    those of the current state, whatever the order of updates (a stale pass would return the
    previous state's), and a repeated state must give the same numbers to round-off (a pass with
    tangents computes the moments by the forward sweep, one without by autograd)."""
    s = Sheet(strip(0.005, effects=("membrane", "bending"), geometry={"size": [0.02, 0.02]},
                    material={"bending_model": "models/sandwich-moment",
                              "membrane_model": "models/sandwich-membrane"}))
    rng = np.random.default_rng(1)
    x1 = 1e-4 * rng.standard_normal(len(s.free))
    x2 = 1.5 * x1 + 2e-5 * rng.standard_normal(len(s.free))
    s.update(x1)
    e1, g1 = s.energy(), s.gradient()
    s.update(x2)
    s.update(x2)                          # no request in between: nothing evaluated yet
    e2, g2 = s.energy(), s.gradient()
    assert abs(e2 - e1) > 1e-3 * abs(e1)  # the two states differ, so staleness would show
    s.update(x1)
    s.hessian()                           # tangents (and values) at x1
    def same(g, ref):
        np.testing.assert_allclose(g, ref, rtol=0, atol=1e-12 * np.abs(ref).max())

    assert s.energy() == pytest.approx(e1, rel=1e-13)
    same(s.gradient(), g1)
    s.update(x2)
    assert s.energy() == pytest.approx(e2, rel=1e-13)
    same(s.gradient(), g2)
    # a fresh sheet at x2 agrees: nothing of x1 is left in the networks' fields
    t = Sheet(s.scene)
    t.update(x2)
    assert t.energy() == pytest.approx(e2, rel=1e-13)
    same(t.gradient(), g2)
