"""DEM raster readers (GeoTIFF, ENVI): a file in, its native grid out (metres, row 0 south, NaN holes).

Formats (see docs/terrain.md): GeoTIFF (``.tif``/``.tiff``; rasterio, or tifffile when rasterio is
absent), ENVI (``.bil`` with its ``.hdr``, either path; rasterio, or a small header parser),
``.npy`` (a bare array) and ``.npz`` (matplotlib's sample layouts, or a plain
``height``/``elevation`` array with ``cell_size``).

Geometry. A raster's row 0 is its *north* edge; :class:`~models.terrain.Terrain` row 0 is *south*,
so every reader flips north-up arrays exactly once, here. Geographic rasters (degrees) get metres
per cell at the tile's centre latitude on the WGS 84 ellipsoid (dx and dy separately: a
square-degree pixel is not square in metres); projected ones are scaled by their CRS's linear unit.
The ``.npy``/``.npz`` readers are :mod:`models.dem_numpy`; :func:`models.dem.read_native`
picks the reader by suffix. Nothing is filled or resampled here: :mod:`models.dem_holes` and
:mod:`models.dem_resample` do that.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from models.errors import TerrainError

# WGS 84 ellipsoid, for metres per degree at a latitude.
_WGS84_A = 6378137.0
_WGS84_E2 = 6.69437999014e-3


@dataclass
class NativeGrid:
    """A DEM as read, before resampling: heights (row 0 south, NaN at holes) on dx x dy m cells."""

    height: np.ndarray
    dx: float
    dy: float
    name: str
    meta: dict = field(default_factory=dict)

    @property
    def extent_m(self) -> tuple[float, float]:
        """Tile size (x width, y depth) in metres."""
        rows, cols = self.height.shape
        return cols * self.dx, rows * self.dy


# ----------------------------------------------------------------------------------------- geometry


def metres_per_degree(lat_deg: float) -> tuple[float, float]:
    """Metres per degree of longitude and of latitude at ``lat_deg`` on the WGS 84 ellipsoid."""
    phi = math.radians(lat_deg)
    s2 = math.sin(phi) ** 2
    n = _WGS84_A / math.sqrt(1.0 - _WGS84_E2 * s2)  # prime-vertical radius
    m = _WGS84_A * (1.0 - _WGS84_E2) / (1.0 - _WGS84_E2 * s2) ** 1.5  # meridional radius
    return math.radians(1.0) * n * math.cos(phi), math.radians(1.0) * m


def positive_m(value: object, field: str) -> float:
    """``value`` as a positive finite float (metres) or a TerrainError naming ``field``."""
    if not isinstance(value, (int, float, np.integer, np.floating)) or isinstance(value, bool):
        raise TerrainError(f"expected a positive number of metres, got {value!r}", field=field)
    if not (math.isfinite(float(value)) and float(value) > 0):
        raise TerrainError(f"expected a positive number of metres, got {value!r}", field=field)
    return float(value)


# ------------------------------------------------------------------------------------------ readers


def numeric_raster(arr: np.ndarray, path: Path, what: str) -> np.ndarray:
    """``arr`` as float64 or a TerrainError when it is not a real-valued numeric raster."""
    arr = np.asarray(arr)
    if arr.dtype.kind not in "iuf":
        raise TerrainError(
            f"{what} has dtype {arr.dtype}; expected a numeric (integer or float) elevation raster",
            path=str(path),
        )
    if arr.ndim != 2 or min(arr.shape) < 2:
        raise TerrainError(
            f"{what} has shape {arr.shape}; expected a 2-D grid of at least 2x2 cells",
            path=str(path),
        )
    return arr.astype(np.float64)


def _apply_nodata(h: np.ndarray, raw: np.ndarray, nodata: float | None) -> np.ndarray:
    """NaN wherever ``raw`` equals the nodata value (float32-rounded compare for float rasters)."""
    if nodata is None or not math.isfinite(nodata):  # NaN nodata: NaN cells are holes anyway
        return h
    if raw.dtype.kind == "f":
        hit = np.isclose(raw.astype(np.float64), np.float64(raw.dtype.type(nodata)), rtol=1e-6, atol=0)
    else:
        hit = raw == nodata
    h = h.copy()
    h[hit] = np.nan
    return h


def _json_number(v: float | None) -> float | str | None:
    """Return ``v`` as is when finite (or None), else its text: JSON has no NaN or infinity."""
    return v if v is None or math.isfinite(v) else str(v)


def geo_cells(
    dx: float, dy: float, geographic: bool, unit_m: float, lat_c: float | None, meta: dict
) -> tuple[float, float]:
    """Native cell size in metres (x, y) from the CRS units; records what it did in ``meta``."""
    if geographic:
        if lat_c is None or not -90.0 <= lat_c <= 90.0:
            raise TerrainError(
                f"geographic raster with centre latitude {lat_c!r}; expected -90..90 degrees",
                path=meta.get("source"),
            )
        mx, my = metres_per_degree(lat_c)
        meta.update(geographic=True, native_cell_deg=[dx, dy], center_lat_deg=lat_c)
        return dx * mx, dy * my
    meta["geographic"] = False
    return dx * unit_m, dy * unit_m


def _read_rasterio(path: Path) -> NativeGrid:
    import rasterio
    from rasterio.errors import RasterioError

    try:
        with rasterio.open(path) as ds:
            if ds.count != 1:
                raise TerrainError(
                    f"raster has {ds.count} bands; expected one elevation band", path=str(path)
                )
            raw = ds.read(1)
            t, crs, nodata, bounds, driver = ds.transform, ds.crs, ds.nodata, ds.bounds, ds.driver
    except RasterioError as exc:
        raise TerrainError(f"cannot read the raster: {exc}", path=str(path)) from exc
    h = _apply_nodata(numeric_raster(raw, path, "raster band 1"), raw, nodata)
    if abs(t.b) > 1e-12 * abs(t.a) or abs(t.d) > 1e-12 * abs(t.e):
        raise TerrainError(
            f"rotated or sheared geotransform {tuple(t)[:6]}; expected a north-up grid",
            path=str(path),
        )
    meta: dict = {
        "source": str(path),
        "format": driver,
        "crs": crs.to_string() if crs else None,
        "nodata": _json_number(nodata),
        "native_shape": list(h.shape),
    }
    unit_m = 1.0
    if crs is None:
        meta["crs_note"] = "no CRS: cell units taken as metres"
    elif not crs.is_geographic:
        unit_name, unit_m = crs.linear_units_factor
        meta["crs_units"] = unit_name
    lat_c = (bounds.bottom + bounds.top) / 2.0
    dx, dy = geo_cells(abs(t.a), abs(t.e), bool(crs and crs.is_geographic), unit_m, lat_c, meta)
    if crs is not None:
        try:
            from rasterio.warp import transform as warp

            lon, lat = warp(crs, "EPSG:4326", [(bounds.left + bounds.right) / 2.0], [lat_c])
            meta["center_lonlat_deg"] = [round(lon[0], 6), round(lat[0], 6)]
        except Exception:  # provenance only: a PROJ hiccup must not block loading
            pass
    if t.e < 0:  # row 0 is north (the usual case): flip to row 0 south
        h = h[::-1]
    meta["native_row0"] = "north" if t.e < 0 else "south"
    return NativeGrid(np.ascontiguousarray(h), dx, dy, path.name, meta)


_GEOTIFF_LINEAR_M = {9001: 1.0, 9002: 0.3048, 9003: 1200.0 / 3937.0}


def _read_tifffile(path: Path) -> NativeGrid:
    """GeoTIFF through tifffile (no GDAL): model pixel scale + tie point, GeoKeys, GDAL_NODATA."""
    import logging

    import tifffile

    log = logging.getLogger("tifffile")
    level = log.level
    log.setLevel(logging.ERROR)  # it warns about GDAL_NODATA values it cannot cast; we parse them
    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages.first
            raw = page.asarray()
            geo = tif.geotiff_metadata or {}
            tag = page.tags.get(42113)
            nodata_txt = tag.value if tag is not None else None
    except (OSError, ValueError, tifffile.TiffFileError) as exc:
        hint = (
            " (LZW/deflate GeoTIFFs need rasterio or the imagecodecs package)"
            if "codec" in str(exc).lower() or "imagecodecs" in str(exc)
            else ""
        )
        raise TerrainError(f"cannot read the GeoTIFF: {exc}{hint}", path=str(path)) from exc
    finally:
        log.setLevel(level)
    if raw.ndim == 3:
        raise TerrainError(f"raster has shape {raw.shape}; expected one elevation band", path=str(path))
    nodata = None
    if nodata_txt:
        try:
            nodata = float(str(nodata_txt).strip("\x00 "))
        except ValueError:
            nodata = None
    h = _apply_nodata(numeric_raster(raw, path, "raster band 1"), raw, nodata)
    if "ModelTransformation" in geo:
        m = np.asarray(geo["ModelTransformation"], dtype=float).reshape(4, 4)
        if abs(m[0, 1]) > 1e-12 or abs(m[1, 0]) > 1e-12:
            raise TerrainError(
                "rotated or sheared model transformation; expected a north-up grid", path=str(path)
            )
        sx, sy, x0, y0 = m[0, 0], -m[1, 1], m[0, 3], m[1, 3]
    else:
        scale = geo.get("ModelPixelScale", [1.0, 1.0, 0.0])
        tie = geo.get("ModelTiepoint", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        sx, sy = float(scale[0]), float(scale[1])
        x0 = tie[3] - tie[0] * sx
        y0 = tie[4] + tie[1] * sy
    model = int(geo.get("GTModelTypeGeoKey", 1)) if geo else None
    geographic = model == 2
    epsg = geo.get("ProjectedCSTypeGeoKey") if model == 1 else geo.get("GeographicTypeGeoKey")
    meta: dict = {
        "source": str(path),
        "format": "GTiff (tifffile)",
        "crs": f"EPSG:{int(epsg)}" if epsg is not None else None,
        "nodata": _json_number(nodata),
        "native_shape": list(h.shape),
    }
    unit_m = 1.0
    if not geo:
        meta["crs_note"] = "no GeoTIFF keys: cell units taken as metres"
    elif not geographic:
        unit_m = _GEOTIFF_LINEAR_M.get(int(geo.get("ProjLinearUnitsGeoKey", 9001)), 1.0)
    lat_c = y0 - sy * h.shape[0] / 2.0
    dx, dy = geo_cells(abs(sx), abs(sy), geographic, unit_m, lat_c, meta)
    if sy > 0:
        h = h[::-1]
    meta["native_row0"] = "north" if sy > 0 else "south"
    if geographic:
        meta["center_lonlat_deg"] = [round(x0 + sx * h.shape[1] / 2.0, 6), round(lat_c, 6)]
    return NativeGrid(np.ascontiguousarray(h), dx, dy, path.name, meta)


def read_geotiff(path: Path) -> NativeGrid:
    """A GeoTIFF through rasterio, or tifffile when rasterio is absent."""
    try:
        import rasterio  # noqa: F401
    except ImportError:
        return _read_tifffile(path)
    return _read_rasterio(path)


def _envi_paths(path: Path) -> tuple[Path, Path]:
    """Find the (data file, header file) of an ENVI pair given either one."""
    if path.suffix.lower() == ".hdr":
        for suffix in (".bil", ".bsq", ".bip", ".img", ".dat", ""):
            data = path.with_suffix(suffix)
            if data.is_file():
                return data, path
        raise TerrainError(
            "ENVI header without its data file (looked for .bil/.bsq/.bip/.img/.dat)",
            path=str(path),
        )
    for hdr in (path.with_suffix(".hdr"), Path(str(path) + ".hdr")):
        if hdr.is_file():
            return path, hdr
    raise TerrainError(f"ENVI data file without its header {path.with_suffix('.hdr').name}", path=str(path))


_ENVI_DTYPES = {1: "u1", 2: "i2", 3: "i4", 4: "f4", 5: "f8", 12: "u2", 13: "u4", 14: "i8", 15: "u8"}


def parse_envi_header(hdr: Path) -> dict[str, str]:
    """Parse the ``key = value`` pairs of an ENVI ``.hdr`` (braced values may span lines)."""
    try:
        text = hdr.read_text(errors="replace")
    except OSError as exc:
        raise TerrainError(f"cannot read the ENVI header: {exc}", path=str(hdr)) from exc
    if not text.lstrip().startswith("ENVI"):
        raise TerrainError("not an ENVI header (first word is not 'ENVI')", path=str(hdr))
    out: dict[str, str] = {}
    for m in re.finditer(r"^\s*([^=\n]+?)\s*=\s*(\{[^}]*\}|[^\n]*)", text, flags=re.M):
        out[m.group(1).strip().lower()] = m.group(2).strip().strip("{}").strip()
    return out


def _read_envi_plain(data: Path, hdr: Path) -> NativeGrid:
    """ENVI single-band raster read with numpy from its header (no GDAL)."""
    head = parse_envi_header(hdr)
    try:
        rows, cols = int(head["lines"]), int(head["samples"])
        bands = int(head.get("bands", "1"))
        dtype = np.dtype(_ENVI_DTYPES[int(head["data type"])])
    except (KeyError, ValueError) as exc:
        raise TerrainError(
            f"ENVI header lacks or mangles {exc}; expected lines, samples, data type", path=str(hdr)
        ) from exc
    if bands != 1:
        raise TerrainError(f"raster has {bands} bands; expected one elevation band", path=str(hdr))
    dtype = dtype.newbyteorder(">" if head.get("byte order", "0") == "1" else "<")
    offset = int(head.get("header offset", "0"))
    try:
        raw = np.fromfile(data, dtype=dtype, count=rows * cols, offset=offset)
    except (OSError, ValueError) as exc:
        raise TerrainError(f"cannot read the ENVI data: {exc}", path=str(data)) from exc
    if raw.size != rows * cols:
        raise TerrainError(
            f"ENVI data holds {raw.size} samples; the header says {rows}x{cols}", path=str(data)
        )
    raw = raw.reshape(rows, cols)
    nodata = float(head["data ignore value"]) if "data ignore value" in head else None
    h = _apply_nodata(numeric_raster(raw, data, "ENVI band 1"), raw, nodata)
    info = [s.strip() for s in head.get("map info", "").split(",")]
    meta: dict = {
        "source": str(data),
        "format": "ENVI (header parser)",
        "nodata": _json_number(nodata),
        "native_shape": [rows, cols],
        "crs": None,
    }
    geographic = bool(info) and info[0].lower().startswith("geographic")
    if len(info) >= 7:
        dx, dy = float(info[5]), float(info[6])
        if info[0].upper() == "UTM" and len(info) >= 9:
            meta["crs"] = f"UTM zone {info[7]} {info[8]} ({info[9] if len(info) > 9 else '?'})"
        else:
            meta["crs"] = info[0]
        ref_row, north = float(info[2]), float(info[4])
        lat_c = north - (rows / 2.0 - (ref_row - 1.0)) * dy
    else:
        dx = dy = 1.0
        lat_c = None
        meta["crs_note"] = "no map info: cell units taken as metres"
    dx, dy = geo_cells(dx, dy, geographic, 1.0, lat_c, meta)
    meta["native_row0"] = "north"
    return NativeGrid(np.ascontiguousarray(h[::-1]), dx, dy, data.name, meta)


def read_envi(path: Path) -> NativeGrid:
    """An ENVI ``.bil`` with its ``.hdr`` (either path), through rasterio or the header parser."""
    data, hdr = _envi_paths(path)
    try:
        import rasterio  # noqa: F401
    except ImportError:
        return _read_envi_plain(data, hdr)
    grid = _read_rasterio(data)
    grid.meta["header"] = str(hdr)
    return grid
