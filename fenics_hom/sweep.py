"""Sweeps: many probe samples along rays, distributed over MPI ranks, written incrementally.

A *ray* is a sequence of load states solved in order, each warm-started by linear extrapolation
of the previous two states.  Bending rays (the paper's protocol): for each of N angles
theta_i = i pi / N and each sign, curvatures k = +-j dk, j = 1..steps.  Stretch rays (kappa = 0,
macro F prescribed): uniaxial F = I + s d d^T along several directions (tension and compression),
biaxial F = I + s1 d d^T + s2 d' d'^T grids, and optionally free-edge rays: uniaxial stress,
F = I + s d d^T + s2 d' d'^T with s2 found so that the lateral membrane force d'.N d' vanishes
(the state of a strip or patch with free long edges, which the two other families reach only
near rest: a compressed sheet expands laterally).

Ranks take rays round-robin, each solving its own serial copy of the cell; rank 0 gathers and
rewrites the dataset atomically after every ray, so a rerun resumes where the last one stopped.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from .config import CellConfig, ConfigError


@dataclass(frozen=True)
class Ray:
    index: int
    angle: float
    loads: tuple        # ((step, load), ...): load = k (bending) or h = (h0, h1, h2) (stretch)
    free_edge: bool = False     # stretch: the lateral stretch relaxed (h: its axial part)


@dataclass(frozen=True)
class Plan:
    mode: str
    rays: tuple
    settings: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return sum(len(r.loads) for r in self.rays)


def bending_plan(angles: int = 25, max_curvature: float = 150.0, steps: int = 15,
                 angle_offset: float = 0.0, extra_angles: tuple = ()) -> Plan:
    """Rays at theta_i = (i + angle_offset) pi / angles, then at `extra_angles` (degrees, in
    [0, 180)).  An offset of 0.5 keeps every ray off the lattice's symmetry lines (theta = 0,
    pi/4, pi/2 for a square cell), where a symmetric state can stay an equilibrium after it has
    lost stability (stability.py); extra rays put samples back on those lines where a cell's
    response changes within less than the rays' spacing of them (a square scale's faces meet
    parallel only on the axes).  Extra rays come last, so a finished sweep extended by them
    keeps its rays' indices (run_sweep resumes it)."""
    extra = tuple(float(a) for a in extra_angles)
    if angles < 1 or steps < 1 or not max_curvature > 0 or not 0.0 <= angle_offset < 1.0:
        raise ConfigError(f"sweep: need --angles >= 1, --steps >= 1, --max-curvature > 0, "
                          f"0 <= --angle-offset < 1 (got {angles}, {steps}, {max_curvature}, "
                          f"{angle_offset})")
    thetas = [(i + angle_offset) * math.pi / angles for i in range(angles)]
    for a in extra:
        if not 0.0 <= a < 180.0:
            raise ConfigError(f"sweep: --extra-angles {a:g}: directions are in [0, 180) degrees")
        if (any(math.isclose(math.radians(a), t, abs_tol=1e-11) for t in thetas)
                or extra.count(a) > 1):
            raise ConfigError(f"sweep: --extra-angles {a:g}: a ray of the sweep already has "
                              "that direction")
    rays: list[Ray] = []
    for theta in thetas + [math.radians(a) for a in extra]:
        for sign in (1, -1):
            loads = tuple((sign * j, sign * j * max_curvature / steps) for j in range(1, steps + 1))
            rays.append(Ray(len(rays), theta, loads))
    settings: dict = {"angles": angles, "max_curvature": max_curvature, "steps": steps}
    if angle_offset:        # (absent when 0: files written before the option still resume)
        settings["angle_offset"] = angle_offset
    if extra:
        settings["extra_angles"] = list(extra)
    return Plan("bending", tuple(rays), settings)


def _h(theta: float, s1: float, s2: float = 0.0) -> tuple:
    c, s = math.cos(theta), math.sin(theta)
    H = s1 * np.outer([c, s], [c, s]) + s2 * np.outer([-s, c], [-s, c])
    return (float(H[0, 0]), float(H[0, 1]), float(H[1, 1]))


