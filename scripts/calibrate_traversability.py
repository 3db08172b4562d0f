"""Calibrate the fuzzy traversability model on the physics UGV (issue 4; docs/calibration.md).

``python -m scripts.calibrate_traversability [--out DIR] [--img-dir docs/img] [--workers 2] ...``

1. Patches: seeded procedural ones (a tilted plane of 0-45 deg plus fractal bumps of 0-1.6 m relief,
   1 m or 0.5 m cells) and random crops of the real 1 m DEM tiles in ../shared/data/dem (pypi_lidar,
   demsd2011, gabilan; tahoe bare-earth resampled to 0.5 m). Without the data folder only procedural
   patches are used (the script says so). Every patch is ``--patch-m`` square; the route is a straight
   ``--route-m`` line through its centre at a seeded heading.
2. Trials: :func:`sim.trials.drive_patch` on each patch in a process pool; outcomes and the route's
   slope/roughness features (neither depends on the fuzzy config) are cached in ``DIR/trials.jsonl``,
   so a rerun or a retune never redrives physics.
3. Scores: tau along the route (mission.calibration.route_scores; ``min`` aggregate, ``mean`` also
   reported) under the round-1 placeholder config and the current defaults; ROC AUC and the confusion at
   the Youden threshold chosen on the tuning split.
4. Tuning (unless ``--no-tune``): mission.calibration.tune on the tuning split only; AUC on the
   held-out split. Split: held out = every patch of the tiles gabilan (steep; twice the crops) and tahoe,
   and procedural patches whose index is a multiple of 3; tuning = the rest (pypi_lidar, demsd2011 and
   the other procedural seeds).

Writes ``DIR/trials.csv`` (one row per trial), ``DIR/summary.json`` (AUCs, thresholds, confusions,
per-tile table, tuned break points), ``DIR/tuned_fuzzy_config.json`` (loadable with ``mps fuzzy
--config``), ``calib_roc.png`` and ``calib_tau_vs_outcome.png`` (in DIR and in ``--img-dir`` if given).
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from models.data_paths import shared_data_root

REPO = Path(__file__).resolve().parents[1]
SHARED = shared_data_root(REPO.parent / "shared" / "data")

#: The real tiles used (name -> path under the DEM folder, cell size in metres).
TILES: dict[str, tuple[str, float]] = {
    "pypi_lidar": ("pypi_lidar/dem.tif", 1.0),
    "demsd2011": ("opentopography_RGR-pdal-topo/demsd2011.tif", 1.0),
    "gabilan": ("lsdtopotools_ExampleTopoDatasets/gabilan.bil", 1.0),
    "tahoe": ("cran_spatial.tools/tahoe_lidar_bareearth.tif", 0.5),
}
HELD_OUT_TILES = ("gabilan", "tahoe")
#: Crops per tile are ``--n-per-tile`` times this (gabilan, the steep tile, is where real failures are).
CROP_FACTOR = {"gabilan": 2}
HELD_OUT_EVERY = 3  # procedural patch i is held out when i % 3 == 0

#: The round-1 placeholder break points (docs/traversability.md before calibration), for "before".
PLACEHOLDER_BREAKS = (5.0, 12.0, 18.0, 25.0, 0.03, 0.08, 0.15, 0.25)

#: Bump this when trial code or limits change meaning: cached rows of another version are redriven.
TRIAL_VERSION = 3  # 3: one motor per side, the route tracker and turn handling (issue 10)


# ----------------------------------------------------------------------------------------------
# patch specs (plain dicts: cache keys and worker arguments)


def make_specs(seed: int, n_procedural: int, n_per_tile: int, tiles: list[str], patch_m: float) -> list[dict]:
    """Seeded patch specs; each spec's own draws come from ``default_rng([seed, kind, index])``."""
    specs: list[dict] = []
    for i in range(n_procedural):
        r = np.random.default_rng([seed, 0, i])
        specs.append(
            {
                "kind": "procedural",
                "tile": "procedural",
                "seed": seed,
                "index": i,
                "cell": float(r.choice([1.0, 0.5])),
                "slope_deg": float(r.uniform(0.0, 45.0)),
                "aspect": float(r.uniform(0.0, 2 * math.pi)),
                "relief_m": float(r.uniform(0.0, 1.6)),
                "rough": float(r.uniform(0.3, 0.8)),
                "heading": float(r.uniform(0.0, 2 * math.pi)),
                "patch_m": patch_m,
            }
        )
    for name in tiles:
        for j in range(n_per_tile * CROP_FACTOR.get(name, 1)):
            r = np.random.default_rng([seed, 1 + list(TILES).index(name), j])
            specs.append(
                {
                    "kind": "dem",
                    "tile": name,
                    "seed": seed,
                    "index": j,
                    "cell": TILES[name][1],
                    "u": float(r.uniform()),
                    "v": float(r.uniform()),
                    "heading": float(r.uniform(0.0, 2 * math.pi)),
                    "patch_m": patch_m,
                }
            )
    return specs


