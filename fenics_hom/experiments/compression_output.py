"""What a compression run writes: compression.csv, compression.json (the contract: `rows` and
`timing`), compression.md (kappa tables, errors against native, Table 2 timing) and the plots."""
from __future__ import annotations

import csv
import io
import json


def csv_text(rows, fields) -> str:
    """rows (dicts) as CSV text with these columns (other keys left out)."""
    buf = io.StringIO(newline="")
    wr = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore")
    wr.writeheader()
    wr.writerows(rows)
    return buf.getvalue()


def write(rows, timing, models, out, widths):
    """Every file written whole (a temporary file renamed over it): a run killed while
    writing leaves the previous compression.json, never half of one."""
    from ..io import atomic_write_text

    atomic_write_text(out / "compression.csv", csv_text(
        rows, ["model", "width", "dL", "kappa1", "kappa2", "gaussian", "fit_rms",
               "newton_iterations", "failed_newton_iterations"]))
    mirror = sorted(label for label, m in models.items() if mirror_symmetric(m))
    distances = surface_distances(rows, timing, models, out)
    atomic_write_text(out / "compression.json", json.dumps(
        {"rows": rows, "timing": timing, "mirror_symmetric": mirror,
         "surface_distance": {k: r["steps"] for k, r in distances.items()}}, indent=1))
    plot(rows, models, out / "compression.png")
    if widths:
        plot_widths(rows, models, out / "gaussian_vs_width.png")
    if distances:
        from .surface_distance import plot as plot_distances

        plot_distances(distances, out / "surface_distance.png")
    atomic_write_text(out / "compression.md", tables(rows, timing, models)
                      + distance_table(distances, timing))


def reference_label(models):
    """The native-scale model the others are compared with (a closed-form sheet is not
    ground truth), or None."""
    return next((l for l in models if str(models[l]).startswith("native")), None)


def surface_distances(rows, timing, models, out) -> dict:
    """{case key: surface_distance.case_distances} of every homogenized case against the
    native case of its width, where both cases' XDMF files are in `out`."""
    from .surface_distance import case_distances

    ref = reference_label(models)
    if ref is None:
        return {}
    kappa1 = {(r["model"], r["width"], round(r["dL"], 9)): r["kappa1"] for r in rows}
    result = {}
    for key, t in timing.items():
        label, width = t["model"], t["width"]
        nat = next((k for k, v in timing.items() if v["model"] == ref and v["width"] == width),
                   None)
        if label == ref or nat is None:
            continue
        paths = out / f"{nat}.xdmf", out / f"{key}.xdmf"
        if not all(p.is_file() for p in paths):
            continue
        even = mirror_symmetric(models[label])

        def mirrored(dL, label=label, width=width):
            a, b = kappa1.get((label, width, dL)), kappa1.get((ref, width, dL))
            return even and a is not None and b is not None and a * b < 0
        d = case_distances(*paths, mirrored)
        if d is not None and d["steps"]:
            result[key] = d
    return result


def distance_table(distances, timing) -> str:
    if not distances:
        return ""
    out = ["\nDistance of the homogenized sheet's vertices to the native mid-surface (the "
           "paper's Fig. 7 colouring; `surface_distance` in compression.json, maps at the last "
           "step in surface_distance.png) at the last load step both reached: the largest over "
           "the vertices off the sheet's boundary (which face the native sample's cut cells), "
           "over all vertices, the mean, and the largest off the boundary over every step; "
           "side: the sample's larger side\n",
           "| case | last dL (mm) | max (mm) | max incl. boundary (mm) | mean (mm) | max / side "
           "| max over steps (mm) |", "|---|---|---|---|---|---|---|"]
    from .surface_distance import summary

    for key, d in distances.items():
        t = timing[key]
        m = summary(d["steps"], max(t["width"], t.get("length", 0.0)))
        out.append(f"| {key} | {m['dL'] * 1e3:.1f} | {m['max_interior_m'] * 1e3:.2f} | "
                   f"{m['max_m'] * 1e3:.2f} | {m['mean_m'] * 1e3:.2f} | "
                   f"{m['max_over_side']:.1%} | {m['worst_m'] * 1e3:.2f} |")
    return "\n".join(out) + "\n"


def extrapolates(row: dict) -> bool:
    """Whether a row's sheet is beyond a network's training range somewhere."""
    inf = float("inf")
    return (row.get("max_curvature", 0.0) > row.get("training_range", inf)
            or row.get("max_strain", 0.0) > row.get("strain_range", inf))


def mirror_symmetric(model) -> bool:
    """Whether a sheet model is symmetric about its mid-plane: a bending network trained as
    even (psi(-kappa) = psi(kappa), nn/model.py, chosen from the data by nn/data.is_even).  A
    native sample or a closed form is not declared so (nothing to read it from)."""
    from pathlib import Path

    meta = Path(str(model)) / "model.json"
    if not meta.is_file():
        return False
    return bool(json.loads(meta.read_text()).get("architecture", {}).get("even", False))


def curvature_errors(row: dict, ref: dict, mirror: bool = False) -> tuple[float, float, bool]:
    """(|dk1| / |k1|, |dk2| / |k2|, mirrored) of a row against the reference row.  For a
    sheet symmetric about its mid-plane (mirror) every state's mirror image z -> -z is a state
    of the same energy up to the small lateral nudge, so which side a sample buckles to is
    the solver's path, not the material: where the two buckled to opposite sides (kappa1 of
    opposite sign) the row is compared with the reference's mirror image (-k1, -k2)."""
    flip = mirror and row["kappa1"] * ref["kappa1"] < 0
    s = -1.0 if flip else 1.0
    return (abs(row["kappa1"] - s * ref["kappa1"]) / abs(ref["kappa1"]),
            abs(row["kappa2"] - s * ref["kappa2"]) / abs(ref["kappa2"]), flip)


