"""The per-material pipeline's stages (fenics_hom/pipeline.py), as the commands it runs."""
import argparse

from fenics_hom import pipeline


def _commands(monkeypatch, tmp_path, **kw):
    ran = []
    monkeypatch.setattr(pipeline, "sh", lambda *cmd: ran.append([str(c) for c in cmd]))
    args = argparse.Namespace(cell="cells/scaled.toml", out=str(tmp_path), ranks=1,
                              max_curvature=25.0, quick=True)
    assert pipeline.run(args, xdmf_loads=(), **kw) == 0
    return ran


def test_a_symmetric_cell_trains_and_reports_on_its_symmetrized_sweep(monkeypatch, tmp_path):
    """With the cell's symmetry operations the sweep is symmetrized right after it is swept,
    and the network is trained and validated on that file (where the default takes invariant
    inputs); without them, on the sweep itself."""
    ran = _commands(monkeypatch, tmp_path, symmetry=("mirror", "quarter"))
    stages = [c[3] for c in ran]
    assert stages == ["sweep", "symmetrize", "train", "report"]
    sym = ran[1]
    assert sym[4:] == [str(tmp_path / "bending.h5"), "--out",
                       str(tmp_path / "bending_symmetric.h5"), "--operations", "mirror", "quarter"]
    assert ran[2][4] == ran[3][5] == str(tmp_path / "bending_symmetric.h5")
    plain = _commands(monkeypatch, tmp_path)
    assert [c[3] for c in plain] == ["sweep", "train", "report"]
    assert plain[1][4] == plain[2][5] == str(tmp_path / "bending.h5")