def stretch_plan(angles: int = 20, step: float = 0.01, tension_steps: int = 16,
                 compression_steps: int = 8, biaxial_angles: int = 10,
                 biaxial_values: tuple | None = None, free_edge: bool = False) -> Plan:
    """Uniaxial rays in steps of `step`, and biaxial rays over the grid biaxial_values^2
    (default -4, 0, 4, 8 steps: -0.04 ... 0.08 at the default step), warm-started along it;
    with free_edge, also free-edge (uniaxial stress) rays along the biaxial directions, in
    the uniaxial rays' steps."""
    if biaxial_values is None:
        biaxial_values = tuple(m * step for m in (-4.0, 0.0, 4.0, 8.0))
    rays: list[Ray] = []
    for i in range(angles):
        theta = i * math.pi / angles
        for sign, n in ((1, tension_steps), (-1, compression_steps)):
            loads = tuple((sign * j, _h(theta, sign * j * step)) for j in range(1, n + 1))
            rays.append(Ray(len(rays), theta, loads))
    for i in range(biaxial_angles):
        theta = i * math.pi / biaxial_angles
        for a, s1 in enumerate(biaxial_values):
            loads = tuple((1000 * (a + 1) + j, _h(theta, s1, s2))
                          for j, s2 in enumerate(biaxial_values) if (s1, s2) != (0.0, 0.0))
            rays.append(Ray(len(rays), theta, loads))
    if free_edge:
        for i in range(biaxial_angles):
            theta = i * math.pi / biaxial_angles
            for sign, n in ((1, tension_steps), (-1, compression_steps)):
                loads = tuple((sign * j, _h(theta, sign * j * step)) for j in range(1, n + 1))
                rays.append(Ray(len(rays), theta, loads, free_edge=True))
    settings = {"angles": angles, "step": step, "tension_steps": tension_steps,
                "compression_steps": compression_steps, "biaxial_angles": biaxial_angles,
                "biaxial_values": list(biaxial_values)}
    if free_edge:           # (absent when off: files written before the option still resume)
        settings["free_edge"] = True
    return Plan("stretch", tuple(rays), settings)


def _lateral_force(res, theta: float) -> float:
    """d'.N d' of the membrane force N (N/m), d' = (-sin, cos) theta: across the ray."""
    n11, n22, n12 = res.membrane_force
    c, s = math.cos(theta), math.sin(theta)
    return n11 * s * s + n22 * c * c - 2.0 * n12 * s * c


def free_edge_stretch(probe, theta: float, s1: float, hist: list, step: float,
                      rtol: float = 1e-6):
    """The free-edge (uniaxial stress) state of axial stretch s1 along theta, continued from
    `hist` (a ray's [(load h, fluctuation)], empty at rest): the lateral stretch s2 by the
    secant method on the lateral membrane force (from the last state's lateral-to-axial
    ratio), each solve continued from the last (_stretch_to).  The force is converged to
    `rtol` of the axial one; raises ConvergenceError otherwise.  Returns (result, load h);
    the probe is left at that state."""
    from .solve import ConvergenceError

    last_h = hist[-1][0] if hist else np.zeros(3)
    ratio = 0.0
    if hist and abs(s1) > 0:
        H = np.array([[last_h[0], last_h[1]], [last_h[1], last_h[2]]])
        d, dp = np.array([math.cos(theta), math.sin(theta)]), np.array([-math.sin(theta),
                                                                        math.cos(theta)])
        ax = d @ H @ d
        ratio = (dp @ H @ dp) / ax if abs(ax) > 0 else 0.0
    local = list(hist)
    cost = {"newton_iterations": 0, "wall_time_s": 0.0}

    def solve(s2):
        h = np.array(_h(theta, s1, s2))
        res = _stretch_to(probe, h, local, step)
        local.append((h, probe.state() - probe._affine_state(h)))
        del local[:-1]          # later solves start from this one, without extrapolating
        cost["newton_iterations"] += res.newton_iterations
        cost["wall_time_s"] += res.wall_time_s
        # the sample's cost: every solve of the secant iteration (a sub-stepped first one
        # reports only its last sub-step's)
        return dataclasses.replace(res, **cost), h

    a = ratio * s1
    res, h = solve(a)
    fa = _lateral_force(res, theta)
    if abs(fa) <= rtol * max(abs(_lateral_force(res, theta + math.pi / 2)), 1e-300):
        return res, h           # the guess is the state (at rest, or a converged ratio)
    b = a + 0.1 * step * (-1.0 if fa > 0 else 1.0)
    for _ in range(30):
        res, h = solve(b)
        fb = _lateral_force(res, theta)
        axial = abs(_lateral_force(res, theta + math.pi / 2))
        if abs(fb) <= rtol * max(axial, 1e-300):
            return res, h
        if fb == fa:
            break
        a, b, fa = b, b - fb * (b - a) / (fb - fa), fb
    raise ConvergenceError(f"free-edge stretch {s1:g} at theta {theta:.4f}: the lateral "
                           f"membrane force did not vanish (last {fb:.3e} N/m against an "
                           f"axial {axial:.3e} N/m)", [])


