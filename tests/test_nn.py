"""Neural energy: derivatives, the moment-vs-energy ablation on closed-form data, the default
preset against plate theory at any stiffness scale, commands.

Synthetic data come from psi = 1/2 kappa . D kappa (exact moments m = D kappa) on the paper's
uniaxial protocol.  Uniaxial energies only see u . D u with u = (c^2, s^2, 2cs), i.e. D11, D22,
D13, D23 and the combination D12 + 2 D33: two plates with equal D12 + 2 D33 but different D12
give *identical* energy data, so no energy-only method can recover D12 for both, while the
moments tell them apart.  That is the paper's central point, tested as such.
"""
import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from fenics_hom.nn.data import load_bending, ray_slopes
from fenics_hom.nn.model import EnergyMLP, energy_and_moment, evaluate
from fenics_hom.nn.synthetic import isotropic_D, make_dataset
from fenics_hom.nn.taylor import moments, principal_third_derivatives
from fenics_hom.nn.train import TrainSettings, _directions, preset, train

torch.set_num_threads(1)
# short trainings for the tests of what the data identify (the L-BFGS polish: cheap, and what
# they test does not depend on the optimizer); the default (LM) is tested as it ships below
FAST = dict(epochs=100, polish="lbfgs", polish_iterations=500, log_every=10**9)
TINY = dict(epochs=30, polish="lbfgs", polish_iterations=20, log_every=10**9)
# isotropic plates: a 0.2 mm soft film and a 3 mm board, D 3.4e8 apart (same nu, so their
# uniaxial data differ by a factor only)
FILM = (1.0e5, 0.35, 0.2e-3)
BOARD = (1.0e10, 0.35, 3.0e-3)


EVEN = {"output": "linear", "rest": True, "quadratic": True, "even": True}
CONVEX = {"output": "linear", "rest": True, "quadratic": True, "convex": True}
# a square motif's invariants, plain and with rounded corners (kink well inside the inputs'
# range, so both sides of the rounding are exercised), and squared and rounded side by side;
# a mirror's with corners
SQUARE = {"output": "linear", "rest": True, "quadratic": True, "symmetry": "square"}
SQUARE_KINK = dict(SQUARE, kink=0.05)
SQUARE_BOTH = dict(SQUARE_KINK, squares="both")
MIRROR_KINK = {"output": "softplus", "rest": True, "symmetry": "mirror", "kink": 0.05}


@pytest.mark.parametrize("arch", [{}, {"output": "linear", "rest": True, "quadratic": True},
                                  EVEN, CONVEX, SQUARE, SQUARE_KINK, SQUARE_BOTH,
                                  MIRROR_KINK])
def test_taylor_mode_matches_autograd(arch):
    torch.manual_seed(3)
    m = EnergyMLP(input_scale=150.0, energy_scale=2.0, **arch)
    if m.quadratic:
        with torch.no_grad():
            m.quad.copy_(torch.randn(6, dtype=torch.float64))
    k = torch.randn(7, 3, dtype=torch.float64) * 80
    p1, g1 = energy_and_moment(m, k)
    p2, g2 = moments(m, k)
    assert torch.allclose(p1, p2, rtol=1e-13) and torch.allclose(g1, g2, rtol=1e-11, atol=0)
    x = torch.randn(6, 2, dtype=torch.float64)
    a, b = _directions(torch.rand(6, dtype=torch.float64) * math.pi)
    xg = x.clone().requires_grad_(True)
    f = m(150.0 * (xg[:, :1] * a + xg[:, 1:] * b)) / 2.0

    def d(y):
        return torch.autograd.grad(y.sum(), xg, create_graph=True)[0]

    g = d(f)
    h1, h2 = d(g[:, 0]), d(g[:, 1])
    t1, t2 = d(h1[:, 0]), d(h2[:, 1])
    ref = (t1[:, 0], t1[:, 1], t2[:, 0], t2[:, 1])
    for r, q in zip(ref, principal_third_derivatives(m, x, a, b)):
        assert torch.allclose(r, q, rtol=1e-9, atol=1e-14 * r.abs().max().item())


def test_even_network_and_the_data_test_that_selects_it(tmp_path):
    """An even network is even to round-off at any weights; is_even accepts a plate's data
    (psi = 1/2 k.D k) and rejects the same data with a small cubic term (a cell that is not
    symmetric about its mid-plane), and a dataset without mirror rays."""
    from fenics_hom.nn.data import is_even

    torch.manual_seed(2)
    m = EnergyMLP(input_scale=50.0, energy_scale=1.0, **EVEN)
    k = torch.randn(9, 3, dtype=torch.float64) * 40
    assert torch.allclose(m(k), m(-k), rtol=1e-14, atol=0)
    make_dataset(tmp_path / "plate.h5", isotropic_D(*BOARD), max_curvature=100.0)
    d = load_bending(tmp_path / "plate.h5")
    assert is_even(d)
    bent = replace(d, energy=d.energy * (1 + 1e-4 * d.curvature[:, 0] / d.max_curvature))
    assert not is_even(bent)
    one_side = d.k > 0
    assert not is_even(replace(d, curvature=d.curvature[one_side], energy=d.energy[one_side],
                               moment=d.moment[one_side]))


@pytest.mark.parametrize("group, operations", [("square", ("mirror", "quarter")),
                                               ("mirror", ("mirror",))])
@pytest.mark.parametrize("kink, squares", [(0.0, "rounded"), (0.05, "rounded"),
                                           (0.05, "both")])
def test_invariant_inputs_give_the_cells_symmetry_at_any_weights(group, operations, kink,
                                                                 squares):
    """A network on a lattice's invariants has psi(Q k Q^T) = psi(k) and moments that
    transform like k (m(Q k Q^T) = Q m Q^T) for every Q of the group, at random weights, and
    not for a map outside it (the plain network has neither: the test can fail); its moment on
    a mirror line has no component across it (bending along a lattice axis of a square motif
    carries no twisting moment)."""
    from fenics_hom.symmetry import group as sym_group
    from fenics_hom.symmetry import voigt_image

    torch.manual_seed(5)
    m = EnergyMLP(input_scale=50.0, energy_scale=2.0, output="linear", rest=True,
                  quadratic=True, symmetry=group, kink=kink, squares=squares)
    plain = EnergyMLP(input_scale=50.0, energy_scale=2.0, output="linear", rest=True)
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.3 * torch.randn_like(p))
    k = np.random.default_rng(1).normal(size=(11, 3)) * 30
    phi, mom, _ = evaluate(m, k, hessian=False)
    for Q in sym_group(operations)[1:]:
        phi_q, mom_q, _ = evaluate(m, voigt_image(Q, k), hessian=False)
        assert np.allclose(phi_q, phi, rtol=1e-12, atol=0)
        assert np.allclose(mom_q, voigt_image(Q, mom), rtol=1e-10, atol=1e-12 * abs(mom).max())
        p0, _, _ = evaluate(plain, k, hessian=False)
        pq, _, _ = evaluate(plain, voigt_image(Q, k), hessian=False)
        assert not np.allclose(pq, p0, rtol=1e-6)
    # a rotation by 30 degrees maps no square or mirror onto itself
    c, s_ = math.cos(math.pi / 6), math.sin(math.pi / 6)
    R = np.array([[c, -s_], [s_, c]])
    assert not np.allclose(evaluate(m, voigt_image(R, k), hessian=False)[0], phi, rtol=1e-6)
    on_axis = k.copy()
    on_axis[:, 2] = 0.0
    assert np.abs(evaluate(m, on_axis, hessian=False)[1][:, 2]).max() < 1e-12 * abs(mom).max()


