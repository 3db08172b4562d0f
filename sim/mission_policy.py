"""Policy-driven UGVs of ``mps run`` (Fig. 3.19): observation from the sensed tau, next cell per step.

:class:`PolicyDriving` is a mixin of :class:`sim.mission_task.MissionTask`: a learned policy
(``policies``) or a :class:`sim.ga_driver.GaDriver` picks the next cell / point from the UGV's sensed
tau (sim.sensing) and a subgoal on its approximate A* path, each time the robot has reached the last
one.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from mission.grid import center_of
from models.errors import InputError
from sim.ga_driver import GaDriver
from sim.mission_state import Cell, MissionParts

if TYPE_CHECKING:
    from sim.world import World


class PolicyChoice(NamedTuple):
    """One policy decision: the ``cell`` to drive to and the policy's ``action``.

    ``fallback`` is True when the policy chose a blocked or off-grid cell (``chosen``) and the next
    cell of the approximate path was taken instead.
    """

    cell: Cell
    action: int
    fallback: bool
    chosen: Cell


def path_progress(route: list[Cell], cell: Cell) -> int:
    """Index on the approximate path ``route`` nearest to ``cell`` (Chebyshev distance, first on ties)."""
    d = [max(abs(r - cell[0]), abs(c - cell[1])) for r, c in route]
    return int(np.argmin(d)) if d else 0


def subgoal_xy(
    route: list[Cell],
    cell: Cell,
    task_cell: Cell,
    task_xy: tuple[float, float],
    lookahead: int,
    cell_size: float,
) -> tuple[float, float]:
    """The policy's subgoal (metres): ``lookahead`` cells ahead on ``route`` from ``cell``.

    Never past the next task's cell; the task itself (``task_xy``) once the robot stands on the subgoal.
    """
    k = path_progress(route, cell)
    j = min(k + lookahead, len(route) - 1)
    if task_cell in route[k : j + 1]:
        j = k + route[k : j + 1].index(task_cell)
    if route[j] == cell and task_cell != cell:  # at the subgoal already: aim at the task itself
        return task_xy
    return center_of(route[j][0], route[j][1], cell_size)


def sensed_tau8(sensor: Any, cell: Cell, blocked: np.ndarray, unknown: float) -> np.ndarray:
    """tau_1..tau_8 (N, NE, ... NW) from a UGV's sensed map; blocked/off-grid -1, unknown ``unknown``.

    The one neighbour-tau definition (mission.traversability.neighbour_tau) the policies were
    trained on, applied to the sensed map (sim.sensed_map.SensedMap.neighbour_tau).
    """
    from policies.env import OBSTACLE_OBS

    return sensor.neighbour_tau(cell, blocked=blocked, obstacle=OBSTACLE_OBS, unknown=unknown)


def policy_observation(
    sensor: Any,
    grid: Any,
    cell: Cell,
    subgoal: tuple[float, float],
    goal: tuple[float, float],
    variant: str,
    last_action: int | None,
    cfg: Any,
    who: str = "",
) -> np.ndarray:
    """The policy's state at ``cell`` from the UGV's sensing: eq. 3.20 (``thesis``) or ``patch``.

    ``subgoal`` is on the agent's approximate path (:func:`subgoal_xy`), ``goal`` its next task
    (metres); the ``patch`` window is the sensed tau around the cell (blocked and off-grid -1,
    unsensed ``cfg.unknown_tau``), its distances scaled by the subgoal look-ahead and the grid's side
    as in training (policies.env.patch_observation).
    """
    from policies.env import OBSTACLE_OBS, patch_observation, thesis_observation

    sx, sy = subgoal
    cx, cy = center_of(cell[0], cell[1], grid.cell_size)
    if variant == "thesis":
        return thesis_observation(
            math.atan2(sy - cy, sx - cx), sensed_tau8(sensor, cell, grid.blocked, cfg.unknown_tau)
        )
    if variant != "patch":
        raise InputError(f"UGV {who!r}: mps run reads the thesis or patch state, not {variant!r}")
    cs = grid.cell_size
    gx, gy = goal
    goal_d = math.hypot(gx - cx, gy - cy) / cs
    window = sensor.tau_window(cell, 2, blocked=grid.blocked, obstacle=OBSTACLE_OBS, unknown=cfg.unknown_tau)
    return patch_observation(
        math.atan2(sy - cy, sx - cx),
        math.hypot(sx - cx, sy - cy) / cs,
        math.atan2(gy - cy, gx - cx) if goal_d > 0 else 0.0,
        goal_d,
        window,
        last_action,
        lookahead_cells=cfg.policy_lookahead_cells,
        size=max(grid.shape),
    )


def policy_cell(
    driver: Any,
    sensor: Any,
    grid: Any,
    cfg: Any,
    cell: Cell,
    route: list[Cell],
    task: tuple[Cell, tuple[float, float]],
    last_action: int | None,
    who: str = "",
) -> PolicyChoice:
    """Ask a learned policy for the next cell from ``cell`` (Fig. 3.19), the one rule of every caller.

    ``route`` is the approximate (A*) path, ``task`` the next task's (cell, (x, y) m); the subgoal,
    the observation and the move follow :func:`subgoal_xy`, :func:`policy_observation` and
    policies.grid4.MOVES. A blocked or off-grid choice takes the path's next cell instead.
    """
    from policies.grid4 import MOVES

    sub = subgoal_xy(route, cell, task[0], task[1], cfg.policy_lookahead_cells, grid.cell_size)
    obs = policy_observation(sensor, grid, cell, sub, task[1], driver.variant, last_action, cfg, who)
    action = driver.act(obs, deterministic=True)
    nxt = (cell[0] + MOVES[action][0], cell[1] + MOVES[action][1])
    rows, cols = grid.shape
    if not (0 <= nxt[0] < rows and 0 <= nxt[1] < cols) or grid.blocked[nxt]:
        k = path_progress(route, cell)
        return PolicyChoice(route[min(k + 1, len(route) - 1)], action, True, nxt)
    return PolicyChoice(nxt, action, False, nxt)


def ga_point(
    driver: GaDriver,
    sensor: Any,
    grid: Any,
    cfg: Any,
    cell: Cell,
    xy: tuple[float, float],
    route: tuple[list[Cell], list[tuple[float, float]]],
    goal: tuple[float, float],
    rng: np.random.Generator,
) -> tuple[float, float]:
    """The GA local planner's next point (metres) from ``xy`` in ``cell`` (sim.ga_driver.GaDriver.step).

    ``route``: the approximate path's cells and their (x, y) points; the GA follows its remainder
    from the point after the one nearest the robot, over the sensed sector taus (obstacles read 0).
    """
    cells, pts = route
    tau8 = np.maximum(sensed_tau8(sensor, cell, grid.blocked, cfg.unknown_tau), 0.0)
    k = path_progress(cells, cell)
    path = np.array([xy, *pts[k + 1 :]] if k + 1 < len(pts) else [xy, pts[-1]])
    return driver.step(xy, path, tau8, grid, goal, rng)


class PolicyDriving(MissionParts):
    """The policy steps of :class:`sim.mission_task.MissionTask` (below: the state it adds)."""

    sensors: dict[str, Any]
    policy_last_action: dict[str, int | None]
    policy_decisions: int
    policy_overrides: int

    def _tau8(self, name: str, cell: Cell) -> np.ndarray:
        """The UGV's sensed tau_1..tau_8 at ``cell`` (:func:`sensed_tau8`)."""
        return sensed_tau8(self.sensors[name], cell, self.grid.blocked, self.cfg.unknown_tau)

    def _next_task(self, name: str) -> tuple[Cell, tuple[float, float]]:
        first = self.agents[name].bundle[0]
        return self.task_cells[first], self.tasks[first].position

    def _policy_move(self, world: World, name: str, pose: Any) -> None:
        """Ask the policy for the next cell once the robot has reached the last one it was sent to."""
        target = self.policy_target.get(name)
        x, y = float(pose.position[0]), float(pose.position[1])
        if target is not None and math.hypot(target[0] - x, target[1] - y) > self.cfg.policy_reach_m:
            return
        cell = self._cell_here(world, name)
        driver = self.policies[name]
        if isinstance(driver, GaDriver):
            st = self.agents[name]
            route = (st.route_cells, st.route_xy)
            goal = self.tasks[st.bundle[0]].position
            sensor = self.sensors[name]
            tx, ty = ga_point(driver, sensor, self.grid, self.cfg, cell, (x, y), route, goal, self.rng)
            self.policy_decisions += 1
            self.policy_target[name] = (tx, ty)
            self.followers[name].set_route([(tx, ty)])
            return
        choice = policy_cell(
            driver,
            self.sensors[name],
            self.grid,
            self.cfg,
            cell,
            self.agents[name].route_cells,
            self._next_task(name),
            self.policy_last_action.get(name),
            name,
        )
        self.policy_last_action[name] = choice.action
        self.policy_decisions += 1
        if choice.fallback:
            self.policy_overrides += 1
            self._emit(
                world.time_s,
                "log",
                {
                    "level": "warning",
                    "text": f"{name}: policy chose blocked/off-grid {choice.chosen}; took {choice.cell}",
                },
            )
        nxt = choice.cell
        self.policy_target[name] = center_of(nxt[0], nxt[1], self.grid.cell_size)
        self.agents[name].repair = False
        self.followers[name].set_route([self.policy_target[name]])
