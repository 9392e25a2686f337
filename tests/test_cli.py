"""Command contracts: probe --json, sweep (HDF5 schema, resume, interruption, MPI)."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

PLATE_TOML = """
[cell]
type = "plate"
size = [0.004, 0.004]
thickness = 0.001
[material]
model = "neo-hookean"
youngs_modulus = 1.0e6
poisson_ratio = 0.3
[mesh]
element = "tet10"
size = 0.002
"""

EXE = [sys.executable, "-m", "fenics_hom"]


@pytest.fixture
def cell(tmp_path):
    p = tmp_path / "plate.toml"
    p.write_text(PLATE_TOML)
    return p


def run(args, **kw):
    return subprocess.run(EXE + [str(a) for a in args], capture_output=True, text=True, **kw)


def test_probe_json_contract(cell):
    r = run(["probe", cell, "--curvature", "3", "--angle", "0.25", "--json"])
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)   # stdout carries only the JSON object
    for key in ("energy_density", "moment", "curvature", "macro_F", "newton_iterations",
                "residual_norm", "dofs", "wall_time_s"):
        assert key in out
    assert len(out["moment"]) == 3 and len(out["curvature"]) == 3
    assert np.array(out["macro_F"]).shape == (2, 2)
    assert out["moment"][0] > 0      # k > 0: top fibres stretch, m11 > 0
    fixed = json.loads(run(["probe", cell, "--curvature", "3", "--angle", "0.25", "--json",
                            "--fix-macro"]).stdout)
    assert fixed["macro_F"] == [[1.0, 0.0], [0.0, 1.0]]


def test_probe_bad_input_exit_code_and_message(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PLATE_TOML.replace("poisson_ratio = 0.3", "poisson_ratio = 0.5"))
    r = run(["probe", bad, "--curvature", "1", "--json"])
    assert r.returncode == 2
    assert "bad.toml" in r.stderr and "poisson_ratio" in r.stderr
    # a number that is not finite: refused by name before anything runs (was a traceback,
    # or for energy a NaN printed with exit 0)
    root = Path(__file__).resolve().parents[1]
    for args in (["probe", root / "cells" / "structured.toml", "--curvature", "nan"],
                 ["probe", root / "cells" / "structured.toml", "--curvature", "1", "--angle",
                  "inf"],
                 ["energy", root / "models" / "structured-moment", "--curvature", "nan", "0",
                  "0"]):
        r = run(args)
        assert r.returncode == 2 and "invalid finite value" in r.stderr, r.stderr


def test_sweep_refuses_zero_rays_or_steps(cell, tmp_path):
    """--angles 0 or --steps 0 is refused naming the flag (it used to fall back to the
    default: a full 750-sample sweep for --angles 0), and nothing is written."""
    for flag in ("--angles", "--steps"):
        for mode in ("bending", "stretch"):
            out = tmp_path / f"{mode}{flag}.h5"
            r = run(["sweep", cell, "--out", out, "--mode", mode, flag, "0"])
            assert r.returncode == 2 and f"{flag} = 0" in r.stderr and ">= 1" in r.stderr, (
                r.stderr)
            assert not out.exists()
    r = run(["sweep", cell, "--out", tmp_path / "s.h5", "--mode", "stretch", "--strain-step",
             "0"])
    assert r.returncode == 2 and "--strain-step" in r.stderr


def test_sweep_keeps_an_existing_file_that_is_not_a_sweep(cell, tmp_path):
    """--out naming a file that is not a sweep (not HDF5 at all): exit 2 naming it, and the
    file is left as it was (it was a traceback, exit 1)."""
    junk = tmp_path / "notes.h5"
    junk.write_text("not a sweep")
    r = run(["sweep", cell, "--out", junk, "--angles", "2", "--steps", "1"])
    assert r.returncode == 2 and "not a sweep dataset" in r.stderr and str(junk) in r.stderr
    assert junk.read_text() == "not a sweep"


def test_probe_writes_xdmf(cell, tmp_path):
    r = run(["probe", cell, "--curvature", "20", "--xdmf", tmp_path / "viz"])
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "viz" / "probe.xdmf").exists() and (tmp_path / "viz" / "probe.h5").exists()


def _read(path):
    from fenics_hom.io import read_dataset

    return read_dataset(path)


def test_sweep_schema_resume_and_interrupt(cell, tmp_path):
    out = tmp_path / "sweep.h5"
    args = ["sweep", cell, "--out", out, "--angles", "3", "--steps", "4", "--max-curvature", "40"]
    proc = subprocess.Popen(EXE + [str(a) for a in args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while not out.exists() and time.time() - t0 < 300:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)      # the hardest interruption
    proc.wait()
    cols, attrs, _ = _read(out)           # the file left behind is complete and readable
    n_first = len(cols["ray"])
    assert 0 < n_first <= 24 and attrs["planned_samples"] == 24
    # a kill between writing the next version's temporary file and renaming it leaves that
    # file (nothing catches SIGKILL); the next run removes it (io.py _temporary)
    (tmp_path / ".sweep.h5.tmp999999999").write_text("a dead writer's leftover")

    r = run(args + ["--json"])
    assert r.returncode == 0, r.stderr
    assert not [p for p in os.listdir(tmp_path) if ".tmp" in p]
    summary = json.loads(r.stdout)
    assert summary["samples"] == 24 and summary["new_samples"] == 24 - n_first
    cols, attrs, fails = _read(out)
    assert attrs["complete"] and not fails
    assert cols["moment"].shape == (24, 3) and cols["curvature"].shape == (24, 3)
    assert cols["macro_F"].shape == (24, 2, 2)
    assert len({(a, b) for a, b in zip(cols["ray"], cols["step"])}) == 24
    assert attrs["config"]["cell"]["thickness"] == 0.001 and "dolfinx" in attrs["versions"]
    again = json.loads(run(args + ["--json"]).stdout)
    assert again["new_samples"] == 0

    other = run(["sweep", cell, "--out", out, "--angles", "5", "--steps", "4"])
    assert other.returncode == 2 and "different" in other.stderr


def test_sweep_extended_by_extra_angles(cell, tmp_path):
    """--extra-angles appended to a finished sweep's own extend it: the old samples stay
    (none re-solved), the new rays follow with the next indices, and the isotropic plate's
    extra ray on the axis carries the same energy as a regular ray (isotropy: psi depends on
    |k| alone).  Anything else on an existing file is refused (exit 2)."""
    out = tmp_path / "sweep.h5"
    base = ["sweep", cell, "--out", out, "--angles", "2", "--steps", "2",
            "--max-curvature", "30", "--angle-offset", "0.5", "--json"]
    first = json.loads(run(base).stdout)
    assert first["samples"] == 8
    r = run(base + ["--extra-angles", "0", "90"])
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["samples"] == 16 and summary["new_samples"] == 8
    cols, attrs, fails = _read(out)
    assert attrs["complete"] and not fails and attrs["planned_samples"] == 16
    assert attrs["sweep"]["plan"]["extra_angles"] == [0.0, 90.0]
    extra = cols["ray"] >= 4
    assert sorted(set(np.round(np.degrees(cols["angle"][extra]), 9))) == [0.0, 90.0]
    for kk in (15.0, 30.0, -30.0):
        on = cols["energy_density"][extra & np.isclose(cols["curvature_magnitude"], kk)]
        off = cols["energy_density"][~extra & np.isclose(cols["curvature_magnitude"], kk)]
        assert np.allclose(on, off[0], rtol=1e-6)
    # a shorter list than the file's, or another plan, is not an extension
    assert run(base + ["--extra-angles", "0"]).returncode == 2
    assert run(base[:-1] + ["--extra-angles", "0", "90", "200"]).returncode == 2


def test_sweep_mpi_matches_serial(cell, tmp_path):
    args = ["--angles", "2", "--steps", "2", "--max-curvature", "30"]
    serial, par = tmp_path / "s.h5", tmp_path / "p.h5"
    assert run(["sweep", cell, "--out", serial] + args).returncode == 0
    r = subprocess.run(["mpirun", "-n", "2"] + EXE + ["sweep", str(cell), "--out", str(par)]
                       + args, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    a, _, _ = _read(serial)
    b, attrs, _ = _read(par)
    assert attrs["mpi_size"] == 2
    assert np.allclose(a["moment"], b["moment"], rtol=1e-8, atol=1e-14)


def test_stretch_sweep_stores_strain_and_stress(cell, tmp_path):
    out = tmp_path / "stretch.h5"
    r = run(["sweep", cell, "--out", out, "--mode", "stretch", "--angles", "2", "--steps", "2"])
    assert r.returncode == 0, r.stderr
    cols, attrs, fails = _read(out)
    assert attrs["mode"] == "stretch"
    # biaxial rays turn in strain space (loads of equal norm follow each other): the warm
    # start must not extrapolate by the norm (it gave 0/0 and NaN initial guesses)
    assert fails == []
    E, n, psi = cols["green_strain"], cols["membrane_stress"], cols["energy_density"]
    assert np.all(psi > 0) and np.all(np.isfinite(n))
    # homogeneous plate: uniform state, n = h * plane-strain-free 3D response; check psi = W h
    # through the work identity for small strain: psi ~ 1/2 n . E to second order
    small = np.abs(E).max(axis=1) <= 0.011
    assert np.allclose(psi[small], 0.5 * np.sum(n[small] * E[small], axis=1), rtol=3e-2)


def test_stretch_sweep_free_edge_rays_are_uniaxial_stress(cell, tmp_path):
    """--free-edge adds uniaxial-stress rays: the lateral membrane force vanishes at every
    sample, and the homogeneous plate's lateral strain and energy are uniaxial stress's
    closed forms to the strain's order (E22 = -nu E11, psi = Y h E11^2 / 2; uniaxial strain
    would give E22 = 0 and psi = Y h E11^2 / (2 (1 - nu^2)), 10 % more)."""
    out = tmp_path / "stretch.h5"
    r = run(["sweep", cell, "--out", out, "--mode", "stretch", "--angles", "2", "--steps", "2",
             "--free-edge"])
    assert r.returncode == 0, r.stderr
    cols, attrs, fails = _read(out)
    assert fails == [] and attrs["sweep"]["plan"]["free_edge"] is True
    free = cols["ray"] >= 8          # 4 uniaxial rays, 4 biaxial ones, then the free edges
    assert free.sum() == 3
    theta, N = cols["angle"][free], cols["membrane_force"][free]
    c, s = np.cos(theta), np.sin(theta)
    lateral = N[:, 0] * s * s + N[:, 1] * c * c - 2 * N[:, 2] * s * c
    axial = N[:, 0] * c * c + N[:, 1] * s * s + 2 * N[:, 2] * s * c
    assert np.all(np.abs(lateral) <= 1e-6 * np.abs(axial))
    E = cols["green_strain"][free]
    E_ax = E[:, 0] * c * c + E[:, 1] * s * s + E[:, 2] * s * c
    E_lat = E[:, 0] * s * s + E[:, 1] * c * c - E[:, 2] * s * c
    strain = np.abs(E_ax)
    assert np.allclose(E_lat / E_ax, -0.3, rtol=3 * strain.max() + 1e-3)
    psi = cols["energy_density"][free]
    assert np.allclose(psi, 1e6 * 1e-3 * E_ax**2 / 2, rtol=3 * strain.max() + 1e-3)
    assert run(["sweep", cell, "--out", tmp_path / "b.h5", "--free-edge"]).returncode == 2

    # resumed with a free-edge ray's later samples missing (their secant iteration then
    # starts without the ray's history): the same states as the uninterrupted sweep
    from fenics_hom.io import read_dataset, write_dataset

    cols, attrs, _ = read_dataset(out)
    keep = ~(free & (np.abs(cols["step"]) >= 2))
    part = tmp_path / "part.h5"
    write_dataset(part, {k: v[keep] for k, v in cols.items()}, {**attrs, "complete": False})
    r = run(["sweep", cell, "--out", part, "--mode", "stretch", "--angles", "2", "--steps", "2",
             "--free-edge", "--json"])
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["new_samples"] == int((~keep).sum()) > 0
    again, attrs_again, _ = read_dataset(part)
    assert attrs_again["complete"]
    order = {(a, b): i for i, (a, b) in enumerate(zip(again["ray"], again["step"]))}
    idx = [order[(a, b)] for a, b in zip(cols["ray"], cols["step"])]
    assert np.allclose(again["energy_density"][idx], cols["energy_density"], rtol=1e-7)
    assert np.allclose(again["green_strain"][idx], cols["green_strain"], rtol=1e-6,
                       atol=1e-10)


def test_sweep_writes_xdmf_per_ray(cell, tmp_path):
    out = tmp_path / "s.h5"
    r = run(["sweep", cell, "--out", out, "--angles", "1", "--steps", "2", "--max-curvature",
             "20", "--xdmf", tmp_path / "viz"])
    assert r.returncode == 0, r.stderr
    files = sorted(p.name for p in (tmp_path / "viz").iterdir())
    assert files == ["ray_000.h5", "ray_000.xdmf", "ray_001.h5", "ray_001.xdmf"]
    # read back with meshio (as ParaView would): one step per curvature, every field in it
    import meshio

    with meshio.xdmf.TimeSeriesReader(tmp_path / "viz" / "ray_000.xdmf") as rd:
        points, cells = rd.read_points_cells()
        assert cells[0].type == "tetra" and cells[0].data.max() < len(points)
        steps = [rd.read_data(k) for k in range(rd.num_steps)]
    assert [t for t, _, _ in steps] == [10.0, 20.0]
    for _, pd, cd in steps:
        assert pd["mapped_displacement"].shape == (len(points), 3)
        assert cd["S"][0].shape == (len(cells[0].data), 9) and "material" in cd


def test_version_and_info():
    """`fenics-hom --version` and `fenics-hom info --json` for bug reports."""
    r = run(["--version"])
    assert r.returncode == 0 and r.stdout.startswith("fenics-hom ")
    r = run(["info", "--json"])
    assert r.returncode == 0, r.stderr
    env = json.loads(r.stdout)
    for key in ("dolfinx", "petsc", "petsc_mumps", "torch", "mpi_size", "libblas", "python"):
        assert key in env
    assert env["petsc_mumps"] is True and env["dolfinx"].startswith("0.9")


def test_synthetic_and_simulate_misuse_exit_2(tmp_path):
    """Input errors of `synthetic` and `simulate --model` are exit 2 with the flag and its
    valid range named (before: SystemExit, exit 1)."""
    r = run(["synthetic", "--out", tmp_path / "d.h5", "--D", "1", "2", "1", "0", "0", "1"])
    assert r.returncode == 2 and "positive definite" in r.stderr and "--D" in r.stderr
    r = run(["synthetic", "--out", tmp_path / "d.h5", "--isotropic", "1e6", "0.7", "1e-3"])
    assert r.returncode == 2 and "NU" in r.stderr and "(-1, 0.5)" in r.stderr
    assert not (tmp_path / "d.h5").exists()
    root = Path(__file__).resolve().parents[1]
    r = run(["simulate", root / "scenes" / "compression_structured.toml", "--out",
             tmp_path / "o", "--model", "moment"])
    assert r.returncode == 2 and "LABEL=DIR" in r.stderr, r.stderr
    # a [models] entry that is not a bending model's directory: refused before any case runs
    # (it was a traceback after the cases before it, the native sample among them, had run)
    scene = (root / "scenes" / "compression_structured.toml").read_text()
    for entry, says in (("models/nonexistent", "no model.json"),
                        ("coupled:models/nonexistent", "no model.json"),
                        (str(root / "models" / "structured-membrane"), "membrane model")):
        bad = tmp_path / "bad_models.toml"
        bad.write_text(scene.replace('moment = "models/structured-moment"',
                                     f'moment = "{entry}"'))
        r = run(["simulate", bad, "--out", tmp_path / "o"], cwd=root)
        assert r.returncode == 2 and "[models] moment" in r.stderr and says in r.stderr, (
            r.stderr)
        assert not (tmp_path / "o" / "cases").exists()
    r = run(["simulate", root / "scenes" / "compression_structured.toml", "--out",
             tmp_path / "o", "--model", "extra=models/nonexistent"], cwd=root)
    assert r.returncode == 2 and "--model extra" in r.stderr, r.stderr
    # a [models] entry that --model replaces is not checked (the command line supplies it):
    # the run gets past the checks to the next refusal, a bad --only label
    bad.write_text(scene.replace('moment = "models/structured-moment"',
                                 'moment = "models/nonexistent"'))
    r = run(["simulate", bad, "--out", tmp_path / "o", "--model",
             "moment=models/structured-moment", "--only", "nolabel"], cwd=root)
    assert r.returncode == 2 and "--only nolabel" in r.stderr, r.stderr


def test_benchmarks_on_a_scene_refuse_a_missing_network_before_solving(tmp_path):
    """The benchmarks that read a compression scene check the network directories they will
    use, as `simulate` does (load() leaves them to its callers, since --model may replace one):
    exit 2 naming the scene's entry, before any sheet or native sample is built."""
    root = Path(__file__).resolve().parents[1]
    scene = (root / "scenes" / "compression_structured.toml").read_text()
    bad = tmp_path / "bad_models.toml"
    bad.write_text(scene.replace('moment = "models/structured-moment"',
                                 'moment = "models/nonexistent"'))
    out = ["--out", tmp_path / "out"]
    for script, args in (("profile_sheet", out), ("ratio_noise", out), ("table2_overhead", out),
                         ("macro_settings", [*out, "--models", "moment"]),
                         ("native_resolution", [*out, "--label", "native", "--sheet", "moment"]),
                         ("kappa2_bands", ["--dir", tmp_path / "out", "--sheets", "moment"]),
                         ("jit_flags", out), ("kappa2_causes", out), ("macro_resolution", out),
                         ("sheet_assembly", out), ("step_inertia", [*out, "--model", "moment"]),
                         ("patch_corner", []), ("patch_support", [])):
        r = subprocess.run([sys.executable, root / "benchmarks" / f"{script}.py", "--scene", bad,
                            *args], capture_output=True, text=True, cwd=root)
        assert r.returncode == 2, (script, r.stderr)
        assert "[models] moment" in r.stderr and "no model.json" in r.stderr, (script, r.stderr)
        assert not (tmp_path / "out").exists(), script


