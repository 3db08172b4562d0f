"""A brain without consensus: the agent drives a fixed list of tasks in order and reports each one done.

Used where the world participant and the process plumbing are under test and the allocation is
not (tests/test_distributed_world.py): ``setup["bundles"][name]`` lists the agent's tasks (absent:
every agent plans the whole mission itself, mission.plan.plan_mission with the scenario's seed,
and takes its own bundle: a replicated plan, no messages between agents); UAVs fly
straight legs, UGVs drive the A* cells of mission.live.ugv_route on the scenario's grid, which the
agent builds itself from the scenario (mission.plan.load_terrain / build_grid, the scenario's
seed), as every robot loaded with the mission file would.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class ScriptedBrain:
    """Drive ``bundle`` in order; report ``done`` once within a task's radius (2-D metres)."""

    def __init__(self, name: str, setup: dict[str, Any], _radio: Any) -> None:
        sc = setup["scenario"]
        self.name = name
        self.agent = next(a for a in sc.agents if a.name == name)
        self.tasks = {t.name: t for t in sc.tasks}
        bundles = setup.get("bundles")
        if bundles is None:  # the replicated plan: every agent plans the same mission from the same seed
            from mission.plan import plan_mission

            bundles = {n: list(ap.bundle) for n, ap in plan_mission(sc).agents.items()}
        self.bundle = list(bundles.get(name, []))
        self.grid = _grid(sc) if self.agent.kind == "ugv" else None
        self.state: dict[str, Any] = {}
        self.sent: list | None = None
        self.done: list[str] = []

    def on_state(self, state: dict[str, Any]) -> None:
        """Keep the latest robot state."""
        self.state = state

    def _route(self) -> list[list[float]]:
        pts = [self.tasks[n].position for n in self.bundle]
        if self.grid is None or not pts:
            return [list(p) for p in pts]
        from mission.grid import center_of
        from mission.live import ugv_route
        from mission.plan import LegPlanner

        here = tuple(self.state["cell"])
        goals = [(n, self.grid.cell_of(*self.tasks[n].position)) for n in self.bundle]
        cells, _, _, _ = ugv_route(LegPlanner(self.grid), here, goals)
        return [list(center_of(r, c, self.grid.cell_size)) for r, c in cells[1:]] or [list(pts[-1])]

    def step(self, t: float) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
        """Report tasks reached; send a new route when the bundle changed."""
        events = []
        x, y = self.state["xyz"][:2]
        for n in list(self.bundle):
            tx, ty = self.tasks[n].position
            if math.hypot(tx - x, ty - y) <= self.tasks[n].radius:
                self.bundle.remove(n)
                self.done.append(n)
                events.append({"kind": "done", "task": n})
        route = self._route() if self.bundle else None
        if self.sent is not None and events == [] and self.sent == [self.bundle]:
            return None, events
        self.sent = [list(self.bundle)]
        return {"route": route, "bundle": list(self.bundle)}, events

    def close(self) -> None:
        """Nothing to release."""


def _grid(scenario: Any) -> Any:
    """The scenario's grid, built as mission.plan.plan_mission builds it (same seed, same streams)."""
    from mission.plan import build_grid, load_terrain

    terrain = load_terrain(scenario, np.random.default_rng(scenario.seed))  # sim.run_common.scenario_terrain
    _, r_grid, *_ = np.random.default_rng(scenario.seed).spawn(5)
    return build_grid(scenario, terrain, r_grid)


def make(name: str, setup: dict[str, Any], radio: Any) -> ScriptedBrain:
    """Factory named by ``setup["brain"] = "sim.distributed.scripted_brain:make"``."""
    return ScriptedBrain(name, setup, radio)