def test_symmetrized_sweep_selects_invariant_inputs(tmp_path):
    """--symmetry auto takes the operations a symmetrized sweep records (fenics-hom
    symmetrize writes them), and plain inputs for a raw sweep, an even one, or "none"."""
    import h5py

    from fenics_hom.nn.train import build_model

    make_dataset(tmp_path / "plate.h5", isotropic_D(*BOARD), max_curvature=100.0)
    raw = load_bending(tmp_path / "plate.h5")
    assert raw.symmetry == ()
    with h5py.File(tmp_path / "plate.h5", "a") as f:
        f.attrs["symmetrized"] = json.dumps({"operations": ["mirror", "quarter"]})
    d = load_bending(tmp_path / "plate.h5")
    assert d.symmetry == ("mirror", "quarter")
    odd = preset("default", parity="none")
    assert build_model(d, odd).symmetry == "square"
    assert build_model(raw, odd).symmetry is None
    assert build_model(d, preset("default")).symmetry is None        # even: the monomials
    assert build_model(d, preset("default", parity="none", symmetry="none")).symmetry is None
    assert build_model(raw, preset("default", parity="none", symmetry="mirror")).symmetry \
        == "mirror"
    assert preset("paper").symmetry == "none"
    with pytest.raises(ValueError, match="invariants"):
        EnergyMLP(even=True, symmetry="square")
    with pytest.raises(ValueError, match="symmetry"):
        TrainSettings(symmetry="hexagon")


def test_squares_both_gives_each_square_beside_its_rounded_one(tmp_path):
    """--squares both: each even invariant enters squared and rounded (the square motif's
    five inputs (a, u^2, rho(u), w^2, rho(w)), rho(l) = sqrt(l^2 + d^2) - d, against their
    formulas; the mirror's four); without a kink there is nothing to round (three inputs);
    the choice is saved in model.json and load_model rebuilds the same network."""
    import h5py

    from fenics_hom.nn.invariants import InvariantInputs
    from fenics_hom.nn.train import build_model, load_model, save

    z = torch.tensor(np.random.default_rng(2).normal(size=(7, 3)) * 0.1)
    d = 0.05

    def rho(v):
        return torch.sqrt(v * v + d * d) - d

    a, u, w = z[:, 0] + z[:, 1], z[:, 0] - z[:, 1], z[:, 2]
    x = InvariantInputs("square", d, "both")(z)
    assert x.shape == (7, 5)
    assert torch.allclose(x, torch.stack([a, u * u, rho(u), w * w, rho(w)], 1), atol=1e-15)
    assert InvariantInputs("mirror", d, "both").n_out == 4
    assert InvariantInputs("square", 0.0, "both").n_out == 3
    with pytest.raises(ValueError, match="squares"):
        InvariantInputs("square", d, "cubes")
    with pytest.raises(ValueError, match="squares"):
        TrainSettings(squares="cubes")
    make_dataset(tmp_path / "plate.h5", isotropic_D(*BOARD), max_curvature=100.0)
    with h5py.File(tmp_path / "plate.h5", "a") as f:
        f.attrs["symmetrized"] = json.dumps({"operations": ["mirror", "quarter"]})
    data = load_bending(tmp_path / "plate.h5")
    s = preset("default", parity="none", squares="both")
    m = build_model(data, s)
    assert m.invariants is not None and m.invariants.n_out == 5
    summary = {"train": {}, "validation": {}, "all_samples": {}, "train_time_s": 0.0,
               "validation_indices": []}
    history = [{"time_s": 0.0, "energy_loss": 1.0, "val_energy_max": 1.0,
                "val_moment_max": 1.0}]
    save(tmp_path / "m", m, s, data, history, summary)
    back, meta = load_model(tmp_path / "m")
    assert meta["architecture"]["squares"] == "both"
    kap = np.random.default_rng(3).normal(size=(5, 3)) * 40
    assert np.array_equal(evaluate(back, kap)[0], evaluate(m, kap)[0])


def test_input_convex_network_has_a_psd_hessian_at_any_weights():
    """Convex by construction (not by training): with every raw parameter drawn at random,
    large, the Hessian's smallest eigenvalue is >= 0 (to round-off) at curvatures spread
    over and beyond any training range; the quadratic term set from an indefinite A keeps
    its positive part."""
    torch.manual_seed(4)
    m = EnergyMLP(input_scale=20.0, energy_scale=0.5, **CONVEX)
    with torch.no_grad():
        for p in m.parameters():
            p.copy_(3 * torch.randn_like(p))
    kap = np.random.default_rng(1).normal(size=(400, 3)) * 40
    _, _, H = evaluate(m, kap)
    lam = np.linalg.eigvalsh(H)
    assert lam.min() >= -1e-12 * np.abs(lam).max()
    m.set_quadratic([1.0, 2.0, 0.0, 1.0, 0.0, 0.5])          # eigenvalues 3, -1, 0.5
    assert np.linalg.eigvalsh(m.quad_matrix().detach().numpy()).min() > 0
    with pytest.raises(ValueError, match="even monomials"):
        EnergyMLP(even=True, convex=True)


def test_rest_model_has_no_energy_or_moment_at_rest():
    torch.manual_seed(0)
    m = EnergyMLP(input_scale=10.0, energy_scale=3.0, output="linear", rest=True)
    phi, mom, _ = evaluate(m, np.zeros((1, 3)))
    assert abs(phi[0]) < 1e-15 and np.abs(mom).max() < 1e-15
    # still after the weights change the way the LM polish sets them (vector_to_parameters
    # assigns .data: the rest terms kept for frozen or no-grad evaluations must follow), in
    # every evaluation path, and frozen as load_model leaves a model
    from torch.nn.utils import vector_to_parameters

    for frozen in (False, True):
        m.requires_grad_(not frozen)
        for _ in range(2):
            flat = torch.cat([p.detach().reshape(-1) for p in m.parameters()])
            with torch.no_grad():
                vector_to_parameters(flat + 0.1 * torch.randn_like(flat), m.parameters())
            for method in ("forward", "autograd"):
                phi, mom, _ = evaluate(m, np.zeros((1, 3)), hessian=False, method=method)
                assert abs(phi[0]) < 1e-14 and np.abs(mom).max() < 1e-14, (frozen, method)
            with torch.no_grad():
                assert abs(float(m(torch.zeros(1, 3, dtype=torch.float64))[0])) < 1e-14


