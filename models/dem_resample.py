"""DEM resampling: a native grid (dx x dy metres) sampled at square cells, cropped and re-datumed.

The native grid is sampled at the centres of square cells by bilinear or cubic interpolation
(scipy.ndimage), with a Gaussian anti-alias filter when coarsening; target cells that are native
cells are copied exactly. Heights are re-datumed: the lowest sample is 0 and ``Terrain.datum_m``
keeps its elevation.
"""

from __future__ import annotations

import math

import numpy as np

from models.dem_read import NativeGrid, positive_m
from models.errors import TerrainError
from models.terrain import Terrain


def _sample(
    grid: NativeGrid,
    cell: float,
    x0: float,
    y0: float,
    rows: int,
    cols: int,
    order: int,
    antialias: bool,
) -> np.ndarray:
    """Heights at the centres ``(x0 + (c+.5)*cell, y0 + (r+.5)*cell)`` of a rows x cols grid."""
    from scipy import ndimage

    h = grid.height
    fx = (x0 + (np.arange(cols) + 0.5) * cell) / grid.dx - 0.5
    fy = (y0 + (np.arange(rows) + 0.5) * cell) / grid.dy - 0.5
    on_native = (
        abs(cell - grid.dx) < 1e-9 * cell
        and abs(cell - grid.dy) < 1e-9 * cell
        and np.allclose(fx, np.round(fx), atol=1e-6)
        and np.allclose(fy, np.round(fy), atol=1e-6)
    )
    if on_native:  # the target cells are native cells: copy, no interpolation error at all
        r0, c0 = round(fy[0]), round(fx[0])
        return np.array(h[r0 : r0 + rows, c0 : c0 + cols], dtype=np.float64)
    if antialias:
        sigma = (max(0.0, (cell / grid.dy - 1.0) / 2.0), max(0.0, (cell / grid.dx - 1.0) / 2.0))
        if max(sigma) > 0:
            h = ndimage.gaussian_filter(h, sigma=sigma, mode="nearest")
    fyy, fxx = np.meshgrid(fy, fx, indexing="ij")
    return ndimage.map_coordinates(h, [fyy, fxx], order=order, mode="nearest", prefilter=order > 1)


def crop_offset_m(offset: tuple[float, float]) -> tuple[float, float]:
    """A crop offset [x, y] as two finite floats >= 0 (metres) or a TerrainError."""
    try:
        ox, oy = (float(offset[0]), float(offset[1]))
        bad = len(offset) != 2 or not (math.isfinite(ox) and math.isfinite(oy) and min(ox, oy) >= 0)
    except (TypeError, ValueError, IndexError):
        bad = True
    if bad:
        raise TerrainError(f"expected offsets >= 0 metres [x, y], got {offset!r}", field="offset")
    return ox, oy


def _fit_cells(extent: float, cell: float) -> int:
    """Count the whole ``cell``-metre cells in ``extent`` metres (a hair of rounding tolerated)."""
    return math.floor(extent / cell + 1e-6)


def _check_order(order: int) -> None:
    if order not in (1, 3):
        raise TerrainError(f"expected 1 (bilinear) or 3 (cubic), got {order!r}", field="order")


def sample_terrain(
    grid: NativeGrid,
    cell: float,
    offset: tuple[float, float],
    size: tuple[int, int] | None,
    order: int,
    antialias: bool,
) -> Terrain:
    """Sample ``grid`` at ``cell`` metres, cutting ``size`` cells at ``offset`` metres; re-datum."""
    cell = positive_m(cell, "cell_size")
    _check_order(order)
    ox, oy = crop_offset_m(offset)
    width, depth = grid.extent_m
    full = (_fit_cells(depth, cell), _fit_cells(width, cell))
    rows, cols = full if size is None else (int(size[0]), int(size[1]))
    if rows < 2 or cols < 2:
        raise TerrainError(f"expected at least [2, 2] cells, got {[rows, cols]}", field="size")
    tol = 1e-6 * cell
    if ox + cols * cell > width + tol or oy + rows * cell > depth + tol:
        raise TerrainError(
            f"{grid.name}: a crop of {rows}x{cols} cells ({cols * cell:g} x {rows * cell:g} m) "
            f"at offset "
            f"[{ox:g}, {oy:g}] m does not fit the tile of {width:g} x {depth:g} m "
            f"({full[0]}x{full[1]} cells of {cell:g} m; native {grid.height.shape[0]}x"
            f"{grid.height.shape[1]} cells of {grid.dx:g} x {grid.dy:g} m)",
            field="size",
        )
    h = _sample(grid, cell, ox, oy, rows, cols, order, antialias)
    low = float(h.min())
    meta = {**grid.meta, "cell_size_m": cell}
    if size is not None or ox or oy:
        meta["crop_offset_m"] = [ox, oy]
        meta["crop_size"] = [rows, cols]
    if abs(cell - grid.dx) > 1e-9 * cell or abs(cell - grid.dy) > 1e-9 * cell:
        meta["resampled"] = {"order": order, "antialias": antialias}
    return Terrain(h - low, float(cell), float(grid.meta.get("datum_offset_m", 0.0)) + low, grid.name, meta)


def resample(terrain: Terrain, cell_size: float, *, order: int = 1, antialias: bool = True) -> Terrain:
    """Resample ``terrain`` to square cells of ``cell_size`` metres (as much of the extent as fits).

    ``order`` 1 is bilinear (it reproduces ``Terrain.height_at`` at the new centres), 3 cubic
    spline. Coarsening by a factor f first applies a Gaussian of sigma (f - 1) / 2 native cells
    (anti-alias); ``antialias=False`` skips it.
    """
    grid = NativeGrid(
        np.asarray(terrain.height),
        terrain.cell_size,
        terrain.cell_size,
        terrain.name,
        {**terrain.meta, "datum_offset_m": terrain.datum_m},
    )
    out = sample_terrain(grid, cell_size, (0.0, 0.0), None, order, antialias)
    meta = {k: v for k, v in out.meta.items() if k != "datum_offset_m"}
    return Terrain(out.height, out.cell_size, out.datum_m, out.name, meta)
