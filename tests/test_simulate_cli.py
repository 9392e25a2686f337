"""`fenics-hom simulate`: the sheet scene's outputs (JSON, one XDMF time stamp per load step)
and the compression experiment's contract (models from the command line, finished cases
reused on a rerun, Table-2 timing keys)."""
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parents[1]

STRIP = """
[scene]
effects = ["bending", "gravity"]
[geometry]
size = [0.1, 0.01]
mesh_size = 0.02
[material]
thickness = 0.0005
youngs_modulus = 1.0e6
density = 1000.0
[boundary]
pinned = ["left", "right"]
[load]
gravity = [0.0, 0.0, -0.01]
steps = 3
"""

COMPRESSION = """
[scene]
experiment = "compression"
effects = ["membrane", "bending"]
[geometry]
size = [0.06, 0.02]
mesh_size = 0.01
[material]
thickness = 0.001
youngs_modulus = 1.0e6
poisson_ratio = 0.3
[boundary]
pinned = ["left", "right"]
[load]
compression = 0.002
imperfection = 0.001
perturbation = 0.02
steps = 1
[models]
native = "closed-form"
"""


def simulate(*args):
    return subprocess.run([sys.executable, "-m", "fenics_hom", "simulate", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=900)


def test_sheet_scene_writes_json_and_one_time_stamp_per_step(tmp_path):
    scene = tmp_path / "strip.toml"
    scene.write_text(STRIP)
    p = simulate(scene, "--out", tmp_path / "out", "--json")
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["converged"] and summary["effects"] == ["bending", "gravity"]
    assert [r["load_factor"] for r in summary["steps"]] == [1 / 3, 2 / 3, 1.0]
    xdmf = (tmp_path / "out" / "sheet.xdmf").read_text()
    assert len(re.findall(r"<Time Value=", xdmf)) == 3
    import meshio  # readable by meshio too (one function: one temporal collection)

    with meshio.xdmf.TimeSeriesReader(tmp_path / "out" / "sheet.xdmf") as rd:
        points, cells = rd.read_points_cells()
        u = [rd.read_data(k)[1]["u"] for k in range(rd.num_steps)]
    assert len(u) == 3 and u[-1].shape == (len(points), 3) and np.abs(u[-1]).max() > 0


def test_compression_models_from_the_command_line_and_reuse(tmp_path):
    scene = tmp_path / "c.toml"
    scene.write_text(COMPRESSION)
    out = tmp_path / "out"
    model = ROOT / "models" / "plate-moment"
    p = simulate(scene, "--out", out, "--model", f"moment={model}")
    assert p.returncode == 0, p.stderr
    d = json.loads((out / "compression.json").read_text())
    assert {r["model"] for r in d["rows"]} == {"native", "moment"}
    for t in d["timing"].values():
        assert {"unknowns", "nodes", "wall_time_s", "steps", "ranks", "failed_attempts",
                "failed_newton_iterations"} <= set(t)
        steps = [r for r in d["rows"] if r["model"] == t["model"] and r["width"] == t["width"]]
        assert t["failed_newton_iterations"] == sum(r["failed_newton_iterations"] for r in steps)
    assert (out / "native.xdmf").exists() and (out / "moment.xdmf").exists()
    # the network's rows say how far the sheet's curvature goes against the network's data:
    # the largest principal curvature bounds the fitted midpoint curvature of the sin-shaped
    # buckle from above (to the fit's discretization), and the range is the model's own
    meta = json.loads((model / "model.json").read_text())
    for r in d["rows"]:
        if r["model"] == "moment":
            assert 0.9 * abs(r["kappa1"]) <= r["max_curvature"] <= 3.0 * abs(r["kappa1"])
            assert r["training_range"] == meta["training_range"]["max_principal_curvature"]
        else:
            assert "max_curvature" not in r
    # a rerun reuses the finished cases (same scene file, same models) and says so
    p2 = simulate(scene, "--out", out, "--model", f"moment={model}")
    assert p2.returncode == 0 and p2.stderr.count("reused") == 2, p2.stderr
    assert json.loads((out / "compression.json").read_text())["rows"] == d["rows"]
    # --only runs the named entries alone; the others are not run and not reported
    p3 = simulate(scene, "--out", tmp_path / "only", "--model", f"moment={model}",
                  "--only", "moment")
    assert p3.returncode == 0 and "native: not run (--only moment)" in p3.stderr, p3.stderr
    d3 = json.loads((tmp_path / "only" / "compression.json").read_text())
    assert {r["model"] for r in d3["rows"]} == {"moment"} and set(d3["timing"]) == {"moment"}


def test_compression_cli_errors_are_clear(tmp_path):
    scene = tmp_path / "c.toml"
    scene.write_text(COMPRESSION)
    p = simulate(scene, "--out", tmp_path / "o", "--model", "moment")
    assert p.returncode != 0 and "use LABEL=DIR" in p.stderr
    p = simulate(scene, "--out", tmp_path / "o", "--membrane-model",
                 ROOT / "models" / "plate-moment")
    assert p.returncode != 0 and "is a bending model" in p.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text(COMPRESSION.replace('[models]', '[native]\ncells = 3\n[models]'))
    p = simulate(bad, "--out", tmp_path / "o")
    assert p.returncode == 2 and "[native] unknown key" in p.stderr, p.stderr
    p = simulate(scene, "--out", tmp_path / "o", "--only", "nosuch")
    assert p.returncode == 2 and "--only nosuch: not a [models] label" in p.stderr, p.stderr


def test_compression_cache_stamp_follows_the_native_cell_and_the_code(tmp_path, monkeypatch):
    """A cached case is reused only for the same inputs: editing the native cell file (same
    path) or the code changes its stamp (before, both were ignored and stale cases reused)."""
    from fenics_hom.experiments import cache

    scene = tmp_path / "c.toml"
    scene.write_text(COMPRESSION)
    cell = tmp_path / "cell.toml"
    cell.write_text((ROOT / "cells" / "structured.toml").read_text())
    model = f"native:{cell}"
    a = cache.case_stamp(scene, model, None, 0.05)
    assert cache.case_stamp(scene, model, None, 0.05) == a
    cell.write_text(cell.read_text().replace("poisson_ratio = 0.4", "poisson_ratio = 0.3"))
    b = cache.case_stamp(scene, model, None, 0.05)
    assert b["native_cell_sha256"] != a["native_cell_sha256"]
    monkeypatch.setattr(cache, "code_hash", lambda kind="network": "another version")
    assert cache.case_stamp(scene, model, None, 0.05)["code_sha256"] != b["code_sha256"]


def test_compression_cache_native_cases_outlive_a_trainer_change(tmp_path, monkeypatch):
    """Editing the networks' code (the trainer, the network's evaluation) makes a network
    sheet's cached case stale but leaves a native sample's valid: it runs no network."""
    import importlib
    import types

    from fenics_hom.experiments import cache

    scene = tmp_path / "c.toml"
    scene.write_text(COMPRESSION)
    real = importlib.import_module

    def source(name):
        f = tmp_path / f"{name}.py"
        if not f.exists():
            f.write_text("version = 1\n")
        return f

    def fake(name, *args):
        if name in cache.NETWORK_CODE:     # stand-ins for the networks' sources
            return types.SimpleNamespace(__file__=str(source(name)))
        return real(name, *args)

    monkeypatch.setattr(importlib, "import_module", fake)
    native = f"native:{ROOT / 'cells' / 'structured.toml'}"
    network = str(ROOT / "models" / "plate-moment")
    a, b = (cache.case_stamp(scene, m, None, 0.05) for m in (native, network))
    source("fenics_hom.nn.train").write_text("version = 2\n")
    assert cache.case_stamp(scene, native, None, 0.05) == a
    assert cache.case_stamp(scene, network, None, 0.05)["code_sha256"] != b["code_sha256"]


def test_compression_cache_stamp_ignores_other_models_not_settings(tmp_path):
    """Another [models] entry leaves the cases already run valid (their stamp unchanged); a
    changed setting (the load) makes them stale."""
    from fenics_hom.experiments import cache

    scene = tmp_path / "c.toml"
    scene.write_text(COMPRESSION)
    model = str(ROOT / "models" / "plate-moment")
    a = cache.case_stamp(scene, model, None, 0.05)
    scene.write_text(COMPRESSION + 'extra = "laminate:cells/sandwich.toml"\n')
    assert cache.case_stamp(scene, model, None, 0.05) == a
    scene.write_text(COMPRESSION.replace("steps = 1", "steps = 2"))
    assert cache.case_stamp(scene, model, None, 0.05)["scene_sha256"] != a["scene_sha256"]


def test_compression_cache_stamp_ignores_other_widths_and_sizes(tmp_path):
    """Adding a width or a patch size to a scene leaves the cases already run valid (before,
    a third patch size made the two finished native patches stale); the case's own width
    is in its stamp, so another width is another case."""
    from fenics_hom.experiments import cache

    scene = tmp_path / "c.toml"
    model = str(ROOT / "models" / "plate-moment")
    for table in ("widths", "sizes"):
        scene.write_text(COMPRESSION + f"\n[{table}]\nvalues = [0.05]\n")
        a = cache.case_stamp(scene, model, None, 0.05)
        scene.write_text(COMPRESSION + f"\n[{table}]\nvalues = [0.05, 0.08]\n")
        assert cache.case_stamp(scene, model, None, 0.05) == a
        assert cache.case_stamp(scene, model, None, 0.08) != a


def test_native_samples_run_no_sheet_code():
    """experiments/cache.py leaves SHEET_CODE (and NETWORK_CODE) out of a native case's code
    hash: that holds only while the native samples' modules import none of them, at module
    level or inside a function (read from their sources, so a new import fails here)."""
    import ast

    from fenics_hom.experiments import cache

    def imported(module):
        tree = ast.parse((ROOT / (module.replace(".", "/") + ".py")).read_text())
        pkg = module.rsplit(".", 1)[0]
        out = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(pkg.split(".")[:len(pkg.split(".")) - node.level + 1]
                                    + ([base] if base else []))
                out |= {base} | {f"{base}.{a.name}" for a in node.names}
            elif isinstance(node, ast.Import):
                out |= {a.name for a in node.names}
        return out

    seen, todo = set(), ["fenics_hom.macro.native"]
    while todo:        # the native modules and the fenics_hom modules they import, in turn
        m = todo.pop()
        if m in seen or not (ROOT / (m.replace(".", "/") + ".py")).exists():
            continue
        seen.add(m)
        todo += [n for n in imported(m) if n.startswith("fenics_hom.")]
    assert "fenics_hom.macro.problem" in seen
    for name in cache.SHEET_CODE + cache.NETWORK_CODE:
        assert name not in seen, f"a native sample imports {name}"


def test_output_directories_name_their_scene_on_any_rank_count():
    """docs/<scene>-nN holds the scene's run on N ranks (summaries.py and revalidate_cases.py
    find its cached cases' scene by it); a scene whose own name ends in digits keeps them."""
    from fenics_hom.experiments.cache import scene_name

    assert scene_name(Path("docs/compression-structured-patches")) == \
        "compression-structured-patches"
    assert scene_name("docs/compression-structured-patches-n1") == \
        "compression-structured-patches"
    assert scene_name("compression-rods-n2") == scene_name("compression-rods-n16") == \
        "compression-rods"
    assert scene_name("compression-plate2") == "compression-plate2"


def test_compression_cache_revalidation_from_git_history(tmp_path, monkeypatch):
    """A case stamped under older code is valid again (scripts/revalidate_cases.py) only when
    git history shows the sources it depends on unchanged since: a network-only edit leaves a
    native case valid but not a network case; an edit to shared code leaves neither.  The
    hash of a commit's sources equals the working tree's when they are the same files."""
    import json
    import subprocess

    from fenics_hom.experiments import cache

    repo = tmp_path / "repo"
    (repo / "pkg").mkdir(parents=True)
    for f, text in (("pkg/__init__.py", ""), ("pkg/a.py", "a = 1\n"), ("core.py", "c = 1\n"),
                    ("net.py", "n = 1\n"), ("sheet.py", "s = 1\n")):
        (repo / f).write_text(text)

    def git(*args):
        subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t",
                        *args], check=True, capture_output=True)

    def commit(msg):
        git("add", "-A")
        git("commit", "-q", "-m", msg)

    monkeypatch.setattr(cache, "code_units", lambda kind="network": [
        repo / "pkg", repo / "core.py", *([repo / "net.py"] if kind == "network" else []),
        *([repo / "sheet.py"] if kind != "native" else [])])
    git("init", "-q")
    commit("code v1")
    for kind in cache.KINDS:
        assert cache.code_hash_at("HEAD", repo, kind) == cache.code_hash(kind)
    fields = {"scene_sha256": "s", "model": "native:c.toml", "model_sha256": None, "width": 0.05,
              "membrane_sha256": None, "native_cell_sha256": "n"}
    native = repo / "native.json"      # stamped as before native cases left the networks out
    native.write_text(json.dumps({"stamp": {**fields,
                                            "code_sha256": cache.code_hash("network")}}))
    network_fields = {**fields, "model": "models/m", "model_sha256": "w"}
    network = repo / "network.json"
    network.write_text(json.dumps({"stamp": {**network_fields,
                                             "code_sha256": cache.code_hash("network")}}))
    laminate_fields = {**fields, "model": "laminate:c.toml"}
    laminate = repo / "laminate.json"
    laminate.write_text(json.dumps({"stamp": {**laminate_fields,
                                              "code_sha256": cache.code_hash("sheet")}}))
    commit("cases")
    v1 = subprocess.run(["git", "-C", str(repo), "rev-list", "--max-parents=0", "HEAD"],
                        capture_output=True, text=True, check=True).stdout.strip()
    (repo / "net.py").write_text("n = 2\n")
    commit("a trainer change")
    now = {**fields, "code_sha256": cache.code_hash("native")}
    assert cache.revalidate(native, now, repo) == v1
    assert cache.revalidate(network, {**network_fields,
                                      "code_sha256": cache.code_hash("network")}, repo) is None
    lam_now = {**laminate_fields, "code_sha256": cache.code_hash("sheet")}
    assert cache.revalidate(laminate, lam_now, repo) == v1
    (repo / "sheet.py").write_text("s = 2\n")
    commit("a sheet change")
    assert cache.revalidate(laminate, {**lam_now, "code_sha256": cache.code_hash("sheet")},
                            repo) is None
    now = {**fields, "code_sha256": cache.code_hash("native")}
    assert cache.revalidate(native, now, repo) == v1
    assert cache.revalidate(native, {**now, "scene_sha256": "other"}, repo) is None
    (repo / "pkg" / "b.py").write_text("b = 1\n")      # a new module in a package counts
    commit("shared code")
    assert cache.revalidate(native, {**fields, "code_sha256": cache.code_hash("native")},
                            repo) is None


