#!/usr/bin/env python3
"""A shell cell's file with its pattern shifted by a fraction of the period: the same periodic
material, a unit cell cut elsewhere.  A native sample tiles whole cells from the origin, so its
free edges cut the pattern where the cell's own edges do; the shifted cell's sample has the
same material with other edges (benchmarks/kappa2_bands.py --extra-natives: how much a native
strip's kappa2 depends on where its tiling is cut).

The region polygons are repeated over the lattice, united, clipped to the cell's box moved by
(fx W, fy H) and moved back; a piece that comes out with a hole is cut into simple polygons
(regions must be simple) as meshes/patterns.py does.  The area fraction of every material is
checked unchanged.

    docker/run python3 benchmarks/shifted_cell.py cells/bimaterial.toml --shift 0 0.5 \
        --out benchmarks/cells/bimaterial_shifted.toml
"""
from __future__ import annotations

import argparse
import tomllib
from pathlib import Path


def shifted_regions(regions, W: float, H: float, fx: float, fy: float):
    """[(material, polygon)] of the cell's regions on the box shifted by (fx W, fy H)."""
    from shapely.affinity import translate
    from shapely.geometry import Polygon, box
    from shapely.ops import unary_union

    from fenics_hom.meshes.patterns import _split_holes

    ox, oy = fx * W, fy * H
    out = []
    for material in dict.fromkeys(r["material"] for r in regions):
        polys = [Polygon(r["polygon"]) for r in regions if r["material"] == material]
        tiled = unary_union([translate(p, i * W, j * H) for p in polys
                             for i in (-1, 0, 1, 2) for j in (-1, 0, 1, 2)])
        cut = translate(tiled.intersection(box(ox, oy, ox + W, oy + H)), -ox, -oy)
        before = sum(p.area for p in polys)
        if abs(cut.area - before) > 1e-9 * W * H:
            raise ValueError(f"{material}: area {cut.area:.6e} after the shift, {before:.6e} "
                             "before (regions overlapping or leaving the cell?)")
        # the clip can also return the lines and points where pieces touch the box: polygons
        for g in (g for g in getattr(cut, "geoms", [cut])
                  if isinstance(g, Polygon) and g.area > 0):
            pieces = _split_holes(g) if g.interiors else [
                [list(map(float, c)) for c in list(g.exterior.coords)[:-1]]]
            out.extend((material, p) for p in pieces)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("cell", type=Path)
    p.add_argument("--shift", nargs=2, type=float, default=[0.0, 0.5],
                   help="fractions of the period along x and y")
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args(argv)
    text = a.cell.read_text()
    d = tomllib.loads(text)
    cell = d["cell"]
    if cell.get("type") != "shell" or "regions" not in cell:
        raise SystemExit(f"{a.cell}: [cell] type = \"shell\" with [[cell.regions]] expected")
    W, H = cell["size"]
    regions = shifted_regions(cell["regions"], W, H, *a.shift)
    # the file as it was with its [[cell.regions]] tables replaced (comments above them kept)
    head, _, _ = text.partition("[[cell.regions]]")
    rest = text[text.index("[materials."):]
    body = "".join(f"[[cell.regions]]\nmaterial = \"{m}\"\npolygon = "
                   + "[" + ", ".join(f"[{x:.12g}, {y:.12g}]" for x, y in poly) + "]\n\n"
                   for m, poly in regions)
    note = (f"# {a.cell} with its pattern shifted by ({a.shift[0]:g} W, {a.shift[1]:g} H): the "
            "same periodic material,\n# a cell cut elsewhere (written by "
            "benchmarks/shifted_cell.py).\n")
    a.out.write_text(note + head + body + rest)
    print(f"{a.out}: {len(regions)} region polygon(s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
