"""A UGV's sensed local map without its sensor: LiDAR points -> LocalElevationMap -> tau.

:class:`SensedMap` is what both ends of a LiDAR share: sim.sensing.TerrainSensor (the LiDAR in the
physics world, in process) scans into one, and an agent process of a distributed run
(sim.distributed.onboard_policy) builds one from the world's published scans
(sim.distributed.scan_feed). Pure numpy (no MuJoCo), so an agent process can import it.

API:
    ``SensedMap(shape, cell_size, centre_xy, *, model=None, map_range_m=15.0)``: ``map``, ``model``,
    ``map_range_m``, ``scans``, ``add_scan(origin, points) -> int``, ``tau()``,
    ``tau_window(cell, radius, *, blocked, grid_origin, obstacle, unknown)``,
    ``neighbour_tau(cell, *, blocked, grid_origin, obstacle, unknown)``.
    ``add_points_near(lmap, points, origin, max_range_m) -> int``; ``sensing_model(tau_table_steps)``.
"""

from __future__ import annotations

import numpy as np

from mission.fuzzy import FuzzyModel
from mission.localmap import LocalElevationMap
from mission.traversability import neighbour_tau, tau_window


def sensing_model(tau_table_steps: tuple[float, float] | None = None) -> FuzzyModel:
    """The fuzzy tau model of ``mps run``'s sensing (mission.fuzzy's).

    ``tau_table_steps``: its lookup table's node spacing (degrees, metres; sim.episode.RunOptions);
    None keeps mission.fuzzy's default.
    """
    from dataclasses import replace

    from mission.fuzzy import FuzzyConfig

    cfg = FuzzyConfig()
    if tau_table_steps is not None:
        slope_step, rough_step = tau_table_steps
        cfg = replace(cfg, table_steps=(float(slope_step), float(rough_step)))
    return FuzzyModel(cfg)


def add_points_near(
    lmap: LocalElevationMap, points: np.ndarray, origin: np.ndarray, max_range_m: float | None
) -> int:
    """Add the (M, 3) world points within ``max_range_m`` horizontal metres of ``origin``; how many landed."""
    pts = points
    if max_range_m is not None and pts.size:
        d2 = (pts[:, 0] - origin[0]) ** 2 + (pts[:, 1] - origin[1]) ** 2
        pts = pts[d2 <= max_range_m * max_range_m]
    return lmap.add_points(pts) if pts.size else 0


class SensedMap:
    """A local elevation map centred on a robot and the tau it says (module docstring).

    Args:
        shape: (rows, cols) cells of the local window.
        cell_size: metres per cell (the terrain's).
        centre_xy: world (x, y) metres the window is first centred on (the robot's start).
        model: the fuzzy tau model (default: mission.fuzzy's).
        map_range_m: hits farther than this (horizontal metres from the sensor) are not added; None: all.
    """

    def __init__(
        self,
        shape: tuple[int, int],
        cell_size: float,
        centre_xy: tuple[float, float],
        *,
        model: FuzzyModel | None = None,
        map_range_m: float | None = 15.0,
    ) -> None:
        self.map = LocalElevationMap(shape, cell_size, centre_xy)
        self.model = model if model is not None else FuzzyModel()
        self.map_range_m = map_range_m
        self.scans = 0

    def add_scan(self, origin: np.ndarray, points: np.ndarray) -> int:
        """Recentre the map on the sensor ``origin`` (x, y, z m) and add the scan's hit ``points`` (M, 3)."""
        self.map.recentre((float(origin[0]), float(origin[1])))
        self.scans += 1
        return add_points_near(self.map, points, origin, self.map_range_m)

    def tau(self) -> np.ndarray:
        """(rows, cols) sensed tau of the local map; NaN where the 3x3 window is not fully sensed."""
        return self.map.tau(self.model)

    def robot_cell(self) -> tuple[int, int]:
        """Local-map (row, col) of the robot (only a sensor on a robot knows it: sim.sensing)."""
        raise NotImplementedError("a SensedMap without a robot needs an explicit cell")

    def _view(
        self, cell: tuple[int, int] | None, blocked: np.ndarray | None, grid_origin: tuple[int, int]
    ) -> tuple[np.ndarray, int, int, np.ndarray, tuple[int, int]]:
        """(sensed tau, grid row, grid col, grid obstacle mask, grid-to-map offset) for the readers below."""
        tau = self.tau()
        if blocked is None:  # the local map is the grid
            r, c = self.robot_cell() if cell is None else cell
            return tau, int(r), int(c), np.zeros(tau.shape, dtype=bool), (0, 0)
        o_r, o_c = self.map.origin_cell
        offset = (int(grid_origin[0]) - o_r, int(grid_origin[1]) - o_c)
        if cell is None:
            lr, lc = self.robot_cell()
            cell = (lr - offset[0], lc - offset[1])
        return tau, int(cell[0]), int(cell[1]), np.asarray(blocked, dtype=bool), offset

    def tau_window(
        self,
        cell: tuple[int, int] | None = None,
        radius: int = 1,
        *,
        blocked: np.ndarray | None = None,
        grid_origin: tuple[int, int] = (0, 0),
        obstacle: float = float("nan"),
        unknown: float = float("nan"),
    ) -> np.ndarray:
        """The sensed (2 radius + 1)^2 tau window around a cell (row 0 south), by the one definition.

        :func:`mission.traversability.tau_window` on the sensed per-cell tau map. Without ``blocked`` the
        window is on the local map, centred on ``cell`` (default: the robot's); cells off the map read
        ``obstacle``, unsensed ones ``unknown``. With a planning grid's ``blocked`` mask, ``cell``
        (default: the robot's) is a grid cell, grid cell (0, 0) is world cell ``grid_origin`` (row,
        col), and off-grid or blocked cells read ``obstacle``.
        """
        tau, r, c, mask, offset = self._view(cell, blocked, grid_origin)
        return tau_window(tau, r, c, radius, blocked=mask, offset=offset, obstacle=obstacle, unknown=unknown)

    def neighbour_tau(
        self,
        cell: tuple[int, int] | None = None,
        *,
        blocked: np.ndarray | None = None,
        grid_origin: tuple[int, int] = (0, 0),
        obstacle: float = float("nan"),
        unknown: float = float("nan"),
    ) -> np.ndarray:
        """Sensed tau_1..tau_8 (N, NE, E, SE, S, SW, W, NW) around a cell; arguments of :meth:`tau_window`.

        :func:`mission.traversability.neighbour_tau`, the function the training env reads, on the
        sensed map.
        """
        tau, r, c, mask, offset = self._view(cell, blocked, grid_origin)
        return neighbour_tau(tau, r, c, blocked=mask, offset=offset, obstacle=obstacle, unknown=unknown)
