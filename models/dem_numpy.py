"""DEM arrays in numpy files (``.npy``, ``.npz``) read as a native grid (row 0 south, metres).

An ``.npy`` is a bare array; an ``.npz`` is one of matplotlib's sample layouts or a plain
``height``/``elevation`` array with ``cell_size``. A bare array's cells are ``native_cell_m``
metres (1 m if None); matplotlib's topobathy and ``jacksboro_fault_dem`` layouts carry their own
geometry in degrees.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from models.dem_read import NativeGrid, geo_cells, numeric_raster, positive_m
from models.errors import TerrainError


def _raw_cell(native_cell_m: float | None, path: Path) -> float:
    try:
        return positive_m(1.0 if native_cell_m is None else native_cell_m, "cell_size")
    except TerrainError as exc:
        raise TerrainError(str(exc), path=str(path)) from None


def _array_grid(
    arr: np.ndarray,
    path: Path,
    what: str,
    cell: float,
    row0: str,
    fmt: str,
    meta: dict | None = None,
) -> NativeGrid:
    """Wrap a bare array (row 0 north unless ``row0`` is 'south') on square ``cell``-metre cells."""
    if row0 not in ("north", "south"):
        raise TerrainError(f"expected 'north' or 'south', got {row0!r}", path=str(path), field="row0")
    h = numeric_raster(arr, path, what)
    h = h[::-1] if row0 == "north" else h
    info = {
        "source": str(path),
        "format": fmt,
        "crs": None,
        "native_shape": list(h.shape),
        "native_row0": row0,
        "geographic": False,
        **(meta or {}),
    }
    return NativeGrid(np.ascontiguousarray(h), cell, cell, path.name, info)


#: What each NumPy container starts with, and what it should be.
_NUMPY_MAGIC = {
    ".npy": ((b"\x93NUMPY",), "a NumPy .npy array (numpy.save of a 2-D numeric array)"),
    ".npz": ((b"PK\x03\x04", b"PK\x05\x06"), "a NumPy .npz archive (numpy.savez)"),
}


def _not_a_dem(path: Path, why: str) -> TerrainError:
    """The one-line refusal of a NumPy file that holds no elevation raster."""
    expected = _NUMPY_MAGIC[path.suffix.lower()][1]
    return TerrainError(f"not a DEM: {why}; expected {expected}", path=str(path))


def _np_read(path: Path, read):
    """``read(path)`` for a .npy/.npz file; TerrainError "not a DEM" for other bytes or pickles.

    NumPy's own messages suggest ``allow_pickle=True`` for anything it cannot parse; a DEM never
    needs pickles, so the advice here is what the file is and what a DEM file must be.
    """
    import zipfile
    import zlib

    magics, _ = _NUMPY_MAGIC[path.suffix.lower()]
    try:
        with path.open("rb") as f:
            head = f.read(8)
    except OSError as exc:
        raise TerrainError(f"cannot read the DEM ({exc.strerror or exc})", path=str(path)) from None
    if not head.startswith(magics):
        raise _not_a_dem(path, f"the file does not start with the {path.suffix.lower()} magic bytes")
    try:
        return read(path)
    except TerrainError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        text = str(exc)
        why = (
            "it holds Python objects (pickled data), not numbers"
            if "pickle" in text
            else (f"cannot read it ({text})")
        )
        raise _not_a_dem(path, why) from None


def read_npy(path: Path, native_cell_m: float | None) -> NativeGrid:
    """A bare north-up ``.npy`` array on ``native_cell_m``-metre cells (1 m if None)."""
    arr = _np_read(path, lambda p: np.load(p, allow_pickle=False))
    return _array_grid(arr, path, ".npy array", _raw_cell(native_cell_m, path), "north", "npy")


def _scalar(z: np.lib.npyio.NpzFile, key: str, path: Path) -> float:
    try:
        return float(np.asarray(z[key]).reshape(()))
    except (TypeError, ValueError) as exc:
        raise TerrainError(f"expected a number, got {z[key]!r}", path=str(path), field=key) from exc


def read_npz(path: Path, native_cell_m: float | None) -> NativeGrid:
    """An ``.npz``: a matplotlib sample layout (degrees) or a plain array (``native_cell_m``)."""
    return _np_read(path, lambda p: _read_npz_members(p, native_cell_m))


def _read_npz_members(path: Path, native_cell_m: float | None) -> NativeGrid:
    z = np.load(path, allow_pickle=False)
    keys = set(z.files)
    with z:
        if {"topo", "longitude", "latitude"} <= keys:  # matplotlib topobathy: coordinate vectors
            lon = np.asarray(z["longitude"], dtype=float)
            lat = np.asarray(z["latitude"], dtype=float)
            arr = z["topo"]
            if arr.ndim != 2 or arr.shape != (lat.size, lon.size) or lat.size < 2 or lon.size < 2:
                raise TerrainError(
                    f"topo {arr.shape} does not match latitude ({lat.size},) x longitude ({lon.size},)",
                    path=str(path),
                    field="topo",
                )
            ddx, ddy = float(np.mean(np.abs(np.diff(lon)))), float(np.mean(np.abs(np.diff(lat))))
            row0 = "south" if lat[-1] > lat[0] else "north"
            meta: dict = {"native_row0": row0, "crs": "lon/lat (vectors)"}
            dx, dy = geo_cells(ddx, ddy, True, 1.0, float(lat.mean()), meta)
            h = numeric_raster(arr, path, "topo")
            h = h[::-1] if row0 == "north" else h
            meta.update(
                source=str(path),
                format="npz (topo + longitude/latitude)",
                native_shape=list(h.shape),
            )
            return NativeGrid(np.ascontiguousarray(h), dx, dy, path.name, meta)
        key = "height" if "height" in keys else "elevation" if "elevation" in keys else None
        if key is None:
            raise TerrainError(
                f"no elevation array among keys {sorted(keys)}; expected 'height' or "
                "'elevation' (+ 'cell_size'), 'elevation' + dx/dy/ymin/ymax (degrees), "
                "or 'topo' + 'longitude'/'latitude'",
                path=str(path),
            )
        arr = z[key]
        row0 = str(z["row0"]) if "row0" in keys else "north"
        if "cell_size" in keys:
            cell = _scalar(z, "cell_size", path)
            return _array_grid(arr, path, key, _raw_cell(cell, path), row0, "npz (cell_size)")
        if {"dx", "dy", "ymin", "ymax"} <= keys:  # matplotlib jacksboro: degrees, row 0 north
            meta = {
                "crs": "lon/lat (dx/dy degrees)",
                "npz_note": "ymin/ymax taken only for the centre latitude (the sample swaps them)",
            }
            ddx, ddy = _scalar(z, "dx", path), _scalar(z, "dy", path)
            lat_c = (_scalar(z, "ymin", path) + _scalar(z, "ymax", path)) / 2.0
            dx, dy = geo_cells(abs(ddx), abs(ddy), True, 1.0, lat_c, meta)
            grid = _array_grid(arr, path, key, 1.0, row0, "npz (dx/dy degrees)", meta)
            return NativeGrid(grid.height, dx, dy, grid.name, grid.meta)
        return _array_grid(arr, path, key, _raw_cell(native_cell_m, path), row0, "npz")