FIELDS = ("curvature", "curvature_magnitude", "angle", "moment", "moment_conjugate",
          "energy_density", "dpsi_dk",
          "membrane_stress", "membrane_force", "macro_F", "green_strain", "newton_iterations",
          "residual_norm", "relative_residual", "wall_time_s", "min_distance", "contact_pairs",
          "negative_modes")


def _record(ray: Ray, step: int, res) -> dict:
    d = {k: getattr(res, k) for k in FIELDS}
    F = np.array(res.macro_F)
    kap = np.array(res.curvature)
    K = np.array([[kap[0], kap[2] / 2], [kap[2] / 2, kap[1]]])
    Km = F.T @ K @ F
    d["material_curvature"] = [Km[0, 0], Km[1, 1], 2 * Km[0, 1]]
    d["ray"], d["step"] = ray.index, step
    return d


def _stretch_to(probe, load: np.ndarray, hist: list, step: float):
    """A stretch sample reached by continuation from the ray's last state (the flat cell at
    the ray's start): sub-steps of at most `step` in every strain component, each warm-started
    with the last fluctuation on its affine state, extrapolated along a straight ray.  A
    biaxial grid jumps by four steps between samples and reaches a point from several sides:
    one Newton solve per jump converged, measured, to branches up to five times stiffer than
    the continued one at the same strain."""
    prev, fluct = hist[-1] if hist else (np.zeros(3), np.zeros(probe.n_free))
    slope = None
    if len(hist) >= 2:
        (l1, f1), (l2, f2) = hist[-2:]
        d1, d2 = l2 - l1, load - l2
        # extrapolate only when the new load continues the last step in a straight line
        if np.allclose(d1, d2, rtol=1e-9, atol=1e-12 * max(np.abs(load).max(), 1e-300)):
            slope = f2 - f1
    n = max(1, math.ceil(np.abs(load - prev).max() / step - 1e-9))
    for j in range(1, n + 1):
        h = prev + (load - prev) * (j / n)
        x0 = probe._affine_state(h) + fluct + (slope if slope is not None and n == 1 else 0.0)
        res = probe.stretch(h, x0)
        fluct = probe.state() - probe._affine_state(h)
    return res


