#!/usr/bin/env python3
"""The thick structured sheet, end to end: sweep -> ParaView files -> neural energy ->
validation report.  Run from the repo root:  docker/run python3 scripts/structured.py

Every stage is resumable (the sweep picks up where it stopped) and writes under --out.
"""
import sys

from fenics_hom import pipeline

if __name__ == "__main__":
    sys.exit(pipeline.main("cells/structured.toml", "out/structured", __doc__))