@pytest.mark.parametrize("arch", [{}, {"output": "linear", "rest": True, "quadratic": True},
                                  EVEN, CONVEX, SQUARE, SQUARE_KINK, SQUARE_BOTH,
                                  MIRROR_KINK])
def test_batched_hessian_matches_autograd(arch):
    torch.manual_seed(1)
    m = EnergyMLP(input_scale=100.0, energy_scale=1.0, **arch)
    kap = np.random.default_rng(0).normal(size=(5, 3)) * 50
    phi, mom, H = evaluate(m, kap)
    for i in range(5):
        Hi = torch.autograd.functional.hessian(lambda z: m(z[None])[0], torch.tensor(kap[i]))
        assert np.allclose(H[i], Hi.numpy(), rtol=1e-10, atol=1e-14)
    assert np.allclose(H, np.transpose(H, (0, 2, 1)), rtol=1e-12, atol=1e-16)


@pytest.mark.parametrize("variant, extra", [("moment", {}), ("nhylc", {}),
                                            ("moment", {"weight_convex": 1e-2}),
                                            ("moment", {"convex": "icnn"}),
                                            ("moment", {"parity": "none", "symmetry": "square",
                                                        "kink": 0.05})])
def test_lm_jacobian_matches_finite_differences(tmp_path, variant, extra):
    """The LM polish's per-sample Jacobian (vmap of reverse mode, rows reassembled from the
    parameters' blocks) against central differences of its own residual vector, all rows
    (energy, moments or ray slopes, third-order and convexity points): a wrong row or column
    order shows as an O(1) error.  (The convexity rows once failed under vmap: an in-place
    Hessian assembly.)"""
    from fenics_hom.nn.train import _Objective, build_model, lm_problem, split

    data = _data(tmp_path, "jac", isotropic_D(1e6, 0.4, 4e-3))
    s = preset("default", variant=variant, polish_points=5, **extra)
    torch.manual_seed(0)
    model = build_model(data, s)
    tr, _ = split(len(data), s.validation, s.seed)
    residual, jacobian, flat, _ = lm_problem(model, _Objective(model, data, s), tr[:7], s,
                                             torch.Generator().manual_seed(1))
    J = jacobian(flat)
    rng = np.random.default_rng(0)
    cols = rng.choice(flat.numel(), 12, replace=False)
    h = 1e-6
    for c in cols:
        e = torch.zeros_like(flat)
        e[c] = h
        fd = (residual(flat + e) - residual(flat - e)) / (2 * h)
        assert torch.allclose(J[:, c], fd, rtol=1e-5, atol=1e-7 * J.abs().max().item()), c
    assert J.shape == (len(residual(flat)), flat.numel())


@pytest.mark.parametrize("variant, arch", [
    ("moment", {"parity": "even"}), ("moment", {"parity": "none", "output": "softplus"}),
    ("no-third-order", {"parity": "none"}), ("nhylc", {"parity": "none", "rest": False}),
    ("energy-only", {"parity": "even", "quadratic": False}),
    ("moment", {"parity": "none", "symmetry": "square", "kink": 0.05}),
    ("nhylc", {"parity": "none", "symmetry": "mirror"})])
def test_lm_rows_by_one_reverse_pass_match_vmapped_reverse_mode(tmp_path, variant, arch):
    """jacobian.py's data rows (one Taylor-mode forward pass, one reverse pass, outer products)
    against torch.func's reverse mode vmapped over the rows, with Lawson-like row factors and
    weights moved off their initial values (a rest or quadratic column out of place, or a
    wrong order-1 adjoint, shows as an O(1) difference)."""
    from fenics_hom.nn.train import _Objective, build_model, lm_problem, objective_moment_rows

    data = _data(tmp_path, "rows", isotropic_D(1e6, 0.4, 4e-3))
    s = preset("default", variant=variant, polish_points=5, **arch)
    torch.manual_seed(0)
    model = build_model(data, s)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.1 * torch.randn_like(p))
    objective = _Objective(model, data, s)
    tr = np.arange(9)
    w = 0.5 + torch.rand(len(tr), 1 + objective_moment_rows(objective), dtype=torch.float64)
    J = [lm_problem(model, objective, tr, s, torch.Generator().manual_seed(1), weights=w,
                    fast_rows=fast)[1](torch.nn.utils.parameters_to_vector(model.parameters()))
         for fast in (False, True)]
    assert J[0].shape == J[1].shape
    assert torch.allclose(J[1], J[0], rtol=1e-10, atol=1e-12 * J[0].abs().max().item())


def test_levenberg_marquardt_on_a_zero_residual_problem():
    """lm.py on an exponential fit with exact data converges to the parameters (zero-residual
    Gauss-Newton: quadratic convergence, the loss floor reached in a few Jacobians)."""
    from fenics_hom.nn.lm import levenberg_marquardt

    t = torch.linspace(0, 1, 20, dtype=torch.float64)
    y = 2.0 * torch.exp(-1.5 * t)

    def residual(p):
        return p[0] * torch.exp(p[1] * t) - y

    def jacobian(p):
        e = torch.exp(p[1] * t)
        return torch.stack([e, p[0] * t * e], dim=1)

    p, f, its = levenberg_marquardt(residual, jacobian, torch.tensor([1.0, 0.0],
                                                                     dtype=torch.float64), 50)
    assert torch.allclose(p, torch.tensor([2.0, -1.5], dtype=torch.float64), atol=1e-8)
    assert f < 1e-16 and its < 20


def test_fd_slopes_exact_for_quadratic():
    k = np.array([10.0, 20.0, 30.0, -10.0, -20.0, -30.0])
    ray = np.array([0, 0, 0, 1, 1, 1])
    assert np.allclose(ray_slopes(k, 3.0 * k**2, ray), 6.0 * k, rtol=1e-12)


def _D_pair():
    Da = isotropic_D(1e6, 0.4, 4e-3)
    delta = 0.3 * Da[0, 1]
    Db = Da.copy()
    Db[0, 1] = Db[1, 0] = Da[0, 1] - 2 * delta
    Db[2, 2] = Da[2, 2] + delta
    return Da, Db


def _data(tmp_path, name, D):
    path = tmp_path / f"{name}.h5"
    make_dataset(path, D, angles=10, max_curvature=150.0, steps=6)
    return load_bending(path)


