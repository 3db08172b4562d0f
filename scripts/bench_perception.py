"""Perception benchmark: fuzzy fast path vs scikit-fuzzy, GA step time, GA Pareto front and walks.

``python -m scripts.bench_perception [--out DIR] [--ref-grid N] [--pairs N]`` writes
``DIR/bench_perception.json`` (default DIR: bench_out/) and, with ``--figures``, the docs figures
``docs/img/ga_pareto.png`` and ``docs/img/ga_walk.png``. Times are wall-clock seconds on this machine;
speed is reported as ratios to the scikit-fuzzy reference measured in the same run.

Sections (each a function returning a dict): :func:`bench_fuzzy`, :func:`bench_ga_step`,
:func:`ga_pareto`, :func:`bench_walks`, :func:`bench_lidar` (LiDAR rays/s of MuJoCo's ray cast against
the fast terrain path, ratios in the same run; docs/lidar.md). ``--only SECTION`` runs a subset.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from models.data_paths import shared_data_root

REPO = Path(__file__).resolve().parents[1]
SHARED = shared_data_root(REPO.parent / "shared" / "data")
DEM = SHARED / "dem" / "opentopography_RGR-pdal-topo" / "demsd2011.tif"


def bench_fuzzy(ref_grid: int = 40, map_size: int = 1024, seed: int = 0) -> dict:
    """Reference time per evaluation, fast/exact map times and max errors against the reference."""
    from mission.fuzzy import FuzzyModel, build_table

    model = FuzzyModel()
    cfg = model.config
    t0 = time.perf_counter()
    build_table(cfg)
    build_s = time.perf_counter() - t0
    s = np.linspace(0.0, cfg.slope.cap * 1.2, ref_grid)
    r = np.linspace(0.0, cfg.roughness.cap * 1.2, ref_grid)
    ss, rr = np.meshgrid(s, r, indexing="ij")
    model.tau_reference(1.0, 0.01)  # build the skfuzzy system outside the timing
    t0 = time.perf_counter()
    ref = np.array([model.tau_reference(a, b) for a, b in zip(ss.ravel(), rr.ravel(), strict=True)])
    ref_per_eval = (time.perf_counter() - t0) / ref.size
    fast_grid = model.tau(ss, rr).ravel()
    exact_grid = model.tau_exact(ss, rr).ravel()
    rng = np.random.default_rng(seed)
    hs = rng.uniform(0.0, 40.0, (map_size, map_size))
    hr = rng.uniform(0.0, 0.4, (map_size, map_size))
    model.tau(hs[:8], hr[:8])
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        fast_map = model.tau(hs, hr)
        times.append(time.perf_counter() - t0)
    fast_s = min(times)
    n_ex = 200_000
    t0 = time.perf_counter()
    exact = model.tau_exact(hs.ravel()[:n_ex], hr.ravel()[:n_ex])
    exact_per_eval = (time.perf_counter() - t0) / n_ex
    return {
        "reference_grid": [ref_grid, ref_grid],
        "reference_s_per_eval": ref_per_eval,
        "reference_map_s_estimate": ref_per_eval * map_size * map_size,
        "table_build_s": build_s,
        "table_shape": list(build_table(cfg).values.shape),
        "fast_map_s": fast_s,
        "map_size": [map_size, map_size],
        "fast_s_per_eval": fast_s / hs.size,
        "exact_s_per_eval": exact_per_eval,
        "speedup_fast_vs_reference": ref_per_eval * hs.size / fast_s,
        "max_err_fast_vs_reference_grid": float(np.max(np.abs(fast_grid - ref))),
        "max_err_exact_vs_reference_grid": float(np.max(np.abs(exact_grid - ref))),
        "max_err_fast_vs_exact_random": float(np.max(np.abs(fast_map.ravel()[:n_ex] - exact))),
        "random_points": n_ex,
        "goal_map_s": 0.1,
        "goal_err": 1e-3,
    }


def bench_ga_step(runs: int = 50, seed: int = 0) -> dict:
    """GA time, generations and evaluations per local-planning step on the thesis's one-step example."""
    from mission.ga import GAConfig, run_ga, thesis_example

    rng = np.random.default_rng(seed)
    cfg = GAConfig()
    times, gens, evals, gaps, xs = [], [], [], [], []
    r, th = np.meshgrid(np.linspace(0.5, 1, 256), np.linspace(0, 2 * np.pi, 1024))
    grid = np.stack([r.ravel(), th.ravel()], axis=1)
    for _ in range(runs):
        prob = thesis_example(rng)
        t0 = time.perf_counter()
        res = run_ga(prob, cfg, rng)
        times.append(time.perf_counter() - t0)
        gens.append(res.generations)
        evals.append(res.evaluations)
        gaps.append(res.value - float(prob(grid).min()))
        xs.append(res.x)
    return {
        "runs": runs,
        "step_s_mean": float(np.mean(times)),
        "step_s_p95": float(np.percentile(times, 95)),
        "generations_mean": float(np.mean(gens)),
        "evaluations_mean": float(np.mean(evals)),
        "gap_to_grid_optimum_mean": float(np.mean(gaps)),
        "gap_to_grid_optimum_max": float(np.max(gaps)),
        "share_within_0.01_of_optimum": float(np.mean(np.array(gaps) <= 0.01)),
        "r_mean_m": float(np.mean([x[0] for x in xs])),
    }


