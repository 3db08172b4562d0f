"""Benchmark IACA: speed at 4x6, 10x30, 50x200 agents x tasks, and score over the exact optimum.

``bench_iaca()`` times :func:`mission.iaca.run_iaca` (Euclidean legs, cached per agent-task leg
inside the auction) beside its baseline in the same process, the centralised sequential greedy
auction on the same bids, and checks that both allocate identically; a lossy run (``loss`` 0.3)
shows the extra consensus rounds. ``bench_quality()`` gives the distribution of IACA score /
optimum on seeded small instances (<= 4 agents x <= 6 tasks), with the MILP checked against
exhaustive search.

Run: ``.venv/bin/python -m scripts.bench_mission_iaca [--out out/bench_mission_iaca.json]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

from mission.bids import euclidean  # noqa: E402
from mission.greedy import run_greedy  # noqa: E402
from mission.iaca import run_iaca  # noqa: E402
from mission.optimum import optimum_exhaustive, optimum_milp  # noqa: E402
from mission.random_teams import random_team  # noqa: E402

SIZES = ((4, 6), (10, 30), (50, 200))
TILE_M = 100.0
DISCOUNT = 0.97


def make_instance(n_agents: int, n_tasks: int, seed: int):
    """Return a seeded mixed team on a 100 m tile with capacity matching the task count."""
    rng = np.random.default_rng(seed)
    agents, tasks, graph = random_team(
        rng,
        agents=n_agents,
        tasks=n_tasks,
        tile_m=TILE_M,
        kinds="cycle",
        bundle_limit="fit",
        profit=(50.0, 150.0),
        topology="random",
    )
    return agents, tasks, graph, rng


def _timed(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def bench_iaca(seed: int = 0, repeats: int = 3) -> dict:
    """Wall time, iterations, rounds and messages per size, beside the greedy baseline."""
    rows = {}
    for n_agents, n_tasks in SIZES:
        agents, tasks, graph, _ = make_instance(n_agents, n_tasks, seed)
        calls = {"n": 0}

        def counted(agent, from_xy, task, _c=calls):
            _c["n"] += 1
            return euclidean(agent, from_xy, task)

        t_iaca, res = _timed(
            lambda a=agents, t=tasks, g=graph, f=counted: run_iaca(
                a, t, f, g, discount=DISCOUNT, rng=np.random.default_rng(seed)
            ),
            repeats,
        )
        legs = calls["n"] // repeats
        t_greedy, ref = _timed(
            lambda a=agents, t=tasks: run_greedy(a, t, euclidean, discount=DISCOUNT), repeats
        )
        t_lossy, lossy = _timed(
            lambda a=agents, t=tasks, g=graph: run_iaca(
                a, t, euclidean, g, discount=DISCOUNT, rng=np.random.default_rng(seed), loss=0.3
            ),
            repeats,
        )
        rows[f"{n_agents}x{n_tasks}"] = {
            "agents": n_agents,
            "tasks": n_tasks,
            "edges": len(graph.edges),
            "diameter": graph.diameter(),
            "wall_s": t_iaca,
            "iterations": res.iterations,
            "consensus_rounds": res.consensus_rounds,
            "messages": res.messages,
            "distance_legs": legs,
            "assigned": n_tasks - len(res.unassigned),
            "score": res.score,
            "greedy_wall_s": t_greedy,
            "greedy_picks": ref.iterations,
            "ratio_iaca_over_greedy_time": t_iaca / t_greedy if t_greedy > 0 else None,
            "same_allocation_as_greedy": res.bundles == ref.bundles,
            "loss_0.3": {
                "wall_s": t_lossy,
                "consensus_rounds": lossy.consensus_rounds,
                "extra_rounds": lossy.extra_rounds,
                "messages": lossy.messages,
                "messages_lost": lossy.messages_lost,
                "same_allocation": lossy.bundles == res.bundles,
            },
        }
    big = rows["50x200"]
    return {"sizes": rows, "goal_50x200_under_5s": big["wall_s"] < 5.0, "repeats": repeats}


def bench_quality(n_instances: int = 300, seed: int = 0) -> dict:
    """Return the distribution of IACA score / optimum on seeded <= 4 x <= 6 instances."""
    ratios, agree, t_ex, t_milp = [], 0, 0.0, 0.0
    rng = np.random.default_rng(seed)
    for _ in range(n_instances):
        agents, tasks, graph = random_team(
            rng, agents=(1, 4), tasks=(1, 6), tile_m=40.0, bundle_limit=(1, 3), topology="random"
        )
        res = run_iaca(agents, tasks, euclidean, graph, discount=0.95, rng=rng)
        t0 = time.perf_counter()
        ex = optimum_exhaustive(agents, tasks, euclidean, discount=0.95)
        t1 = time.perf_counter()
        mi = optimum_milp(agents, tasks, euclidean, discount=0.95)
        t2 = time.perf_counter()
        t_ex, t_milp = t_ex + t1 - t0, t_milp + t2 - t1
        agree += abs(mi.score - ex.score) <= 1e-9 * max(1.0, ex.score)
        if ex.score > 0:
            ratios.append(res.score / ex.score)
    r = np.array(ratios)
    return {
        "instances": n_instances,
        "with_takeable_tasks": int(r.size),
        "ratio_min": float(r.min()),
        "ratio_p05": float(np.percentile(r, 5)),
        "ratio_p25": float(np.percentile(r, 25)),
        "ratio_median": float(statistics.median(r)),
        "ratio_mean": float(r.mean()),
        "fraction_optimal": float(np.mean(r >= 1 - 1e-9)),
        "iaca_above_optimum": int(np.sum(r > 1 + 1e-9)),
        "milp_agrees_with_exhaustive": f"{agree}/{n_instances}",
        "exhaustive_total_s": t_ex,
        "milp_total_s": t_milp,
    }


def main(argv: list[str] | None = None) -> int:
    """Run both benchmarks and write their JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "out" / "bench_mission_iaca.json")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quality-instances", type=int, default=300)
    args = ap.parse_args(argv)
    result = {
        "machine": {"python": platform.python_version(), "processor": platform.processor()},
        "iaca": bench_iaca(seed=args.seed),
        "quality": bench_quality(n_instances=args.quality_instances, seed=args.seed),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
