#!/usr/bin/env python3
"""The paper's multi-layer sandwich (orthotropic faces at +-pi/4, soft core; quadratic wedges),
end to end: bending sweep -> ParaView files -> neural bending energy -> validation report ->
stretch sweep -> neural membrane energy -> compression of a 64 x 36 mm sheet (paper Fig. 6
row 2), native (the laminate in prism18 over the sheet) against homogenized (these networks).
Run from the repo root:  docker/run python3 scripts/sandwich.py

Every stage is resumable (the sweeps pick up where they stopped) and writes under --out.
"""
import sys

from fenics_hom import pipeline

if __name__ == "__main__":
    sys.exit(pipeline.main("cells/sandwich.toml", "out/sandwich", __doc__, membrane=True,
                           scenes=(("scenes/compression_sandwich.toml", "homogenized"),)))