def ga_pareto(seed: int = 0, n_weights: int = 21, figure: Path | None = None) -> dict:
    """Sweep a1 in [0, 1] (a2 = 1 - a1) on one seeded one-step example: the Pareto front of Fig. 3.8."""
    from mission.ga import GAConfig, run_ga, thesis_example

    base = thesis_example(np.random.default_rng(seed))
    cfg = GAConfig()
    pts = []
    for a1 in np.linspace(0.0, 1.0, n_weights):
        prob = type(base)(**{**base.__dict__, "weights": (float(a1), float(1.0 - a1))})
        best = None
        for k in range(5):  # best of 5 GA runs per weight, as a GA is not exact
            res = run_ga(prob, cfg, np.random.default_rng(1000 * seed + k))
            if best is None or res.value < best.value:
                best = res
        phi1, phi2 = base.objectives(np.array([best.x]))
        pts.append({"a1": float(a1), "x": list(best.x), "phi1": float(phi1[0]), "phi2": float(phi2[0])})
    half = next(p for p in pts if abs(p["a1"] - 0.5) < 1e-9)
    if figure is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.5, 4))
        p1 = [p["phi1"] for p in pts]
        p2 = [p["phi2"] for p in pts]
        sc = ax.scatter(p1, p2, c=[p["a1"] for p in pts], cmap="viridis", zorder=3)
        ax.plot(p1, p2, "k-", lw=0.6, alpha=0.5)
        ax.scatter(
            [half["phi1"]],
            [half["phi2"]],
            s=120,
            facecolors="none",
            edgecolors="r",
            label="a = [0.5, 0.5]",
            zorder=4,
        )
        ax.set_xlabel("phi1 = 1 - tau_s (risk)")
        ax.set_ylabel("phi2 = |P_i - P_p|^2 (m^2)")
        ax.set_title("GA one-step example: weighted-sum front")
        fig.colorbar(sc, ax=ax, label="a1 (a2 = 1 - a1)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        figure.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(figure, dpi=120)
        plt.close(fig)
    return {"seed": seed, "points": pts, "a_half": half}


def _tile(size: int = 100):
    """A size x size crop of a real 1 m DEM when present, else a seeded procedural tile."""
    from models.terrain import procedural

    if DEM.is_file():
        try:
            from models.dem import load_dem

            t = load_dem(DEM)
            r0, c0 = (t.shape[0] - size) // 2, (t.shape[1] - size) // 2
            return t.crop(r0, c0, size, size), f"{DEM.name} crop [{r0}:{r0 + size}, {c0}:{c0 + size}]"
        except ImportError:
            pass
    return procedural(size, size, 1.0, rng=np.random.default_rng(7), relief_m=15.0), "procedural"


def bench_walks(pairs: int = 50, seed: int = 0, planner: str = "astar", figure: Path | None = None) -> dict:
    """GA walks over ``pairs`` seeded start/goal pairs on a 100 x 100 DEM crop: success and steps."""
    from mission.ga_walk import WalkConfig, astar_planner, estimator_planner, walk
    from mission.traversability import tau_maps

    tile, name = _tile()
    rng = np.random.default_rng(seed)
    maps = tau_maps(tile.height, tile.cell_size)
    ok = maps.tau >= 0.3
    free = np.argwhere(ok)
    results = []
    cfg = WalkConfig()
    t_all = time.perf_counter()
    keep = None
    for i in range(pairs):
        while True:
            a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
            if math.dist(a, b) >= 30:
                break
        start = ((a[1] + 0.5) * tile.cell_size, (a[0] + 0.5) * tile.cell_size)
        goal = ((b[1] + 0.5) * tile.cell_size, (b[0] + 0.5) * tile.cell_size)
        plan = (
            astar_planner(tile.cell_size)
            if planner == "astar"
            else estimator_planner(tile.cell_size, planner=planner, budget_s=0.05, seed=seed + i)
        )
        res = walk(tile.height, tile.cell_size, start, goal, planner=plan, rng=rng, config=cfg)
        results.append(res)
        if keep is None and res.reached and res.replans > 0:
            keep = (start, goal, res)
    wall = time.perf_counter() - t_all
    reached = [r for r in results if r.reached]
    reasons: dict[str, int] = {}
    for r in results:
        reasons[r.reason] = reasons.get(r.reason, 0) + 1
    if figure is not None and results:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        start, goal, res = keep if keep is not None else (None, None, results[0])
        tr = np.array(res.trajectory)
        fig, ax = plt.subplots(figsize=(5.5, 5))
        ext = [0, tile.extent_m[0], 0, tile.extent_m[1]]
        im = ax.imshow(maps.tau, origin="lower", extent=ext, cmap="RdYlGn", vmin=0, vmax=1)
        ax.plot(tr[:, 0], tr[:, 1], "b-", lw=1.5, label=f"GA walk ({res.steps} steps, {res.replans} replans)")
        ax.plot(tr[0, 0], tr[0, 1], "ko", label="start")
        ax.plot(tr[-1, 0], tr[-1, 1], "k*", ms=12, label="end")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"GA local planner on {name.split(' ')[0]}")
        fig.colorbar(im, ax=ax, label="tau")
        ax.legend(fontsize=7, loc="upper left")
        fig.tight_layout()
        figure.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(figure, dpi=120)
        plt.close(fig)
    steps = [r.steps for r in reached]
    total_steps = sum(r.steps for r in results)
    return {
        "tile": name,
        "planner": planner,
        "pairs": pairs,
        "success_rate": len(reached) / pairs,
        "steps_mean_success": float(np.mean(steps)) if steps else None,
        "steps_median_success": float(np.median(steps)) if steps else None,
        "replans_mean": float(np.mean([r.replans for r in results])),
        "marked_cells_mean": float(np.mean([r.marked_cells for r in results])),
        "reasons": reasons,
        "ga_s_per_step": sum(r.ga_time_s for r in results) / max(total_steps, 1),
        "wall_s": wall,
    }


