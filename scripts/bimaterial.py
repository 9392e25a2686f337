#!/usr/bin/env python3
"""The bi-material thin sheet (stiff honeycomb walls, ratio 50, nu = 0; Kirchhoff shells),
end to end: sweep -> ParaView files -> neural energy -> validation report.
Run from the repo root:  docker/run python3 scripts/bimaterial.py

Every stage is resumable (the sweep picks up where it stopped) and writes under --out.
"""
from __future__ import annotations

import argparse
import sys

from fenics_hom import pipeline


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    pipeline.add_args(p, "cells/bimaterial.toml", "out/bimaterial")
    return pipeline.run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
