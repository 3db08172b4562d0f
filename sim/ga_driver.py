"""The thesis's GA local planner (mission.ga, section 3.3.3) as a per-step UGV driver of ``mps run``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class GaDriver:
    """The thesis's GA local planner (mission.ga, section 3.3.3) as a per-step UGV driver.

    Each step builds a :class:`mission.ga.LocalProblem` at the robot's position: the 8 sector taus
    from the UGV's sensed map (blocked neighbours 0), the remaining approximate path, the blocked
    cells within 2 cells as obstacles (eq. 3.9), and the flat penalty of ``mission.ga.walk`` for a
    search point in a blocked or off-grid cell; :func:`mission.ga.run_ga` picks ``[r, theta]``
    (0.5..1 m) and the follower drives to that point. A step that would end within 1 m of the task
    goes to the task itself.
    """

    name = "ga"

    def __init__(self, weights: tuple[float, float] = (0.5, 0.5), epsilon_cells: float = 0.75) -> None:
        from mission.ga import GAConfig

        self.config = GAConfig()
        self.weights = weights
        self.epsilon_cells = epsilon_cells
        self.blocked_penalty = 1000.0

    def step(
        self,
        xy: tuple[float, float],
        path_xy: np.ndarray,
        tau8: np.ndarray,
        grid: Any,
        goal_xy: tuple[float, float],
        rng: np.random.Generator,
    ) -> tuple[float, float]:
        """Return the next point (x, y) metres."""
        from mission.ga import LocalProblem, run_ga
        from mission.grid import NEIGHBOURS

        if math.hypot(goal_xy[0] - xy[0], goal_xy[1] - xy[1]) <= 1.0:
            return (float(goal_xy[0]), float(goal_xy[1]))
        cell = grid.cell_size
        rows, cols = grid.shape
        angles = np.array([math.atan2(dr, dc) for dr, dc in NEIGHBOURS])
        order = np.argsort(np.mod(angles, 2 * math.pi))  # sector 0 = E, counter-clockwise
        r, c = grid.cell_of(*xy)
        rr, cc = np.mgrid[r - 2 : r + 3, c - 2 : c + 3]
        inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
        is_obs = ~inside
        is_obs[inside] = grid.blocked[rr[inside], cc[inside]]
        obs = np.stack([(cc[is_obs] + 0.5) * cell, (rr[is_obs] + 0.5) * cell], axis=1)
        problem = LocalProblem(
            position=(float(xy[0]), float(xy[1])),
            path_xy=np.asarray(path_xy, dtype=np.float64),
            sector_tau=np.asarray(tau8, dtype=np.float64)[order],
            obstacles=obs,
            weights=self.weights,
            epsilon=self.epsilon_cells * cell,
        )

        def objective(x: np.ndarray) -> np.ndarray:
            pts = problem.search_points(x)
            pr = np.floor(pts[:, 1] / cell).astype(np.int64)
            pc = np.floor(pts[:, 0] / cell).astype(np.int64)
            off = (pr < 0) | (pr >= rows) | (pc < 0) | (pc >= cols)
            hit = off.copy()
            hit[~off] = grid.blocked[pr[~off], pc[~off]]
            return problem(x) + self.blocked_penalty * hit

        res = run_ga(objective, self.config, rng)
        pts = problem.search_points(np.array([res.x]))[0]
        w, d = grid.extent_m
        return (float(min(max(pts[0], 0.0), w - 1e-6)), float(min(max(pts[1], 0.0), d - 1e-6)))
