"""Datasets (HDF5) and deformed cells (XDMF for ParaView).

HDF5 files are always complete: every update writes a temporary file beside the target and
renames it over the old one (atomic on POSIX), so an interrupted sweep leaves the last good file
and never a half-written one.  Schema: see README.md, "Dataset schema".
"""
from __future__ import annotations

import datetime
import json
import math
import os
import platform
from pathlib import Path

import numpy as np

from .forms import jit

SCHEMA_VERSION = 1

UNITS = {
    "curvature": "1/m (k11, k22, 2 k12)", "curvature_magnitude": "1/m", "angle": "rad",
    "moment": "N (m11, m22, m12) = N m/m", "moment_conjugate": "N (m11, m22, m12)",
    "energy_density": "J/m^2", "dpsi_dk": "N",
    "membrane_stress": "N/m (n11, n22, n12)", "membrane_force": "N/m",
    "green_strain": "1 (E11, E22, 2 E12)", "macro_F": "1", "wall_time_s": "s",
    "material_curvature": "1/m (F^T kappa F in Voigt form)",
    "min_distance": "m (smallest scale-scale distance; 0 without contact)",
}


def versions() -> dict:
    import importlib.metadata as md

    out = {}
    for name in ("fenics-dolfinx", "fenics-ufl", "fenics-basix", "fenics-ffcx", "petsc4py",
                 "h5py", "numpy", "gmsh", "fenics-hom"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            pass
    try:
        import dolfinx

        out["dolfinx"] = dolfinx.__version__
    except ImportError:
        pass
    return out


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = 0
    try:
        for line in open("/proc/meminfo"):
            if line.startswith("MemTotal"):
                mem = int(line.split()[1]) // 1024 // 1024
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_GiB": mem,
            "python": platform.python_version(), "date": datetime.date.today().isoformat()}


def _temporary(path: Path) -> Path:
    """This process's temporary file for an atomic write of `path`, after removing those of
    earlier writers that are gone: a process killed outright (SIGKILL, a lost node) between
    writing its temporary file and renaming it leaves it behind, and the next write of the
    same file is where it is known to be garbage."""
    for old in path.parent.glob(f".{path.name}.tmp*"):
        pid = old.name.rsplit(".tmp", 1)[1]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            old.unlink(missing_ok=True)
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:          # another user's process
        return True
    return True


def write_dataset(path: str | Path, columns: dict[str, np.ndarray], attrs: dict,
                  failures: list[dict] | None = None) -> None:
    """Write columns under /samples, failures under /failures, attrs at the root, atomically."""
    import h5py

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(path)
    try:
        with h5py.File(tmp, "w") as f:
            for key, val in attrs.items():
                f.attrs[key] = json.dumps(val) if isinstance(val, (dict, list)) else val
            f.attrs["schema_version"] = SCHEMA_VERSION
            f.attrs["units"] = json.dumps(UNITS)
            g = f.create_group("samples")
            for key, val in columns.items():
                ds = g.create_dataset(key, data=np.asarray(val))
                if key in UNITS:
                    ds.attrs["units"] = UNITS[key]
            fg = f.create_group("failures")
            failures = failures or []
            for key in ("ray", "step", "curvature_magnitude", "angle"):
                fg.create_dataset(key, data=np.array([x[key] for x in failures], float))
            fg.create_dataset("message", data=np.array([x["message"] for x in failures],
                                                       dtype=h5py.string_dtype()))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def model_at_revision(repo: str | Path, revision: str, model_dir: str, dest: str | Path) -> Path:
    """A committed model directory (model.json, model.pt) as git revision `revision` of the
    checkout `repo` left it, written to `dest` once (a rerun reuses it): a network a later
    commit replaced, beside the current one."""
    import subprocess

    dest = Path(dest)
    if not (dest / "model.pt").exists():
        dest.mkdir(parents=True, exist_ok=True)
        for name in ("model.json", "model.pt"):
            blob = subprocess.run(["git", "show", f"{revision}:{model_dir}/{name}"], cwd=repo,
                                  capture_output=True, check=True).stdout
            (dest / name).write_bytes(blob)
    return dest


def atomic_write_text(path: str | Path, text: str):
    """Write a text file via a temporary file renamed over it: never half-written."""
    path = Path(path)
    tmp = _temporary(path)
    tmp.write_text(text)
    os.replace(tmp, path)


def read_dataset(path: str | Path) -> tuple[dict, dict, list[dict]]:
    """(columns, attrs, failures) of a dataset written by write_dataset."""
    import h5py

    with h5py.File(path, "r") as f:
        cols = {k: f["samples"][k][()] for k in f["samples"]}
        attrs = {}
        for k, v in f.attrs.items():
            if isinstance(v, (bytes, str)):
                v = v.decode() if isinstance(v, bytes) else v
                try:
                    v = json.loads(v)
                except ValueError:
                    pass
            attrs[k] = v
        fails = []
        if "failures" in f and "ray" in f["failures"]:
            fg = f["failures"]
            for i in range(len(fg["ray"])):
                fails.append({"ray": int(fg["ray"][i]), "step": int(fg["step"][i]),
                              "curvature_magnitude": float(fg["curvature_magnitude"][i]),
                              "angle": float(fg["angle"][i]),
                              "message": fg["message"][i].decode()
                              if isinstance(fg["message"][i], bytes) else str(fg["message"][i])})
    return cols, attrs, fails


