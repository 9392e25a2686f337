#!/usr/bin/env python3
"""The rod network sheet (cells/rods.toml: a skewed honeycomb of 1 mm rods, rigid joints),
end to end: bending sweep (750 samples to +-150 1/m) -> ParaView files -> neural bending
energy -> validation report -> stretch sweep -> neural membrane energy -> compression of a
90 x 51 mm strip, native (the network tiled over it, the same rods) against homogenized.
Run from the repo root:  docker/run python3 scripts/rods.py   (--quick: a smoke run)

Every stage is resumable (the sweeps pick up where they stopped) and writes under --out.
"""
import sys

from fenics_hom import pipeline

if __name__ == "__main__":
    # stretch to |s| <= 6.4 %: beyond ~10 % shear the warm-started rays of the honeycomb
    # jump to far stiffer branches (sections turned by up to 150 degrees), measured
    sys.exit(pipeline.main("cells/rods.toml", "out/rods", __doc__, membrane=True,
                           scenes=("scenes/compression_rods.toml",),
                           stretch_args=("--strain-step", "0.004")))