def test_bad_native_and_paraboloid_values_exit_2(tmp_path):
    """[native] and [paraboloid] values are checked with the field and its valid range named
    (before: a float layers count or a string diameter went through to a traceback, exit 1)."""
    for text, needle in ((COMPRESSION.replace('[models]', '[native]\nlayers = 2.5\n[models]'),
                          "[native] layers = 2.5: must be an integer >= 1"),
                         (COMPRESSION.replace('[models]', '[native]\nsolver = "cg"\n[models]'),
                          "[native] solver = 'cg'")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        p = simulate(bad, "--out", tmp_path / "o")
        assert p.returncode == 2 and needle in p.stderr, p.stderr
    par = (ROOT / "scenes" / "paraboloid_plate.toml").read_text()
    for old, new, needle in (("diameters = [0.01, 0.02, 0.04]", 'diameters = [0.01, "2 cm"]',
                              "[geometry] diameters = '2 cm'"),
                             ("elements_across = 12", "elements_across = 12.5",
                              "elements_across = 12.5: an integer >= 2"),
                             ('moment = "models/plate-moment"', 'moment = "models/nope"',
                              "models/nope")):
        bad = tmp_path / "badp.toml"
        bad.write_text(par.replace(old, new))
        p = simulate(bad, "--out", tmp_path / "o")
        assert p.returncode == 2 and needle in p.stderr, p.stderr


def test_paraboloid_refuses_mpirun(tmp_path):
    """The paraboloid experiment is serial (small disks): under mpirun every rank would run
    it and write the same files, so it is refused before any work, exit 2."""
    p = subprocess.run(["mpirun", "-n", "2", sys.executable, "-m", "fenics_hom", "simulate",
                        str(ROOT / "scenes" / "paraboloid_plate.toml"), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True, cwd=ROOT,
                       timeout=300)
    assert p.returncode == 2, p.stderr
    assert "runs on one rank" in p.stderr
    assert not (tmp_path / "o" / "paraboloid.json").exists()


def test_pinned_span_holds_only_the_middle_of_each_end():
    """[boundary] pinned_span: of a pinned edge only the points within half the span of its
    midpoint are held (and moved by the compression); without it, the whole edge."""
    import tomllib
    from types import SimpleNamespace

    from fenics_hom.macro.problem import DirichletProblem
    from fenics_hom.macro.scene import parse

    y = np.linspace(0.0, 0.02, 21)
    X = np.stack([np.r_[0 * y, 0 * y + 0.06], np.r_[y, y], 0 * np.r_[y, y]], 1)

    def held(text):
        d = tomllib.loads(text)
        d.pop("models")
        d["scene"].pop("experiment")
        scene = parse(d, "c.toml")
        fake = SimpleNamespace(scene=scene, block=3)
        fixed = DirichletProblem._pin_edges(fake, X, np.ones(len(X), bool))
        return scene, fixed[:, 0], fake.u_bc.reshape(-1, 3)[:, 0]

    scene, h, u = held(COMPRESSION.replace('pinned = ["left", "right"]',
                                           'pinned = ["left", "right"]\npinned_span = 0.01'))
    assert scene.pinned_span == 0.01
    assert np.array_equal(h, np.abs(X[:, 1] - 0.01) <= 0.005 + 1e-12) and h.sum() == 22
    assert np.allclose(u[h & (X[:, 0] == 0)], 0.001) and np.all(u[~h] == 0)
    _, h, _ = held(COMPRESSION)
    assert h.all()


def test_pinned_depth_holds_a_footprint_through_the_thickness():
    """[boundary] pinned_depth: every point within the depth of a pinned edge and within the
    span is held and moved with its edge, the sheet's and a native sample's alike (the native
    one at every height, not only its mid-plane); a depth reaching half the sheet is refused."""
    import tomllib
    from types import SimpleNamespace

    from fenics_hom.config import ConfigError
    from fenics_hom.macro.problem import DirichletProblem
    from fenics_hom.macro.scene import parse

    g = np.linspace(0.0, 1.0, 11)
    x, y, z = (a.ravel() for a in np.meshgrid(0.06 * g, 0.02 * g, [-0.001, 0.0, 0.001]))
    X = np.stack([x, y, z], 1)

    def parsed(text):
        d = tomllib.loads(text)
        d.pop("models")
        d["scene"].pop("experiment")
        return parse(d, "c.toml")

    scene = parsed(COMPRESSION.replace('pinned = ["left", "right"]',
                                       'pinned = ["left", "right"]\npinned_span = 0.01\n'
                                       'pinned_depth = 0.012'))
    assert scene.pinned_depth == 0.012
    fake = SimpleNamespace(scene=scene, block=3, X=X, comm=None)
    fake._pin_edges = lambda X, support: DirichletProblem._pin_edges(fake, X, support)
    fake._set_free = lambda fixed: setattr(fake, "fixed", fixed)
    fake.V = SimpleNamespace(mesh=SimpleNamespace(comm=SimpleNamespace(allreduce=lambda v: v)))
    DirichletProblem._support_on(fake, np.abs(z) < 1e-12)       # a native sample's support
    fixed = fake.fixed[:, 0]
    u = fake.u_bc.reshape(-1, 3)[:, 0]
    left = (x <= 0.012 + 1e-12) & (np.abs(y - 0.01) <= 0.005 + 1e-12)
    right = (x >= 0.048 - 1e-12) & (np.abs(y - 0.01) <= 0.005 + 1e-12)
    assert np.array_equal(fixed, left | right)
    assert set(np.unique(z[fixed])) == {-0.001, 0.0, 0.001}     # through the thickness
    assert np.allclose(u[left], 0.001) and np.allclose(u[right], -0.001)
    assert np.all(u[~fixed] == 0)
    with pytest.raises(ConfigError, match="pinned_depth"):
        parsed(COMPRESSION.replace('pinned = ["left", "right"]',
                                   'pinned = ["left", "right"]\npinned_depth = 0.03'))


def test_square_patches_compressed_by_the_same_fraction(tmp_path):
    """[sizes]: square patches (paper Fig. 7), each compressed by the scene's fraction of its
    length; rows carry the patch's width and length."""
    scene = tmp_path / "c.toml"
    scene.write_text(COMPRESSION.replace("[models]", "[sizes]\nvalues = [0.03, 0.04]\n[models]")
                     .replace('pinned = ["left", "right"]',
                              'pinned = ["left", "right"]\npinned_span = 0.01'))
    p = simulate(scene, "--out", tmp_path / "out")
    assert p.returncode == 0, p.stderr
    d = json.loads((tmp_path / "out" / "compression.json").read_text())
    assert {(r["width"], r["length"]) for r in d["rows"]} == {(0.03, 0.03), (0.04, 0.04)}
    for r in d["rows"]:
        assert r["dL"] == pytest.approx(0.002 / 0.06 * r["length"])
    assert set(d["timing"]) == {"native-s30", "native-s40"}
    bad = tmp_path / "bad.toml"
    bad.write_text(scene.read_text().replace("[models]", "[widths]\nvalues = [0.02]\n[models]"))
    p = simulate(bad, "--out", tmp_path / "o")
    assert p.returncode == 2 and "exclude each other" in p.stderr, p.stderr


def test_mirror_image_compared_only_for_a_mid_plane_symmetric_sheet(tmp_path):
    """A sample of a sheet symmetric about its mid-plane (an even bending network) that
    buckled to the other side from native is compared with native's mirror image (-k1, -k2)
    and marked; a sheet not declared symmetric keeps the plain error (here about 200 %)."""
    from fenics_hom.experiments.compression_output import curvature_errors, tables

    for name, even in (("even", True), ("odd", False)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "model.json").write_text(
            json.dumps({"architecture": {"even": even}}))
    ref = {"model": "native", "width": 0.1, "dL": 0.002, "kappa1": 10.5, "kappa2": -2.1}
    rows = [ref] + [dict(ref, model=m, kappa1=-10.0, kappa2=2.0) for m in ("even", "odd")]
    models = {"native": "native:cells/structured.toml", "even": str(tmp_path / "even"),
              "odd": str(tmp_path / "odd")}
    e1, e2, flip = curvature_errors(rows[1], ref, mirror=True)
    assert flip and e1 == pytest.approx(0.5 / 10.5) and e2 == pytest.approx(0.1 / 2.1)
    e1, e2, flip = curvature_errors(rows[2], ref, mirror=False)
    assert not flip and e1 == pytest.approx(20.5 / 10.5) and e2 == pytest.approx(4.1 / 2.1)
    # the same side: never mirrored
    assert curvature_errors(ref, dict(ref, kappa1=10.0), mirror=True)[2] is False
    line = next(ln for ln in tables(rows, {}, models).splitlines() if ln.startswith("| 2.0"))
    assert line.endswith(f"| {0.5 / 10.5:.1%} / {0.1 / 2.1:.1%} (m) | "
                         f"{20.5 / 10.5:.1%} / {4.1 / 2.1:.1%} |")
