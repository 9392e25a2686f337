"""How far a homogenized sheet lies from the native sample's mid-surface, vertex by vertex and
load step by load step.  The paper colours the homogenized patches of its Fig. 7 by their
nearest distance to the mid-surface of the native-scale model; this is that distance.

Both surfaces come from the cases' XDMF files (macro/output.py: the reference mesh and its
displacement at each load step, time = dL).  The native mid-surface is the sample's vertices
on its reference mid-plane z = 0, triangulated over the reference plane (across the cell's holes,
which the homogenized sheet spans too), or the sheet itself for a native model that is a
sheet; a line mesh (rods) has no mid-surface and gets no distance.  Each homogenized vertex's
distance is to the closest point of that triangulated surface (pyvista's closest-cell query).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def read_steps(path):
    """(reference points (n, 3), cell type, cells, {round(t, 9): displacement (n, 3)})."""
    import meshio

    with meshio.xdmf.TimeSeriesReader(str(path)) as reader:
        points, cells = reader.read_points_cells()
        steps = {}
        for k in range(reader.num_steps):
            t, point_data, _ = reader.read_data(k)
            steps[round(float(t), 9)] = np.asarray(point_data["u"], float)[:, :3]
    X = np.zeros((len(points), 3))
    X[:, :points.shape[1]] = points
    return X, cells[0].type, np.asarray(cells[0].data), steps


def mid_surface(X, kind: str, cells):
    """(vertex indices, triangles over them) of a native model's mid-surface, or None where
    it has none."""
    if kind == "triangle":
        return np.arange(len(X)), cells
    if kind not in ("tetra", "wedge", "hexahedron"):
        return None
    from scipy.spatial import Delaunay

    # every native solid puts its reference mid-plane at z = 0 (macro/native.py: the
    # structured sheet's middle level, the scaled sheet's substrate, a laminate's middle)
    z = X[:, 2]
    on = np.flatnonzero(np.abs(z) <= 1e-6 * max(np.ptp(z), 1e-300))
    if len(on) < 3:                  # an odd number of layers: no vertex on the mid-plane
        return None
    return on, Delaunay(X[on, :2]).simplices


def nearest_distances(points, triangles, query):
    """Distance from each query point to the closest point of the triangulated surface."""
    import pyvista as pv

    faces = np.hstack([np.full((len(triangles), 1), 3), triangles]).ravel()
    surface = pv.PolyData(np.asarray(points, float), faces)
    _, closest = surface.find_closest_cell(np.asarray(query, float), return_closest_point=True)
    return np.linalg.norm(np.asarray(query) - closest, axis=1)


def case_distances(native_path, model_path, mirrored=lambda dL: False):
    """Per load step both cases reached: {"dL", "max_m", "mean_m", "rms_m", "max_interior_m"
    (the max over the sheet's vertices off its boundary), "mirrored"}, and
    the homogenized vertices' reference positions and distances at the last such step.
    mirrored(dL): whether to compare with the native mid-surface's mirror image z -> -z
    (an even sheet that buckled to the other side, as compression_output's errors do).
    None where the native model has no mid-surface."""
    Xn, kind, cells, native = read_steps(native_path)
    surface = mid_surface(Xn, kind, cells)
    if surface is None:
        return None
    on, tri = surface
    Xm, _, _, model = read_steps(model_path)
    # the sheet's boundary vertices face the native sample's cut cells (a hole at a corner
    # leaves no mid-plane material within millimetres): "interior" leaves them out
    lo, hi = Xm[:, :2].min(axis=0), Xm[:, :2].max(axis=0)
    tol = 1e-9 * float(np.max(hi - lo))
    inside = np.all((Xm[:, :2] > lo + tol) & (Xm[:, :2] < hi - tol), axis=1)
    rows, last = [], None
    for dL in sorted(set(native) & set(model)):
        P = Xn[on] + native[dL][on]
        flip = bool(mirrored(dL))
        if flip:
            P[:, 2] *= -1.0
        d = nearest_distances(P, tri, Xm + model[dL])
        rows.append({"dL": dL, "max_m": float(d.max()), "mean_m": float(d.mean()),
                     "rms_m": float(np.sqrt(np.mean(d**2))),
                     "max_interior_m": float(d[inside].max()) if inside.any() else None,
                     "mirrored": flip})
        last = d
    return {"steps": rows, "reference_points": Xm, "final_distance": last}


def summary(steps, side: float) -> dict:
    """The numbers a table quotes from one case's steps: the last common step's dL, its max
    off the boundary, max over all vertices and mean (m), that max over the side, and the
    largest off-boundary max over every step (NaN where a sheet has no inner vertex)."""
    nan = float("nan")
    last = steps[-1]
    inner = last["max_interior_m"] if last.get("max_interior_m") is not None else nan
    worst = max((s["max_interior_m"] for s in steps if s.get("max_interior_m") is not None),
                default=nan)
    return {"dL": last["dL"], "max_interior_m": inner, "max_m": last["max_m"],
            "mean_m": last["mean_m"], "max_over_side": inner / side, "worst_m": worst}


def plot(results, path):
    """Where the homogenized sheets are far from native at their last common step: one map
    over the reference plane per case (vertex distances, mm)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k, r in results.items() if r["final_distance"] is not None]
    if not keys:
        return
    fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 3.6), squeeze=False)
    for ax, key in zip(axes[0], keys):
        r = results[key]
        X, d = r["reference_points"], r["final_distance"] * 1e3
        im = ax.tricontourf(X[:, 0] * 1e2, X[:, 1] * 1e2, d, levels=12, cmap="viridis")
        fig.colorbar(im, ax=ax, label="distance to native mid-surface (mm)")
        ax.set(title=f"{key}, dL = {r['steps'][-1]['dL'] * 1e3:.1f} mm", xlabel="x (cm)",
               ylabel="y (cm)", aspect="equal")
    fig.tight_layout()
    fig.savefig(Path(path), dpi=120)
    plt.close(fig)
