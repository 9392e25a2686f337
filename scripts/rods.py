#!/usr/bin/env python3
"""The rod network sheet (cells/rods.toml: a skewed honeycomb of 1 mm rods, rigid joints),
end to end: bending sweep (750 samples to +-150 1/m) -> ParaView files -> neural bending
energy -> validation report -> stretch sweep -> neural membrane energy -> compression of a
strip, native (the network tiled over it, the same rods) against homogenized.
Run from the repo root:  docker/run python3 scripts/rods.py   (--quick: a smoke run)

Every stage is resumable (the sweeps pick up where they stopped) and writes under --out.
"""
import sys

from fenics_hom import pipeline

if __name__ == "__main__":
    sys.exit(pipeline.main("cells/rods.toml", "out/rods", __doc__, membrane=True,
                           scenes=()))