def spec_key(spec: dict, route_m: float) -> str:
    """Cache key of one trial."""
    return json.dumps({**spec, "route_m": route_m, "v": TRIAL_VERSION}, sort_keys=True)


def held_out(spec: dict) -> bool:
    """The split (module docstring): held-out tiles, and every third procedural patch."""
    if spec["kind"] == "dem":
        return spec["tile"] in HELD_OUT_TILES
    return spec["index"] % HELD_OUT_EVERY == 0


@functools.lru_cache(maxsize=8)
def _tile(name: str, dem_dir: str):
    from models.dem import load_dem

    rel, cell = TILES[name]
    return load_dem(Path(dem_dir) / rel, cell_size=cell)


def build_patch(spec: dict, dem_dir: str | None):
    """The terrain patch of a spec (re-datumed to its minimum)."""
    from models.terrain import Terrain, procedural

    cell = spec["cell"]
    n = round(spec["patch_m"] / cell)
    if spec["kind"] == "procedural":
        rng = np.random.default_rng([spec["seed"], spec["index"], 7])
        yy, xx = (np.mgrid[0:n, 0:n] + 0.5) * cell
        g = math.tan(math.radians(spec["slope_deg"]))
        plane = g * (xx * math.cos(spec["aspect"]) + yy * math.sin(spec["aspect"]))
        bumps = procedural(n, n, cell, rng=rng, relief_m=max(spec["relief_m"], 1e-6), roughness=spec["rough"])
        h = plane + bumps.height
    else:
        if dem_dir is None:
            raise RuntimeError("a DEM patch needs the DEM folder")
        tile = _tile(spec["tile"], dem_dir)
        rows, cols = tile.shape
        r0 = int(spec["v"] * (rows - n))
        c0 = int(spec["u"] * (cols - n))
        h = tile.height[r0 : r0 + n, c0 : c0 + n]
    return Terrain(np.asarray(h - h.min(), dtype=np.float64), cell, 0.0, spec["tile"], {})


