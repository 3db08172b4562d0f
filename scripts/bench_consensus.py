"""Benchmark the asynchronous consensus of mission/distributed over the loopback network model.

``bench_iaca()`` runs :func:`mission.distributed.team.run_async_iaca` on seeded random teams (2
to 8 agents, 0 to 20 tasks, as tests/test_iaca.py draws them) under three networks (ideal; 50 ms
+- 20 ms; 50 ms +- 20 ms with 30 % loss) and reports how often it ends at synchronous IACA's
allocation, whether every task is held once, the consensus time (sim s) and, loss-free, its ratio
to the bound (2 N + 4) L_max of docs/distributed.md, and the messages. ``bench_cbca()`` runs
:func:`mission.distributed.team.run_cbca_over_messages` on the CBCA layouts with 4 and 6 UGVs
(``--cbca-ugvs``) on 12 x 12 grids with the ideal and the lossy network: executed conflicts,
instances finished (and which did not), wait-for cycles broken, and the ticks beside the
centralised :func:`run_cbca`'s makespan. ``bench_large()``: 16 agents on 48 tasks under loss.

Run: ``.venv/bin/python -m scripts.bench_consensus [--teams 100] [--only iaca|cbca|large]
[--cbca-seeds 8] [--cbca-ugvs 4,6] [--out out/bench_consensus.json]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

from mission.astar import astar  # noqa: E402
from mission.bids import euclidean  # noqa: E402
from mission.cbca_instances import make_instance  # noqa: E402
from mission.cbca_run import run_cbca  # noqa: E402
from mission.conflicts import executed_conflicts, executed_corner_cuts  # noqa: E402
from mission.distributed.network import NetworkSpec  # noqa: E402
from mission.distributed.team import run_async_iaca, run_cbca_over_messages  # noqa: E402
from mission.iaca import run_iaca  # noqa: E402
from mission.random_teams import random_team  # noqa: E402


def random_instance(seed: int, max_agents: int, max_tasks: int):
    """The team of tests/test_iaca.py's ``random_instance(seed, ...)`` (same draws, same order)."""
    rng = np.random.default_rng(seed)
    agents, tasks, graph = random_team(rng, agents=(1, max_agents), tasks=(0, max_tasks), tile_m=60.0)
    return agents, tasks, graph, rng


NETWORKS = {
    "ideal": NetworkSpec(),
    "delay 50+-20 ms": NetworkSpec(latency_ms=50.0, jitter_ms=20.0),
    "delay + 30 % loss": NetworkSpec(latency_ms=50.0, jitter_ms=20.0, loss=0.3),
}


def _stats(xs):
    xs = sorted(xs)
    if not xs:
        return {}
    return {
        "median": statistics.median(xs),
        "p95": xs[min(len(xs) - 1, int(0.95 * len(xs)))],
        "max": xs[-1],
    }


def bench_iaca(n_teams: int) -> dict:
    """Async IACA against synchronous IACA on ``n_teams`` seeded teams per network."""
    seeds = [s for s in range(10 * n_teams) if len(random_instance(s, max_agents=8, max_tasks=20)[0]) >= 2]
    seeds = seeds[:n_teams]
    out = {}
    for label, spec in NETWORKS.items():
        same = once = 0
        times, ratios, sent, lost = [], [], [], []
        t0 = time.perf_counter()
        for seed in seeds:
            agents, tasks, graph, rng = random_instance(seed, max_agents=8, max_tasks=20)
            ref = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng)
            hb = 0.25 if spec.loss > 0 else 1000.0  # loss-free: no heartbeats, the bound is on messages
            res = run_async_iaca(
                agents, tasks, euclidean, discount=0.97, spec=spec, seed=seed, until_s=30.0, heartbeat_s=hb
            )
            same += res.bundles == ref.bundles
            once += all(len(v) == 1 for v in res.owners().values()) and res.agreed
            if res.consensus_time_s is not None:
                times.append(res.consensus_time_s)
                n = sum(len(b) for b in res.bundles.values())
                if spec.loss == 0 and spec.max_delay_s > 0:
                    ratios.append(res.consensus_time_s / ((2 * n + 4) * spec.max_delay_s))
            sent.append(res.traffic.sent)
            lost.append(res.traffic.lost)
        out[label] = {
            "teams": len(seeds),
            "same_allocation_as_sync": same,
            "every_task_once_and_agreed": once,
            "consensus_time_s": _stats(times),
            "time_over_bound": _stats(ratios),
            "messages_sent_mean": statistics.mean(sent),
            "messages_lost_mean": statistics.mean(lost),
            "wall_s": time.perf_counter() - t0,
        }
    return out