# ------------------------------------------------------------------------------------ XDMF
def mapped_positions(X: np.ndarray, u: np.ndarray, k: float, theta: float) -> np.ndarray:
    """x = Phi_k,theta(X + u): bend w = X + u onto the cylinder (no 1/k: sinc forms)."""
    w = X + u
    c, s = math.cos(theta), math.sin(theta)
    w1 = c * w[:, 0] + s * w[:, 1]
    w2 = -s * w[:, 0] + c * w[:, 1]
    w3 = w[:, 2]
    a = k * w1
    r = 1.0 + k * w3
    x1 = r * w1 * np.sinc(a / np.pi)                                   # r sin(k w1) / k
    x3 = w3 - r * 0.5 * k * w1**2 * np.sinc(a / (2 * np.pi)) ** 2      # w3 + r (cos(a) - 1) / k
    return np.stack([c * x1 - s * w2, s * x1 + c * w2, x3], axis=1)


class CellWriter:
    """Writes the mapped (bent) cell to XDMF, one time step per sample: the mapped displacement
    x - X (P1), the fluctuation u (P1; rods also their rotation's Gibbs vector) and cell
    averages of the model's output fields (solids and shells: the second Piola-Kirchhoff
    stress S; rods: section forces and moments, and the section's semi-axes, from which
    ParaView's Tube filter draws the rods)."""

    def __init__(self, probe, path: str | Path):
        import basix.ufl
        import ufl
        from dolfinx import fem

        self.probe = probe
        forms = probe.forms
        mesh = probe.cell.mesh
        cell = mesh.basix_cell()
        self.Vb = fem.functionspace(mesh, ("Lagrange", 1, (forms.block,)))
        self.V1 = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
        self.full = fem.Function(self.Vb)
        self.disp = fem.Function(self.V1, name="mapped_displacement")
        self.fluct = fem.Function(self.V1, name="u")
        self.extra = [fem.Function(self.V1, name="rotation")] if forms.block == 6 else []
        Q0 = fem.functionspace(mesh, ("DG", 0))
        self.mat = fem.Function(Q0, name="material")
        self.mat.x.array[probe.cell.cell_tags.indices] = probe.cell.cell_tags.values - 1
        if probe._output_forms is None:   # compiled once per probe
            from .forms.solid import stress_form

            fields = list(forms.output_fields) or [("S", None)]
            compiled = []
            for name, expr in fields:
                shape = (3, 3) if expr is None else ufl.shape(expr)
                T = fem.functionspace(mesh, basix.ufl.element("DG", cell, 0, shape=shape))
                q = ufl.TestFunction(T)
                form = stress_form(forms, q) if expr is None else ufl.inner(expr, q) * forms.dx
                compiled.append((name, T, jit.form(form)))
            vol = fem.assemble_vector(jit.form(ufl.TestFunction(Q0) * ufl.dx(domain=mesh))).array
            probe._output_forms = (compiled, vol)
        compiled, self.vol = probe._output_forms
        self.fields = [(fem.Function(T, name=name), form) for name, T, form in compiled]
        self.constant = []
        section = getattr(forms, "section", None)
        if section is not None:
            for name, val in zip(("semi_axis_a", "semi_axis_b"), section.semi_axes):
                f = fem.Function(Q0, name=name)
                f.x.array[:] = val
                self.constant.append(f)
        # meshio's XDMF time series (one collection, every field per step), readable by
        # meshio and ParaView alike; dolfinx's own writer puts each function in its own
        # collection (and mesh tags in a grid of their own), of which meshio reads one.
        # Points: the P1 dofs (the vertices), cells in those dofs (quadratic geometry is
        # drawn through its vertices).
        import meshio

        kind = {"tetrahedron": "tetra", "prism": "wedge", "triangle": "triangle",
                "interval": "line"}[mesh.topology.cell_name()]
        self.points = self.V1.tabulate_dof_coordinates()
        self.cells = [(kind, self.V1.dofmap.list.copy())]
        self.cell_dof = Q0.dofmap.list[:, 0].copy()      # DG0 dof of each cell
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.file = meshio.xdmf.TimeSeriesWriter(str(path))
        # what __enter__ does, with the heavy data beside the .xdmf: meshio 5.3 opens it as
        # "<stem>.h5" relative to the working directory (the XML refers to it by basename)
        import h5py

        self.file.h5_filename = str(Path(path).with_suffix(".h5"))
        self.file.h5_file = h5py.File(self.file.h5_filename, "w")
        self.file.write_points_cells(self.points, self.cells)

    def write(self, result, t: float | None = None):
        from dolfinx import fem

        self.full.interpolate(self.probe.forms.u)
        bs = self.probe.forms.block
        full = self.full.x.array.reshape(-1, bs)
        self.fluct.x.array[:] = full[:, :3].ravel()
        for f in self.extra:
            f.x.array[:] = full[:, 3:6].ravel()
        X = self.points                              # the P1 dofs' coordinates
        x = mapped_positions(X, full[:, :3], result.curvature_magnitude, result.angle)
        self.disp.x.array[:] = (x - X).ravel()
        for f, form in self.fields:
            vals = fem.assemble_vector(form).array.reshape(len(self.vol), -1)
            f.x.array[:] = (vals / self.vol[:, None]).ravel()
        t = result.curvature_magnitude if t is None else t
        point = {f.name: f.x.array.reshape(len(self.points), 3).copy()
                 for f in (self.disp, self.fluct, *self.extra)}
        cell = {}
        for f in (*(f for f, _ in self.fields), self.mat, *self.constant):
            per_dof = f.x.array.reshape(len(self.cell_dof), -1)[self.cell_dof]
            cell[f.name] = [per_dof[:, 0] if per_dof.shape[1] == 1 else per_dof]
        self.file.write_data(float(t), point_data=point, cell_data=cell)

    def close(self):
        self.file.__exit__(None, None, None)
