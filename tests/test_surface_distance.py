"""The Fig. 7 distance between a homogenized sheet and a native sample's mid-surface, on
surfaces whose distance is known in closed form (experiments/surface_distance.py)."""
import numpy as np
import pytest

L, T = 0.04, 0.004          # m: the slab's side and thickness


def _write(path, points, kind, cells, steps):
    import meshio

    with meshio.xdmf.TimeSeriesWriter(str(path)) as w:
        w.write_points_cells(points, [(kind, cells)])
        for t, u in steps:
            w.write_data(t, point_data={"u": u})


def _native_slab(path, mid_z, skin_z):
    """A tetrahedral slab (vertex layers at -T/2, 0, T/2) whose mid-plane moves by mid_z(x)
    and whose faces move by skin_z(x) at each step: a distance read from the wrong layer is
    wrong by far more than the tolerances below."""
    from scipy.spatial import Delaunay

    g = np.linspace(0.0, L, 9)
    X = np.array([(x, y, z) for z in (-T / 2, 0.0, T / 2) for y in g for x in g])
    cells = Delaunay(X).simplices
    mid = np.isclose(X[:, 2], 0.0)
    steps = []
    for t, (fm, fs) in enumerate(zip(mid_z, skin_z), start=1):
        u = np.zeros_like(X)
        u[:, 2] = np.where(mid, fm(X[:, 0]), fs(X[:, 0]))
        steps.append((1e-3 * t, u))
    _write(path, X, "tetra", cells, steps)


def _sheet(path, z):
    """A triangulated sheet (2D reference points, as the macro sheet writes them) on another
    grid than the slab's, displaced by z(x) at each step."""
    from scipy.spatial import Delaunay

    g = np.linspace(0.0, L, 7)
    X = np.array([(x, y) for y in g for x in g])
    steps = []
    for t, f in enumerate(z, start=1):
        u = np.zeros((len(X), 3))
        u[:, 2] = f(X[:, 0])
        steps.append((1e-3 * t, u))
    _write(path, X, "triangle", Delaunay(X).simplices, steps)


def test_distance_to_the_native_mid_surface(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)      # meshio's writer puts the HDF5 file in the working dir
    from fenics_hom.experiments.surface_distance import case_distances

    c = 20.0                                     # 1/m: a cylinder z = c (x - L/2)^2 / 2
    bend = lambda x: 0.5 * c * (x - L / 2) ** 2  # noqa: E731
    native, sheet = tmp_path / "native.xdmf", tmp_path / "sheet.xdmf"
    # step 1: native mid-plane lifted by 2 mm, sheet flat: 2 mm everywhere
    # step 2: both bent alike: the native surface's linear interpolation error only
    # step 3: native at -3 mm, sheet at +3 mm: 6 mm, or 0 against the mirror image
    _native_slab(native, [lambda x: 0 * x + 2e-3, bend, lambda x: 0 * x - 3e-3],
                 [lambda x: 0 * x + 0.05] * 3)
    _sheet(sheet, [lambda x: 0 * x, bend, lambda x: 0 * x + 3e-3])
    d = case_distances(native, sheet)
    s1, s2, s3 = d["steps"]
    assert [s["dL"] for s in d["steps"]] == pytest.approx([1e-3, 2e-3, 3e-3])
    assert s1["max_m"] == pytest.approx(2e-3, rel=1e-9)
    assert s1["mean_m"] == pytest.approx(2e-3, rel=1e-9)
    h = L / 8                                    # the slab's vertex spacing
    assert s2["max_m"] <= c * h**2 / 8 * 1.01    # interpolation error of a parabola
    assert s3["max_m"] == pytest.approx(6e-3, rel=1e-9)
    mirrored = case_distances(native, sheet, mirrored=lambda dL: dL > 2.5e-3)
    assert mirrored["steps"][2]["max_m"] < 1e-12 and mirrored["steps"][2]["mirrored"]
    assert mirrored["steps"][0]["max_m"] == pytest.approx(2e-3, rel=1e-9)


def test_no_mid_surface_no_distance(tmp_path, monkeypatch):
    """A line mesh (a rod network) has no mid-surface: no distance, not a wrong one."""
    monkeypatch.chdir(tmp_path)
    from fenics_hom.experiments.surface_distance import case_distances

    X = np.array([[0.0, 0.0, 0.0], [L, 0.0, 0.0], [L, L, 0.0]])
    rods = tmp_path / "rods.xdmf"
    _write(rods, X, "line", np.array([[0, 1], [1, 2]]), [(1e-3, np.zeros_like(X))])
    sheet = tmp_path / "sheet.xdmf"
    _sheet(sheet, [lambda x: 0 * x])
    assert case_distances(rods, sheet) is None


def test_compression_output_pairs_each_case_with_the_native_of_its_width(tmp_path, monkeypatch):
    """compression.json's surface_distance holds each homogenized case against the native
    case of the same width, keyed by the case, and compression.md's table reports it."""
    from fenics_hom.experiments.compression_output import distance_table, surface_distances

    monkeypatch.chdir(tmp_path)
    _native_slab(tmp_path / "native-s40.xdmf", [lambda x: 0 * x + 1e-3], [lambda x: 0 * x])
    _sheet(tmp_path / "moment-s40.xdmf", [lambda x: 0 * x])
    models = {"native": "native:cells/structured.toml", "moment": str(tmp_path / "none")}
    timing = {k: {"model": k.split("-")[0], "width": L, "length": L}
              for k in ("native-s40", "moment-s40")}
    rows = [{"model": m, "width": L, "dL": 1e-3, "kappa1": 1.0} for m in models]
    d = surface_distances(rows, timing, models, tmp_path)
    assert list(d) == ["moment-s40"]
    assert d["moment-s40"]["steps"][0]["max_interior_m"] == pytest.approx(1e-3, rel=1e-9)
    assert "| moment-s40 | 1.0 | 1.00 | 1.00 | 1.00 | 2.5% | 1.00 |" in distance_table(d, timing)
