#!/usr/bin/env python3
"""Which minimax iteration after the least-squares polish: Lawson's rounds on the scaled sheet.

The default training (nn/train.py) ended with three rounds of Lawson reweighting until session
43 (each round multiplies a sample's squared-residual weight by its error and refits, 20
Jacobians) and kept the round with the smallest max error on held-out training samples. On the
scaled sheet's symmetrized sweep these rounds do most of the work (seed 0: validation energy
max 3.6 % after the polish, 0.89 % after the rounds) but stall for some seeds (seed 1: 2.45 %).
This study starts every variant from the same least-squares fit (the default's state after its
240 LM Jacobians, cached per seed) and runs `--rounds` rounds of each:

- lawson:  w <- w * e, the default's update until session 43 (its first three rounds are the
           training shipped until then);
- damped:  w <- w * sqrt(e), half of Lawson's step (smaller weight jumps between refits;
           `fenics-hom train --minimax-step 0.5`);
- quarter: w <- w * e^(1/4), a quarter of it (`--minimax-step 0.25`);
- irls:    w <- e^(p - 2) with p = 4, 8, 16, ... doubling per round, not cumulative: iteratively
           reweighted least squares for the L_p norm of the errors, p growing towards the max
           (the minimax fit as p -> infinity).

e is a sample's current relative error (energy, and the norm of the moment's), each term's
weights renormalized to mean 1 with the default's floor of 1e-3; the held-out samples keep
weight 1, as in the default.  Each round records the held-out max (energy + moment, what the
default's choice sees), the training max and the validation maxima (which no choice sees);
"kept" is the round the default's rule (nn/train.py, _lawson_rounds) picks from the held-out
maxima.

    docker/run python3 benchmarks/lawson_variants.py [--seeds 0 1] [--rounds 6] [--jobs 2]
        [--variants ...] [--data SWEEP.h5 --batch-size 32]

writes benchmarks/results/lawson_variants.{json,md,png} (with --data another sweep:
lawson_variants_<its name>.*).  Each seed's least-squares fit and each finished variant are
kept in .cache/lawson_variants/ (git-ignored; other sweeps in a folder of their name): a rerun
resumes there, and the tables show each variant's longest run.
Trainings of two seeds run side by side on one thread each (the times say so).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "results"
CACHE = ROOT / ".cache" / "lawson_variants"
DATA = ROOT / "data" / "scaled_bending_symmetric.h5"
VARIANTS = ("lawson", "damped", "quarter", "irls")
STEPS = {"lawson": 1.0, "damped": 0.5, "quarter": 0.25}    # the library's --minimax-step
BATCH = 128                             # scripts/models.py's scaled-moment
# --quick: a smoke run of the machinery (its own cache), not a measurement
QUICK = {"epochs": 2, "polish_iterations": 3, "minimax_iterations": 2}


def reweight(variant: str, weights, r, rows: int, k: int) -> None:
    """Round k's (from 0) new weights of `variant` (module docstring), in place."""
    import torch

    from fenics_hom.nn.train import lawson_update

    if variant in STEPS:
        lawson_update(weights, r, rows, STEPS[variant])
        return
    err = (r.reshape(-1, rows) / weights).abs()
    parts = [(slice(0, 1), err[:, :1]), (slice(1, rows), err[:, 1:].norm(dim=1, keepdim=True))]
    for cols, e in parts:
        if cols.stop <= cols.start:
            continue
        p = 4.0 * 2**k
        # relative to the term's max first: e^(p - 2) underflows for large p otherwise
        new = (e / e.max().clamp_min(1e-300)) ** (p - 2)
        new = new / new.mean().clamp_min(1e-300)
        weights[:, cols] = torch.clamp(new, min=1e-3).sqrt()


def least_squares_fit(seed: int, quick: bool, data_path: Path = DATA, batch: int = BATCH):
    """The default's state after its LM polish (before the rounds), from the cache or trained
    now: (settings, model, objective, training and validation indices, generator state)."""
    import torch

    import fenics_hom.nn.train as T
    from fenics_hom.nn.data import load_bending

    data = load_bending(str(data_path))
    extra = {"batch_size": batch, **(QUICK if quick else {})}
    s = T.preset("default", **extra, seed=seed, log_every=10**9)
    tr, va = T.split(len(data), s.validation, s.seed)
    path = cache(quick, data_path) / f"seed{seed}_least_squares.pt"
    if path.exists():
        saved = torch.load(path, weights_only=False)
        model = T.build_model(data, s)
        model.load_state_dict(saved["model"])
        return s, data, model, T._Objective(model, data, s), tr, va, saved["gen"], \
            saved["time_s"]
    captured = {}
    original = T.lm_problem

    def recording(model, objective, tr_, s_, gen, *a, **k):
        captured["gen"] = gen.get_state()
        captured["objective"] = objective
        return original(model, objective, tr_, s_, gen, *a, **k)

    T.lm_problem = recording
    t0 = time.perf_counter()
    try:
        model, _, _ = T.train(data, T.preset("default", **extra, seed=seed,
                                             log_every=10**9, minimax_rounds=0),
                              log=lambda m: None)
    finally:
        T.lm_problem = original
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save({"model": model.state_dict(), "gen": captured["gen"],
                "time_s": time.perf_counter() - t0}, tmp)
    tmp.replace(path)
    return s, data, model, captured["objective"], tr, va, captured["gen"], \
        time.perf_counter() - t0


