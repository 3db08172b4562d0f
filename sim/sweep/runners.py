"""One run of a sweep, turned into one results row (``execute_run``), for every command.

A row is the run's identity (``run_id``, ``cell``, ``seed``, its axis values), ``status``
(``ok`` or ``failed``), ``error`` (``Type: message`` of a crash, None otherwise), ``wall_s``,
``cpu_s`` (the worker's CPU seconds: below ``wall_s`` when the cores are shared) and the
figures of the command's summary (:data:`METRICS`). Any exception inside a run is caught here and
becomes a failed row, so one bad run never stops a sweep.
"""

from __future__ import annotations

import math
import time
import traceback
from pathlib import Path
from typing import Any

from sim.sweep.spec import RunTask

BASE_COLUMNS = ("run_id", "cell", "seed", "status", "error", "wall_s", "cpu_s")
PLAN_METRICS = (
    "success",
    "tasks_total",
    "tasks_assigned",
    "score",
    "score_estimated",
    "optimum",
    "score_ratio",
    "mission_time_s",
    "iterations",
    "consensus_rounds",
    "messages",
    "messages_lost",
    "reruns",
    "reauctions",
    "collisions",
    "conflicts",
    "replans",
    "cbca_success",
    "makespan_ticks",
    "plan_wall_s",
)
RUN_METRICS = (
    "success",
    "tasks_total",
    "tasks_completed",
    "tasks_assigned",
    "mission_time_s",
    "reruns",
    "reauctions",
    "collisions",
    "cbca_replans",
    "tipped",
    "stuck",
    "agents_failed",
    "min_ugv_separation_m",
    "stop_reason",
    "real_time_factor",
    "sim_wall_s",
)
VALIDATE_METRICS = (
    "success",
    "success_grid",
    "grid_only",
    "outcome",
    "time_s",
    "path_m",
    "time_grid_s",
    "path_grid_m",
    "xte_mean_m",
    "max_roll_deg",
    "max_pitch_deg",
    "tipped",
    "stuck",
    "energy_j",
    "mean_tau_grid",
    "shortest_steps",
)
METRICS = {"plan": PLAN_METRICS, "run": RUN_METRICS, "validate": VALIDATE_METRICS}


def execute_run(task: RunTask) -> dict[str, Any]:
    """Run ``task``; return its row. Never raises for a failure of the run itself."""
    t0, c0 = time.perf_counter(), time.process_time()
    row: dict[str, Any] = {
        "run_id": task.run_id,
        "cell": task.cell,
        "seed": task.seed,
        **{k: param_value(v) for k, v in task.params.items()},
    }
    try:
        figures = RUNNERS[task.command](task)
        row.update(status="ok", error=None)
        row.update(figures)
    except Exception as exc:  # a crashed run is data, not the end of the sweep
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}{where}")
    row["wall_s"] = round(time.perf_counter() - t0, 4)
    row["cpu_s"] = round(time.process_time() - c0, 4)
    return row


def param_value(v: Any) -> Any:
    """An axis value as a results cell: scalars as they are, lists/tables as compact JSON text."""
    if isinstance(v, list | tuple | dict):
        import json

        return json.dumps(v, separators=(",", ":"))
    return v


def _scenario(task: RunTask):
    from mission.scenario import parse_scenario

    return parse_scenario(task.scenario_toml, path=task.base_path)


def run_plan(task: RunTask) -> dict[str, Any]:
    """The ``plan`` command: IACA + A* + assessment + CBCA on the grid (mission.plan)."""
    from mission.plan import plan_mission
    from mission.plan_json import plan_to_json

    scenario = _scenario(task)
    plan = plan_mission(scenario, estimator=task.options.get("estimator"))
    doc = plan_to_json(plan)
    total = len(scenario.tasks)
    assigned = sum(len(b) for b in doc["allocation"].values())
    times = [ap.length_m / scenario.agent(name).speed for name, ap in plan.agents.items() if ap.bundle]
    optimum = _optimum(plan) if task.options.get("optimum", True) else None
    score = doc["score"]
    av = doc["avoidance"]
    return {
        "success": bool(assigned == total and av["success"]),
        "tasks_total": total,
        "tasks_assigned": assigned,
        "score": score,
        "score_estimated": doc["score_estimated"],
        "optimum": optimum,
        "score_ratio": None if optimum in (None, 0.0) or score is None else round(score / optimum, 6),
        "mission_time_s": round(max(times), 4) if times else 0.0,
        "iterations": doc["iaca"]["iterations"],
        "consensus_rounds": doc["iaca"]["consensus_rounds"],
        "messages": doc["iaca"]["messages"],
        "messages_lost": doc["iaca"]["messages_lost"],
        "reruns": doc["iaca"]["reruns"],
        "reauctions": doc["iaca"]["auctions"] - 1,
        "collisions": 0 if av["success"] else av["conflicts"],
        "conflicts": av["conflicts"],
        "replans": av["replans"],
        "cbca_success": bool(av["success"]),
        "makespan_ticks": av["makespan"],
        "plan_wall_s": doc["wall_time_s"],
    }


