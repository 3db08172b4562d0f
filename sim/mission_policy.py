"""Policy-driven UGVs of ``mps run`` (Fig. 3.19): observation from the sensed tau, next cell per step.

:class:`PolicyDriving` is a mixin of :class:`sim.mission_task.MissionTask`: a learned policy
(``policies``) or a :class:`sim.ga_driver.GaDriver` picks the next cell / point from the UGV's sensed
tau (sim.sensing) and a subgoal on its approximate A* path, each time the robot has reached the last
one.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from mission.grid import center_of
from models.errors import InputError
from sim.ga_driver import GaDriver
from sim.mission_state import Cell, MissionParts

if TYPE_CHECKING:
    from sim.world import World


class PolicyDriving(MissionParts):
    """The policy steps of :class:`sim.mission_task.MissionTask` (below: the state it adds)."""

    sensors: dict[str, Any]
    policy_last_action: dict[str, int | None]
    policy_decisions: int
    policy_overrides: int

    def _progress(self, name: str, cell: Cell) -> int:
        """Index on the approximate path nearest to ``cell`` (Chebyshev distance, first on ties)."""
        route = self.agents[name].route_cells
        d = [max(abs(r - cell[0]), abs(c - cell[1])) for r, c in route]
        return int(np.argmin(d)) if d else 0

    def _subgoal(self, name: str, cell: Cell) -> tuple[float, float]:
        st = self.agents[name]
        route = st.route_cells
        k = self._progress(name, cell)
        j = min(k + self.cfg.policy_lookahead_cells, len(route) - 1)
        nxt = self.task_cells[st.bundle[0]]
        if nxt in route[k : j + 1]:
            j = k + route[k : j + 1].index(nxt)
        if route[j] == cell and nxt != cell:  # at the subgoal already: aim at the task itself
            return self.tasks[st.bundle[0]].position
        return center_of(route[j][0], route[j][1], self.grid.cell_size)

    def _tau8(self, name: str, cell: Cell) -> np.ndarray:
        """tau_1..tau_8 (N, NE, ... NW) from the UGV's sensed map; blocked/off-grid -1, unknown filled.

        The one neighbour-tau definition (mission.traversability.neighbour_tau) the policies were
        trained on, applied to the sensed map (sim.sensing.TerrainSensor.neighbour_tau).
        """
        from policies.env import OBSTACLE_OBS

        return self.sensors[name].neighbour_tau(
            cell, blocked=self.grid.blocked, obstacle=OBSTACLE_OBS, unknown=self.cfg.unknown_tau
        )

    def _policy_observation(self, name: str, cell: Cell, variant: str) -> np.ndarray:
        """The policy's state at ``cell`` from the UGV's sensing: eq. 3.20 (``thesis``) or ``patch``.

        The subgoal is on the agent's approximate path (:meth:`_subgoal`), the goal is its next task;
        the ``patch`` window is the sensed tau around the cell (blocked and off-grid -1, unsensed
        ``unknown_tau``), its distances scaled by the subgoal look-ahead and the grid's side as in
        training (policies.env.patch_observation).
        """
        from policies.env import OBSTACLE_OBS, patch_observation, thesis_observation

        sx, sy = self._subgoal(name, cell)
        cx, cy = center_of(cell[0], cell[1], self.grid.cell_size)
        if variant == "thesis":
            return thesis_observation(math.atan2(sy - cy, sx - cx), self._tau8(name, cell))
        if variant != "patch":
            raise InputError(f"UGV {name!r}: mps run reads the thesis or patch state, not {variant!r}")
        cs = self.grid.cell_size
        gx, gy = self.tasks[self.agents[name].bundle[0]].position
        goal_d = math.hypot(gx - cx, gy - cy) / cs
        window = self.sensors[name].tau_window(
            cell, 2, blocked=self.grid.blocked, obstacle=OBSTACLE_OBS, unknown=self.cfg.unknown_tau
        )
        return patch_observation(
            math.atan2(sy - cy, sx - cx),
            math.hypot(sx - cx, sy - cy) / cs,
            math.atan2(gy - cy, gx - cx) if goal_d > 0 else 0.0,
            goal_d,
            window,
            self.policy_last_action.get(name),
            lookahead_cells=self.cfg.policy_lookahead_cells,
            size=max(self.grid.shape),
        )

    def _policy_move(self, world: World, name: str, pose: Any) -> None:
        """Ask the policy for the next cell once the robot has reached the last one it was sent to."""
        from policies.grid4 import MOVES

        target = self.policy_target.get(name)
        x, y = float(pose.position[0]), float(pose.position[1])
        if target is not None and math.hypot(target[0] - x, target[1] - y) > self.cfg.policy_reach_m:
            return
        cell = self._cell_here(world, name)
        driver = self.policies[name]
        if isinstance(driver, GaDriver):
            tau8 = np.maximum(self._tau8(name, cell), 0.0)  # the GA reads obstacles as tau 0
            st = self.agents[name]
            k = self._progress(name, cell)
            path = np.array(
                [(x, y), *st.route_xy[k + 1 :]] if k + 1 < len(st.route_xy) else [(x, y), st.route_xy[-1]]
            )
            goal = self.tasks[st.bundle[0]].position
            tx, ty = driver.step((x, y), path, tau8, self.grid, goal, self.rng)
            self.policy_decisions += 1
            self.policy_target[name] = (tx, ty)
            self.followers[name].set_route([(tx, ty)])
            return
        action = driver.act(self._policy_observation(name, cell, driver.variant), deterministic=True)
        self.policy_last_action[name] = action
        nxt = (cell[0] + MOVES[action][0], cell[1] + MOVES[action][1])
        self.policy_decisions += 1
        rows, cols = self.grid.shape
        if not (0 <= nxt[0] < rows and 0 <= nxt[1] < cols) or self.grid.blocked[nxt]:
            route = self.agents[name].route_cells
            k = self._progress(name, cell)
            fallback = route[min(k + 1, len(route) - 1)]
            self.policy_overrides += 1
            self._emit(
                world.time_s,
                "log",
                {"level": "warning", "text": f"{name}: policy chose blocked/off-grid {nxt}; took {fallback}"},
            )
            nxt = fallback
        self.policy_target[name] = center_of(nxt[0], nxt[1], self.grid.cell_size)
        self.agents[name].repair = False
        self.followers[name].set_route([self.policy_target[name]])