def _solve_ray(probe, plan: Plan, ray: Ray, done: set, log, writer_factory=None):
    from .solve import ConvergenceError

    records, failures = [], []
    hist: list[tuple[float | np.ndarray, np.ndarray]] = []     # (load, state)
    writer = None
    for step, load in ray.loads:
        if (ray.index, step) in done:
            hist = []       # the state of a sample from an earlier run is not stored
            continue
        param = float(load) if plan.mode == "bending" else float(np.linalg.norm(load))
        x0 = None
        if plan.mode == "bending":
            if len(hist) >= 2:
                (p1, x1), (p2, x2) = hist[-2:]
                x0 = x2 + (x2 - x1) * (param - p2) / (p2 - p1)
            elif len(hist) == 1:
                x0 = hist[-1][1] * (param / hist[-1][0])
        try:
            if plan.mode == "bending":
                res = probe.bend(param, ray.angle, x0)
            elif ray.free_edge:
                res, load = free_edge_stretch(probe, ray.angle, math.copysign(param, step), hist,
                                          plan.settings.get("step", 0.01))
            else:
                res = _stretch_to(probe, np.array(load, float), hist,
                                  plan.settings.get("step", 0.01))
        except ConvergenceError as exc:
            failures.append({"ray": ray.index, "step": step, "angle": ray.angle,
                             "curvature_magnitude": param if plan.mode == "bending" else 0.0,
                             "message": str(exc)})
            log(f"ray {ray.index} step {step}: FAILED ({exc}); rest of the ray skipped")
            break
        if plan.mode == "bending":
            if not hist:
                hist.append((0.0, np.zeros_like(probe.state())))
            hist.append((param, probe.state()))
        else:       # the load and the fluctuation about its affine state
            hist.append((np.array(load, float),
                         probe.state() - probe._affine_state(np.array(load, float))))
        records.append(_record(ray, step, res))
        if writer_factory is not None:
            writer = writer or writer_factory(ray)
            writer.write(res, t=param)
        log(f"ray {ray.index:3d} theta={ray.angle:.4f} step {step:+5d}: "
            f"psi={res.energy_density:.6e}"
            f" m=({res.moment[0]:.4e}, {res.moment[1]:.4e}, {res.moment[2]:.4e}) "
            f"newton {res.newton_iterations} ({res.wall_time_s:.2f} s)")
    if writer is not None:
        writer.close()
    return records, failures


def _columns(records: list[dict]) -> dict:
    records = sorted(records, key=lambda r: (r["ray"], r["step"]))
    keys = list(FIELDS) + ["material_curvature", "ray", "step"]
    # files written before the contact columns existed resume with them 0 (no contact then),
    # before the stability column with -1 (not checked)
    optional = {"min_distance": 0.0, "contact_pairs": 0, "negative_modes": -1}
    return {k: np.array([r.get(k, optional[k]) if k in optional else r[k] for r in records])
            for k in keys} if records else {k: np.zeros((0,)) for k in keys}


def _records_from(cols: dict) -> list[dict]:
    n = len(cols.get("ray", []))
    return [{k: (v[i].tolist() if hasattr(v[i], "tolist") else v[i]) for k, v in cols.items()}
            for i in range(n)]