def route_of(spec: dict, route_m: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Start and goal (metres): a straight line through the patch centre at the spec's heading."""
    c = spec["patch_m"] / 2.0
    dx, dy = math.cos(spec["heading"]) * route_m / 2.0, math.sin(spec["heading"]) * route_m / 2.0
    return (c - dx, c - dy), (c + dx, c + dy)


def run_trial(spec: dict, route_m: float, dem_dir: str | None) -> dict:
    """Worker: build the patch, drive it, and compute its (config-independent) route features."""
    from mission.calibration import route_features
    from sim.trials import drive_patch

    patch = build_patch(spec, dem_dir)
    start, goal = route_of(spec, route_m)
    rng = np.random.default_rng(
        [spec["seed"], list(TILES).index(spec["tile"]) + 1 if spec["kind"] == "dem" else 0, spec["index"], 11]
    )
    t0 = time.perf_counter()
    res = drive_patch(patch, rng=rng, start=start, goal=goal)
    wall = time.perf_counter() - t0
    feats = route_features(patch.height, patch.cell_size, start, goal)
    return {
        "spec": spec,
        "route_m": route_m,
        "result": res.to_dict(),
        "wall_s": wall,
        "route_slope_deg": feats.slope_deg.tolist(),
        "route_roughness_m": feats.roughness_m.tolist(),
        "patch_max_slope_deg": float(np.nanmax(_slope(patch))),
    }


def _slope(patch) -> np.ndarray:
    from mission.features import slope_map_deg

    return slope_map_deg(patch.height, patch.cell_size)


# ----------------------------------------------------------------------------------------------
# running with a cache


def load_cache(path: Path) -> dict[str, dict]:
    """Cached trial rows by key (a truncated last line, from a killed run, is ignored)."""
    out: dict[str, dict] = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            out[spec_key(row["spec"], row["route_m"])] = row
    return out


def run_all(specs: list[dict], route_m: float, dem_dir: str | None, cache: Path, workers: int) -> list[dict]:
    """Every trial, from the cache where possible; new rows are appended to the cache as they finish."""
    from tqdm import tqdm

    have = load_cache(cache)
    todo = [s for s in specs if spec_key(s, route_m) not in have]
    print(f"{len(specs)} trials: {len(specs) - len(todo)} cached, {len(todo)} to drive", file=sys.stderr)
    if todo:
        cache.parent.mkdir(parents=True, exist_ok=True)
        with open(cache, "a") as fh, tqdm(total=len(todo), desc="trials", file=sys.stderr) as bar:
            if workers <= 1:
                for s in todo:
                    row = run_trial(s, route_m, dem_dir)
                    have[spec_key(s, route_m)] = row
                    fh.write(json.dumps(row) + "\n")
                    fh.flush()
                    bar.update()
            else:
                with ProcessPoolExecutor(max_workers=workers) as pool:
                    futs = [pool.submit(run_trial, s, route_m, dem_dir) for s in todo]
                    for fut in as_completed(futs):
                        row = fut.result()
                        have[spec_key(row["spec"], route_m)] = row
                        fh.write(json.dumps(row) + "\n")
                        fh.flush()
                        bar.update()
    return [have[spec_key(s, route_m)] for s in specs]


# ----------------------------------------------------------------------------------------------
# analysis


def _feats(rows: list[dict]) -> list:
    from mission.calibration import RouteFeatures

    return [RouteFeatures(np.array(r["route_slope_deg"]), np.array(r["route_roughness_m"])) for r in rows]


def evaluate(cfg, rows: list[dict], how: str, threshold: float | None = None) -> dict:
    """AUC of ``cfg``'s route score on ``rows``; with a threshold, the confusion there too."""
    from mission.calibration import confusion, roc_auc, route_scores

    labels = np.array([r["result"]["outcome"] == "success" for r in rows])
    scores = route_scores(cfg, _feats(rows), how)
    out = {"n": len(rows), "successes": int(labels.sum()), "auc": roc_auc(scores, labels)}
    if threshold is not None:
        out["confusion"] = confusion(scores, labels, threshold).to_dict()
    return out


def per_tile(rows: list[dict], before, after, how: str, thr_before: float, thr_after: float) -> list[dict]:
    """The docs table: per tile trials, outcomes, AUC before/after, confusion at the thresholds."""
    table = []
    for tile in dict.fromkeys(r["spec"]["tile"] for r in rows):
        sub = [r for r in rows if r["spec"]["tile"] == tile]
        outs = [r["result"]["outcome"] for r in sub]
        e_b = evaluate(before, sub, how, thr_before)
        e_a = evaluate(after, sub, how, thr_after)
        table.append(
            {
                "tile": tile,
                "held_out": "all" if tile in HELD_OUT_TILES else ("1/3" if tile == "procedural" else "none"),
                "trials": len(sub),
                **{
                    o: outs.count(o)
                    for o in ("success", "tipover", "stuck", "off_patch", "timeout", "diverged")
                },
                "auc_before": e_b["auc"],
                "auc_after": e_a["auc"],
                "confusion_after": e_a["confusion"],
            }
        )
    return table


def plot_roc(curves: dict[str, tuple], path: Path) -> None:
    """ROC curves (label -> (fpr, tpr, auc))."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 5))
    for label, (fpr, tpr, auc) in curves.items():
        ax.plot(fpr, tpr, lw=2, label=f"{label} (AUC {auc:.3f})")
    ax.plot([0, 1], [0, 1], "k:", lw=1)
    ax.set_xlabel("false-positive rate (failures scored traversable)")
    ax.set_ylabel("true-positive rate (successes scored traversable)")
    ax.set_title("route tau vs physics outcome (held-out patches)")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_tau_vs_outcome(rows: list[dict], scores: np.ndarray, threshold: float, path: Path) -> None:
    """Route tau against the steepest route cell, coloured by outcome; the threshold as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"success": "tab:green", "tipover": "tab:red", "stuck": "tab:orange",
               "off_patch": "tab:purple", "timeout": "tab:brown", "diverged": "k"}  # fmt: skip
    fig, ax = plt.subplots(figsize=(7, 4.2))
    slope = np.array([max(r["route_slope_deg"]) for r in rows])
    outs = [r["result"]["outcome"] for r in rows]
    for o, c in colours.items():
        m = np.array([x == o for x in outs])
        if m.any():
            mk = "o" if o == "success" else "x"
            ax.scatter(slope[m], scores[m], s=14, c=c, marker=mk, label=f"{o} ({int(m.sum())})", alpha=0.8)
    ax.axhline(threshold, color="k", ls="--", lw=1, label=f"threshold {threshold:.3f}")
    ax.set_xlabel("steepest route cell, slope feature (deg)")
    ax.set_ylabel("tau, min along the route (tuned defaults)")
    ax.legend(fontsize=7, loc="upper right", ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_csv(rows: list[dict], scores: dict[str, np.ndarray], path: Path) -> None:
    """One row per trial: spec, outcome, metrics, and tau scores."""
    keys = ["tile", "index", "kind", "cell", "heading", "slope_deg", "relief_m", "rough", "u", "v"]
    res_keys = ["outcome", "time_s", "route_m", "progress_m", "distance_m", "energy_j",
                "max_roll_deg", "max_pitch_deg", "max_tilt_deg", "detail"]  # fmt: skip
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*keys, "held_out", *res_keys, "route_max_slope_deg", "route_max_rough_m", *scores])
        for i, r in enumerate(rows):
            s = r["spec"]
            w.writerow(
                [s.get(k, "") for k in keys]
                + [held_out(s)]
                + [r["result"][k] for k in res_keys]
                + [max(r["route_slope_deg"]), max(r["route_roughness_m"])]
                + [f"{scores[k][i]:.4f}" for k in scores]
            )