def test_bending_plan_offset_keeps_rays_off_symmetry_lines():
    """--angle-offset 0.5: no ray on theta = 0, pi/4, pi/2, 3 pi/4 (a square lattice's mirror
    lines); offset 0 keeps the settings (and so the resume check) of earlier files."""
    import math

    import pytest

    from fenics_hom.config import ConfigError
    from fenics_hom.sweep import bending_plan

    plan = bending_plan(8, 25.0, 2, angle_offset=0.5)
    thetas = sorted({r.angle for r in plan.rays})
    assert len(thetas) == 8
    mirrors = [j * math.pi / 4 for j in range(4)]
    assert min(abs(t - m) for t in thetas for m in mirrors) > 0.49 * math.pi / 8
    assert plan.settings["angle_offset"] == 0.5
    assert "angle_offset" not in bending_plan(8, 25.0, 2).settings
    with pytest.raises(ConfigError, match="angle-offset"):
        bending_plan(8, 25.0, 2, angle_offset=1.0)


def test_energy_and_report_bad_input_exit_2(tmp_path):
    """`energy` and `report` on what is not a model or not its kind of data: exit 2 with the
    file named (before: tracebacks, exit 1); a membrane model takes --strain, not --curvature,
    and its stress is the derivative of its energy (a central difference)."""
    root = Path(__file__).resolve().parents[1]
    bending = root / "models" / "structured-moment"
    membrane = root / "models" / "structured-membrane"
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "model.json").write_text((bending / "model.json").read_text())
    (fake / "model.pt").write_text("not torch's")
    for args, named in ((["energy", tmp_path, "--curvature", 1, 2, 3], tmp_path),
                        (["energy", fake, "--curvature", 1, 2, 3], fake),
                        (["energy", membrane, "--curvature", 1, 2, 3], "--strain"),
                        (["energy", bending, "--strain", 0.01, 0, 0], "--curvature"),
                        (["report", bending, tmp_path / "none.h5", "--out", tmp_path / "r"],
                         "none.h5"),
                        (["report", bending, root / "data" / "structured_stretch.h5", "--out",
                          tmp_path / "r"], "not a bending sweep")):
        r = run(args)
        assert r.returncode == 2 and str(named) in r.stderr and "Traceback" not in r.stderr, (
            args, r.stderr)
    E, h = np.array([0.02, -0.01, 0.005]), 1e-5

    def at(e):
        r = run(["energy", membrane, "--strain", *e, "--json"])
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)

    out = at(E)
    assert set(out) >= {"energy_density", "stress", "hessian", "strain"}
    assert out["kind"] == "membrane"
    d = np.array([0.6, -0.3, 0.74])         # one direction: the derivative along it
    fd = (at(E + h * d)["energy_density"] - at(E - h * d)["energy_density"]) / (2 * h)
    assert np.dot(out["stress"], d) == pytest.approx(fd, rel=1e-5)


