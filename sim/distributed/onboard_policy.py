"""A policy UGV's onboard planner in its agent process: LiDAR scans -> local map -> policy -> next cell.

In a distributed run (docs/distributed.md "Policy and GA UGVs in their agent process") the world
publishes the scans of every UGV driven by a learned policy or the GA (``LidarScan`` on
``robot/<name>/lidar``, sim.distributed.scan_feed), and the UGV's agent process
(sim.distributed.mission_brain) holds an :class:`OnboardPolicy`:

- **Local map.** Each scan goes into a sim.sensed_map.SensedMap of ``local_map_cells`` square cells
  of the terrain's size with the run's fuzzy model (:func:`sim.sensed_map.sensing_model`): the map
  sim.sensing.TerrainSensor builds in process, from the same points.
- **Policy.** :meth:`OnboardPolicy.decide` asks the policy (policies.policy.load_policy of the UGV's
  ``controller``) for the next cell from the robot's cell, by sim.mission_policy.policy_cell: the
  same subgoal on the approximate A* path (``policy_lookahead_cells`` ahead, never past the next
  task), the same observation through the one neighbour-tau function, the same fallback to the
  path's next cell for a blocked or off-grid choice.
- The brain puts that cell into its CbcaAgent as the robot's horizon (inside CBCA over messages), or
  sends it as a ``NextCellCommand`` itself when no CBCA runs; the world only executes the cells.
- **GA** (``controller = "ga"``): :meth:`OnboardPolicy.point` is the GA local planner's next point
  (sim.mission_policy.ga_point, as in process), from the agent's own seeded Generator; the brain
  sends it as a one-point RouteCommand. As in process the GA UGV is outside CBCA.

API::

    onboard = OnboardPolicy(name, scenario, grid, terrain_cell_m, setup)
    onboard.on_scan(msg)                       # a LidarScan of its robot
    onboard.set_route(cells, tasks)            # approximate path, [(task cell, (x, y) m), ...]
    onboard.decide(cell) -> cell | None        # None: nothing left to do
    onboard.point(cell, xy) -> (x, y) | None   # the GA's next point
"""

from __future__ import annotations

import math
from typing import Any

from mission.distributed.messages import LidarScan
from sim.distributed.scan_feed import ScanReader
from sim.mission_state import Cell, MissionConfig
from sim.sensed_map import SensedMap, sensing_model

ONBOARD_DEFAULTS: dict[str, Any] = {"local_map_cells": 48, "tau_table_steps": (0.1, 0.0005), "mission": None}
"""What an agent needs of ``mps run``'s options to sense as the world would (sim.episode.RunOptions)."""


def onboard_setup(opts: Any) -> dict[str, Any]:
    """The agents' sensing settings from sim.episode.RunOptions (their setup's ``onboard`` entry)."""
    return {
        "local_map_cells": opts.local_map_cells,
        "tau_table_steps": opts.tau_table_steps,
        "mission": opts.mission,
    }


def onboard_controllers(scenario: Any) -> dict[str, str]:
    """UGV name -> controller of the UGVs whose local planner runs in their agent process.

    Every controller that reads the sensed tau (mission.names.sensing_controllers): the learned
    policies and the GA.
    """
    from mission.names import sensing_controllers

    sensed = set(sensing_controllers())
    return {a.name: a.controller for a in scenario.agents if a.kind == "ugv" and a.controller in sensed}


class OnboardPolicy:
    """One policy UGV's local map and policy (module docstring)."""

    def __init__(
        self, name: str, scenario: Any, grid: Any, terrain_cell_m: float, setup: dict[str, Any] | None = None
    ) -> None:
        import zlib

        import numpy as np

        from policies.policy import load_policy
        from sim.ga_driver import GaDriver

        opts = {**ONBOARD_DEFAULTS, **(setup or {})}
        agent = next(a for a in scenario.agents if a.name == name)
        self.name = name
        self.grid = grid
        self.cfg: MissionConfig = opts["mission"] or MissionConfig()
        self.is_ga = agent.controller == "ga"
        self.driver: Any = GaDriver() if self.is_ga else load_policy(agent.controller)
        self.rng = np.random.default_rng([int(scenario.seed), zlib.crc32(name.encode())])  # the GA's draws
        n = int(opts["local_map_cells"])
        self.sensed = SensedMap(
            (n, n), float(terrain_cell_m), (float(agent.start[0]), float(agent.start[1])),
            model=sensing_model(opts["tau_table_steps"]),
        )  # fmt: skip
        self.reader = ScanReader()
        self.route: list[Cell] = []
        self.tasks: list[tuple[Cell, tuple[float, float]]] = []
        self.last_action: int | None = None
        self.decisions = 0
        self.overrides = 0
        self.fresh = False  # a new route came: decide anew from the robot's cell (as in process)

    def on_scan(self, msg: LidarScan) -> None:
        """Add one of its robot's scans to the local map (sim.sensed_map.SensedMap.add_scan)."""
        origin, points = self.reader.points(msg)
        self.sensed.add_scan(origin, points)

    def set_route(self, cells: list[Cell], tasks: list[tuple[Cell, tuple[float, float]]]) -> None:
        """The approximate path (grid cells from the robot's) and the tasks on it, in order."""
        self.route = [(int(r), int(c)) for r, c in cells]
        self.tasks = list(tasks)
        self.fresh = True

    def decide(self, cell: Cell) -> Cell | None:
        """The policy's next cell from ``cell`` (an 8-neighbour), or None when no task is left."""
        from sim.mission_policy import policy_cell

        self.fresh = False
        if not self.tasks or not self.route:
            return None
        choice = policy_cell(
            self.driver, self.sensed, self.grid, self.cfg, cell, self.route, self.tasks[0], self.last_action,
            self.name,
        )  # fmt: skip
        self.last_action = choice.action
        self.decisions += 1
        self.overrides += int(choice.fallback)
        return choice.cell

    def point(self, cell: Cell, xy: tuple[float, float]) -> tuple[float, float] | None:
        """The GA's next point (x, y) m from ``xy`` in ``cell``, or None when no task is left."""
        from mission.grid import center_of
        from sim.mission_policy import ga_point

        self.fresh = False
        if not self.tasks or not self.route:
            return None
        pts = [center_of(r, c, self.grid.cell_size) for r, c in self.route]
        self.decisions += 1
        route, goal = (self.route, pts), self.tasks[0][1]
        return ga_point(self.driver, self.sensed, self.grid, self.cfg, cell, xy, route, goal, self.rng)

    def reached(self, position: tuple[float, ...], target: tuple[float, float]) -> bool:
        """Whether the robot at ``position`` (m) is within ``policy_reach_m`` of ``target`` (x, y m)."""
        return math.hypot(position[0] - target[0], position[1] - target[1]) <= self.cfg.policy_reach_m

    def report(self) -> dict[str, int]:
        """For summary.json: its decisions and the blocked/off-grid choices overridden."""
        return {"decisions": self.decisions, "overrides": self.overrides}
