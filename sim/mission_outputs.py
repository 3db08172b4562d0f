"""What ``mps run`` (sim.episode) writes when the mission has ended: summary.json's dict and map.png.

API::

    summary = mission_summary(scenario, plan, task, world, shell.outcome(wall), opts, timer)
    draw_map(mission.plot.plan_figure(plan), plan, task, trails, path)   # the plan with the executed trails
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from sim.plots import plot_run_map
from sim.run_common import round_or_none
from sim.run_loop import terrain_entry

if TYPE_CHECKING:
    from mission.scenario import Scenario
    from sim.episode import RunOptions, SectionTimer
    from sim.mission_task import MissionTask
    from sim.world import World


def mission_summary(
    scenario: Scenario,
    plan: Any,
    task: MissionTask,
    world: World,
    outcome: dict[str, Any],
    opts: RunOptions,
    timer: SectionTimer,
) -> dict[str, Any]:
    """summary.json of ``mps run`` (SCENARIO.md's fields, then the extras of docs/run.md).

    ``outcome``: the fields every run has (sim.run_loop.RunShell.outcome: how the run ended, sim and
    wall time, video frames).
    """
    sim_t = world.time_s
    mission_t = task.mission_time_s if task.mission_time_s is not None else sim_t
    # what drove each robot: a UGV's scenario controller; a UAV flies straight legs
    controllers = {a.name: a.controller if a.kind == "ugv" else "straight" for a in scenario.agents}
    agents = {}
    for n, st in task.agents.items():
        agents[n] = {
            "kind": st.kind,
            "controller": controllers[n],
            "completed": list(st.completed),
            "distance_m": round(st.distance_m, 3),
            "max_roll_deg": round(st.max_roll_deg, 2),
            "max_pitch_deg": round(st.max_pitch_deg, 2),
            "tipped": st.tipped,
            "stuck": st.stuck,
            "collisions": st.collisions,
            "failed": st.failed,
            "failure": st.failure,
            "failed_at_s": round_or_none(st.failed_at_s),
            "final_bundle": list(st.bundle),
            "final_position": [round(float(v), 3) for v in world.pose(n).position],
        }
    failures = [
        {"agent": n, "reason": st.failure, "time_s": round_or_none(st.failed_at_s)}
        for n, st in task.agents.items()
        if st.failed
    ]
    plan_reruns = len(plan.reruns)
    done = len(task.done_at)
    return {
        "scenario": scenario.name,
        "seed": scenario.seed,
        "tasks_total": len(scenario.tasks),
        "tasks_completed": done,
        "mission_time_s": round(mission_t, 3),
        "allocation": {n: list(ap.bundle) for n, ap in plan.agents.items() if ap.bundle},
        "reruns": plan_reruns + task.sa_reruns,
        "min_ugv_separation_m": round_or_none(task.min_ugv_separation_m),
        "agents": agents,
        # extras (docs/run.md)
        "command": "run",
        "success": done == len(scenario.tasks) and not outcome["interrupted"] and outcome["failure"] is None,
        **outcome,
        "failures": failures,
        "unassigned": sorted(set(task.unassigned) - set(task.done_at)),
        "tasks": {
            tk.name: {
                "state": task.task_state(tk.name)[0],
                "agent": task.done_by.get(tk.name) or task.task_state(tk.name)[1],
                "done_at_s": round_or_none(task.done_at.get(tk.name)),
            }
            for tk in scenario.tasks
        },
        "plan_reruns": plan_reruns,
        "reauctions": task.reauctions,
        "cbca": {**task.cbca_totals, "keep_out_stops": task.safety_stops},
        "policy": {
            "agents": {n: p.name for n, p in task.policies.items()},
            "decisions": task.policy_decisions,
            "overrides": task.policy_overrides,
        },
        "mission_tick_s": round(task.tick_s, 4),
        "render": opts.render,
        "timing_s": {k: round(v, 3) for k, v in timer.seconds.items()},
        "terrain": terrain_entry(world.terrain),
        "outputs": {
            "mcap": "run.mcap",
            "mp4": "run.mp4" if opts.render else None,
            "summary": "summary.json",
            "map": "map.png",
        },
    }


def draw_map(fig: Any, plan: Any, task: MissionTask, trails: dict, out: Path) -> None:
    """map.png: the plan figure with the executed trails and done tasks on top (sim.plots draws it)."""
    from mission.plot import agent_colours

    failed = {n for n in trails if task.agents[n].failed}
    done_xy = [task.tasks[name].position for name in task.done_at]
    notes = [f"executed: {len(task.done_at)}/{len(task.tasks)} tasks done", f"end: {task.stop_reason}"]
    notes += [f"re-auctions: {len(task.reauctions)}", f"CBCA repairs: {task.cbca_totals['replans']}"]
    notes += [f"{n} failed: {st.failure}" for n, st in task.agents.items() if st.failed]
    plot_run_map(fig, agent_colours(plan), trails, failed, done_xy, notes, out)
