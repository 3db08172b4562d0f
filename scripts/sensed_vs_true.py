"""Sensed vs true traversability on every raster DEM tile: the UGV's LiDAR tau against the DEM's own tau.

``python -m scripts.sensed_vs_true [--dem-dir DIR] [--out DIR] [--crop-m 60] [--lidar light] [--seed 0]
[--figure PNG]`` finds every raster DEM in the folder (default ../shared/data/dem: .tif, .bil, .npy,
.npz), loads it at its native square cell size, and skips with a note a tile whose cells are coarser than
``--max-cell-m`` (the ~90 m SRTM tiles: a 0.5 m UGV sees a few cells of them). On each other tile it cuts
two ``--crop-m`` square crops (searched on a quarter-crop stride): the one with the lowest 90th-percentile
slope (``gentlest``, the most drivable window) and the one with the median p90 slope (``median``, a typical
window), drives the physics UGV around a square loop at 25-75 % of the crop
(sim.sensing.drive_and_sense), and reports the mean absolute tau error, its 95th percentile, the height
error and the coverage (share of the cells within 10 m of the driven path with a sensed tau). Writes
``OUT/sensed_vs_true.json``, ``OUT/sensed_vs_true.md`` (the table) and ``OUT/<tile>_<crop>.mcap`` per drive
(``/tf``, ``/terrain`` and every 5th scan's point cloud on ``/lidar/ugv1``; open it in Foxglove).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from pathlib import Path

import numpy as np

from models.data_paths import shared_data_root

REPO = Path(__file__).resolve().parents[1]
DEM_DIR = shared_data_root(REPO.parent / "shared" / "data") / "dem"
RASTER_SUFFIXES = (".tif", ".tiff", ".bil", ".npy", ".npz")


def find_rasters(dem_dir: Path) -> list[Path]:
    """Raster DEM files under ``dem_dir`` (an ENVI tile once, by its .bil), sorted."""
    return sorted(p for p in dem_dir.rglob("*") if p.is_file() and p.suffix.lower() in RASTER_SUFFIXES)


def pick_crop(terrain, size_cells: int, which: str = "gentlest"):
    """A size x size crop by its 90th-percentile slope (quarter-size stride): (crop, r0, c0).

    ``gentlest``: the lowest p90 slope (the most drivable window); ``median``: the window whose p90 slope is
    the median of all windows (a typical one, often beyond what the UGV climbs).
    """
    from models.slope import gradient_slope_deg as slope_deg

    rows, cols = terrain.shape
    n = min(size_cells, rows, cols)
    slope = slope_deg(terrain.height, terrain.cell_size)
    step = max(1, n // 4)
    cands = []
    for r0 in range(0, rows - n + 1, step):
        for c0 in range(0, cols - n + 1, step):
            cands.append((float(np.nanpercentile(slope[r0 : r0 + n, c0 : c0 + n], 90)), r0, c0))
    cands.sort()
    _, r0, c0 = cands[0] if which == "gentlest" else cands[len(cands) // 2]
    return terrain.crop(r0, c0, n, n), r0, c0


def loop_route(extent_m: tuple[float, float]) -> list[tuple[float, float]]:
    """A square loop at 25-75 % of the tile, back to just past its start (metres)."""
    w, d = extent_m
    a, b, c, e = 0.25 * w, 0.75 * w, 0.25 * d, 0.75 * d
    return [(a, c), (b, c), (b, e), (a, e), (a, c + 0.05 * d)]


def _slug(path: Path, root: Path) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(path.relative_to(root)).rsplit(".", 1)[0])


def run_tile(path: Path, root: Path, args) -> list[dict]:
    """Load, crop, drive and compare one tile; one table row per crop kind."""
    from models.dem import load_dem
    from models.errors import MpsError
    from models.slope import gradient_slope_deg as slope_deg
    from sim.recorder import Recorder
    from sim.sensing import drive_and_sense

    row: dict = {"tile": str(path.relative_to(root))}
    try:
        terrain = load_dem(path)
    except MpsError as exc:
        row["skipped"] = f"does not load: {exc}"
        return [row]
    row["cell_m"] = terrain.cell_size
    if terrain.cell_size > args.max_cell_m:
        row["skipped"] = (
            f"{terrain.cell_size:.1f} m cells are too coarse for a UGV (> {args.max_cell_m:g} m): "
            "a 30 m LiDAR covers a handful of cells"
        )
        return [row]
    size = max(8, round(args.crop_m / terrain.cell_size))
    rows = []
    for which in args.crop:
        crop, r0, c0 = pick_crop(terrain, size, which)
        s = slope_deg(crop.height, crop.cell_size)
        out = dict(row, crop_kind=which, crop=[r0, c0, crop.shape[0], crop.shape[1]])
        out["crop_mean_slope_deg"] = float(np.nanmean(s))
        args.out.mkdir(parents=True, exist_ok=True)
        mcap = args.out / f"{_slug(path, root)}_{which}.mcap"
        with Recorder(mcap) as rec:
            rec.log_robots(0.0, {"ugv1": "ugv"})
            rec.log_terrain(0.0, crop)
            res = drive_and_sense(
                crop,
                loop_route(crop.extent_m),
                rng=np.random.default_rng(args.seed),
                lidar=args.lidar,
                speed=args.speed,
                recorder=rec,
            )
        out.update(res.to_dict())
        out["mcap"] = str(mcap)
        if args.figure is not None and path.name == args.figure_tile and which == "gentlest":
            figure(res, crop, args.figure, out["tile"])
        rows.append(out)
    return rows


def figure(res, crop, out: Path, name: str) -> None:
    """Sensed tau, DEM tau and their absolute difference side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ext = [0, crop.extent_m[0], 0, crop.extent_m[1]]
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    for ax, img, title in (
        (axes[0], res.sensed_tau, "sensed tau (LiDAR)"),
        (axes[1], res.true_tau, "true tau (DEM)"),
    ):
        im = ax.imshow(img, origin="lower", extent=ext, cmap="RdYlGn", vmin=0, vmax=1)
        ax.set_title(title)
        ax.set_xlabel("x (m)")
    fig.colorbar(im, ax=axes[:2].tolist(), shrink=0.8, label="tau")
    err = np.abs(res.sensed_tau - res.true_tau)
    im2 = axes[2].imshow(err, origin="lower", extent=ext, cmap="magma", vmin=0, vmax=0.2)
    axes[2].set_title(f"|error| (MAE {res.mae_tau:.3f})")
    fig.colorbar(im2, ax=axes[2], shrink=0.8)
    axes[0].set_ylabel("y (m)")
    fig.suptitle(f"{name}: sensed vs true tau along a {res.path_m:.0f} m loop")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def table(rows: list[dict]) -> str:
    """The Markdown table of the rows."""
    lines = [
        "| tile | cell (m) | crop | crop mean slope (deg) | path (m) | reached | scans | tau MAE "
        "| tau p95 abs err | height MAE (m) | coverage | cells compared |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        if "skipped" in r:
            cell = f"{r['cell_m']:.2f}" if "cell_m" in r else "-"
            lines.append(f"| {r['tile']} | {cell} | skipped: {r['skipped']} | | | | | | | | | |")
            continue
        lines.append(
            f"| {r['tile']} | {r['cell_m']:.2f} | {r['crop_kind']} | {r['crop_mean_slope_deg']:.1f} | "
            f"{r['path_m']:.0f} | "
            f"{'yes' if r['reached'] else 'no'} | {r['scans']} | {r['mae_tau']:.3f} | "
            f"{r['p95_abs_err_tau']:.3f} | "
            f"{r['mae_height_m']:.3f} | {r['coverage']:.2f} | {r['cells_compared']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run every tile and write the JSON, the table and the MCAPs."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dem-dir", type=Path, default=DEM_DIR)
    ap.add_argument("--out", type=Path, default=REPO / "out" / "sensed_vs_true")
    ap.add_argument("--crop-m", type=float, default=60.0, help="side of the square crop, metres")
    ap.add_argument(
        "--crop", choices=["gentlest", "median"], action="append", help="crop kinds (default both)"
    )
    ap.add_argument("--max-cell-m", type=float, default=5.0, help="skip tiles with coarser cells")
    ap.add_argument("--lidar", default="light", help="LiDAR preset (sim.lidar.PRESETS)")
    ap.add_argument("--speed", type=float, default=1.5, help="UGV speed, m/s")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--figure", type=Path, default=None, help="write the sensed/true/error figure here")
    ap.add_argument("--figure-tile", default="dem.tif", help="file name of the tile drawn in --figure")
    args = ap.parse_args(argv)
    args.crop = args.crop or ["gentlest", "median"]
    if not args.dem_dir.is_dir():
        print(f"no DEM folder at {args.dem_dir}: nothing to compare (pass --dem-dir)")
        return 2
    rows = []
    t0 = time.perf_counter()
    for path in find_rasters(args.dem_dir):
        for row in run_tile(path, args.dem_dir, args):
            rows.append(row)
            if "skipped" in row:
                print(f"{row['tile']}: skipped ({row['skipped']})", flush=True)
            else:
                print(
                    f"{row['tile']} ({row['crop_kind']}): tau MAE {row['mae_tau']:.3f}, "
                    f"coverage {row['coverage']:.2f}, {row['scans']} scans, {row['wall_s']:.1f} s wall",
                    flush=True,
                )
    args.out.mkdir(parents=True, exist_ok=True)
    payload = {
        "command": "python -m scripts.sensed_vs_true " + " ".join(sys.argv[1:] if argv is None else argv),
        "lidar": args.lidar,
        "crop_m": args.crop_m,
        "seed": args.seed,
        "wall_s": time.perf_counter() - t0,
        "tiles": rows,
    }
    (args.out / "sensed_vs_true.json").write_text(
        json.dumps(payload, indent=2, default=lambda v: None if isinstance(v, float) and math.isnan(v) else v)
    )
    md = table(rows)
    (args.out / "sensed_vs_true.md").write_text(md)
    print(md)
    print(f"wrote {args.out / 'sensed_vs_true.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