def _lidar_terrain(size: int):
    """A size x size tile of 1 m cells: the built-in real DEM crop, or procedural when it is missing."""
    from models.dem import terrain_from_source
    from models.errors import MpsError

    try:
        return terrain_from_source(
            "builtin", cell_size=1.0, size=(size, size), offset=(72.0, 72.0)
        ), "builtin"
    except MpsError:  # the built-in DEM is fetched at setup: fall back, and say so in the name
        from models.terrain import procedural

        return procedural(size, size, 1.0, rng=np.random.default_rng(7), relief_m=15.0), "procedural"


def bench_lidar(size: int = 256, repeats: int = 3, tiles: tuple[int, ...] = (16, 8)) -> dict:
    """LiDAR rays/s: MuJoCo's mj_multiRay (one hfield geom, tiled geoms) against the fast terrain path.

    One UGV in the middle of a size x size real DEM crop; patterns ``vlp16`` (16 x 1800, 100 m) and
    ``light`` (16 x 360, 30 m), noise off. Each figure is the best of ``repeats`` scans (the fast path's
    first call, which compiles, is left out); ``vs_mujoco_single`` is the speed ratio to MuJoCo on one
    hfield geom measured in this run, and ``vlp16_core_share`` the share of one core a VLP-16 at 10 Hz
    costs (288k rays per second of sim) on that path. Times are this process's CPU seconds
    (``time.process_time``; both paths are single-threaded), so other jobs on the machine inflate them
    less than wall time. Fast and reference scans are compared too (same hits, max range difference).
    """
    from models.scene import RobotPlacement, SceneOptions
    from sim.lidar import Lidar, lidar_preset
    from sim.world import World

    terrain, name = _lidar_terrain(size)
    out: dict = {"terrain": f"{name} {size}x{size} cells of 1 m", "paths": {}}
    ref_rate: dict[str, float] = {}
    robot = [RobotPlacement("ugv1", "ugv", size / 2, size / 2)]
    layouts = [("single", None), *[(f"tiles{t}", t) for t in tiles]]
    for layout, tc in layouts:
        world = World.build(terrain, robot, options=SceneOptions(tile_cells=tc))
        for _ in range(10):
            world.step_control()
        for preset in ("vlp16", "light"):
            cfg = replace(lidar_preset(preset), noise_m=0.0)
            scans = {}
            for backend in ("mujoco", "fast"):
                lid = Lidar(world, "ugv1", cfg, backend=backend)
                if backend == "fast":
                    lid.scan()  # compile / warm up
                best = math.inf
                reps = 1 if (backend == "mujoco" and tc is None and preset == "vlp16") else repeats
                for _ in range(reps):
                    t0 = time.process_time()
                    scans[backend] = lid.scan()
                    best = min(best, time.process_time() - t0)
                rate = cfg.rays / best
                key = f"{backend}_{layout}"
                if key == "mujoco_single":
                    ref_rate[preset] = rate
                needed = cfg.rays * cfg.rate_hz
                out["paths"].setdefault(key, {})[preset] = {
                    "rays": cfg.rays,
                    "scan_s": best,
                    "rays_per_s": rate,
                    "vs_mujoco_single": rate / ref_rate[preset],
                    "core_share_at_rate": needed / rate,
                }
            a, b = scans["mujoco"], scans["fast"]
            out["paths"][f"fast_{layout}"][preset]["same_hits_as_mujoco"] = bool(np.array_equal(a.hit, b.hit))
            out["paths"][f"fast_{layout}"][preset]["max_range_diff_m"] = float(
                np.nanmax(np.abs(a.ranges - b.ranges)) if a.n_hits else 0.0
            )
    out["vlp16_rays_per_s_needed"] = 16 * 1800 * 10
    out["goal_core_share"] = 0.1
    best_fast = max(v["vlp16"]["rays_per_s"] for k, v in out["paths"].items() if k.startswith("fast"))
    out["vlp16_core_share_fast_single"] = out["paths"]["fast_single"]["vlp16"]["core_share_at_rate"]
    out["best_fast_rays_per_s"] = best_fast
    return out