def test_train_never_writes_a_nan_model(tmp_path):
    """A training that diverges (Adam at a learning rate of 1e30) ends with exit 3 and no
    model directory, not exit 0 beside a NaN network; the N-HYLC baseline (ray slopes of
    bending sweeps) on a stretch sweep, which came out NaN, is refused (exit 2)."""
    root = Path(__file__).resolve().parents[1]
    data = tmp_path / "syn.h5"
    assert run(["synthetic", "--out", data, "--angles", "6", "--steps", "4"]).returncode == 0
    r = run(["train", data, "--out", tmp_path / "m", "--epochs", "3", "--polish-iterations",
             "0", "--lr", "1e30"])
    assert r.returncode == 3 and "non-finite" in r.stderr, r.stderr
    assert not (tmp_path / "m").exists()
    r = run(["train", root / "data" / "structured_stretch.h5", "--out", tmp_path / "n",
             "--variant", "nhylc", "--epochs", "1", "--polish-iterations", "0"])
    assert r.returncode == 2 and "nhylc" in r.stderr and not (tmp_path / "n").exists()


def test_a_killed_training_never_pairs_new_weights_with_an_old_model_json(tmp_path):
    """The model directory's files are written apart and moved in, model.json last: a write
    that stops halfway leaves the previous model whole; one that completes replaces its files
    and keeps the directory's others (a training log, a report)."""
    from fenics_hom.cli.train import _save_whole

    out = tmp_path / "m"
    out.mkdir()
    for name, text in (("model.json", "old json"), ("model.pt", "old weights"),
                       ("train.log", "log")):
        (out / name).write_text(text)

    def interrupted(d):
        d.mkdir()
        (d / "model.pt").write_text("new weights")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _save_whole(out, interrupted)
    assert [p.name for p in tmp_path.iterdir()] == ["m"]
    assert (out / "model.pt").read_text() == "old weights"
    assert (out / "model.json").read_text() == "old json"

    def complete(d):
        d.mkdir()
        (d / "model.pt").write_text("new weights")
        (d / "model.json").write_text("new json")

    _save_whole(out, complete)
    assert [(out / n).read_text() for n in ("model.pt", "model.json", "train.log")] == [
        "new weights", "new json", "log"]
    assert [p.name for p in tmp_path.iterdir()] == ["m"]     # no scratch directory left