def solve_time(t: dict) -> float:
    """A case's time without its setup (JIT compilation is a one-time cost of the code, not of
    the model: a warm cache makes it vanish)."""
    return t["wall_time_s"] - t.get("setup_time_s", 0.0)


def tables(rows, timing, models) -> str:
    """Markdown: kappa1 / kappa2 per model and load step, errors against the first native
    model (or the first model), and the timing table (Table 2) with speed-ups."""
    labels = list(models)
    ref = reference_label(models)
    others = [l for l in labels if l != ref] if ref else []
    mirror = {l: mirror_symmetric(models[l]) for l in others}
    out = []
    for w in sorted({r["width"] for r in rows}):
        sel = {(r["model"], round(r["dL"], 9)): r for r in rows if r["width"] == w}
        steps = sorted({d for (l, d) in sel if l == (ref or labels[0])})
        flipped = False
        out += [f"Width {w * 1e2:.2f} cm: kappa1 / kappa2 (1/m)" + (
                    f", and relative errors against '{ref}' (|dk1| / |k1|, |dk2| / |k2|)"
                    if ref else " (no native-scale model: no errors)") + "\n",
                "| dL (mm) | " + " | ".join(labels + [f"err {l}" for l in others]) + " |",
                "|---" * (1 + len(labels) + len(others)) + "|"]
        for d in steps:
            cells, errs = [], []
            r0 = sel.get((ref, d))
            for l in labels:
                r = sel.get((l, d))
                beyond = r is not None and extrapolates(r)
                cells.append(f"{r['kappa1']:.3f} / {r['kappa2']:.3f}" + (" (x)" if beyond else "")
                             if r else "-")
                if ref and l != ref:
                    if r and r0:
                        e1, e2, flip = curvature_errors(r, r0, mirror[l])
                        flipped |= flip
                        errs.append(f"{e1:.1%} / {e2:.1%}" + (" (m)" if flip else ""))
                    else:
                        errs.append("-")
            out.append(f"| {d * 1e3:.1f} | " + " | ".join(cells + errs) + " |")
        if flipped:
            out.append(f"\n(m): buckled to the other side from '{ref}'; the sheet is "
                       "symmetric about its mid-plane (an even bending network), so the "
                       f"error is against '{ref}''s mirror image (-kappa1, -kappa2)")
        if any(extrapolates(r) for r in sel.values()):
            out.append("\n(x): the sheet's largest principal curvature or strain is beyond "
                       "its network's training range there (rows' max_curvature, "
                       "training_range, max_strain, strain_range)")
        out.append("")
    out += ["Timings (Table 2).  wall: the whole case, setup (the modules imported on first "
            "use, mesh, forms, networks; the forms' JIT compilation when the cache is cold) "
            "included; solve: wall minus setup, what "
            "the speed-up compares; Newton iterations: the converged attempts', and in brackets "
            "those of the attempts that failed and were cut (their number)\n",
            "| case | ranks | nodes | unknowns | load steps | "
            "Newton iterations | factorizations | wall (s) | solve (s) | speed-up vs native |",
            "|---" * 10 + "|"]
    for key, t in timing.items():
        nat = next((v for k, v in timing.items() if v["width"] == t["width"]
                    and str(models.get(v["model"], "")).startswith("native")), None)
        sp = f"{solve_time(nat) / solve_time(t):.1f}x" if nat else "-"
        failed = (f" (+{t['failed_newton_iterations']} in {t['failed_attempts']})"
                  if t.get("failed_attempts") else "")
        out.append(f"| {key} | {t['ranks']} | {t['nodes']} | {t['unknowns']} | {t['steps']} | "
                   f"{t['newton_iterations']}{failed} | {t['factorizations']} | "
                   f"{t['wall_time_s']:.1f} | {solve_time(t):.1f} | {sp} |")
    return "\n".join(out) + "\n"


def plot_widths(rows, models, path):
    """Gaussian curvature at each sample's final dL against the sample width, per model
    (Fig. 8; for square patches of several sizes, each compressed by the same fraction, the
    width is the side)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
    for label in models:
        sel = [r for r in rows if r["model"] == label]
        if not sel:
            continue
        ws = sorted({r["width"] for r in sel})
        last = [max((r for r in sel if r["width"] == w), key=lambda r: r["dL"]) for w in ws]
        dLs = sorted({round(r["dL"] * 1e3, 1) for r in last})
        at = f"dL = {dLs[0]:g} mm" if len(dLs) == 1 else "final dL"
        ax.plot([w * 1e2 for w in ws], [r["gaussian"] for r in last], "o-",
                label=f"{label} ({at})")
    ax.set(xlabel="sample width (cm)", ylabel="Gaussian curvature K (1/m^2)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot(rows, models, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    widths = sorted({r.get("width") for r in rows})
    for label in models:
        for w in widths:
            sel = [r for r in rows if r["model"] == label and r.get("width") == w]
            name = label if len(widths) == 1 else f"{label}, {w * 1e2:.1f} cm"
            for a, key in zip(ax, ("kappa1", "kappa2")):
                a.plot([r["dL"] * 1e3 for r in sel], [r[key] for r in sel], "o-", ms=3,
                       label=name)
    for a, key in zip(ax, ("kappa1 (along the compression)", "kappa2 (across)")):
        a.set(xlabel="dL (mm)", ylabel=f"{key}, 1/m")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