def main(argv: list[str] | None = None) -> int:
    """Entry point (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--out", type=Path, default=REPO / "out" / "calibration", help="output folder (and trial cache)"
    )
    p.add_argument("--img-dir", type=Path, default=None, help="also write the two figures here (docs/img)")
    p.add_argument("--dem-dir", type=Path, default=SHARED / "dem", help="folder of the real DEM tiles")
    p.add_argument("--n-procedural", type=int, default=360, help="procedural patches")
    p.add_argument("--n-per-tile", type=int, default=50, help="crops per real tile")
    p.add_argument("--patch-m", type=float, default=12.0, help="patch side, metres")
    p.add_argument("--route-m", type=float, default=8.0, help="route length, metres")
    p.add_argument("--workers", type=int, default=2, help="process pool size")
    p.add_argument("--seed", type=int, default=0, help="seed of the patch draws and the tuning search")
    p.add_argument("--how", choices=("min", "mean"), default="min", help="route aggregate used for tuning")
    p.add_argument("--n-random", type=int, default=600, help="random candidates of the tuning search")
    p.add_argument("--no-tune", action="store_true", help="evaluate only")
    args = p.parse_args(argv)

    from mission.calibration import (
        best_threshold,
        breaks_of,
        config_from_breaks,
        roc_auc,
        roc_curve,
        route_scores,
        tune,
    )
    from mission.fuzzy_config import FuzzyConfig

    if args.dem_dir.is_dir():
        tiles = [t for t in TILES if (args.dem_dir / TILES[t][0]).is_file()]
        dem_dir: str | None = str(args.dem_dir)
    else:
        tiles, dem_dir = [], None
    if not tiles:
        print(f"no DEM folder at {args.dem_dir}: running on procedural patches only", file=sys.stderr)
    specs = make_specs(args.seed, args.n_procedural, args.n_per_tile, tiles, args.patch_m)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = run_all(specs, args.route_m, dem_dir, args.out / "trials.jsonl", args.workers)
    trials_s = time.perf_counter() - t0

    tune_rows = [r for r in rows if not held_out(r["spec"])]
    hold_rows = [r for r in rows if held_out(r["spec"])]
    before = config_from_breaks(PLACEHOLDER_BREAKS)
    current = FuzzyConfig()

    def labels(rs: list[dict]) -> np.ndarray:
        return np.array([r["result"]["outcome"] == "success" for r in rs])

    summary: dict = {
        "command": "python -m scripts.calibrate_traversability " + " ".join(argv or sys.argv[1:]),
        "tiles": tiles,
        "split": {
            "held_out_tiles": list(HELD_OUT_TILES),
            "held_out_procedural": f"index % {HELD_OUT_EVERY} == 0",
            "tuning": len(tune_rows),
            "held_out": len(hold_rows),
        },
        "trials_wall_s": trials_s,
        "sim_s": float(sum(r["result"]["time_s"] for r in rows)),
        "drive_wall_s": float(sum(r["wall_s"] for r in rows)),
    }
    thr_before = best_threshold(route_scores(before, _feats(tune_rows), args.how), labels(tune_rows))
    configs = {"placeholder": before, "current_defaults": current}
    one_class = len(set(labels(tune_rows).tolist())) < 2
    if one_class and not args.no_tune:
        print("the tuning split has only one outcome class: tuning skipped", file=sys.stderr)
    if not args.no_tune and not one_class:
        from tqdm import tqdm

        with tqdm(total=None, desc="tuning candidates", file=sys.stderr) as bar:
            res = tune(
                _feats(tune_rows), labels(tune_rows), rng=np.random.default_rng(args.seed),
                base=before, how=args.how, n_random=args.n_random, progress=bar.update,
            )  # fmt: skip
        configs["tuned"] = res.config
        summary["tuned_breaks"] = dict(zip(
            ("slope_flat_end", "slope_sloped_start", "slope_sloped_end", "slope_steep_start",
             "rough_flat_end", "rough_medium_start", "rough_medium_end", "rough_rough_start"),
            (round(float(b), 4) for b in res.breaks), strict=True))  # fmt: skip
        summary["tuning_candidates"] = res.evaluated
        (args.out / "tuned_fuzzy_config.json").write_text(json.dumps(res.config.to_dict(), indent=2))
    after = configs.get("tuned", current)
    thr_after = best_threshold(route_scores(after, _feats(tune_rows), args.how), labels(tune_rows))
    summary["results"] = {}
    for name, cfg in configs.items():
        thr = best_threshold(route_scores(cfg, _feats(tune_rows), args.how), labels(tune_rows))
        summary["results"][name] = {
            how: {
                "threshold_from_tuning": thr if how == args.how else None,
                "tuning": evaluate(cfg, tune_rows, how, thr if how == args.how else None),
                "held_out": evaluate(cfg, hold_rows, how, thr if how == args.how else None),
                "all": evaluate(cfg, rows, how),
            }
            for how in ("min", "mean")
        }
    summary["per_tile"] = per_tile(rows, before, after, args.how, thr_before, thr_after)
    energy = {}
    for o in ("success", "tipover", "stuck", "off_patch", "timeout"):
        e = [r["result"]["energy_j"] / max(r["result"]["distance_m"], 1e-3) for r in rows
             if r["result"]["outcome"] == o and r["result"]["distance_m"] > 0.5]  # fmt: skip
        if e:
            energy[o] = {"n": len(e), "median_j_per_m": float(np.median(e))}
    summary["energy_per_metre"] = energy
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))

    scores = {
        f"tau_{n}_{h}": route_scores(c, _feats(rows), h) for n, c in configs.items() for h in ("min", "mean")
    }
    write_csv(rows, scores, args.out / "trials.csv")
    curves = {}
    shown = {"placeholder": before, "defaults" if "tuned" not in configs else "tuned": after}
    if "tuned" in configs and not np.allclose(breaks_of(current), breaks_of(after)):
        shown["current defaults"] = current
    for name, cfg in shown.items():
        for how in dict.fromkeys((args.how, "mean")):
            s = route_scores(cfg, _feats(hold_rows), how)
            fpr, tpr, _ = roc_curve(s, labels(hold_rows))
            curves[f"{name}, {how} tau, held out"] = (fpr, tpr, roc_auc(s, labels(hold_rows)))
    img_dirs = [args.out] + ([args.img_dir] if args.img_dir else [])
    for d in img_dirs:
        d.mkdir(parents=True, exist_ok=True)
        plot_roc(curves, d / "calib_roc.png")
        plot_tau_vs_outcome(rows, route_scores(after, _feats(rows), args.how), thr_after,
                            d / "calib_tau_vs_outcome.png")  # fmt: skip

    outs = [r["result"]["outcome"] for r in rows]
    print(f"trials: {len(rows)} ({', '.join(f'{o} {outs.count(o)}' for o in dict.fromkeys(outs))})")
    for name in configs:
        r = summary["results"][name][args.how]
        print(
            f"{name:>17}: AUC tuning {r['tuning']['auc']:.3f}, held out {r['held_out']['auc']:.3f} "
            f"(mean-aggregate held out {summary['results'][name]['mean']['held_out']['auc']:.3f}); "
            f"threshold {r['threshold_from_tuning']:.3f}, held-out confusion {r['held_out']['confusion']}"
        )
    print(
        f"wrote {args.out}/summary.json, trials.csv"
        + (", tuned_fuzzy_config.json" if "tuned" in configs else "")
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