def main(argv: list[str] | None = None) -> int:
    """Run every section and write the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "bench_out")
    ap.add_argument("--ref-grid", type=int, default=40, help="reference grid side (N x N skfuzzy calls)")
    ap.add_argument("--pairs", type=int, default=50)
    ap.add_argument("--planner", default="astar", help="path estimator of the walks: astar | rrtstar | prm")
    ap.add_argument("--figures", action="store_true", help="write docs/img/ga_pareto.png and ga_walk.png")
    ap.add_argument(
        "--only",
        choices=["fuzzy", "ga_step", "ga_pareto", "ga_walks", "lidar"],
        action="append",
        help="run only these sections (repeatable); default all",
    )
    args = ap.parse_args(argv)
    img = REPO / "docs" / "img"
    sections = {
        "fuzzy": lambda: bench_fuzzy(ref_grid=args.ref_grid),
        "ga_step": bench_ga_step,
        "ga_pareto": lambda: ga_pareto(figure=img / "ga_pareto.png" if args.figures else None),
        "ga_walks": lambda: bench_walks(
            pairs=args.pairs, planner=args.planner, figure=img / "ga_walk.png" if args.figures else None
        ),
        "lidar": bench_lidar,
    }
    out = {k: fn() for k, fn in sections.items() if not args.only or k in args.only}
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench_perception.json"
    path.write_text(json.dumps(out, indent=2))
    print(json.dumps({k: v for k, v in out.items() if k != "ga_pareto"}, indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
