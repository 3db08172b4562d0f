"""What ``mps run`` (sim.episode) writes when the mission has ended: summary.json's dict and map.png.

API::

    summary = mission_summary(scenario, plan, task, world, shell.outcome(wall), opts, timer)
    draw_map(mission.plot.plan_figure(plan), plan, task, trails, path)   # the plan with the executed trails
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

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
    """map.png: the plan figure with the executed trails (white-edged) and done tasks on top."""
    from mission.plot import agent_colours

    ax = fig.axes[0]
    colours = agent_colours(plan)
    for n, pts in trails.items():
        if len(pts) >= 2:
            xy = np.array(pts)[:, :2]
            ax.plot(xy[:, 0], xy[:, 1], color="white", lw=3.6, alpha=0.9, zorder=6)
            ax.plot(xy[:, 0], xy[:, 1], color=colours[n], lw=1.8, zorder=7)
            ax.plot(*xy[-1], marker="o", ms=6, mfc=colours[n], mec="black", zorder=8)
        st = task.agents[n]
        if st.failed:
            ax.plot(*np.array(pts[-1][:2]), marker="x", ms=12, mew=3, color="black", zorder=9)
    for name in task.done_at:
        x, y = task.tasks[name].position
        ax.plot(x, y, marker="o", ms=14, mfc="none", mec="#00c000", mew=2.0, zorder=9)
    from matplotlib.lines import Line2D

    old = ax.get_legend()
    handles = list(old.legend_handles) if old is not None else []
    labels = [t.get_text() for t in old.get_texts()] if old is not None else []
    handles += [
        Line2D([], [], color="grey", lw=1.8),
        Line2D([], [], ls="none", marker="o", ms=10, mfc="none", mec="#00c000", mew=2.0),
        Line2D([], [], ls="none", marker="x", ms=9, mew=2.5, color="black"),
    ]
    labels += ["executed trail", "task done", "agent failed"]
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    done = len(task.done_at)
    lines = [f"executed: {done}/{len(task.tasks)} tasks done", f"end: {task.stop_reason}"]
    lines += [f"re-auctions: {len(task.reauctions)}", f"CBCA repairs: {task.cbca_totals['replans']}"]
    lines += [f"{n} failed: {st.failure}" for n, st in task.agents.items() if st.failed]
    ax.text(1.02, 0.0, "\n".join(lines), transform=ax.transAxes, va="bottom", ha="left", fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
