"""DEM tiles in: the terrain of a scenario from a named source or a DEM file, on square cells.

The steps live in their own modules: :mod:`models.dem_read` (formats, north-up flip, degrees to
metres), :mod:`models.dem_holes` (trim margins, fill small holes, refuse big ones) and
:mod:`models.dem_resample` (square cells, crop, re-datum). This module chains them:
:func:`load_dem` for a file, :func:`terrain_from_source` for a scenario's ``[terrain]`` table
(``builtin``, ``flat``, ``procedural`` or a path). The report of ``mps terrain`` is
:mod:`models.tile_report`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from models.dem_holes import (
    DEFAULT_MAX_HOLE_CELLS,
    DEFAULT_MAX_HOLE_FRACTION,
    DEFAULT_TRIM_FRACTION,
    fill_holes,
)
from models.dem_numpy import read_npy, read_npz
from models.dem_read import NativeGrid, positive_m, read_envi, read_geotiff
from models.dem_resample import crop_offset_m, sample_terrain
from models.errors import TerrainError, checked_suffix
from models.sources import DEM_SUFFIXES
from models.terrain import Terrain, flat, procedural

__all__ = [
    "DEFAULT_MAX_HOLE_CELLS",
    "DEFAULT_MAX_HOLE_FRACTION",
    "DEM_SUFFIXES",
    "load_dem",
    "read_native",
    "terrain_from_source",
]


def read_native(path: str | Path, *, native_cell_m: float | None = None) -> NativeGrid:
    """Read a DEM file into its native grid (metres, row 0 south, NaN at holes); no filling yet.

    ``native_cell_m`` is the cell size of a bare array (.npy, .npz without geometry); 1 m if None.
    """
    p = Path(path)
    suffix = checked_suffix(p, DEM_SUFFIXES, "DEM", TerrainError)
    if not p.is_file():
        raise TerrainError("DEM file not found" if not p.exists() else "DEM path is not a file", path=str(p))
    if suffix in (".tif", ".tiff"):
        return read_geotiff(p)
    if suffix in (".bil", ".hdr"):
        return read_envi(p)
    if suffix == ".npy":
        return read_npy(p, native_cell_m)
    return read_npz(p, native_cell_m)


def _default_cell(grid: NativeGrid) -> float:
    """Pick the finer native cell side (metres): resampling to it never loses resolution."""
    return float(min(grid.dx, grid.dy))


def load_dem(
    path: str | Path,
    *,
    cell_size: float | None = None,
    max_hole_fraction: float = DEFAULT_MAX_HOLE_FRACTION,
    max_hole_cells: int = DEFAULT_MAX_HOLE_CELLS,
    native_cell_m: float | None = None,
    trim_fraction: float = DEFAULT_TRIM_FRACTION,
    order: int = 1,
) -> Terrain:
    """Load a DEM file as a hole-free, re-datumed `Terrain` on square cells.

    ``cell_size`` (metres) is the output cell: for georeferenced rasters the default is the finer
    native side; for a bare array (.npy or plain .npz) it *is* the array's cell size unless
    ``native_cell_m`` gives that, so ``load_dem("x.npy", cell_size=0.5)`` reads 0.5 m cells
    (default 1 m). Holes: see :func:`fill_holes`. ``order`` 1 is bilinear, 3 cubic resampling.
    """
    p = Path(path)
    bare = p.suffix.lower() == ".npy" or p.suffix.lower() == ".npz"
    if bare and native_cell_m is None and cell_size is not None:
        native_cell_m = cell_size
    grid = read_native(p, native_cell_m=native_cell_m)
    grid = fill_holes(
        grid,
        max_hole_fraction=max_hole_fraction,
        max_hole_cells=max_hole_cells,
        trim_fraction=trim_fraction,
    )
    grid.meta["native_cell_m"] = [grid.dx, grid.dy]
    cell = _default_cell(grid) if cell_size is None else cell_size
    return sample_terrain(grid, cell, (0.0, 0.0), None, order, True)


def _named_grid(
    source: str,
    *,
    cell: float,
    need: tuple[int, int],
    relief_m: float,
    rng: np.random.Generator | None,
) -> NativeGrid:
    """Make the flat or procedural tile as a native grid of ``need`` cells of ``cell`` metres."""
    rows, cols = need
    if source == "flat":
        t = flat(rows, cols, cell)
    else:
        if rng is None:
            raise TerrainError("the procedural source needs a numpy Generator; got None", field="rng")
        t = procedural(rows, cols, cell, rng=rng, relief_m=relief_m)
    return NativeGrid(
        np.array(t.height),
        cell,
        cell,
        t.name,
        {**t.meta, "source": source, "crs": None, "native_cell_m": [cell, cell]},
    )


def terrain_from_source(
    source: str,
    *,
    cell_size: float,
    size: tuple[int, int] | None = None,
    offset: tuple[float, float] = (0.0, 0.0),
    relief_m: float = 4.0,
    rng: np.random.Generator | None = None,
    max_hole_fraction: float = DEFAULT_MAX_HOLE_FRACTION,
    max_hole_cells: int = DEFAULT_MAX_HOLE_CELLS,
) -> Terrain:
    """Build the planning tile of a scenario's ``[terrain]`` table.

    ``source`` is ``builtin``, ``flat``, ``procedural`` (seeded from ``rng``; ``relief_m`` is its
    max-min height in metres) or a DEM path. The DEM is sampled on ``cell_size``-metre cells and
    ``size`` = (rows, cols) cells are cut at ``offset`` = (x, y) metres from its south-west corner
    (None: the whole tile); TerrainError when the crop does not fit. ``relief_m`` applies to the
    procedural source only. For flat and procedural the generated tile spans offset + size, so the
    offset keeps its meaning.
    A bare .npy array has cells of ``cell_size`` metres.
    """
    cell_size = positive_m(cell_size, "cell_size")
    offset = crop_offset_m(offset)
    if source in ("flat", "procedural"):
        if size is None:
            raise TerrainError(f"the {source} source needs a size [rows, cols]", field="size")
        need = (
            int(size[0]) + math.ceil(offset[1] / cell_size - 1e-9),
            int(size[1]) + math.ceil(offset[0] / cell_size - 1e-9),
        )
        grid = _named_grid(source, cell=cell_size, need=need, relief_m=relief_m, rng=rng)
    elif source == "builtin":
        from models.builtin import FETCH_HINT, builtin_dem_path

        path = builtin_dem_path()
        if not path.is_file():
            raise TerrainError(f"the built-in DEM is missing; {FETCH_HINT}", path=str(path))
        grid = fill_holes(
            read_native(path), max_hole_fraction=max_hole_fraction, max_hole_cells=max_hole_cells
        )
        grid.name = "builtin"
    else:
        p = Path(source)
        bare = p.suffix.lower() in (".npy", ".npz")
        grid = read_native(p, native_cell_m=cell_size if bare else None)
        grid = fill_holes(grid, max_hole_fraction=max_hole_fraction, max_hole_cells=max_hole_cells)
    grid.meta.setdefault("native_cell_m", [grid.dx, grid.dy])
    return sample_terrain(grid, cell_size, offset, size, 1, True)
