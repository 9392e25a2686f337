#!/usr/bin/env python3
"""The thick structured sheet, end to end: bending sweep -> ParaView files -> neural bending
energy -> validation report -> stretch sweep -> neural membrane energy -> compression of a
2 x 9.3 cm strip, native (tiled cells, 10-node tets) against homogenized (these networks).
Run from the repo root:  docker/run python3 scripts/structured.py   (--quick: a smoke run;
--scene scenes/compression_structured.toml: the three widths of paper Fig. 8, ~25 min more)

Every stage is resumable (the sweeps pick up where they stopped) and writes under --out.
"""
import sys

from fenics_hom import pipeline

if __name__ == "__main__":
    # the stretch sweep to |s| = 0.28 in tension and 0.14 in compression, with free-edge
    # (uniaxial stress) rays: a compressed patch with free edges expands laterally, outside
    # the uniaxial and biaxial rays' states (benchmarks/results/membrane_bending.md)
    sys.exit(pipeline.main("cells/structured.toml", "out/structured", __doc__, membrane=True,
                           scenes=("scenes/compression_structured_small.toml",),
                           stretch_args=("--steps", "28", "--free-edge")))
