#!/usr/bin/env python3
"""The scaled sheet (cells/scaled.toml: quasi-rigid scales on a thin substrate, IPC contact
between neighbouring scales), end to end: bending sweep (the paper's protocol: 8,000 samples,
100 directions x 40 steps per sign to +-25 1/m, the directions half a step off the lattice's
mirror lines, plus one ray along each mirror line, where compressed strips bend; states
checked for stability) -> ParaView files (before contact, in full
contact, and the opening side) -> the sweep made consistent with the square cell's mirror and
quarter turn (fenics-hom symmetrize: each orbit on its lowest branch) -> neural bending energy
on inputs invariant under them (batch 128, as the paper) ->
validation report -> stretch sweep (|s| <= 6.4 %: the gaps stay open in-plane) -> neural
membrane energy -> the compression of strips 2 and 4 cells wide (scenes/compression_scaled.toml,
native scaled strips with contact vs homogenized).
Run from the repo root:  docker/run python3 scripts/scaled.py   (--quick: a smoke run)

Every stage is resumable (the sweep picks up where it stopped) and writes under --out.
"""
import sys

from fenics_hom import pipeline

if __name__ == "__main__":
    sys.exit(pipeline.main("cells/scaled.toml", "out/scaled", __doc__, max_curvature=25.0,
                           membrane=True, scenes=("scenes/compression_scaled.toml",),
                           stretch_args=("--strain-step", "0.004"),
                           sweep_args=("--angles", "100", "--steps", "40",
                                       "--angle-offset", "0.5",
                                       "--extra-angles", "0", "45", "90", "135"),
                           train_args=("--batch-size", "128"),
                           symmetry=("mirror", "quarter"),
                           xdmf_loads=((0.5, 0.0), (-0.5, 0.0), (-1.0, 0.0),
                                       (-1.0, 0.785398))))