def _optimum(plan: Any) -> float | None:
    """The MILP optimum of the bid model with the executed leg lengths, when the instance is small."""
    from mission.bids import euclidean, speeds_differ
    from mission.legs import LegPlanner
    from mission.optimum import MAX_AGENTS, MAX_TASKS, optimum_milp
    from mission.plan import bid_agents, bid_tasks

    s = plan.scenario
    if len(s.agents) > MAX_AGENTS or len(s.tasks) > MAX_TASKS or not s.tasks:
        return None
    agents, tasks = bid_agents(s), bid_tasks(s)
    legs, grid = LegPlanner(plan.grid), plan.grid

    def executed(agent, from_xy, tk) -> float:
        if agent.kind == "uav":
            return euclidean(agent, from_xy, tk)
        p = legs.leg(grid.cell_of(*from_xy), grid.cell_of(*tk.position))
        return math.inf if p is None else p.length * grid.cell_size

    opt = optimum_milp(
        agents, tasks, executed, discount=s.allocation.discount, per_second=speeds_differ(agents)
    )
    return round(opt.score, 4)


def run_physics(task: RunTask) -> dict[str, Any]:
    """The ``run`` command: the whole mission in physics (sim.episode), no video."""
    import shutil

    from sim.episode import RunOptions, run_mission

    scenario = _scenario(task)
    opts = RunOptions(
        duration_s=task.options.get("duration_s"),
        render=False,
        quiet=True,
        sensing=task.options.get("sensing", True),
    )
    out = Path(task.out_dir)
    shutil.rmtree(out, ignore_errors=True)  # left by an interrupted earlier try of this run
    try:
        s = run_mission(scenario, out, opts)
    finally:
        if not task.options.get("keep_outputs", False):
            shutil.rmtree(out, ignore_errors=True)
    agents = s.get("agents", {})
    return {
        "success": bool(s.get("success")),
        "tasks_total": s["tasks_total"],
        "tasks_completed": s["tasks_completed"],
        "tasks_assigned": sum(len(b) for b in s.get("allocation", {}).values()),
        "mission_time_s": s["mission_time_s"],
        "reruns": s["reruns"],
        "reauctions": len(s.get("reauctions", []) or []),
        "collisions": sum(int(a.get("collisions", 0)) for a in agents.values()),
        "cbca_replans": (s.get("cbca") or {}).get("replans"),
        "tipped": sum(bool(a.get("tipped")) for a in agents.values()),
        "stuck": sum(bool(a.get("stuck")) for a in agents.values()),
        "agents_failed": sum(bool(a.get("failed")) for a in agents.values()),
        "min_ugv_separation_m": s.get("min_ugv_separation_m"),
        "stop_reason": s.get("stop_reason"),
        "real_time_factor": s.get("real_time_factor"),
        "sim_wall_s": s.get("wall_time_s"),
    }


def run_validate(task: RunTask) -> dict[str, Any]:
    """The ``validate`` command: one seeded episode of one controller on one tile, grid and physics."""
    from sim.validation import ValidationConfig, validate

    v = task.options["validate"]
    cfg_keys = ("size", "obstacle_fraction", "path_planner", "speed_mps")
    cfg = ValidationConfig(episodes=1, seed=task.seed, **{k: v[k] for k in cfg_keys if k in v})
    res = validate([v["controller"]], [v["dem"]], cfg)
    ep = res["episodes"][0]
    grid, phys = ep["grid"], ep["physics"]
    return {
        "success": bool(phys.get("success")),
        "success_grid": bool(grid.get("success")),
        "grid_only": bool(grid.get("success")) and not phys.get("success"),
        "outcome": phys.get("outcome"),
        "time_s": phys.get("time_s"),
        "path_m": phys.get("path_m"),
        "time_grid_s": grid.get("time_s"),
        "path_grid_m": grid.get("path_m"),
        "xte_mean_m": phys.get("xte_mean_m"),
        "max_roll_deg": phys.get("max_roll_deg"),
        "max_pitch_deg": phys.get("max_pitch_deg"),
        "tipped": phys.get("outcome") == "tipover",
        "stuck": phys.get("outcome") == "stuck",
        "energy_j": phys.get("energy_j"),
        "mean_tau_grid": grid.get("mean_tau"),
        "shortest_steps": ep.get("shortest_steps"),
    }


RUNNERS = {"plan": run_plan, "run": run_physics, "validate": run_validate}
