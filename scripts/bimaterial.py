#!/usr/bin/env python3
"""The bi-material thin sheet (stiff honeycomb walls, ratio 50, nu = 0; Kirchhoff shells),
end to end: bending sweep -> ParaView files -> neural bending energy -> validation report ->
stretch sweep -> neural membrane energy -> compression of a 62 x 36 mm sheet (paper Fig. 6
row 1), native (the cell's shells tiled over the sheet) against homogenized (these networks).
Run from the repo root:  docker/run python3 scripts/bimaterial.py

Every stage is resumable (the sweeps pick up where they stopped) and writes under --out.
"""
import sys

from fenics_hom import pipeline

if __name__ == "__main__":
    sys.exit(pipeline.main("cells/bimaterial.toml", "out/bimaterial", __doc__, membrane=True,
                           scenes=(("scenes/compression_bimaterial.toml", "homogenized"),)))
