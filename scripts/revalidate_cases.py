#!/usr/bin/env python3
"""Re-stamp cached compression cases whose code has not changed in anything they depend on.

A finished case (DIR/cases/KEY.json) is reused by `fenics-hom simulate` only while its stamp
matches (fenics_hom/experiments/cache.py): the scene's settings, the model, and a hash of the
code.  Any edit to a module of the cache's CODE list changes that hash, so hours of native
samples become stale even when the edit was to code they never run (the networks' modules,
before native cases left them out of their hash).  This finds, from git history, the commit
whose sources give the case's recorded hash, and re-stamps the case when the sources it
depends on are the same now as there (cache.revalidate); every other field of the stamp must
already match.  It changes nothing else: the rows and timings stay what the run wrote.

    docker/run python3 scripts/revalidate_cases.py [--dry-run] [DIR ...]

(default: every docs/compression-*/ with a scene of that name under scenes/, a rank-count
suffix "-nN" sharing its scene).  Prints one line per case: current, revalidated (and the
commit), or stale.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="*", type=Path, help="compression output directories")
    ap.add_argument("--dry-run", action="store_true", help="report only, write nothing")
    args = ap.parse_args(argv)

    from fenics_hom.experiments.cache import (
        current_stamp,
        revalidate,
        scene_name,
        scenes_by_name,
    )
    from fenics_hom.io import atomic_write_text

    scenes = scenes_by_name(ROOT / "scenes")
    dirs = args.dirs or sorted(p for p in (ROOT / "docs").glob("compression-*") if p.is_dir())
    counts = {"current": 0, "revalidated": 0, "stale": 0}
    for d in dirs:
        name = scene_name(d)
        if name not in scenes:
            print(f"{d}: no scene named {name!r} under scenes/, skipped", file=sys.stderr)
            continue
        scene = scenes[name]
        for f in sorted((d / "cases").glob("*.json")):
            case = json.loads(f.read_text())
            old = case.get("stamp", {})
            stamp = current_stamp(case, scene)
            if old == stamp:
                state = "current"
            else:
                commit = revalidate(f, stamp, ROOT)
                state = "revalidated" if commit else "stale"
                if commit:
                    if not args.dry_run:
                        case["stamp"] = stamp
                        case["revalidated_from_commit"] = commit
                        atomic_write_text(f, json.dumps(case))
                    state += f" (computed by the sources of {commit[:10]})"
                else:
                    diff = sorted(k for k in stamp if stamp[k] != old.get(k))
                    state += f" ({', '.join(diff)})"
            counts[state.split()[0]] += 1
            print(f"{f.relative_to(ROOT) if f.is_relative_to(ROOT) else f}: {state}")
    print(", ".join(f"{v} {k}" for k, v in counts.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
