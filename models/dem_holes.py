"""DEM holes (nodata or NaN): trim ragged margins, fill small holes harmonically, refuse big ones.

Edge rows/columns that are mostly nodata (a ragged survey boundary) are trimmed first; what is left
is filled by harmonic interpolation (the 4-neighbour mean surface) when small (``max_hole_fraction``
of the cells and ``max_hole_cells`` for the largest 8-connected hole) and refused with a
TerrainError otherwise.
"""

from __future__ import annotations

import numpy as np

from models.dem_read import NativeGrid
from models.errors import TerrainError

DEFAULT_MAX_HOLE_FRACTION = 0.01
DEFAULT_MAX_HOLE_CELLS = 400
DEFAULT_TRIM_FRACTION = 0.5


def _trim_margins(h: np.ndarray, frac: float) -> tuple[np.ndarray, dict]:
    """Drop edge rows/columns while the worst edge is over ``frac`` holes; count cuts per side."""
    bad = ~np.isfinite(h)
    r0, r1, c0, c1 = 0, h.shape[0], 0, h.shape[1]
    cut = {"south": 0, "north": 0, "west": 0, "east": 0}
    while r1 - r0 > 2 and c1 - c0 > 2:
        sub = bad[r0:r1, c0:c1]
        edges = {
            "south": sub[0].mean(),
            "north": sub[-1].mean(),
            "west": sub[:, 0].mean(),
            "east": sub[:, -1].mean(),
        }
        side = max(edges, key=lambda k: edges[k])
        if edges[side] <= frac:
            break
        cut[side] += 1
        if side == "south":
            r0 += 1
        elif side == "north":
            r1 -= 1
        elif side == "west":
            c0 += 1
        else:
            c1 -= 1
    return h[r0:r1, c0:c1], cut


def _harmonic_fill(h: np.ndarray, holes: np.ndarray) -> np.ndarray:
    """Fill ``holes`` with the discrete harmonic surface (4-neighbour mean) over the valid cells."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.linalg import spsolve

    rows, cols = h.shape
    rr, cc = np.nonzero(holes)
    n = rr.size
    index = -np.ones(h.shape, dtype=np.int64)
    index[rr, cc] = np.arange(n)
    deg = np.zeros(n)
    b = np.zeros(n)
    ai, aj = [np.arange(n)], [np.arange(n)]
    for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        r2, c2 = rr + dr, cc + dc
        inside = (r2 >= 0) & (r2 < rows) & (c2 >= 0) & (c2 < cols)
        deg += inside
        i = np.nonzero(inside)[0]
        nb = index[r2[i], c2[i]]
        known = nb < 0
        np.add.at(b, i[known], h[r2[i[known]], c2[i[known]]])
        ai.append(i[~known])
        aj.append(nb[~known])
    data = np.concatenate([deg, -np.ones(sum(a.size for a in ai[1:]))])
    a = coo_matrix((data, (np.concatenate(ai), np.concatenate(aj))), shape=(n, n)).tocsr()
    out = h.copy()
    out[rr, cc] = spsolve(a, b) if n > 1 else b / deg
    return out


def fill_holes(
    grid: NativeGrid,
    *,
    max_hole_fraction: float = DEFAULT_MAX_HOLE_FRACTION,
    max_hole_cells: int = DEFAULT_MAX_HOLE_CELLS,
    trim_fraction: float = DEFAULT_TRIM_FRACTION,
) -> NativeGrid:
    """Trim mostly-nodata margins, then fill small holes (NaN) or raise TerrainError."""
    from scipy import ndimage

    if not 0.0 <= max_hole_fraction <= 1.0:
        raise TerrainError(
            f"expected a fraction in [0, 1], got {max_hole_fraction!r}", field="max_hole_fraction"
        )
    if max_hole_cells < 0:
        raise TerrainError(f"expected a cell count >= 0, got {max_hole_cells!r}", field="max_hole_cells")
    h = grid.height
    src = grid.meta.get("source", grid.name)
    if not np.isfinite(h).any():
        raise TerrainError("every cell is nodata/NaN: no elevation to use", path=src)
    h, cut = _trim_margins(h, trim_fraction)
    holes = ~np.isfinite(h)
    count = int(holes.sum())
    meta = {**grid.meta, "holes_filled": 0, "largest_hole_cells": 0}
    if any(cut.values()):
        meta["trimmed_margins"] = cut
    if count:
        labels, n_holes = ndimage.label(holes, structure=np.ones((3, 3), dtype=bool))
        largest = int(np.bincount(labels.ravel())[1:].max())
        frac = count / holes.size
        if frac > max_hole_fraction or largest > max_hole_cells:
            raise TerrainError(
                f"{count} nodata/NaN cells ({100 * frac:.2f} % of {h.shape[0]}x{h.shape[1]}) "
                f"in {n_holes} "
                f"holes, the largest {largest} cells; the limits are max_hole_fraction="
                f"{max_hole_fraction:g} and max_hole_cells={max_hole_cells}: to fill them by "
                "interpolation raise terrain.max_hole_fraction / terrain.max_hole_cells in the "
                "scenario (mps terrain: --max-hole-fraction / --max-hole-cells)",
                path=src,
            )
        h = _harmonic_fill(h, holes)
        meta.update(holes_filled=count, largest_hole_cells=largest, hole_count=int(n_holes))
    return NativeGrid(h, grid.dx, grid.dy, grid.name, meta)