def _fit(data, variant, **kw):
    settings = TrainSettings(variant=variant, **kw)
    model, hist, summary = train(data, settings, log=lambda m: None)
    return model, summary


def _biaxial_points():
    x = np.array([[100.0, 100.0], [120.0, -60.0], [-80.0, 140.0], [60.0, 30.0]])
    out = []
    for t in (0.0, 0.7, 1.9):
        c, s = math.cos(t), math.sin(t)
        for x1, x2 in x:
            out.append([x1 * c * c + x2 * s * s, x1 * s * s + x2 * c * c, 2 * (x1 - x2) * c * s])
    return np.array(out)


def _d12(model):
    """The coupling a model implies: orthogonal moment per curvature at uniaxial states
    (m2 / k1 at kappa = (k1, 0, 0), m1 / k2 at (0, k2, 0)); D12 for a quadratic energy."""
    ks = np.array([60.0, 100.0, -80.0])
    kap = np.concatenate([np.c_[ks, 0 * ks, 0 * ks], np.c_[0 * ks, ks, 0 * ks]])
    _, m, _ = evaluate(model, kap, hessian=False)
    return float(np.mean(np.concatenate([m[:3, 1] / ks, m[3:, 0] / ks])))


@pytest.fixture(scope="module")
def plates(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("plates")
    Da, Db = _D_pair()
    return _data(tmp, "a", Da), _data(tmp, "b", Db), Da, Db


@pytest.fixture(scope="module")
def moment_fits(plates):
    da, db, _, _ = plates
    return _fit(da, "moment", **FAST), _fit(db, "moment", **FAST)


def test_moment_variant_identifies_d12(plates, moment_fits):
    """The orthogonal moments pin D12 (D12/D11 within 0.01, the issue's criterion for plates),
    and tell the two plates apart (their D12/D11 differ by 0.24); energies within 1 %."""
    _, _, Da, Db = plates
    (ma, sa), (mb, sb) = moment_fits
    assert abs(_d12(ma) - Da[0, 1]) < 0.01 * Da[0, 0]
    assert abs(_d12(mb) - Db[0, 1]) < 0.01 * Db[0, 0]
    assert sa["validation"]["energy_max"] < 0.01 and sb["validation"]["energy_max"] < 0.01


@pytest.mark.parametrize("variant", ["energy-only", "nhylc"])
def test_energy_only_methods_cannot_separate_d12(plates, variant):
    """Trained on the same energies, the baselines cannot see the moments at all: with plate b's
    moments swapped in, the network is bitwise the same, so its D12 is wrong for one plate."""
    import dataclasses

    da, db, Da, Db = plates
    assert np.allclose(da.energy, db.energy, rtol=1e-12)   # identical energy data
    swapped = dataclasses.replace(da, moment=db.moment)
    ma, _ = _fit(da, variant, **TINY)
    mb, _ = _fit(swapped, variant, **TINY)
    pts = _biaxial_points()
    pa, _, Ha = evaluate(ma, pts)
    pb, _, Hb = evaluate(mb, pts)
    assert np.array_equal(pa, pb) and np.array_equal(Ha, Hb)
    d = _d12(ma)
    assert max(abs(d - Da[0, 1]), abs(d - Db[0, 1])) >= 0.5 * abs(Da[0, 1] - Db[0, 1])
    # while the moment variant does see them
    mc, _ = _fit(da, "moment", **TINY)
    md, _ = _fit(swapped, "moment", **TINY)
    assert not np.array_equal(evaluate(mc, pts)[0], evaluate(md, pts)[0])


def test_trained_model_is_stable_beyond_range(moment_fits):
    from fenics_hom.nn.report import stability

    model = moment_fits[0][0]
    st = stability(model, 150.0)
    for rng in st.values():     # the plate's data are convex: so must the fit be
        assert rng["energy_finite"] and rng["energy_positive"]
        assert rng["non_psd_fraction"] <= 0.01


def _plate_data(tmp_path, plate, name):
    path = tmp_path / f"{name}.h5"
    D = isotropic_D(*plate)
    make_dataset(path, D)     # the paper's protocol: 25 directions, +-150 1/m, 750 samples
    return load_bending(path), D


def test_default_is_scale_invariant(tmp_path):
    """The default preset works in units taken from the data: the film's and the board's
    datasets (energies 3.4e8 apart) train to the same dimensionless energy, so either's
    network is the other's times the ratio of their stiffnesses."""
    film, Df = _plate_data(tmp_path, FILM, "film")
    board, Db = _plate_data(tmp_path, BOARD, "board")
    # LM and a Lawson round, as shipped, but short
    s = preset("default", epochs=30, polish_iterations=5, minimax_rounds=1,
               minimax_iterations=3, log_every=10**9)
    mf, _, _ = train(film, s, log=lambda m: None)
    mb, _, _ = train(board, s, log=lambda m: None)
    kap = _biaxial_points()
    pf, gf, Hf = evaluate(mf, kap)
    pb, gb, Hb = evaluate(mb, kap)
    ratio = Db[0, 0] / Df[0, 0]
    assert np.allclose(pb, ratio * pf, rtol=1e-9, atol=0)
    assert np.allclose(Hb, ratio * Hf, rtol=1e-8, atol=1e-9 * np.abs(Hb).max())


def test_default_recovers_plate_theory_biaxially(tmp_path):
    """`fenics-hom train` with no flags, on a closed-form plate's uniaxial data: plate
    theory's energy at double curvature within 1 % and D12/D11 within 0.01 (the issue's
    criterion); its Hessian PSD (the data are convex).  The soft film here; the board, 3.4e8
    stiffer, trains to the same network up to that factor (test_default_is_scale_invariant)."""
    from fenics_hom.nn.report import stability

    data, D = _plate_data(tmp_path, FILM, "plate")
    model, _, summary = train(data, preset("default", log_every=10**9), log=lambda m: None)
    kap = _biaxial_points()
    phi, _, H = evaluate(model, kap)
    truth = 0.5 * np.einsum("ni,ij,nj->n", kap, D, kap)
    assert np.max(np.abs(phi - truth) / truth) < 0.01
    assert abs(_d12(model) / D[0, 0] - D[0, 1] / D[0, 0]) < 0.01
    assert abs(H[:, 0, 1].mean() / D[0, 0] - D[0, 1] / D[0, 0]) < 0.01
    st = stability(model, 150.0)
    assert st["training_range"]["non_psd_fraction"] <= 0.01
    assert st["beyond"]["non_psd_fraction"] <= 0.01


def test_paper_preset_is_the_authors_protocol():
    s = preset("paper")
    assert (s.epochs, s.epochs_fine, s.lr, s.lr_fine, s.batch_size) == (1000, 500, 1e-3, 1e-4, 16)
    assert (s.weight_moment, s.weight_third, s.third_units, s.third_terms) == (
        1.0, 100.0, "reference", "all")
    assert s.polish_iterations == 0 and s.output == "softplus" and not s.rest
    assert s.validation == 0.05 and (s.width, s.depth) == (32, 4)


def test_error_statistics_both_ways():
    """Ours (max of absolute per-sample errors) and the authors' printout (max of signed
    1 - Phi/psi and signed moment components over |m|), by hand on a model of known error."""
    from fenics_hom.nn.data import BendingData
    from fenics_hom.nn.train import errors

    class Scaled(torch.nn.Module):      # Phi = 1.01 psi for psi = 1/2 |k|^2
        def forward(self, k):
            return 1.01 * 0.5 * (k**2).sum(-1)

    kap = np.array([[1.0, 2.0, 0.5], [0.3, 0.2, 0.1], [2.0, 1.0, 1.0]])
    psi = 0.5 * (kap**2).sum(1)
    d = BendingData(kap, kap.copy(), psi, np.zeros(3), np.ones(3), np.arange(3), psi, "m",
                    "", "")
    e = errors(Scaled(), d, np.arange(3))
    assert e["energy_max"] == pytest.approx(0.01) and e["moment_max"] == pytest.approx(0.01)
    assert e["signed_energy_max"] == pytest.approx(-0.01)
    # (m - dPhi/dk)_i / |m| = -0.01 k_i / |k|: the largest is at the smallest k_i / |k|
    assert e["signed_moment_max"] == pytest.approx(-0.01 * 0.5 / math.sqrt(5.25))


def test_train_energy_report_commands(tmp_path):
    data = tmp_path / "syn.h5"
    exe = [sys.executable, "-m", "fenics_hom"]
    assert subprocess.run(exe + ["synthetic", "--out", str(data), "--angles", "6", "--steps",
                                 "4"]).returncode == 0
    r = subprocess.run(exe + ["train", str(data), "--out", str(tmp_path / "m"), "--epochs", "30",
                              "--epochs-fine", "5", "--polish-iterations", "5"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    assert meta["variant"] == "moment" and meta["data"]["sha256"]
    assert (tmp_path / "m" / "loss.png").exists()
    bad = subprocess.run(exe + ["train", str(data), "--out", str(tmp_path / "x"), "--validation",
                                "1.5"], capture_output=True, text=True)
    assert bad.returncode == 2 and "--validation" in bad.stderr
    # settings out of range and invariant inputs that cannot be built: refused before
    # training, nothing written
    for flags, says in ((["--kink", "-1"], "--kink = -1.0: must be >= 0"),
                        (["--minimax-step", "0"], "--minimax-step = 0.0: must be in (0, 1]"),
                        (["--symmetry", "square"], "give --parity none"),
                        (["--symmetry", "mirror", "--convex", "icnn"], "not invariants")):
        bad = subprocess.run(exe + ["train", str(data), "--out", str(tmp_path / "x"), *flags],
                             capture_output=True, text=True)
        assert bad.returncode == 2 and says in bad.stderr, bad.stderr
    assert not (tmp_path / "x").exists()
    e = subprocess.run(exe + ["energy", str(tmp_path / "m"), "--curvature", "50", "-20", "10",
                              "--json"], capture_output=True, text=True)
    out = json.loads(e.stdout)
    assert set(out) >= {"energy_density", "moment", "hessian"}
    assert np.array(out["hessian"]).shape == (3, 3) and out["in_training_range"]
    far = subprocess.run(exe + ["energy", str(tmp_path / "m"), "--curvature", "400", "0", "0",
                                "--json"], capture_output=True, text=True)
    assert far.returncode == 0 and "outside the trained range" in far.stderr
    strict = subprocess.run(exe + ["energy", str(tmp_path / "m"), "--curvature", "400", "0", "0",
                                   "--strict"], capture_output=True, text=True)
    assert strict.returncode == 2 and "150" in strict.stderr
    rep = subprocess.run(exe + ["report", str(tmp_path / "m"), str(data)], capture_output=True,
                         text=True)
    assert rep.returncode == 0, rep.stderr
    assert (tmp_path / "m" / "report" / "polar.png").exists()


def test_report_names_the_samples_with_the_largest_errors(tmp_path):
    """report.worst_samples lists the validation samples where a fit is loosest: its first
    entries are the Table 1 maxima, the errors fall down the list, and each sample's principal
    curvatures and direction are those of its curvature tensor (eigenvalues; a tensor built
    by rotating diag(k1, k2) by a known angle)."""
    from fenics_hom.nn.report import principal, worst_samples
    from fenics_hom.nn.train import errors

    make_dataset(tmp_path / "plate.h5", isotropic_D(*BOARD), max_curvature=100.0)
    d = load_bending(tmp_path / "plate.h5")
    torch.manual_seed(0)
    m = EnergyMLP(input_scale=100.0, energy_scale=float(np.abs(d.energy).max()), rest=True,
                  quadratic=True)
    idx = np.arange(0, len(d), 3)
    worst, table = worst_samples(m, d, idx, n=4), errors(m, d, idx)
    for name in ("energy", "moment"):
        e = [r["error"] for r in worst[name]]
        assert len(e) == 4 and e == sorted(e, reverse=True)
        assert e[0] == pytest.approx(table[f"{name}_max"], rel=1e-12)
        assert {r["sample"] for r in worst[name]} <= set(idx.tolist())
        for r in worst[name]:      # the larger-magnitude curvature first
            assert abs(r["k_major"]) >= abs(r["k_minor"]) and -90 < r["angle_deg"] <= 90
    k1, k2, angle = principal(d.curvature)
    K = d.curvature
    lam = np.linalg.eigvalsh(np.stack([np.stack([K[:, 0], K[:, 2] / 2], -1),
                                       np.stack([K[:, 2] / 2, K[:, 1]], -1)], 1))
    np.testing.assert_allclose(np.c_[k2, k1], lam, atol=1e-9 * np.abs(K).max())
    t = np.radians(30.0)
    R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    T = R @ np.diag([5.0, -2.0]) @ R.T
    p1, p2, a = principal(np.array([[T[0, 0], T[1, 1], 2 * T[0, 1]]]))
    assert (p1[0], p2[0], a[0]) == (pytest.approx(5.0), pytest.approx(-2.0), pytest.approx(30.0))
    # a uniaxial sample bent at -20 1/m along 120 degrees (-60): k_major -20 along -60
    t = np.radians(120.0)
    n_ = np.array([np.cos(t), np.sin(t)])
    T = -20.0 * np.outer(n_, n_)
    d1 = replace(d, curvature=np.array([[T[0, 0], T[1, 1], 2 * T[0, 1]]]),
                 energy=d.energy[:1], moment=d.moment[:1])
    r = worst_samples(m, d1, [0], n=1)["energy"][0]
    assert (r["k_major"], r["k_minor"], r["angle_deg"]) == (
        pytest.approx(-20.0), pytest.approx(0.0, abs=1e-9), pytest.approx(-60.0))


def test_membrane_energy_from_stretch_sweep(tmp_path):
    """Stretch datasets train the membrane energy: for an SVK-like quadratic truth written in
    the stretch schema (p = sym(F S) stored, S = C E the truth), the loader recovers d psi/dE
    exactly and the fitted stress dPhi/dE matches it."""
    from fenics_hom.io import write_dataset
    from fenics_hom.nn.data import load_any

    rng = np.random.default_rng(0)
    C = np.array([[4.0, 1.2, 0.0], [1.2, 4.0, 0.0], [0.0, 0.0, 1.4]]) * 1e3   # N/m
    E = rng.uniform(-0.05, 0.1, size=(300, 3))
    n = E @ C.T
    psi = 0.5 * np.sum(E * n, axis=1)
    # the symmetric macro F with 1/2 (F^T F - I) = E, and p = sym(F S) as a sweep stores it
    Et = np.stack([np.stack([E[:, 0], 0.5 * E[:, 2]], -1),
                   np.stack([0.5 * E[:, 2], E[:, 1]], -1)], 1)
    w, Q = np.linalg.eigh(np.eye(2) + 2 * Et)
    F = np.einsum("nij,nj,nkj->nik", Q, np.sqrt(w), Q)
    S = np.stack([np.stack([n[:, 0], n[:, 2]], -1), np.stack([n[:, 2], n[:, 1]], -1)], 1)
    FS = F @ S
    P = 0.5 * (FS + np.swapaxes(FS, 1, 2))
    cols = {"green_strain": E, "membrane_stress": np.zeros_like(n), "energy_density": psi,
            "macro_F": F, "membrane_force": np.stack([P[:, 0, 0], P[:, 1, 1], P[:, 0, 1]], 1),
            "ray": np.arange(300), "step": np.zeros(300)}
    path = tmp_path / "stretch.h5"
    write_dataset(path, cols, {"mode": "stretch"})
    data, kind = load_any(path)
    assert kind == "membrane" and data.moment_key == "membrane_conjugate"
    assert np.allclose(data.moment, n[data.ray], rtol=1e-10, atol=1e-9)   # S from p and F
    model, _, summary = train(data, TrainSettings(weight_third=0.0, **FAST), log=lambda m: None)
    assert summary["validation"]["moment_max"] < 0.1


def test_training_range_is_judged_by_principal_curvature():
    """The range check compares principal curvatures with the trained |k| (the rays are
    uniaxial): a pure twist k12 has principal curvatures +-k12, while its Voigt component
    2 k12 is twice that (the old check warned at half the range)."""
    from fenics_hom.nn.data import principal_curvatures_max

    rng = np.random.default_rng(3)
    kap = rng.normal(size=(200, 3)) * 100.0
    ref = [np.abs(np.linalg.eigvalsh([[a, c / 2], [c / 2, b]])).max() for a, b, c in kap]
    assert np.allclose(principal_curvatures_max(kap), ref, rtol=1e-12)
    assert principal_curvatures_max([0.0, 0.0, 2 * 90.0]) == pytest.approx(90.0)
    assert principal_curvatures_max([-120.0, 30.0, 0.0]) == pytest.approx(120.0)


def test_membrane_stability_sees_indefinite_compression():
    """A convex energy is PSD everywhere on the strain box; psi = E11^4 - a E11^2 (a double
    well: in-plane buckling) is indefinite exactly where |E11| < sqrt(a/6), which the
    compressive half's fraction counts."""
    from fenics_hom.nn.report import membrane_stability

    class Energy(torch.nn.Module):
        def __init__(self, a):
            super().__init__()
            self.a = a

        def forward(self, e):
            return e[:, 0]**4 - self.a * e[:, 0]**2 + e[:, 1]**2 + e[:, 2]**2

    box = np.array([[-0.1, -0.05, -0.05], [0.1, 0.05, 0.05]])
    assert membrane_stability(Energy(-1.0), box)["strain_box"]["non_psd_fraction"] == 0.0
    a = 6 * 0.05**2                       # indefinite for |E11| < 0.05
    st = membrane_stability(Energy(a), box, n=11)
    # E11 on 11 points in [-0.1, 0.1]: -0.04 ... 0.04 (5 of 11) indefinite; of the E11 <= 0
    # half (6 points) 3: -0.04, -0.02, 0.0
    assert st["strain_box"]["non_psd_fraction"] == pytest.approx(5 / 11)
    assert st["compressive"]["non_psd_fraction"] == pytest.approx(3 / 6)
    assert st["sample_hull"]["points"] == 0          # two samples span no volume
    # samples on the axes (an octahedron inside the same box): its hull holds the middle of
    # the grid, where the double well is indefinite, so a larger share there than in the box
    octa = np.array([[s * 0.1, 0, 0] for s in (-1, 1)] + [[0, s * 0.05, 0] for s in (-1, 1)]
                    + [[0, 0, s * 0.05] for s in (-1, 1)])
    st = membrane_stability(Energy(a), octa, n=11)
    hull = st["sample_hull"]
    assert 0 < hull["points"] < 11**3 and hull["non_psd_fraction"] > 5 / 11 + 0.1


def test_lawson_rounds_approach_the_minimax_fit():
    """Lawson's reweighting (train.lawson_update, as the LM polish's minimax rounds use it)
    turns a least-squares fit into the minimax one: the best uniform straight line to x^2 on
    [0, 1] is x - 1/8 with max error 1/8 (Chebyshev's equioscillation), where least squares
    gives x - 1/6 (on 201 points: 0.166)."""
    from fenics_hom.nn.lm import levenberg_marquardt
    from fenics_hom.nn.train import lawson_update

    x = torch.linspace(0, 1, 201, dtype=torch.float64)
    w = torch.ones(len(x), 1, dtype=torch.float64)
    A = torch.stack([torch.ones_like(x), x], 1)

    def residual(p):
        return w[:, 0] * (A @ p - x**2)

    def jacobian(p):
        return w * A

    p, _, _ = levenberg_marquardt(residual, jacobian, torch.zeros(2, dtype=torch.float64), 20)
    assert float((A @ p - x**2).abs().max()) == pytest.approx(1 / 6, rel=0.01)
    ls = p.clone()
    for _ in range(30):
        lawson_update(w, residual(p).detach(), 1)
        p, _, _ = levenberg_marquardt(residual, jacobian, p, 20)
    assert float((A @ p - x**2).abs().max()) == pytest.approx(1 / 8, rel=0.005)
    # the shorter step (weights times the error's square root) heads for the same fit
    p = ls
    w[:] = 1.0
    for _ in range(60):
        lawson_update(w, residual(p).detach(), 1, step=0.5)
        p, _, _ = levenberg_marquardt(residual, jacobian, p, 20)
    assert float((A @ p - x**2).abs().max()) == pytest.approx(1 / 8, rel=0.005)


def test_lawson_update_multiplies_each_terms_weights_by_its_error_to_the_step():
    """train.lawson_update on two samples with an energy row and two moment rows: the squared
    weights times the energy error (the moment error's norm) to the power `step`, each term
    renormalized to mean 1, floored at 1e-3; the residuals it is given are weighted."""
    from fenics_hom.nn.train import lawson_update

    w = torch.tensor([[1.0, 2.0, 2.0], [1.0, 1.0, 1.0]], dtype=torch.float64)
    err = torch.tensor([[0.04, 0.3, 0.4], [0.01, 0.0, 1e-9]], dtype=torch.float64)
    for step in (1.0, 0.5):
        u = w.clone()
        lawson_update(u, (w * err).reshape(-1), 3, step)
        e = np.array([0.04, 0.01]) ** step
        we = e / e.mean()
        mom = np.array([4 * 0.5**step, 1e-9**step])
        wm = np.maximum(mom / mom.mean(), 1e-3)
        assert np.allclose(u[:, 0].numpy() ** 2, we)
        assert np.allclose(u[:, 1].numpy() ** 2, wm) and np.allclose(u[:, 2], u[:, 1])


def test_kept_round_is_the_latest_within_the_tie_of_the_best():
    """train.kept_round: the best held-out max wins unless a later round is within LAWSON_TIE
    (10 %) of it; a worse later round never does, nor does an earlier near-tie."""
    from fenics_hom.nn.train import kept_round

    assert kept_round([1.0, 0.5, 0.54, 0.8]) == 2       # 0.54 <= 1.1 * 0.5
    assert kept_round([1.0, 0.5, 0.56, 0.8]) == 1       # 0.56 > 0.55
    assert kept_round([0.3, 0.5, 0.4]) == 0             # the fit before the rounds
    assert kept_round([0.52, 0.5]) == 1                 # an earlier near-tie loses


def test_polar_magnitudes_from_contact_onset(tmp_path):
    """report.contact_magnitudes: on the closing side (k < 0 here), the last curvature with
    no pair on any ray, the first with one, and the range's end; None without contact."""
    import h5py

    from fenics_hom.nn.report import contact_magnitudes

    k = np.concatenate([np.arange(1, 9), -np.arange(1, 9)] * 2).astype(float)
    pairs = np.where(k <= -6, 3, 0)
    pairs[(k == -5)] = [0, 2]          # onset on one ray first
    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as f:
        f["samples/curvature_magnitude"] = k
        f["samples/contact_pairs"] = pairs
    assert contact_magnitudes(path) == [-4.0, -5.0, -8.0]
    with h5py.File(path, "a") as f:
        f["samples/contact_pairs"][...] = 0
    assert contact_magnitudes(path) is None


def test_models_script_retrains_when_a_default_changes(tmp_path, monkeypatch):
    """scripts/models.py keeps a committed model only if its data, its flags and the settings
    they resolve to today all match: a changed default (e.g. the polish length) makes every
    model trained with the old one stale, not only those whose flags changed."""
    import importlib.util
    from dataclasses import asdict

    from fenics_hom.nn.data import file_hash

    spec = importlib.util.spec_from_file_location(
        "models_script", Path(__file__).parents[1] / "scripts" / "models.py")
    models = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(models)
    monkeypatch.setattr(models, "ROOT", tmp_path)
    make_dataset(tmp_path / "d.h5", isotropic_D(*BOARD), max_curvature=100.0)
    flags = ["--batch-size", "64"]
    meta = {"kind": "bending", "data": {"sha256": file_hash(tmp_path / "d.h5")},
            "command": flags, "settings": asdict(preset("default", batch_size=64))}
    (tmp_path / "models" / "m").mkdir(parents=True)
    path = tmp_path / "models" / "m" / "model.json"
    path.write_text(json.dumps(meta))
    assert models.up_to_date("m", "d.h5", flags)
    assert not models.up_to_date("m", "d.h5", [])                     # other flags
    old = {**meta["settings"], "polish_iterations": meta["settings"]["polish_iterations"] // 2}
    path.write_text(json.dumps({**meta, "settings": old}))
    assert not models.up_to_date("m", "d.h5", flags)                  # another default
    # a setting added since a model was trained counts at the value it was trained with: a
    # model.json without minimax_step took Lawson's full step, no longer the default's
    legacy = {k: v for k, v in meta["settings"].items() if k != "minimax_step"}
    assert models.BEFORE_ADDED["minimax_step"] != preset("default").minimax_step
    path.write_text(json.dumps({**meta, "settings": legacy}))
    assert not models.up_to_date("m", "d.h5", flags)
    pinned = [*flags, "--minimax-step", "1"]
    path.write_text(json.dumps({**meta, "command": pinned, "settings": legacy}))
    assert models.up_to_date("m", "d.h5", pinned)
    # ... and without Lawson rounds (the paper's protocol) the step is never used
    paper = {k: v for k, v in asdict(preset("paper")).items() if k != "minimax_step"}
    path.write_text(json.dumps({**meta, "command": ["--preset", "paper"], "settings": paper}))
    assert models.up_to_date("m", "d.h5", ["--preset", "paper"])


def test_lawson_rounds_keep_the_round_with_the_smallest_held_out_max(tmp_path, capsys,
                                                                    monkeypatch):
    """The polish's Lawson rounds are not monotone in the max error (on the structured sheet a
    round made it worse); the model returned is the round, or the state before them, with the
    smallest max over the training samples held out of the reweighting (the latest within
    LAWSON_TIE of it).  Here the last round is spoiled on purpose (its parameters shaken), so
    returning the last round would fail."""
    from fenics_hom.nn import lm
    from fenics_hom.nn.train import LAWSON_TIE, errors, lawson_holdout, split

    real, calls = lm.levenberg_marquardt, []

    def spoil_last(residual, jacobian, p0, iterations, callback=None, **kw):
        calls.append(1)
        p, f, it = real(residual, jacobian, p0, iterations, callback, **kw)
        if len(calls) == 4:                           # the polish, then rounds 1, 2, 3
            p = p + 1e-2 * torch.randn(p.shape, dtype=p.dtype,
                                       generator=torch.Generator().manual_seed(0))
        return p, f, it

    monkeypatch.setattr(lm, "levenberg_marquardt", spoil_last)
    path = tmp_path / "nonlinear.h5"
    make_dataset(path, isotropic_D(1e6, 0.4, 4e-3), 0.3, angles=8, steps=5)
    data = load_bending(path)
    s = preset("default", epochs=20, polish_iterations=8, minimax_rounds=3,
               minimax_iterations=3, log_every=10**9)
    model, _, _ = train(data, s, log=lambda m: None)
    printed = [float(line.split()[-1]) for line in capsys.readouterr().err.splitlines()
               if line.startswith("lawson") and "max" in line]
    assert len(printed) == 4 and len(calls) == 4      # before the rounds, then three rounds
    assert printed[-1] > min(printed)                 # the spoiled round is worse
    tr, _ = split(len(data), s.validation, s.seed)
    held = tr[lawson_holdout(len(tr), s.minimax_holdout, s.seed)]
    assert 0 < len(held) < len(tr)
    e = errors(model, data, held)
    # the latest state within LAWSON_TIE of the best held-out max
    kept = max(i for i, v in enumerate(printed) if v <= (1 + LAWSON_TIE) * min(printed))
    assert kept < 3
    assert e["energy_max"] + e["moment_max"] == pytest.approx(printed[kept], rel=1e-3)


def test_lawson_rounds_do_not_trade_the_fit_for_samples_it_cannot_follow(tmp_path, capsys):
    """A few training samples the network cannot follow (energies 5 % off a smooth plate:
    outliers, as an unresolved feature is to a smooth fit) draw Lawson's weights; the rounds
    then cut the training max but spoil the fit elsewhere, which the held-out samples show,
    so the least-squares fit before the rounds is kept.  Choosing by the training max would
    take a reweighted round."""
    from fenics_hom.nn.train import errors, lawson_holdout, split

    path = tmp_path / "plate.h5"
    make_dataset(path, isotropic_D(1e6, 0.4, 4e-3), 0.3, angles=8, steps=5)
    data = load_bending(path)
    s = preset("default", epochs=20, polish_iterations=30, minimax_rounds=3,
               minimax_iterations=10, log_every=10**9)
    tr, _ = split(len(data), s.validation, s.seed)
    held = set(tr[lawson_holdout(len(tr), s.minimax_holdout, s.seed)])
    bad = [i for i in tr if i not in held][:3]
    data.energy[bad] *= 1.05
    data.moment[bad] *= 1.05
    model, _, _ = train(data, s, log=lambda m: None)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("lawson")
             and "max" in ln]
    printed = [float(ln.split()[-1]) for ln in lines]
    assert "held-out" in lines[0] and len(printed) == 4
    assert min(printed[1:]) > printed[0]           # every round worse on the held-out samples
    e = errors(model, data, sorted(held))
    assert e["energy_max"] + e["moment_max"] == pytest.approx(printed[0], rel=1e-3)
    # the same with the training max as the judge: a round is taken
    capsys.readouterr()
    train(data, replace(s, minimax_holdout=0.0), log=lambda m: None)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("lawson")
             and "max" in ln]
    printed = [float(ln.split()[-1]) for ln in lines]
    assert "training" in lines[0] and min(printed[1:]) < printed[0]


def _homogeneous_data(a: float, n_angles: int = 48, n_k: int = 8):
    """psi = r^2 (1 + a cos 8 phi) in the (k11, k22) plane, exact gradients: convex along
    every ray for |a| < 1; its Hessian in polar form, [[2g, g'], [g', 2g + g'']] with
    g = 1 + a cos 8phi, indefinite where 2g + g'' = 2 - 62 a cos 8phi < 0 (so convex for
    a < 1/31)."""
    from fenics_hom.nn.data import BendingData

    phi, r = np.meshgrid(np.linspace(0, 2 * np.pi, n_angles, endpoint=False),
                         np.linspace(10.0, 150.0, n_k), indexing="ij")
    phi, r = phi.ravel(), r.ravel()
    x = np.stack([r * np.cos(phi), r * np.sin(phi), 0 * r], 1)
    g, dg = 1 + a * np.cos(8 * phi), -8 * a * np.sin(8 * phi)
    m = 2 * x * g[:, None] + dg[:, None] * np.stack([-x[:, 1], x[:, 0], 0 * r], 1)
    return BendingData(curvature=x, moment=m, energy=r**2 * g, angle=phi, k=r,
                       ray=np.repeat(np.arange(n_angles), n_k), fd_slope=0 * r,
                       moment_key="moment", sha256="", path="")


def test_pair_convexity_sees_non_convexity_across_rays(tmp_path):
    """The first-order test passes exact data of a convex energy (a = 0.01) and fails data
    that are convex along every ray but not as a function (a = 0.5), at every direction where
    the Hessian is indefinite (near phi = 0, pi/4, ...)."""
    from fenics_hom.nn.report import pair_convexity, plot_nonconvex

    good = pair_convexity(_homogeneous_data(0.01))
    assert good["convex"] and good["min_gap_relative"] > -1e-12
    data = _homogeneous_data(0.5)
    bad = pair_convexity(data)
    assert not bad["convex"] and bad["min_gap_relative"] < -0.01
    # where 2 g + g'' < 0 the tangent plane cuts the graph at the neighbouring rays
    w = bad["worst_per_sample"]
    concave = 2 - 62 * 0.5 * np.cos(8 * data.angle) < 0
    assert np.all(w[concave] < -1e-3)
    plot_nonconvex(tmp_path / "nonconvex.png", data, bad)
    assert (tmp_path / "nonconvex.png").stat().st_size > 1000


@pytest.mark.parametrize("inputs", [{}, {"even": True}, {"symmetry": "square"},
                                    {"symmetry": "square", "kink": 0.05},
                                    {"symmetry": "square", "kink": 0.05, "squares": "both"},
                                    {"symmetry": "mirror", "kink": 0.05}])
@pytest.mark.parametrize("output", ["linear", "softplus"])
def test_forward_sweep_derivatives_equal_autograd(inputs, output):
    """model.forward_derivatives (the macro scale's Hessians without autograd) against
    autograd's energy, gradient and Hessian, with the rest normalization and the quadratic
    term on and off: the same to round-off (a wrong chain-rule term is O(1))."""
    from fenics_hom.nn.model import forward_derivatives

    torch.manual_seed(0)
    k = torch.randn(300, 3, dtype=torch.float64) * 80
    for rest in (False, True):
        for quadratic in (False, True):
            m = EnergyMLP(16, 3, 120.0, 3.0, output, rest, quadratic, **inputs)
            if quadratic:
                with torch.no_grad():
                    m.quad.copy_(torch.randn(6, dtype=torch.float64))
            ref = evaluate(m, k.numpy(), method="autograd")
            got = evaluate(m, k.numpy(), method="forward")
            for r, g in zip(ref, got):
                assert np.abs(g - r).max() <= 1e-12 * np.abs(r).max()
            phi, mom, H = forward_derivatives(m, k, hessian=False)
            assert H is None and np.allclose(mom.numpy(), ref[1], rtol=0, atol=1e-12 * np.abs(
                ref[1]).max())
    with pytest.raises(ValueError, match="method"):
        evaluate(m, k.numpy(), method="taylor")