def cache(quick: bool, data_path: Path) -> Path:
    """The cache of one sweep's fits and variants (the scaled sheet's at the top)."""
    root = CACHE / "quick" if quick else CACHE
    return root if data_path == DATA else root / data_path.stem


def suffix(data_path: Path) -> str:
    """The results files' name: lawson_variants{suffix}.md (the scaled sheet's without one)."""
    return "" if data_path == DATA else f"_{data_path.stem}"


def run_seed(job):
    """Every variant's rounds from one seed's least-squares fit; returns its rows."""
    import torch

    import fenics_hom.nn.train as T

    seed, rounds = job["seed"], job["rounds"]
    torch.set_num_threads(1)
    s, data, model, objective, tr, va, gen_state, ls_time = least_squares_fit(
        seed, job["quick"], job["data"], job["batch"])
    start = [p.detach().clone() for p in model.parameters()]
    rows_out = []
    for variant in job["variants"]:
        path = cache(job["quick"], job["data"]) / f"seed{seed}_{variant}_r{rounds}.json"
        if path.exists():
            rows_out.append(json.loads(path.read_text()))
            continue
        with torch.no_grad():
            for p, q in zip(model.parameters(), start):
                p.copy_(q)
        record = {"seed": seed, "variant": variant, "least_squares_s": ls_time, "rounds": []}

        def rounds_of(s_, flat, its, weights, rows, residual, jacobian, sample_max, done):
            from fenics_hom.nn.lm import levenberg_marquardt

            n = weights.shape[0]
            held = T.lawson_holdout(n, s_.minimax_holdout, s_.seed)
            held_t = torch.as_tensor(held, dtype=torch.long)
            t0 = time.perf_counter()

            def state(k, flat):
                h = sample_max(flat, held)            # sets the model's parameters
                v = T.errors(model, data, va)
                t = T.errors(model, data, tr)
                record["rounds"].append({
                    "round": k, "held_out_max": h, "train_energy_max": t["energy_max"],
                    "train_moment_max": t["moment_max"], "val_energy_max": v["energy_max"],
                    "val_moment_max": v["moment_max"], "time_s": time.perf_counter() - t0})
                print(f"seed {seed} {variant} round {k}: held-out {h:.3e}, validation "
                      f"{v['energy_max']:.2e} / {v['moment_max']:.2e}", file=sys.stderr,
                      flush=True)

            state(0, flat)
            for k in range(s_.minimax_rounds):
                reweight(variant, weights, residual(flat).detach()[:weights.numel()], rows, k)
                weights[held_t] = 1.0
                flat, _, _ = levenberg_marquardt(residual, jacobian, flat,
                                                 s_.minimax_iterations, None)
                state(k + 1, flat)
            return flat, its

        original = T._lawson_rounds
        T._lawson_rounds = rounds_of
        gen = torch.Generator()
        gen.set_state(gen_state)
        try:
            from dataclasses import replace

            T.polish_lm(model, objective, tr, replace(s, polish_iterations=0,
                                                      minimax_rounds=rounds), gen)
        finally:
            T._lawson_rounds = original
        held = [r["held_out_max"] for r in record["rounds"]]
        record["kept"] = T.kept_round(held)
        # the choice of the default until session 43: its rule over the first three rounds
        record["kept_of_default_rounds"] = T.kept_round(held[:4])
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(record))
        tmp.replace(path)
        rows_out.append(record)
    return rows_out


