#!/usr/bin/env python3
"""The bi-material thin sheet (stiff honeycomb walls, ratio 50, nu = 0; Kirchhoff shells),
end to end: sweep -> ParaView files -> neural energy -> validation report -> compression of a
9 x 5 cm sheet with this network (membrane: the closed-form Voigt estimate; no native tiled
shell sample exists).  Run from the repo root:  docker/run python3 scripts/bimaterial.py

Every stage is resumable (the sweep picks up where it stopped) and writes under --out.
"""
import sys

from fenics_hom import pipeline

if __name__ == "__main__":
    sys.exit(pipeline.main("cells/bimaterial.toml", "out/bimaterial", __doc__,
                           scenes=(("scenes/compression_bimaterial.toml", "homogenized"),)))
