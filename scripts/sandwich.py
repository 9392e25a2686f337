#!/usr/bin/env python3
"""The paper's multi-layer sandwich (orthotropic faces at +-pi/4, soft core; quadratic wedges),
end to end: sweep -> ParaView files -> neural energy -> validation report.
Run from the repo root:  docker/run python3 scripts/sandwich.py

Every stage is resumable (the sweep picks up where it stopped) and writes under --out.
"""
from __future__ import annotations

import argparse
import sys

from fenics_hom import pipeline


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    pipeline.add_args(p, "cells/sandwich.toml", "out/sandwich")
    return pipeline.run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
