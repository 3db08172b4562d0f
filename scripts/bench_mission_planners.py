"""Benchmarks of the grid planners and the bid estimators (issue 3, "Speed"); writes JSON.

``bench_astar()``: our A* on 100/256/1024 grids with 20 % random obstacles against networkx's A*
and the C++ package pyastar2d in the same run (time ratios; pyastar2d's diagonal moves cost the
same as straight ones, so its paths are not octile-optimal: we report its octile length too), plus
every row of every MovingAI ``.scen`` file in ../shared/data/movingai checked against its
published optimal length.

``bench_estimators()``: RRT*, PRM (OMPL) and the exact Dijkstra estimator on seeded 100x100 empty /
simple / complex maps (mission.maps): time to the first solution, total time per query, success
within the budget, and length over the A* optimum, against the thesis's Table 2.1.

Run: ``.venv/bin/python -m scripts.bench_mission_planners --out bench_planners.json``. pyastar2d
is optional (``pip install pyastar2d``; it belongs in a ``bench`` extra); without it that baseline
is reported as missing. Timings are wall-clock on whatever machine runs this: compare the ratios,
which are measured side by side in one process.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from models.data_paths import shared_data_root

REPO = Path(__file__).resolve().parents[1]

from mission.astar import astar, dijkstra_lengths, path_length_cells  # noqa: E402
from mission.grid import Grid  # noqa: E402
from mission.maps import free_pair, make_map, random_obstacles  # noqa: E402
from mission.movingai import load_map, load_scen  # noqa: E402
from mission.sampling import SamplingConfig, estimate_path  # noqa: E402

#: Thesis Table 2.1: average computation time (s) per agent on 100x100 maps.
TABLE_2_1 = {
    "rrtstar": {"empty": 0.0099, "simple": 0.0241, "complex": 0.0544},
    "prm": {"empty": 0.1751, "simple": 0.1895, "complex": 0.1995},
}
SHARED = shared_data_root(REPO.parent / "shared" / "data")


def _stats(values) -> dict:
    a = np.asarray(list(values), dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "mean": float(a.mean()),
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
    }


def nx_grid_graph(blocked: np.ndarray, cost: np.ndarray | None = None):
    """The 8-connected grid as a networkx graph: octile edge lengths, no corner cutting.

    With ``cost``, an edge weighs its length times the mean cost of its two cells (as mission.astar).
    The reference for A* in this benchmark and in tests/test_astar.py.
    """
    import networkx as nx

    g = nx.Graph()
    rows, cols = blocked.shape
    sq2 = math.sqrt(2.0)
    for r in range(rows):
        for c in range(cols):
            if blocked[r, c]:
                continue
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                nr, nc = r + dr, c + dc
                if not (0 <= nr < rows and 0 <= nc < cols) or blocked[nr, nc]:
                    continue
                if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                    continue
                w = sq2 if dr and dc else 1.0
                if cost is not None:
                    w *= 0.5 * (cost[r, c] + cost[nr, nc])
                g.add_edge((r, c), (nr, nc), weight=w)
    return g


def _octile(a, b) -> float:
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    return max(dr, dc) + (math.sqrt(2.0) - 1.0) * min(dr, dc)


def _pyastar2d():
    try:
        import pyastar2d
    except ImportError:
        return None
    return pyastar2d


def bench_astar(
    sizes=(100, 256, 1024), queries: int = 5, seed: int = 0, networkx_max: int = 256, movingai: bool = True
) -> dict:
    """A* against networkx and pyastar2d on random 20 % obstacle grids, and the MovingAI check."""
    import networkx as nx

    rng = np.random.default_rng(seed)
    pa = _pyastar2d()
    out: dict = {"fraction_blocked": 0.2, "queries": queries, "grids": {}}
    astar(np.zeros((4, 4), bool), (0, 0), (3, 3))  # compile / load the numba code outside the timings
    for n in sizes:
        blocked = random_obstacles(rng, (n, n), 0.2)
        pairs = [free_pair(rng, blocked, dijkstra_lengths, min_separation=0.5 * n) for _ in range(queries)]
        ours, nxt, pyt, ours_len, nx_len, py_len, py_oct = [], [], [], [], [], [], []
        weights = np.where(blocked, np.inf, 1.0).astype(np.float32)
        graph = nx_grid_graph(blocked) if n <= networkx_max else None

        def octile_h(a, b):
            return _octile(a, b)

        if pa is not None:
            pa.astar_path(weights, pairs[0][0], pairs[0][1], allow_diagonal=True)
        for s, g in pairs:
            t = time.perf_counter()
            p = astar(blocked, s, g)
            ours.append(time.perf_counter() - t)
            ours_len.append(p.length)
            if graph is not None:
                t = time.perf_counter()
                q = nx.astar_path(graph, s, g, heuristic=octile_h, weight="weight")
                nxt.append(time.perf_counter() - t)
                nx_len.append(path_length_cells(q))
            if pa is not None:
                t = time.perf_counter()
                q = pa.astar_path(weights, s, g, allow_diagonal=True)
                pyt.append(time.perf_counter() - t)
                py_len.append(float(len(q) - 1))
                py_oct.append(path_length_cells([tuple(int(v) for v in rc) for rc in q]))
        row: dict = {
            "ours_s": _stats(ours),
            "ours_length_cells": _stats(ours_len),
        }
        if nxt:
            row["networkx_s"] = _stats(nxt)
            row["networkx_over_ours"] = float(np.mean(nxt) / np.mean(ours))
            row["lengths_equal_networkx"] = bool(np.allclose(ours_len, nx_len, rtol=1e-9))
        else:
            row["networkx_s"] = f"skipped above {networkx_max}x{networkx_max} (graph build too slow)"
        if pyt:
            row["pyastar2d_s"] = _stats(pyt)
            row["ours_over_pyastar2d"] = float(np.mean(ours) / np.mean(pyt))
            row["pyastar2d_octile_over_ours"] = float(np.mean(np.array(py_oct) / np.array(ours_len)))
        else:
            row["pyastar2d_s"] = "not installed (pip install pyastar2d)"
        out["grids"][f"{n}x{n}"] = row
    if movingai:
        out["movingai"] = bench_movingai()
    return out


def bench_movingai(folder: Path | None = None) -> dict:
    """Every row of every .scen file: count, mismatches against column 9, max relative error, time."""
    folder = Path(folder) if folder is not None else SHARED / "movingai"
    if not folder.is_dir():
        return {"skipped": f"{folder} is absent"}
    files: dict = {}
    total = bad = 0
    worst = 0.0
    t_all = time.perf_counter()
    for scen in sorted(folder.glob("*.scen")):
        rows = load_scen(scen)
        if not rows:
            continue
        m = load_map(folder / rows[0].map_name.split("/")[-1])
        t = time.perf_counter()
        miss = 0
        for r in rows:
            p = astar(m.blocked, r.start, r.goal)
            err = math.inf if p is None else abs(p.length - r.optimal_length) / max(r.optimal_length, 1e-12)
            worst = max(worst, err)
            if err > 1e-4:
                miss += 1
        files[scen.name] = {"rows": len(rows), "mismatches": miss, "time_s": time.perf_counter() - t}
        total += len(rows)
        bad += miss
    return {
        "rows": total,
        "mismatches": bad,
        "max_relative_error": worst,
        "time_s": time.perf_counter() - t_all,
        "files": files,
    }


def bench_estimators(
    runs: int = 50,
    budget_s: float = 0.1,
    seed: int = 0,
    kinds=("empty", "simple", "complex"),
    config: SamplingConfig | None = None,
) -> dict:
    """RRT*, PRM and Dijkstra on seeded 100x100 maps against Table 2.1 (``runs`` queries per map kind).

    Each query draws a new map and a connected start/goal pair at least 30 cells apart. The sampling
    planners run with ``direct=False`` (no straight-segment shortcut) so that the planner itself is
    measured. ``first_solution_s`` is the planner's solve time to its first exact solution; ``total_s``
    the whole call (setup, refinement, simplification); ``length_over_astar`` is metres over the
    octile A* optimum (below 1 is possible: the sampled path is not tied to the 8 grid directions).
    """
    cfg = config if config is not None else SamplingConfig(direct=False)
    rng = np.random.default_rng(seed)
    out: dict = {
        "runs": runs,
        "budget_s": budget_s,
        "map": "100x100, 1 m cells",
        "config": cfg.__dict__,
        "table_2_1_s": TABLE_2_1,
        "maps": {},
    }
    warm = Grid.from_blocked(np.zeros((10, 10), bool))
    estimate_path(warm, (0.5, 0.5), (9.5, 9.5), budget_s=0.1, seed=0, config=cfg)
    for kind in kinds:
        problems = []
        for _ in range(runs):
            blocked = make_map(kind, rng)
            s, g = free_pair(rng, blocked, dijkstra_lengths, min_separation=30)
            problems.append((Grid.from_blocked(blocked), s, g, astar(blocked, s, g).length))
        row: dict = {"blocked_fraction": float(np.mean([p[0].blocked.mean() for p in problems]))}
        for planner in ("rrtstar", "prm"):
            first, total, ratio, solved = [], [], [], 0
            for k, (grid, s, g, opt) in enumerate(problems):
                e = estimate_path(
                    grid,
                    grid.center_of(*s),
                    grid.center_of(*g),
                    planner=planner,
                    budget_s=budget_s,
                    seed=seed * 1000 + k,
                    config=cfg,
                )
                total.append(e.time_s)
                if e.solved:
                    solved += 1
                    first.append(e.solve_s)
                    ratio.append(e.length_m / opt)
            thesis = TABLE_2_1[planner][kind]
            r = np.asarray(ratio)
            row[planner] = {
                "first_solution_s": _stats(first),
                "total_s": _stats(total),
                "solved_fraction": solved / runs,
                "length_over_astar": _stats(ratio),
                "within_15pct_fraction": float(np.mean(r <= 1.15)) if r.size else 0.0,
                "thesis_s": thesis,
                "speedup_first_solution": thesis / float(np.mean(first)) if first else 0.0,
                "speedup_total": thesis / float(np.mean(total)),
            }
        dij = []
        for grid, s, _g, _opt in problems:
            t = time.perf_counter()
            dijkstra_lengths(grid.blocked, s)  # one call gives this agent's distance to every task
            dij.append(time.perf_counter() - t)
        row["dijkstra"] = {
            "per_agent_s": _stats(dij),
            "length_over_astar": 1.0,
            "solved_fraction": 1.0,
            "speedup_vs_rrtstar_table": TABLE_2_1["rrtstar"][kind] / float(np.mean(dij)),
        }
        out["maps"][kind] = row
    return out


def main(argv=None) -> int:
    """Run both benchmarks and write one JSON file."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("bench_planners.json"), help="JSON file to write")
    ap.add_argument("--runs", type=int, default=50, help="estimator queries per map kind (thesis: 50)")
    ap.add_argument("--queries", type=int, default=5, help="A* queries per grid size")
    ap.add_argument("--budget-s", type=float, default=0.1, help="estimator time budget per query, s")
    ap.add_argument("--no-movingai", action="store_true", help="skip the all-rows MovingAI check")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = {
        "estimators": bench_estimators(runs=args.runs, budget_s=args.budget_s),
        "astar": bench_astar(queries=args.queries, movingai=not args.no_movingai),
    }
    res["wall_time_s"] = time.perf_counter() - t0
    args.out.write_text(json.dumps(res, indent=2, default=str))
    print(f"wrote {args.out} in {res['wall_time_s']:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
