"""Sweeps made consistent with a cell's symmetries (fenics_hom.symmetry), against a closed-form
energy invariant under the square's symmetries (an isotropic plate, nonlinear): images of
another branch are replaced by the lowest branch's, failed positions filled, the mesh-like
asymmetry averaged down; a cell without the symmetry is refused."""
import subprocess
import sys

import numpy as np
import pytest

from fenics_hom.io import write_dataset
from fenics_hom.nn.synthetic import closed_form, closed_form_columns, isotropic_D
from fenics_hom.symmetry import angle_image, group, symmetrize, voigt_image

D = isotropic_D(5e6, 0.45, 2.5e-3)
K_MAX = 25.0


def test_group_and_tensor_action():
    assert len(group(["mirror", "quarter"])) == 4       # D4 / {+-I}: the square's
    assert len(group(["mirror"])) == 2 and len(group(["quarter"])) == 2
    quarter = np.array([[0.0, -1.0], [1.0, 0.0]])
    assert np.allclose(voigt_image(quarter, np.array([1.0, 2.0, 3.0])), [2.0, 1.0, -3.0])
    assert np.allclose(voigt_image(np.diag([1.0, -1.0]), np.array([1.0, 2.0, 3.0])),
                       [1.0, 2.0, -3.0])
    # a uniaxial curvature's image is the uniaxial curvature along the image direction
    def u(t):
        return np.array([np.cos(t) ** 2, np.sin(t) ** 2, 2 * np.sin(t) * np.cos(t)])

    for Q in group(["mirror", "quarter"]):
        assert np.allclose(voigt_image(Q, u(0.3)), u(angle_image(Q, 0.3)))
    with pytest.raises(ValueError, match="unknown symmetry"):
        group(["shear"])


def _perturbed(seed=0):
    """The closed form on the offset sweep, with a smooth mesh-like asymmetry (1e-4, odd under
    the mirror or the quarter turn, as a mesh's error that breaks the symmetry), five
    samples on a stiffer branch (+3 % energy, +5 % moment) in 'contact', three failed solves."""
    cols, plan = closed_form_columns(D, 0.5, angles=20, max_curvature=K_MAX, steps=8,
                                     angle_offset=0.5)
    n = len(cols["energy_density"])
    a = cols["angle"]
    noise = 1e-4 * (np.sin(2 * a + 0.7) + np.sin(4 * a)) * (1 + cols["curvature_magnitude"] / 50)
    cols["energy_density"] = cols["energy_density"] * (1 + noise)
    cols["moment_conjugate"] = cols["moment_conjugate"] * (1 + noise)[:, None]
    cols["contact_pairs"] = (cols["curvature_magnitude"] < -15).astype(int)
    rng = np.random.default_rng(seed)
    closing = np.flatnonzero(cols["curvature_magnitude"] < -15)
    # five orbits with one member each on the other branch: directions in (0, 45 deg), which
    # the square's symmetries map onto each other only trivially
    first = closing[np.degrees(cols["angle"][closing]) < 45]
    upper = first[[np.flatnonzero(cols["angle"][first] == a)[0]
                   for a in np.unique(cols["angle"][first])[:5]]]
    cols["energy_density"][upper] *= 1.03
    cols["moment_conjugate"][upper] *= 1.05
    failed = rng.choice(np.setdiff1d(closing, upper), 3, replace=False)
    keep = np.setdiff1d(np.arange(n), failed)
    return {k: v[keep] for k, v in cols.items()}, plan, n, cols["curvature"][upper]


def test_branches_replaced_failures_filled_noise_averaged():
    cols, plan, n, upper_kappa = _perturbed()
    out, summary = symmetrize(cols, ["mirror", "quarter"])
    assert summary["samples_out"] == n and summary["filled"] == 3
    truth_psi, truth_m = closed_form(D, 0.5, K_MAX)(out["curvature"])
    e = np.abs(out["energy_density"] / truth_psi - 1)
    m = np.linalg.norm(out["moment_conjugate"] - truth_m, axis=1) / np.linalg.norm(truth_m, axis=1)
    # every sample on the lowest branch (the other was 3 % stiffer: gone to the asymmetry's
    # level, 3e-4 at most) and, on orbits whose four members are all on it, the asymmetric
    # error averaged away to round-off
    assert e.max() <= 3e-4 and m.max() <= 3e-4
    full = out["symmetry_members"] == 4
    assert full.sum() > 0.9 * n
    assert e[full].max() <= 1e-10 and m[full].max() <= 1e-10
    # the branch tolerance came from the contact-free orbits: the mesh's asymmetry, not 3 %
    assert 1e-5 < summary["branch_tolerance"] < 1e-3
    assert summary["orbits_with_branches"] == 5
    # the curvatures stay each position's own, and the positions are the plan's
    planned = {(round(r.angle, 9), round(k, 9)) for r in plan.rays for _, k in r.loads}
    assert {(round(a, 9), round(k, 9)) for a, k in
            zip(out["angle"], out["curvature_magnitude"])} == planned


def test_asymmetric_cell_refused(tmp_path):
    skew = D.copy()
    skew[0, 2] = skew[2, 0] = 0.2 * D[0, 0]        # a motif off its mirror lines
    cols, plan = closed_form_columns(skew, 0.0, angles=20, max_curvature=K_MAX, steps=4,
                                     angle_offset=0.5)
    with pytest.raises(ValueError, match="not symmetric"):
        symmetrize(cols, ["mirror"])
    path = tmp_path / "skew.h5"
    write_dataset(path, cols, {"mode": "bending"})
    for extra in ([], ["--operations", "shear"]):
        res = subprocess.run([sys.executable, "-m", "fenics_hom", "symmetrize", str(path),
                              "--out", str(tmp_path / "o.h5"), *extra],
                             capture_output=True, text=True)
        assert res.returncode == 2, res.stderr
        assert str(path) in res.stderr or "--operations" in res.stderr
        assert not (tmp_path / "o.h5").exists()
    junk = tmp_path / "junk.h5"            # not HDF5 at all: exit 2 naming it, no traceback
    junk.write_text("not a sweep")
    res = subprocess.run([sys.executable, "-m", "fenics_hom", "symmetrize", str(junk), "--out",
                          str(tmp_path / "o.h5")], capture_output=True, text=True)
    assert res.returncode == 2 and str(junk) in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "o.h5").exists()
