"""Benchmark the distributed run: 16 agents (8 UAV, 8 UGV) as 16 processes, 48 tasks, beside in-process.

The same seeded mission (``team_scenario``: a flat 48 x 48 m tile with a few obstacle blocks, 48
tasks of the three kinds, every agent's bundle limit 4, Dijkstra UGV bids) runs twice in this one
command, as ``mps run --no-render --no-lidar`` would run it: first with ``[comm] transport =
"inprocess"`` (the baseline: centralised IACA and the MissionTask loop), then with ``transport =
"zenoh"`` (one OS process per agent, asynchronous IACA, the world in this process; the UGVs kept
apart by their onboard keep-out reflex), and with ``--cbca`` once more with CBCA over messages
driving the UGVs cell by cell (``--cbca-limit-s`` of sim time). It reports
each run's wall time, sim time, tasks done, and the ratio of the two wall times; optionally a
lossy network (``--loss``, ``--latency-ms``, ``--jitter-ms``) for the distributed run.

``--default`` instead runs the built-in default mission in process and distributed (its agents'
pids, tasks, allocation, consensus time, messages).

Run: ``nice -n 10 .venv/bin/python -m scripts.bench_distributed [--cbca] [--out out/bench_distributed.json]``
or ``... --default [--lidar | --astar]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

KINDS = ("uav", "ugv", "any")


def team_scenario(
    n_uav: int = 8,
    n_ugv: int = 8,
    n_tasks: int = 48,
    *,
    seed: int = 11,
    size: int = 48,
    transport: str = "zenoh",
    comm: str = "",
    time_limit_s: float = 400.0,
) -> str:
    """The benchmark mission as scenario TOML (SCENARIO.md): seeded starts and task positions.

    UGVs start along the south edge, UAVs along the north edge; tasks lie on free cells away from
    the edges; ``comm`` adds lines to ``[comm]`` (e.g. ``loss = 0.3``).
    """
    rng = np.random.default_rng(seed)
    lines = [
        f'name = "bench-{n_uav}uav-{n_ugv}ugv-{n_tasks}"',
        f"seed = {seed}",
        "[terrain]",
        'source = "flat"',
        f"size = [{size}, {size}]",
        "[obstacles]",
        f"rects = [[{size // 3}, {size // 4}, {size // 3 + 1}, {size // 2}], "
        f"[{2 * size // 3}, {size // 2}, {2 * size // 3 + 1}, {3 * size // 4}]]",
        "[comm]",
        'topology = "random"',
        f'transport = "{transport}"',
        comm,
        "[allocation]",
        'ugv_estimator = "dijkstra"',
        "max_reruns = 0",
        "[run]",
        f"time_limit_s = {time_limit_s}",
        "stuck_timeout_s = 20.0",
    ]
    blocked_cols = {size // 3, size // 3 + 1, 2 * size // 3, 2 * size // 3 + 1}
    for kind, n, y, extra in (
        ("ugv", n_ugv, 1.5, ["speed = 1.5"]),
        ("uav", n_uav, size - 1.5, ["speed = 3.0", "altitude = 6.0", "bundle_limit = 4"]),
    ):
        for k in range(n):  # spread along x, UGVs on the south edge, UAVs on the north
            x = 2.5 + k * (size - 5) / max(1, n - 1)
            lines += ["[[agents]]", f'name = "{kind}{k + 1}"', f'kind = "{kind}"', f"start = [{x:.1f}, {y}]"]
            lines += extra
    for j in range(n_tasks):
        while True:
            c, r = (int(v) for v in rng.integers(4, size - 4, 2))
            if c not in blocked_cols:
                break
        lines += [
            "[[tasks]]",
            f'name = "t{j}"',
            f'kind = "{KINDS[j % 3]}"',
            f"position = [{c + 0.5}, {r + 0.5}]",
            f"profit = {float(rng.uniform(60, 140)):.1f}",
        ]
    return "\n".join(lines) + "\n"


def run_once(text: str, out: Path) -> dict:
    """Run the scenario ``text`` like ``mps run --no-render --no-lidar --quiet``; key figures."""
    from mission.scenario import parse_scenario
    from sim.episode import RunOptions, run_mission

    t0 = time.perf_counter()
    s = run_mission(parse_scenario(text), out, RunOptions(render=False, quiet=True, sensing=False))
    wall = time.perf_counter() - t0
    keep = ("transport", "tasks_completed", "tasks_total", "stop_reason", "mission_time_s", "sim_time_s")
    res = {k: s.get(k) for k in keep}
    res["wall_s"] = round(wall, 2)
    res["pids"] = len({a.get("pid") for a in s["agents"].values() if a.get("pid")})
    res["messages"] = {k: v for k, v in s.get("messages", {}).items() if k != "agents"}
    res["consensus_time_s"] = (s.get("consensus") or {}).get("time_s")
    res["done_twice"] = len(s.get("distributed", {}).get("done_twice", []))
    res["same_cell"] = len(s.get("distributed", {}).get("same_cell", []))
    res["cell_driven"] = len(s.get("distributed", {}).get("cell_driven", []))
    res["late_acks"] = s.get("distributed", {}).get("sync", {}).get("late_acks")
    res["failures"] = [f"{f['agent']}: {f['reason']} at {f['time_s']} s" for f in s.get("failures", [])]
    res["reauctions"] = len(s.get("reauctions", []))
    res["allocation"] = s.get("allocation")
    res["min_ugv_separation_m"] = s.get("min_ugv_separation_m")
    res["ugv_collisions"] = sum(int(a.get("collisions") or 0) for a in s["agents"].values())
    res["keep_out_stops"] = (s.get("cbca") or {}).get("keep_out_stops")
    res["cell_moves"] = s.get("distributed", {}).get("cell_moves")
    return res


def default_mission(out: Path, sensing: bool, astar: bool = False) -> dict:
    """The built-in default mission in process and with ``transport = "zenoh"``; key figures of both.

    ``astar``: its UGVs driven by A* instead of their controller (under CBCA over messages when
    distributed).
    """
    from dataclasses import replace

    from sim.episode import RunOptions, builtin_scenario, run_mission

    base = builtin_scenario()
    if astar:
        agents = tuple(replace(a, controller="astar") if a.kind == "ugv" else a for a in base.agents)
        base = replace(base, agents=agents)
    zen = replace(base, comm=replace(base.comm, network=replace(base.comm.network, transport="zenoh")))
    opts = RunOptions(render=False, quiet=True, sensing=sensing)
    res = {}
    for key, sc in (("inprocess", base), ("zenoh", zen)):
        t0 = time.perf_counter()
        s = run_mission(sc, out / key, opts)
        res[key] = {
            "tasks": f"{s['tasks_completed']}/{s['tasks_total']}",
            "mission_time_s": s["mission_time_s"],
            "wall_s": round(time.perf_counter() - t0, 2),
            "allocation": s["allocation"],
            "pids": {n: a.get("pid") for n, a in s["agents"].items()},
            "messages": {k: v for k, v in s.get("messages", {}).items() if k != "agents"},
            "consensus_time_s": (s.get("consensus") or {}).get("time_s"),
            "policy": s.get("policy"),
            "min_ugv_separation_m": s.get("min_ugv_separation_m"),
            "same_cell": len((s.get("distributed") or {}).get("same_cell", [])),
            "keep_out_stops": s["cbca"]["keep_out_stops"],
        }
    res["same_allocation"] = res["inprocess"]["allocation"] == res["zenoh"]["allocation"]
    return res


def main() -> None:
    """Command line (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    p.add_argument("--uav", type=int, default=8)
    p.add_argument("--ugv", type=int, default=8)
    p.add_argument("--tasks", type=int, default=48)
    p.add_argument("--loss", type=float, default=0.0)
    p.add_argument("--latency-ms", type=float, default=0.0)
    p.add_argument("--jitter-ms", type=float, default=0.0)
    p.add_argument("--skip-inprocess", action="store_true", help="only the distributed run")
    p.add_argument(
        "--cbca", action="store_true", help="also run the distributed mission with CBCA over messages"
    )
    p.add_argument("--cbca-limit-s", type=float, default=900.0, help="sim-time limit of that run")
    p.add_argument("--default", action="store_true", help="only the built-in default mission, both ways")
    p.add_argument("--lidar", action="store_true", help="with --default: sensing on (policy UGVs need it)")
    p.add_argument("--astar", action="store_true", help="with --default: its UGVs driven by A* (and CBCA)")
    args = p.parse_args()
    if args.default:
        with tempfile.TemporaryDirectory() as tmp:
            res = default_mission(Path(tmp), args.lidar, args.astar)
        print(json.dumps(res, indent=1))
        if args.out is not None:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(res, indent=2) + "\n")
        return
    net = f"loss = {args.loss}\nlatency_ms = {args.latency_ms}\njitter_ms = {args.jitter_ms}"
    team = {"n_uav": args.uav, "n_ugv": args.ugv, "n_tasks": args.tasks}
    results: dict = {"team": team, "cpus": os.cpu_count(), "python": platform.python_version()}
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_inprocess:
            results["inprocess"] = run_once(team_scenario(**team, transport="inprocess"), Path(tmp) / "in")
            print(
                "inprocess", json.dumps({k: v for k, v in results["inprocess"].items() if k != "allocation"})
            )
        from sim.distributed import session

        for key, cbca in (("zenoh", False), ("zenoh_cbca", True)):
            if key == "zenoh_cbca" and not args.cbca:
                continue
            session.BRAIN_SETUP["cbca"] = cbca
            text = team_scenario(
                **team, transport="zenoh", comm=net, time_limit_s=args.cbca_limit_s if cbca else 400.0
            )
            results[key] = run_once(text, Path(tmp) / key)
            print(key, json.dumps({k: v for k, v in results[key].items() if k != "allocation"}), flush=True)
    if "inprocess" in results:
        a, b = results["inprocess"], results["zenoh"]
        results["wall_ratio_zenoh_over_inprocess"] = round(b["wall_s"] / a["wall_s"], 3)
        results["same_allocation"] = a["allocation"] == b["allocation"]
        print("wall ratio zenoh / inprocess:", results["wall_ratio_zenoh_over_inprocess"])
        if "zenoh_cbca" in results:
            ratio = round(results["zenoh_cbca"]["wall_s"] / a["wall_s"], 3)
            results["wall_ratio_zenoh_cbca_over_inprocess"] = ratio
            print("wall ratio zenoh with CBCA over messages / inprocess:", ratio)
        print("same allocation:", results["same_allocation"])
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
