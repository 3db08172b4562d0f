"""``mps terrain DEM [--out DIR] [--cell-size M] [--json] [--quiet]``: a DEM tile's report and maps.

Report a DEM tile (size, elevation range, slope statistics); with --out, write report.json, a hillshade and
the slope/roughness/tau maps (.npy + .png, row 0 = south). DEM may be 'builtin'.

Prints the tile report of :func:`models.tile_report.tile_report` (size, elevation range, slope statistics).
With ``--out`` it writes ``report.json`` and ``height.png`` (hillshade), and, from the perception
floor (``mission.traversability.tau_maps``), ``slope.npy``, ``roughness.npy``, ``tau.npy`` with a
PNG of each and their statistics. Arrays are in grid order: row 0 is the south edge (SCENARIO.md);
the PNGs are drawn north-up with axes in metres.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from models.errors import InputError
from models.sources import DEM_SUFFIXES
from models.terrain import Terrain

MAPS = (  # (TauMaps field, file stem, colour-bar label, colormap)
    ("slope_deg", "slope", "slope (deg)", "magma"),
    ("roughness_m", "roughness", "roughness (m)", "viridis"),
    ("tau", "tau", "traversability tau", "RdYlGn"),
)


HELP = "report a DEM tile (size, elevation, slope) and write its maps"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``mps terrain``."""
    dem_files = "/".join(DEM_SUFFIXES)
    p.add_argument("dem", metavar="DEM", help=f"a {dem_files} file, or 'builtin' (the shipped 1 m LiDAR DEM)")
    p.add_argument("--out", metavar="DIR", help="write report.json, height.png and the maps here")
    p.add_argument(
        "--cell-size",
        type=float,
        metavar="M",
        help="metres per cell: resample a georeferenced DEM to it; for a bare .npy array (or "
        ".npz without geometry) it is the array's cell size (default 1 m)",
    )
    p.add_argument(
        "--max-hole-fraction",
        type=float,
        metavar="F",
        default=None,
        help="fill nodata holes by interpolation when at most this fraction of the cells is nodata "
        "(default 0.01; the scenario key terrain.max_hole_fraction)",
    )
    p.add_argument(
        "--max-hole-cells",
        type=int,
        metavar="N",
        default=None,
        help="... and the largest hole has at most N cells (default 400; terrain.max_hole_cells)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def load(dem: str, cell_size: float | None, **holes: float | int | None) -> Terrain:
    """Load ``dem`` ('builtin' or a path) at ``cell_size`` metres (None: native).

    ``holes``: ``max_hole_fraction`` / ``max_hole_cells`` of :func:`models.dem_holes.fill_holes` (None:
    the defaults).
    """
    from models import dem as dem_mod

    if cell_size is not None and not (np.isfinite(cell_size) and cell_size > 0):
        raise InputError(f"expected a positive number of metres, got {cell_size!r}", field="--cell-size")
    if dem == "builtin":
        from models.builtin import load_builtin

        terrain = load_builtin()
        return terrain if cell_size is None else dem_mod.resample(terrain, cell_size)
    return dem_mod.load_dem(dem, cell_size=cell_size, **{k: v for k, v in holes.items() if v is not None})


def map_stats(a: np.ndarray) -> dict:
    """Summarise a map: min, mean, p50, p95, max over finite cells, plus the non-finite count."""
    a = np.asarray(a, dtype=np.float64)
    ok = a[np.isfinite(a)]
    if ok.size == 0:
        return {"finite_cells": 0, "nonfinite_cells": int(a.size)}
    return {
        "min": float(ok.min()),
        "mean": float(ok.mean()),
        "p50": float(np.percentile(ok, 50)),
        "p95": float(np.percentile(ok, 95)),
        "max": float(ok.max()),
        "nonfinite_cells": int(a.size - ok.size),
    }


def _figure(terrain: Terrain):
    from matplotlib.figure import Figure

    rows, cols = terrain.shape
    aspect = rows / cols
    fig = Figure(figsize=(7.0, max(3.0, min(12.0, 6.0 * aspect + 1.0))), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    return fig, ax


def save_hillshade(terrain: Terrain, path: Path) -> None:
    """Write a north-up hillshade of the tile (sun from the north-west) coloured by elevation."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LightSource, Normalize

    fig, ax = _figure(terrain)
    h = np.asarray(terrain.height)
    width, depth = terrain.extent_m
    z = h + terrain.datum_m
    cmap = colormaps["gist_earth"]
    # LightSource expects image order (row 0 at the top = north): flip, then draw with origin=upper.
    ls = LightSource(azdeg=315, altdeg=45)
    rgb = ls.shade(
        z[::-1],
        cmap=cmap,
        blend_mode="overlay",
        vert_exag=2.0,
        dx=terrain.cell_size,
        dy=terrain.cell_size,
    )
    ax.imshow(rgb, extent=(0.0, width, 0.0, depth), origin="upper", interpolation="nearest")
    sm = ScalarMappable(norm=Normalize(float(z.min()), float(z.max())), cmap=cmap)
    fig.colorbar(sm, ax=ax, label="elevation (m)", shrink=0.8)
    ax.set_title(f"{terrain.name}: {terrain.shape[0]}x{terrain.shape[1]} cells of {terrain.cell_size:g} m")
    fig.savefig(path, bbox_inches="tight")


def save_map(terrain: Terrain, a: np.ndarray, label: str, cmap: str, path: Path) -> None:
    """Write a north-up colour map of ``a`` (grid order, row 0 south) over the tile in metres."""
    fig, ax = _figure(terrain)
    width, depth = terrain.extent_m
    vmin, vmax = (0.0, 1.0) if label.startswith("traversability") else (None, None)
    im = ax.imshow(
        np.asarray(a, dtype=float),
        extent=(0.0, width, 0.0, depth),
        origin="lower",
        cmap=cmap,
        vmin=vmin,
        vmax=vmax,
        interpolation="nearest",
    )
    fig.colorbar(im, ax=ax, label=label, shrink=0.8)
    ax.set_title(f"{terrain.name}: {label}")
    fig.savefig(path, bbox_inches="tight")


def format_report(report: dict) -> str:
    """Render the report dict as readable text lines."""
    rows, cols = report["cells"]
    w, d = report["extent_m"]
    e, s, n = report["elevation_m"], report["slope_deg"], report.get("native", {})
    lines = [
        f"terrain {report['name']}  ({report['source']})",
        f"  grid           {rows} x {cols} cells (rows x cols) of {report['cell_size_m']:.4g} m"
        f" = {w:.1f} m east x {d:.1f} m north",
    ]
    if n:
        ncell = n.get("native_cell_m")
        native = f"  native         {n.get('format', '?')}, crs {n.get('crs')}"
        if "native_shape" in n:
            native += f", {n['native_shape'][0]} x {n['native_shape'][1]} cells"
        if ncell:
            native += f" of {ncell[0]:.4g} x {ncell[1]:.4g} m"
        if "native_cell_deg" in n:
            native += f" ({n['native_cell_deg'][0]:.3g} x {n['native_cell_deg'][1]:.3g} deg)"
        lines.append(native)
        holes = f"  holes          {n.get('holes_filled', 0)} cells filled"
        if n.get("trimmed_margins"):
            holes += f"; nodata margins trimmed {n['trimmed_margins']}"
        lines.append(holes)
    lines += [
        f"  elevation      {e['min']:.2f} .. {e['max']:.2f} m (relief {e['relief']:.2f} m, "
        f"mean {e['mean']:.2f} m); height 0 = {e['datum']:.2f} m",
        f"  slope          mean {s['mean']:.1f}  p50 {s['p50']:.1f}  p95 {s['p95']:.1f}  "
        f"max {s['max']:.1f} deg",
    ]
    units = {"slope": " deg", "roughness": " m", "tau": ""}
    for key, st in report.get("maps", {}).items():
        if "mean" in st:
            lines.append(
                f"  {key + ' map':<14} mean {st['mean']:.3g}  p50 {st['p50']:.3g}  "
                f"p95 {st['p95']:.3g}  min {st['min']:.3g}  max {st['max']:.3g}{units.get(key, '')}"
                + (f"  ({st['nonfinite_cells']} cells not finite)" if st["nonfinite_cells"] else "")
            )
    for note in report.get("notes", []):
        lines.append(f"  note           {note}")
    return "\n".join(lines)


def write_outputs(terrain: Terrain, report: dict, out: Path, say) -> None:
    """Write the report, the hillshade and (when available) the slope/roughness/tau maps."""
    from models.outputs import prepare_out_dir

    out = prepare_out_dir(out)
    files = []
    save_hillshade(terrain, out / "height.png")
    files.append("height.png")
    from mission.traversability import tau_maps

    maps = tau_maps(np.asarray(terrain.height), terrain.cell_size)
    report["maps"] = {}
    for fieldname, stem, label, cmap in MAPS:
        a = np.asarray(getattr(maps, fieldname), dtype=np.float64)
        np.save(out / f"{stem}.npy", a)
        save_map(terrain, a, label, cmap, out / f"{stem}.png")
        report["maps"][stem] = map_stats(a)
        files += [f"{stem}.npy", f"{stem}.png"]
    report["files"] = [*files, "report.json"]
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    for name in report["files"]:
        say(f"mps terrain: wrote {out / name}")


def run(args: argparse.Namespace) -> int:
    """Load the DEM, print its report, and write the outputs when ``--out`` is given."""
    from models.outputs import check_out_dir

    if args.out is not None:
        check_out_dir(args.out)  # before the DEM is read
    from models.tile_report import tile_report

    def say(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr)

    terrain = load(
        args.dem,
        args.cell_size,
        max_hole_fraction=args.max_hole_fraction,
        max_hole_cells=args.max_hole_cells,
    )
    report = tile_report(terrain)
    if args.out is not None:
        write_outputs(terrain, report, args.out, say)
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    return 0