def table(records, machine: dict, data_path: Path, batch: int, flags: str) -> str:
    lines = [
        f"# Lawson's rounds and other minimax iterations on `{data_path.name}`",
        "",
        f"Written by `docker/run python3 benchmarks/lawson_variants.py{flags}` (module "
        f"docstring: the variants); `{data_path.relative_to(ROOT)}`, the default with batch "
        f"{batch}, every variant from the same least-squares fit "
        f"per seed, rounds of 20 LM Jacobians; machine {machine}.  Held-out: the "
        f"max energy + max moment error on the held-out training samples, what the default "
        f"uses to pick a round ('kept', marked *); validation maxima (energy / moment): seen "
        f"by no choice.  Round 0: the least-squares fit.",
        "",
        "| seed | variant | round | held-out max | train max (energy / moment) | "
        "validation max (energy / moment) | time (s) |",
        "|---|---|---|---|---|---|---|"]
    for r in records:
        for x in r["rounds"]:
            mark = " *" if x["round"] == r["kept"] else ""
            lines.append(
                f"| {r['seed']} | {r['variant']} | {x['round']}{mark} | "
                f"{x['held_out_max']:.4f} | {100 * x['train_energy_max']:.2f} % / "
                f"{100 * x['train_moment_max']:.2f} % | {100 * x['val_energy_max']:.2f} % / "
                f"{100 * x['val_moment_max']:.2f} % | {x['time_s']:.0f} |")
    lines += ["", "Kept rounds: the default's rule (nn/train.py, _lawson_rounds) over all "
              "of a run's rounds, and over the first three (what the variant with "
              "`--minimax-rounds 3`, the default's count until session 43, keeps; for "
              "'lawson' the training shipped until then):", "",
              "| seed | variant | rounds | kept of all rounds | validation max (energy / moment) "
              "| kept of rounds 0-3 |", "|---|---|---|---|---|---|"]
    for r in records:
        k, d = r["rounds"][r["kept"]], r["rounds"][r["kept_of_default_rounds"]]
        lines.append(f"| {r['seed']} | {r['variant']} | {len(r['rounds']) - 1} | {r['kept']} | "
                     f"{100 * k['val_energy_max']:.2f} % / {100 * k['val_moment_max']:.2f} % | "
                     f"round {r['kept_of_default_rounds']}: {100 * d['val_energy_max']:.2f} % "
                     f"/ {100 * d['val_moment_max']:.2f} % |")
    ls = {r["seed"]: r["least_squares_s"] for r in records}
    lines += ["", "Least-squares fits (Adam 100 epochs + LM 240 Jacobians) took "
              + ", ".join(f"{t:.0f} s (seed {k})" for k, t in sorted(ls.items()))
              + " (two seeds side by side on one thread each when run with --jobs 2).", ""]
    return "\n".join(lines)


def plot(records, path: Path, data_path: Path) -> None:
    """Validation maxima (energy, moment) against the rounds' time, per seed and variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fenics_hom.nn.report import PAPER_TABLE1, cell_type

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    styles = {"lawson": "o-", "damped": "s-", "quarter": "d--", "irls": "^:"}
    for r in records:
        t = [x["time_s"] for x in r["rounds"]]
        for ax, key in zip(axes, ("val_energy_max", "val_moment_max")):
            ax.semilogy(t, [100 * x[key] for x in r["rounds"]], styles[r["variant"]],
                        color=f"C{r['seed']}", label=f"seed {r['seed']}, {r['variant']}")
    paper = PAPER_TABLE1.get(cell_type(data_path) or "")
    for ax, what, i in zip(axes, ("energy", "moment"), (1, 2)):
        if paper:
            ax.axhline(100 * paper[i], color="k", lw=0.8, ls="--", label="paper's Table 1")
        ax.set_xlabel("time after the least-squares fit (s)")
        ax.set_ylabel(f"validation max {what} error (%)")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{data_path.name}: minimax rounds after the least-squares polish")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    from fenics_hom.io import machine

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--rounds", type=int, default=6)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    p.add_argument("--data", type=Path, default=DATA,
                   help="a bending sweep (default: the scaled sheet's symmetrized one)")
    p.add_argument("--batch-size", type=int, default=BATCH,
                   help="Adam's batch (default 128, the scaled sheet's; the default "
                        "training's is 32)")
    p.add_argument("--quick", action="store_true",
                   help="a smoke run (a few Jacobians; results not written to results/)")
    a = p.parse_args(argv)
    if a.rounds < 3:
        p.error("--rounds: at least 3 (the default's own rounds)")
    data_path = a.data.resolve()
    if not data_path.is_file():
        p.error(f"--data {a.data}: no such file")
    jobs = [{"seed": s, "rounds": a.rounds, "quick": a.quick, "variants": a.variants,
             "data": data_path, "batch": a.batch_size} for s in a.seeds]
    with ProcessPoolExecutor(a.jobs) as pool:
        records = [r for rows in pool.map(run_seed, jobs) for r in rows]
    # the table holds every seed and variant finished so far, not only this run's, each with
    # its longest run (a shorter run of the same start is that run's first rounds)
    longest: dict = {}
    done = [json.loads(f.read_text()) for f in cache(a.quick, data_path).glob("seed*_r*.json")]
    for r in records + done:
        key = (r["seed"], r["variant"])
        if key not in longest or len(r["rounds"]) > len(longest[key]["rounds"]):
            longest[key] = r
    records = sorted(longest.values(), key=lambda r: (r["seed"], VARIANTS.index(r["variant"])))
    flags = "" if data_path == DATA else \
        f" --data {data_path.relative_to(ROOT)} --batch-size {a.batch_size}"
    if a.quick:
        print(table(records, {}, data_path, a.batch_size, flags))
        return
    OUT.mkdir(exist_ok=True)
    m = machine()
    name = f"lawson_variants{suffix(data_path)}"
    (OUT / f"{name}.json").write_text(json.dumps(
        {"machine": m, "data": str(data_path.relative_to(ROOT)), "batch_size": a.batch_size,
         "records": records}, indent=1))
    (OUT / f"{name}.md").write_text(table(records, m, data_path, a.batch_size, flags))
    plot(records, OUT / f"{name}.png", data_path)
    print((OUT / f"{name}.md").read_text())


if __name__ == "__main__":
    main()