def run_sweep(config: CellConfig, out: str, plan: Plan, *, comm=None, fix_macro: bool = False,
              xdmf_dir: str | None = None, verbose: bool = False, config_text: str = "") -> dict:
    """Run (or resume) a sweep; returns summary statistics (on rank 0; others get {})."""
    from pathlib import Path

    from mpi4py import MPI

    from .io import read_dataset, versions, write_dataset
    from .probe import Probe

    comm = MPI.COMM_WORLD if comm is None else comm
    rank, size = comm.rank, comm.size
    t0 = time.perf_counter()
    settings = {"mode": plan.mode, "plan": plan.settings, "fix_macro": bool(fix_macro)}

    records: list[dict] = []
    failures: list[dict] = []
    error = None
    if rank == 0 and Path(out).exists():
        try:
            cols, old, failures = read_dataset(out)
        except (OSError, KeyError, ValueError) as exc:     # not a sweep file: keep it intact
            cols, old, failures = {}, None, []
            error = (f"{out}: exists and is not a sweep dataset ({exc}); remove it or choose "
                     "another --out")
        if old is not None and (not _extends(old.get("sweep"), settings)
                                or old.get("config") != _jsonable(config.as_dict())):
            error = (f"{out}: exists but was made with a different cell or sweep settings; "
                     "remove it or choose another --out (a sweep can be extended only by "
                     "--extra-angles appended to its own)")
        records = _records_from(cols)
    error = comm.bcast(error, root=0)
    if error:
        raise ConfigError(error)
    done = {(int(r["ray"]), int(r["step"])) for r in records}
    done |= {(int(f["ray"]), int(f["step"])) for f in failures}
    failed_rays = {int(f["ray"]) for f in failures}
    done = comm.bcast(done, root=0)
    failed_rays = comm.bcast(failed_rays, root=0)

    def log(msg):
        print(f"[rank {rank}] {msg}" if size > 1 else msg, file=sys.stderr, flush=True)

    todo = [r for r in plan.rays if r.index % size == rank and r.index not in failed_rays
            and any((r.index, s) not in done for s, _ in r.loads)]
    probe = Probe(config, fix_macro=fix_macro or plan.mode == "stretch", verbose=verbose)
    meta = {"mesh_stats": probe.cell.stats, "dofs": int(probe.prolongation.P.shape[0]),
            "reduced_dofs": int(probe.n_free), "setup_time_s": probe.setup_time}
    if rank == 0:
        log(f"{plan.mode} sweep of {config.source}: {plan.n_samples} samples in "
            f"{len(plan.rays)} rays over {size} rank(s); {len(done)} already done; "
            f"{probe.cell.stats['cells']} {probe.cell.stats['cell_shape']} cells, "
            f"{meta['dofs']} dofs")

    writer_factory = None
    if xdmf_dir:
        from .io import CellWriter

        def writer_factory(ray):
            return CellWriter(probe, Path(xdmf_dir) / f"ray_{ray.index:03d}.xdmf")

    static = {"mode": plan.mode, "sweep": settings, "config": _jsonable(config.as_dict()),
              "config_source": config.source, "config_toml": config_text,
              "versions": versions(), "mesh": meta, "planned_samples": plan.n_samples,
              "mpi_size": size,
              "sign_convention": "k > 0 bends the sheet towards -z; top fibres stretch"}

    def attrs(complete):
        return {**static, "complete": complete}

    n_new = 0

    def save(complete=False):
        write_dataset(out, _columns(records), attrs(complete), failures)

    def merge(recs, fails):
        nonlocal n_new
        records.extend(recs)
        failures.extend(fails)
        n_new += len(recs)
        rate = 60.0 * n_new / max(time.perf_counter() - t0, 1e-9)
        save()
        log(f"{len(records)}/{plan.n_samples} samples in {out} ({rate:.1f} samples/min)")

    for ray in todo:
        recs, fails = _solve_ray(probe, plan, ray, done, log, writer_factory)
        if rank == 0:
            merge(recs, fails)
            while comm.iprobe(source=MPI.ANY_SOURCE, tag=11):
                merge(*comm.recv(source=MPI.ANY_SOURCE, tag=11))
        else:
            comm.send((recs, fails), dest=0, tag=11)
    if rank != 0:
        comm.send(None, dest=0, tag=12)
        comm.barrier()
        return {}
    finished = 1
    while finished < size:
        st = MPI.Status()
        comm.probe(source=MPI.ANY_SOURCE, tag=MPI.ANY_TAG, status=st)
        if st.tag == 11:
            merge(*comm.recv(source=st.source, tag=11))
        else:
            comm.recv(source=st.source, tag=12)
            finished += 1
    # complete: every ray either finished or stopped at a recorded failure
    have = {(int(x["ray"]), int(x["step"])) for x in records}
    failed = {int(f["ray"]) for f in failures}
    complete = all(r.index in failed or all((r.index, st) in have for st, _ in r.loads)
                   for r in plan.rays)
    save(complete)
    comm.barrier()
    wall = time.perf_counter() - t0
    summary = {"out": out, "samples": len(records), "failures": len(failures),
               "new_samples": n_new, "wall_time_s": wall,
               "samples_per_minute": 60.0 * n_new / wall if n_new else 0.0,
               "complete": bool(complete), **meta}
    log(f"done: {summary}")
    return summary


def _extends(old: dict | None, new: dict) -> bool:
    """Whether a file swept with settings `old` can be resumed under `new`: the same settings,
    or `new` adding extra rays after `old`'s own (their indices follow the old rays')."""
    if old is None:
        return False
    po, pn = dict(old.get("plan", {})), dict(new["plan"])
    eo, en = po.pop("extra_angles", []), pn.pop("extra_angles", [])
    return {**old, "plan": po} == {**new, "plan": pn} and en[:len(eo)] == eo


def _jsonable(obj):
    import json

    return json.loads(json.dumps(obj))