def bench_cbca(seeds: int, ugvs: tuple[int, ...] = (4, 6)) -> dict:
    """CBCA over messages on the four layouts, 4 and 6 UGVs, on the ideal and the lossy network."""
    out = {}
    for n_agents in ugvs:
        for label in ("ideal", "delay + 30 % loss"):
            spec = NETWORKS[label]
            conflicts = corner_cuts = finished = total = step_outs = 0
            ratio, stalled = [], []
            for layout in ("open", "corridor", "crossing", "swap"):
                for seed in range(seeds):
                    inst = make_instance(
                        np.random.default_rng(seed), layout=layout, size=12, n_agents=n_agents
                    )
                    paths = [
                        astar(inst.blocked, s, g).cells for s, g in zip(inst.starts, inst.goals, strict=True)
                    ]
                    res = run_cbca_over_messages(
                        inst.blocked, paths, danger_radius=3, window=5, spec=spec, seed=seed
                    )
                    ref = run_cbca(inst.blocked, paths, danger_radius=3, window=5)
                    total += 1
                    conflicts += len(executed_conflicts(res.timed_paths))
                    corner_cuts += len(executed_corner_cuts(res.timed_paths))
                    finished += res.finished
                    step_outs += res.step_outs
                    if not res.finished:
                        stalled.append(f"{layout} {seed}")
                    if res.finished and ref.success and ref.makespan > 0:
                        ratio.append(res.ticks / ref.makespan)
            key = f"{n_agents} UGVs" if label == "delay + 30 % loss" else f"{n_agents} UGVs, ideal"
            out[key] = {
                "network": label,
                "instances": total,
                "executed_conflicts": conflicts,
                "corner_cuts": corner_cuts,
                "finished": finished,
                "not_finished": stalled,
                "step_outs": step_outs,
                "ticks_over_centralised_makespan": _stats(ratio),
            }
    return out


def bench_large() -> dict:
    """16 agents (8 UAV, 8 UGV, bundles of 3) on 48 tasks, 50 +- 20 ms and 30 % loss, seed 1."""
    from mission.bids import BidAgent, BidTask
    from mission.comm import make_comm_graph

    rng = np.random.default_rng(0)
    agents = [
        BidAgent(i, f"a{i}", "uav" if i < 8 else "ugv", tuple(rng.uniform(0, 100, 2)), 1.0, 3)
        for i in range(16)
    ]
    kinds = ["uav", "ugv", "any"]
    tasks = [BidTask(j, f"t{j}", kinds[j % 3], tuple(rng.uniform(0, 100, 2)), 100.0) for j in range(48)]
    t0 = time.perf_counter()
    graph = make_comm_graph("complete", 16, rng=rng)
    ref = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng)
    t1 = time.perf_counter()
    spec = NETWORKS["delay + 30 % loss"]
    res = run_async_iaca(agents, tasks, euclidean, discount=0.97, spec=spec, seed=1, until_s=10.0)
    t2 = time.perf_counter()
    return {
        "same_allocation_as_sync": res.bundles == ref.bundles,
        "consensus_time_s": res.consensus_time_s,
        "traffic": res.traffic.as_dict(),
        "wall_s_sync_iaca": t1 - t0,
        "wall_s_async_10_sim_s": t2 - t1,
    }


def main(argv=None) -> int:
    """Run both benchmarks and write the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--teams", type=int, default=100)
    ap.add_argument("--cbca-seeds", type=int, default=8)
    ap.add_argument("--cbca-ugvs", default="4,6", help="team sizes of the CBCA part, comma-separated")
    ap.add_argument("--only", choices=["iaca", "cbca", "large"], help="run one part")
    ap.add_argument("--out", default="out/bench_consensus.json")
    args = ap.parse_args(argv)
    parts = {
        "iaca": lambda: bench_iaca(args.teams),
        "cbca": lambda: bench_cbca(args.cbca_seeds, tuple(int(n) for n in args.cbca_ugvs.split(","))),
        "large": bench_large,
    }
    result = {k: f() for k, f in parts.items() if args.only in (None, k)}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
