"""A brain without consensus: the agent drives a fixed list of tasks in order and reports each one done.

Used where the world participant and the process plumbing are under test and the allocation is
not (tests/test_distributed_world.py): ``setup["bundles"][name]`` lists the agent's tasks (absent:
every agent plans the whole mission itself, mission.plan.plan_mission with the scenario's seed,
and takes its own bundle: a replicated plan, no messages between agents); UAVs fly
straight legs, UGVs drive the A* cells of mission.legs.LegPlanner.route on the scenario's grid, which the
agent builds itself from the scenario (sim.distributed.mission_brain.scenario_grid).
"""

from __future__ import annotations

import math
from typing import Any

from sim.distributed.mission_brain import scenario_grid


class ScriptedBrain:
    """Drive ``bundle`` in order; drop a task once within its radius (2-D metres) and re-route.

    A mission.distributed.node.Brain: it reads only its robot's RobotState and sends only
    RouteCommand; it never talks to the other agents.
    """

    period_s = 0.0

    def __init__(self, name: str, setup: dict[str, Any]) -> None:
        sc = setup["scenario"]
        self.name = name
        self.run = setup["run"]
        self.agent = next(a for a in sc.agents if a.name == name)
        self.tasks = {t.name: t for t in sc.tasks}
        bundles = setup.get("bundles")
        if bundles is None:  # the replicated plan: every agent plans the same mission from the same seed
            from mission.plan import plan_mission

            bundles = {n: list(ap.bundle) for n, ap in plan_mission(sc).agents.items()}
        self.bundle = list(bundles.get(name, []))
        self.grid = scenario_grid(sc) if self.agent.kind == "ugv" else None
        self.sent: list[str] | None = None

    def subscriptions(self) -> list[str]:
        """Its robot's state only."""
        from mission.distributed import keys

        return [keys.robot_state(self.run, self.name)]

    def start(self, now: float) -> list:
        """Nothing before the first state."""
        return []

    def on_peer(self, name: str, alive: bool, now: float) -> list:
        """The others do not matter to a script."""
        return []

    def wake(self, now: float) -> list:
        """No timers."""
        return []

    def _route(self, state: Any) -> list[tuple[float, float]]:
        pts = [self.tasks[n].position for n in self.bundle]
        if self.grid is None or not pts:
            return [tuple(p) for p in pts]
        from mission.grid import center_of
        from mission.legs import LegPlanner

        here = tuple(state.cell)
        goals = [(n, self.grid.cell_of(*self.tasks[n].position)) for n in self.bundle]
        cells, _, _, _ = LegPlanner(self.grid).route(here, goals)
        return [center_of(r, c, self.grid.cell_size) for r, c in cells[1:]] or [tuple(pts[-1])]

    def on_message(self, msg: Any, now: float) -> list:
        """On its robot's state: drop the tasks reached; send a route when the bundle changed."""
        from mission.distributed import keys
        from mission.distributed.messages import RobotState, RouteCommand

        if not isinstance(msg, RobotState):
            return []
        x, y = msg.position[:2]
        for n in list(self.bundle):
            tx, ty = self.tasks[n].position
            if math.hypot(tx - x, ty - y) <= self.tasks[n].radius:
                self.bundle.remove(n)
        if self.sent == self.bundle:
            return []
        self.sent = list(self.bundle)
        route = self._route(msg) if self.bundle else []
        cmd = RouteCommand(
            t=now, sender=self.name, robot=self.name, waypoints=tuple(route), tasks=tuple(self.bundle)
        )
        return [(keys.command(self.run, self.name), cmd)]


def make(name: str, setup: dict[str, Any]) -> ScriptedBrain:
    """Factory named by ``setup["brain"] = "sim.distributed.scripted_brain:make"``."""
    return ScriptedBrain(name, setup)
