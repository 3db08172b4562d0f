"""One benchmark JSON for the mission layer (issue 3, "Speed"), every figure beside its baseline.

Sections:

- ``astar``: H4's :func:`scripts.bench_mission_planners.bench_astar` (A* vs networkx/pyastar2d).
- ``estimators``: H4's :func:`scripts.bench_mission_planners.bench_estimators` (RRT*/PRM/dijkstra
  on 100x100 empty/simple/complex, against the thesis's Table 2.1).
- ``iaca`` and ``iaca_quality``: H5's :func:`scripts.bench_mission_iaca.bench_iaca` and
  :func:`scripts.bench_mission_iaca.bench_quality`.
- ``estimator_comparison`` (ours): the whole plan pipeline on examples/thesis_{empty,simple,
  complex}.toml with each UGV estimator: executed score, re-runs, estimator and total time; the
  exact ``dijkstra`` estimator is the baseline of the ratios; a second run with zeta = 0.05
  (``estimator_comparison_zeta_0.05``) shows what situation-assessment re-runs cost and buy.
- ``cbca`` (ours): 1,000 seeded instances (2-8 UGVs, 20x20..64x64; open, corridor, crossing,
  swap): executed conflicts (must be 0) against independent A* (its conflicts), added
  sum-of-costs and makespan, success rate per layout, replans, holds, time.

Run: ``.venv/bin/python -m scripts.bench_mission [--out out/bench_mission.json] [--quick]
[--only cbca,estimator_comparison]``. Takes a few minutes in full (``--quick``: seconds).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
import traceback
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

from mission.astar import astar  # noqa: E402
from mission.cbca_instances import LAYOUTS, make_instance  # noqa: E402
from mission.cbca_run import run_cbca  # noqa: E402
from mission.conflicts import executed_conflicts  # noqa: E402
from mission.names import UGV_ESTIMATORS  # noqa: E402
from mission.plan import plan_mission  # noqa: E402
from mission.plan_json import plan_to_json  # noqa: E402
from mission.scenario import load_scenario  # noqa: E402

EXAMPLES = REPO / "examples"
MAPS = ("empty", "simple", "complex")
ESTIMATORS = UGV_ESTIMATORS.names()


def _stats(xs) -> dict:
    xs = [float(x) for x in xs]
    if not xs:
        return {"n": 0}
    return {
        "n": len(xs),
        "mean": statistics.fmean(xs),
        "median": statistics.median(xs),
        "p95": float(np.percentile(xs, 95)),
        "min": min(xs),
        "max": max(xs),
    }


def bench_estimator_comparison(repeats: int = 3, zeta: float | None = None) -> dict:
    """The pipeline on the three 100x100 thesis maps with each estimator (dijkstra = baseline).

    ``zeta`` overrides the examples' ``sa_threshold`` (0.25) to show the re-runs it triggers.
    """
    out: dict = {"repeats": repeats, "zeta": zeta, "maps": {}}
    for name in MAPS:
        sc = load_scenario(EXAMPLES / f"thesis_{name}.toml")
        if zeta is not None:
            sc = replace(sc, allocation=replace(sc.allocation, sa_threshold=zeta))
        out["zeta"] = sc.allocation.sa_threshold
        plan_mission(sc, estimator="dijkstra")  # warm caches (numba, OMPL) outside the timings
        row = {}
        for est in ESTIMATORS:
            runs = []
            for _ in range(repeats):
                doc = plan_to_json(plan_mission(sc, estimator=est))
                runs.append(doc)
            row[est] = {
                "score": _stats(d["score"] for d in runs),
                "score_estimated": _stats(d["score_estimated"] for d in runs),
                "reruns": _stats(d["iaca"]["reruns"] for d in runs),
                "unassigned": _stats(len(d["unassigned"]) for d in runs),
                "estimator_time_s": _stats(d["estimator"]["time_s"] for d in runs),
                "estimator_legs": _stats(d["iaca"]["all_auctions"]["estimator_legs"] for d in runs),
                "unsolved_legs": _stats(d["estimator"]["unsolved"] for d in runs),
                "plan_wall_s": _stats(d["wall_time_s"] for d in runs),
                "final_budget_s": _stats(d["estimator"]["budget_s"] for d in runs),
            }
        base = row["dijkstra"]
        for est in ESTIMATORS:
            row[est]["score_over_dijkstra"] = row[est]["score"]["mean"] / base["score"]["mean"]
            row[est]["time_over_dijkstra"] = row[est]["plan_wall_s"]["mean"] / base["plan_wall_s"]["mean"]
        out["maps"][name] = row
    return out


def bench_cbca(count: int = 1000, seed: int = 2026, danger_radius: int = 3, window: int = 5) -> dict:
    """CBCA on ``count`` seeded instances against independent A* (no avoidance)."""
    rng = np.random.default_rng(seed)
    per: dict[str, dict[str, list]] = {
        k: {"ok": [], "soc_added": [], "makespan_ratio": [], "astar_conflicting": []} for k in LAYOUTS
    }
    totals = {
        "executed_conflicts": 0,
        "astar_conflicts": 0,
        "predicted_conflicts": 0,
        "replans": 0,
        "holds": 0,
        "promotions": 0,
    }
    soc_cbca = soc_astar = 0
    t_astar = t_cbca = 0.0
    agents = []
    for k in range(count):
        layout = LAYOUTS[k % len(LAYOUTS)]
        size = int(rng.integers(20, 65))
        n_agents = int(rng.integers(2, 9))
        agents.append(n_agents)
        inst = make_instance(rng, layout=layout, size=size, n_agents=n_agents)
        t0 = time.perf_counter()
        paths = [astar(inst.blocked, s, g).cells for s, g in zip(inst.starts, inst.goals, strict=True)]
        t1 = time.perf_counter()
        res = run_cbca(inst.blocked, paths, danger_radius=danger_radius, window=window)
        t2 = time.perf_counter()
        t_astar += t1 - t0
        t_cbca += t2 - t1
        independent = [tuple((r, c, t) for t, (r, c) in enumerate(p)) for p in paths]
        raw = executed_conflicts(independent)
        totals["astar_conflicts"] += len(raw)
        totals["executed_conflicts"] += len(executed_conflicts(res.timed_paths))
        totals["predicted_conflicts"] += res.conflicts
        totals["replans"] += res.replans
        totals["holds"] += res.holds
        totals["promotions"] += res.promotions
        d = per[layout]
        d["ok"].append(res.success)
        d["astar_conflicting"].append(bool(raw))
        if res.success:
            base_soc = sum(len(p) - 1 for p in paths)
            base_mk = max(len(p) - 1 for p in paths)
            soc_cbca += res.sum_of_costs
            soc_astar += base_soc
            d["soc_added"].append((res.sum_of_costs - base_soc) / max(base_soc, 1))
            d["makespan_ratio"].append(res.makespan / max(base_mk, 1))
    layouts = {
        k: {
            "instances": len(v["ok"]),
            "success_rate": float(np.mean(v["ok"])),
            "with_astar_conflicts": float(np.mean(v["astar_conflicting"])),
            "sum_of_costs_added_rel": _stats(v["soc_added"]),
            "makespan_over_astar": _stats(v["makespan_ratio"]),
        }
        for k, v in per.items()
    }
    ok = [x for v in per.values() for x in v["ok"]]
    return {
        "instances": count,
        "seed": seed,
        "danger_radius": danger_radius,
        "window": window,
        "agents": _stats(agents),
        "success_rate": float(np.mean(ok)),
        **totals,
        "sum_of_costs_added_rel_overall": (soc_cbca - soc_astar) / max(soc_astar, 1),
        "layouts": layouts,
        "time_s": {
            "independent_astar": t_astar,
            "cbca": t_cbca,
            "cbca_per_instance_ms": 1000 * t_cbca / count,
            "cbca_over_astar": t_cbca / max(t_astar, 1e-12),
        },
    }


def _h4():
    import scripts.bench_mission_planners as m

    return m


def _h5():
    import scripts.bench_mission_iaca as m

    return m


def sections(quick: bool) -> dict:
    """Every section by name -> a zero-argument callable."""
    return {
        "astar": lambda: _h4().bench_astar(
            **({"sizes": (100, 256), "queries": 2, "movingai": False} if quick else {})
        ),
        "estimators": lambda: _h4().bench_estimators(**({"runs": 5} if quick else {})),
        "iaca": lambda: _h5().bench_iaca(),
        "iaca_quality": lambda: _h5().bench_quality(**({"n_instances": 50} if quick else {})),
        "estimator_comparison": lambda: bench_estimator_comparison(1 if quick else 3),
        "estimator_comparison_zeta_0.05": lambda: bench_estimator_comparison(1 if quick else 3, zeta=0.05),
        "cbca": lambda: bench_cbca(100 if quick else 1000),
    }


def main(argv: list[str] | None = None) -> int:
    """Run the sections and write the JSON; a failing section records its error and the rest run."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "out" / "bench_mission.json")
    ap.add_argument("--quick", action="store_true", help="small counts, for a smoke run")
    ap.add_argument("--only", default="", help="comma-separated section names")
    args = ap.parse_args(argv)
    table = sections(args.quick)
    names = [n for n in args.only.split(",") if n] or list(table)
    unknown = sorted(set(names) - set(table))
    if unknown:
        ap.error(f"unknown sections {unknown}; expected some of {sorted(table)}")
    doc: dict = {
        "machine": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "processor": platform.processor(),
        },
        "quick": args.quick,
    }
    for name in names:
        t0 = time.perf_counter()
        print(f"bench_mission: {name} ...", file=sys.stderr, flush=True)
        try:
            doc[name] = table[name]()
        except Exception as exc:
            doc[name] = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=3)}
        print(f"bench_mission: {name} done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(doc, indent=1, default=float) + "\n", encoding="utf-8")
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
