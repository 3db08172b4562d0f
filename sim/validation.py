"""Hardware-realistic policy validation (issue 6): every controller on the physics UGV and on the grid.

For each terrain source (a real DEM tile) :func:`validate` draws seeded episodes
(:func:`policies.validation_grid.draw_episodes`: a ``size x size`` crop, start, goal, optional virtual
obstacles) and runs every controller twice on each: on the grid abstraction (exactly what ``mps eval``
measures) and on the physics UGV (MuJoCo, sim.world + sim.follower, LiDAR sensing). A policy that wins
on the grid and fails in physics shows up as a ``grid_only`` failure in the table.

The physics episode
-------------------
The crop is the middle of a physics tile padded by :attr:`ValidationConfig.pad_cells` on every side
(the real tile's own neighbours where the crop has them, the edge heights repeated otherwise), so the
robot fits on the crop's border cells; grid cell (r, c) is physics cell (r + pad, c + pad). The robot
settles braked, faces its first waypoint and then, by controller kind:

* policies (``a2c``, ``dqn``, ``q``, ``greedy``, ``random``): at each *cell arrival* (within
  ``reach_m`` of the target cell centre; the follower never stops between cells) the policy picks the
  next cell from the **sensed** state: the 8 neighbour taus (or the 5x5 patch) of the UGV's
  :class:`sim.sensing.TerrainSensor` (LiDAR at 10 Hz -> local elevation map -> fuzzy tau; a cell the
  LiDAR has not covered reads ``unknown_tau``; off-grid and obstacle cells read -1 as in training) and
  the subgoal direction on the approximate path. The approximate path, its progress and its re-plans
  are those of a lockstep :class:`policies.env.TerrainNavEnv` stepped with the same moves, so the
  policy's subgoal logic is the one it was trained with. A move into an obstacle or off the grid is a
  bump (the robot stays), as on the grid.
* ``astar``: the follower drives the oracle's planned cells (centres) as one route.
* ``ga``: the follower drives the GA walk's own steps (mission.ga.walk planned on the crop's DEM, the
  thesis's perfect-sensing assumption; docs/validation.md).

An episode ends at the first of: goal (``success``), the grid's step limit (``step_limit``, policies),
``tipover`` / ``stuck`` (:class:`sim.trials.TrialLimits`: |roll|, |pitch| or tilt past ``tip_deg``; no
``stuck_progress_m`` of route progress within ``stuck_s``), ``off_patch`` (left the padded tile),
``timeout`` (``max_time_s`` of sim time, or the per-cell bound below) or ``diverged`` (PhysicsError).

Physics record (JSON-ready): ``outcome``, ``success``, ``time_s`` (release to end), ``path_m`` (driven
xy length), ``xte_mean_m``/``xte_max_m`` (distance from the executed positions at 10 Hz to the polyline
of the controller's own waypoints, start first), ``max_roll_deg``/``max_pitch_deg``, ``energy_j`` (wheel
work, sum |torque x wheel speed| dt per physics step, as sim.trials), ``mean_tau`` (true DEM tau of the
grid cells entered), ``decisions``, ``bumps``, ``tau8_mae`` (mean |sensed - true| of the neighbour taus
the policy read; unknown cells excluded), ``unknown_share`` (share of neighbour readings not sensed yet),
``blocked_cells_entered`` (virtual obstacle cells the robot's centre passed through, corner cutting),
``cells`` and ``path_xy`` (2 Hz); on a failure ``end`` (:meth:`_Drive.end_context`: the cell, its
slope and tau, the heading error to the current target, the grade towards it, roll, pitch) with
``failure_kind`` and ``within_limits`` (:func:`policies.validation_grid.failure_kind`).

The grid twin
-------------
Every grid record also carries the twin's prediction of the physics verdict
(:func:`policies.validation_grid.twin_verdict` with :attr:`ValidationConfig.robot`, the UGV's measured
limits of mission.robot_limits), and the table puts predicted and physics success side by side. The
``astar`` oracle and the ``ga`` walk plan with the same limits (they keep off cells under the tau
threshold when they can).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mission.features import slope_map_deg
from mission.ga import closest_point_on_polyline
from mission.grid import center_of
from mission.robot_limits import RobotLimits
from mission.route_shaping import drivable_route, polyline_cells
from models.errors import InputError, PhysicsError
from models.outputs import prepare_out_dir, write_json, write_text
from models.scene import RobotPlacement
from models.signals import finalising
from models.terrain import Terrain
from policies.env import OBSTACLE_OBS, TerrainNavEnv, patch_observation, thesis_observation
from policies.policy import AstarPolicy, Policy, load_policy
from policies.validation_grid import (
    CONTROLLERS,
    ROUTE_CONTROLLERS,
    Episode,
    aggregate,
    check_controller,
    crop_slope_p90,
    failure_kind,
    ga_grid_run,
    markdown_table,
    nav_config,
    policy_grid_run,
    select_episodes,
    twin_verdict,
)
from sim.follower import make_follower
from sim.sensing import TerrainSensor
from sim.trials import TrialLimits, WheelMeter
from sim.world import World, quat_to_euler

_ROBOT = "ugv1"  # sim.trials' meter reads this robot's wheels


@dataclass(frozen=True)
class ValidationConfig:
    """Settings of one validation run (cells are 1 m; metres, seconds, m/s).

    Attributes:
        size: crop side in cells.
        episodes: episodes per terrain source.
        seed: fixes every episode's layout (start/goal pairs) and the physics noise.
        obstacle_fraction: share of cells under virtual obstacles (known no-go cells, not physical).
        path_planner: approximate-path estimator of the env (``rrtstar`` as training, ``astar``, ``prm``).
        speed_mps: cruise speed of the follower; also the grid's time per metre.
        reach_m: a policy-driven UGV picks its next cell this close to the target cell centre.
        goal_radius_m: the episode succeeds once the robot's centre is this close to the goal cell's
            centre (half a cell: the robot stands in the goal cell), checked every control tick.
        unknown_tau: the tau a policy reads for a neighbour its LiDAR has not sensed (as sim.mission_task).
        lidar: LiDAR preset (sim.lidar.PRESETS).
        map_cells: side of the UGV's local elevation map, cells.
        pad_cells: physics margin around the crop, cells.
        s_per_cell: sim-time bound per grid step of a policy (its step limit times this), seconds.
        limits: tip-over, stuck and time limits (sim.trials.TrialLimits; ``max_time_s`` bounds route
            controllers, ``speed_mps`` there is ignored in favour of ``speed_mps`` here).
        weights: controller name -> weights file for the learned ones (default: the shipped weights).
        robot: the physics UGV's measured limits the grid twin predicts with (mission.robot_limits).
        raw_routes: hand the route controllers' grid routes to the follower as they are, instead of
            made drivable (mission.route_shaping.drivable_route: no loops, no staircases).
        max_slope_p90: keep only crops with nine cells in ten under this slope (degrees; gentle ground,
            policies.validation_grid.select_episodes); None keeps every draw.
    """

    size: int = 30
    episodes: int = 10
    seed: int = 0
    obstacle_fraction: float = 0.0
    path_planner: str = "rrtstar"
    speed_mps: float = 1.0
    reach_m: float = 0.45
    goal_radius_m: float = 0.5
    unknown_tau: float = 0.5
    lidar: str = "light"
    map_cells: int = 33
    pad_cells: int = 3
    s_per_cell: float = 4.0
    limits: TrialLimits = field(default_factory=lambda: TrialLimits(stuck_s=10.0, max_time_s=300.0))
    weights: tuple[tuple[str, str], ...] = ()
    robot: RobotLimits = field(default_factory=RobotLimits)
    raw_routes: bool = False
    max_slope_p90: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.size, bool) or not isinstance(self.size, int) or self.size < 5:
            raise InputError(f"expected an integer >= 5 cells, got {self.size!r}", field="size")
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int) or self.episodes < 1:
            raise InputError(f"expected an integer >= 1, got {self.episodes!r}", field="episodes")
        for name in ("speed_mps", "reach_m", "goal_radius_m", "s_per_cell"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"expected a positive number, got {v!r}", field=name)
        if not 0.0 <= self.unknown_tau <= 1.0:
            raise InputError(f"expected a tau in [0, 1], got {self.unknown_tau!r}", field="unknown_tau")
        if not 0.0 <= self.obstacle_fraction < 0.6:
            raise InputError(
                f"expected a fraction in [0, 0.6), got {self.obstacle_fraction!r}", field="obstacle_fraction"
            )
        if not isinstance(self.pad_cells, int) or self.pad_cells < 2:
            raise InputError(f"expected an integer >= 2 cells, got {self.pad_cells!r}", field="pad_cells")
        p90 = self.max_slope_p90
        if p90 is not None and not (isinstance(p90, int | float) and 0.0 < p90 <= 90.0):
            raise InputError(f"expected degrees in (0, 90], got {p90!r}", field="max_slope_p90")
        for name, _ in self.weights:
            if name not in ("a2c", "dqn", "q"):
                raise InputError(f"weights are for a2c, dqn or q, not {name!r}", field="weights")


# ------------------------------------------------------------------------------------------------------
# The physics tile


def _tile_source(episode: Episode) -> str | None:
    """The DEM source (path or ``builtin``) the episode's crop was cut from, or None (generated terrain)."""
    from policies.tiles import load_tile, resolve_sources

    sources, _ = resolve_sources(episode.source)
    for s in sources:
        if load_tile(s).name == episode.layout.source:
            return s
    return None


def physics_terrain(episode: Episode, pad: int, cell_size: float = 1.0) -> Terrain:
    """The crop padded by ``pad`` cells: the tile's own neighbours when it has them, edge heights else."""
    lay = episode.layout
    n_r, n_c = lay.height.shape
    h = None
    src = _tile_source(episode)
    if lay.origin is not None and src is not None:
        from policies.tiles import load_tile

        tile = load_tile(src)
        r0, c0 = lay.origin
        rows, cols = tile.shape
        if r0 - pad >= 0 and c0 - pad >= 0 and r0 + n_r + pad <= rows and c0 + n_c + pad <= cols:
            big = np.array(
                tile.height[r0 - pad : r0 + n_r + pad, c0 - pad : c0 + n_c + pad], dtype=np.float64
            )
            crop = tile.height[r0 : r0 + n_r, c0 : c0 + n_c]
            h = big - float(np.min(crop))  # the layout's heights are the crop minus its minimum
    if h is None:
        h = np.pad(np.asarray(lay.height, dtype=np.float64), pad, mode="edge")
    return Terrain(height=h, cell_size=cell_size, name=f"validate:{Path(episode.source).name}")


# ------------------------------------------------------------------------------------------------------
# One physics drive


class _Drive:
    """World, follower, sensor and meters of one physics episode; ``tick()`` advances one control period."""

    def __init__(
        self,
        episode: Episode,
        cfg: ValidationConfig,
        rng: np.random.Generator,
        first_xy: tuple[float, float],
        sensing: bool = True,
    ) -> None:
        self.cfg = cfg
        self.pad = cfg.pad_cells
        self.rng = rng
        self.terrain = physics_terrain(episode, self.pad)
        self.cell = self.terrain.cell_size
        lay = episode.layout
        sx, sy = self.xy_of(lay.start)
        fx, fy = first_xy
        yaw = math.atan2(fy - sy, fx - sx) if math.hypot(fx - sx, fy - sy) > 1e-9 else 0.0
        yaw += float(rng.uniform(-cfg.limits.yaw_jitter_rad, cfg.limits.yaw_jitter_rad))
        self.world = World.build(self.terrain, [RobotPlacement(_ROBOT, "ugv", sx, sy, yaw)])
        self.follower = make_follower(self.world, _ROBOT, speed=cfg.speed_mps)
        # a route drive reads nothing from the LiDAR (the route is planned on the grid): no scans, the
        # same physics (the sensor only reads the world)
        shape = (cfg.map_cells,) * 2
        self.sensor = TerrainSensor(self.world, _ROBOT, lidar=cfg.lidar, map_shape=shape) if sensing else None
        self.meter = WheelMeter(self.world)
        self.ticks = 0
        self.positions: list[tuple[float, float]] = [(sx, sy)]
        self.driven = 0.0
        self._last = (sx, sy)
        self.max_roll = self.max_pitch = self.max_tilt = 0.0
        self.roll = self.pitch = self.tilt = 0.0
        self.yaw = yaw
        self.progress_base = 0.0  # route progress of the routes already finished (m)
        self.progress_hist: list[float] = []
        self.t0 = 0.0

    def xy_of(self, cell: tuple[int, int]) -> tuple[float, float]:
        """Physics-tile metres of a grid cell's centre."""
        return center_of(cell[0] + self.pad, cell[1] + self.pad, self.cell)

    def grid_cell(self, x: float, y: float) -> tuple[int, int]:
        """The grid cell under physics-tile point (x, y) (may lie off the grid)."""
        return math.floor(y / self.cell) - self.pad, math.floor(x / self.cell) - self.pad

    def tick(self) -> None:
        """One control period: follower, physics steps (wheel work per step), pose checks, LiDAR."""
        w = self.world
        m, d = w.model, w.data
        dt = m.opt.timestep
        self.follower.update()
        for _ in range(w.rates.control_substeps):
            mujoco.mj_step(m, d)
            self.meter.energy_j += self.meter.power_w(d) * dt
        w.check()
        self.ticks += 1
        qpos, _ = w.root_state(_ROBOT)
        x, y = float(qpos[0]), float(qpos[1])
        self.driven += math.hypot(x - self._last[0], y - self._last[1])
        self._last = (x, y)
        self.roll, self.pitch, self.yaw = quat_to_euler(qpos[3:7])
        qx, qy = qpos[4], qpos[5]
        self.tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))
        self.max_roll = max(self.max_roll, abs(self.roll))
        self.max_pitch = max(self.max_pitch, abs(self.pitch))
        self.max_tilt = max(self.max_tilt, self.tilt)
        if self.ticks % 5 == 0:  # 10 Hz at the 50 Hz control rate
            self.positions.append((x, y))
        self.progress_hist.append(self.progress_base + self.follower.progress_m)
        if self.sensor is not None and self.ticks % self.sensor.every == 0:
            self.sensor.update(self.rng)

    def settle(self) -> None:
        """Stand braked for the settle time, then take a first scan."""
        while self.world.time_s < self.cfg.limits.settle_s:
            self.tick()
        if self.sensor is not None:
            self.sensor.update(self.rng)
        self.t0 = self.world.time_s
        self.progress_hist.clear()
        self.meter.energy_j = 0.0
        self.driven = 0.0
        self.max_roll = self.max_pitch = self.max_tilt = 0.0
        qpos, _ = self.world.root_state(_ROBOT)
        self._last = (float(qpos[0]), float(qpos[1]))
        self.positions = [self._last]

    def new_route(self, points_xy: list[tuple[float, float]]) -> None:
        """Hand the follower a new route; its progress so far is kept for the stuck check."""
        if self.follower.route is not None:
            self.progress_base += self.follower.progress_m
        self.follower.set_route(points_xy)

    def at_goal(self, goal_xy: tuple[float, float]) -> bool:
        """Whether the robot's centre is within ``goal_radius_m`` of ``goal_xy`` (physics-tile metres)."""
        x, y = self._last
        return math.hypot(goal_xy[0] - x, goal_xy[1] - y) <= self.cfg.goal_radius_m

    def failure(self, time_limit_s: float) -> tuple[str, str] | None:
        """The end condition that holds now, if any (tip-over, off the tile, stuck, time)."""
        lim = self.cfg.limits
        tip = math.radians(lim.tip_deg)
        elapsed = self.world.time_s - self.t0
        if abs(self.roll) > tip or abs(self.pitch) > tip or self.tilt > tip:
            r, p = math.degrees(self.roll), math.degrees(self.pitch)
            return "tipover", f"roll {r:.0f} deg, pitch {p:.0f} deg at {elapsed:.1f} s"
        x, y = self._last
        wd, dp = self.terrain.extent_m
        e = lim.edge_margin_m
        if not (e <= x <= wd - e and e <= y <= dp - e):
            return "off_patch", f"left the tile at ({x:.1f}, {y:.1f}) m after {elapsed:.1f} s"
        n = max(1, round(lim.stuck_s / self.world.rates.control_dt))
        h = self.progress_hist
        if len(h) > n and h[-1] - h[-1 - n] < lim.stuck_progress_m and not self.follower.done:
            return "stuck", f"< {lim.stuck_progress_m:g} m of route progress in {lim.stuck_s:g} s"
        if elapsed >= time_limit_s:
            return "timeout", f"no end after {elapsed:.1f} s of sim time"
        return None

    def end_context(
        self, episode: Episode, waypoints: list[tuple[float, float]], target: tuple[float, float] | None
    ) -> dict:
        """Where and how the robot stood when the episode ended (grid frame; degrees).

        ``cell`` under the robot, that cell's ``slope_deg`` (the per-cell slope feature) and ``tau``;
        ``heading_error_deg`` between the robot's heading and its current target (``target``, or for a
        route the waypoint after the one closest to the robot); ``grade_deg``, the grade of the move from
        the robot's cell to the target's (+ uphill); roll and pitch. :func:`failure_kind` names the failure
        from it.
        """
        x, y = self._last
        r, c = self.grid_cell(x, y)
        lay = episode.layout
        n = lay.tau.shape[0]
        r, c = min(max(r, 0), n - 1), min(max(c, 0), n - 1)
        if target is None and waypoints:
            wp = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
            k = int(np.argmin(np.hypot(wp[:, 0] - x, wp[:, 1] - y)))
            target = tuple(wp[min(k + 1, len(wp) - 1)])
        out = {
            "cell": [r, c],
            "slope_deg": float(slope_map_deg(lay.height, self.cell)[r, c]),
            "tau": float(lay.tau[r, c]),
            "heading_error_deg": None,
            "grade_deg": None,
            "roll_deg": math.degrees(self.roll),
            "pitch_deg": math.degrees(self.pitch),
        }
        if target is not None and math.hypot(target[0] - x, target[1] - y) > 1e-6:
            want = math.atan2(target[1] - y, target[0] - x)
            turn = (want - self.yaw + math.pi) % (2 * math.pi) - math.pi
            out["heading_error_deg"] = abs(math.degrees(turn))
            tr, tc = self.grid_cell(*target)
            if 0 <= tr < n and 0 <= tc < n and (tr, tc) != (r, c):
                dist = self.cell * math.hypot(tr - r, tc - c)
                rise = float(lay.height[tr, tc] - lay.height[r, c])
                out["grade_deg"] = math.degrees(math.atan2(rise, dist))
        return out

    def record(
        self,
        outcome: str,
        detail: str | None,
        episode: Episode,
        waypoints: list[tuple[float, float]],
        extra: dict,
        target: tuple[float, float] | None = None,
    ) -> dict:
        """The physics record of the module docstring (grid-frame metres for paths)."""
        off = self.pad * self.cell
        pos = np.asarray(self.positions, dtype=np.float64) - off
        wp = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2) - off
        if len(wp) >= 1 and len(pos):
            q = closest_point_on_polyline(pos, wp)
            xte = np.hypot(*(pos - q).T)
            xte_mean: float | None = float(xte.mean())
            xte_max: float | None = float(xte.max())
        else:
            xte_mean = xte_max = None
        n = episode.layout.tau.shape[0]
        cells: list[tuple[int, int]] = []
        for x, y in pos:
            c = (math.floor(y / self.cell), math.floor(x / self.cell))
            if 0 <= c[0] < n and 0 <= c[1] < n and (not cells or cells[-1] != c):
                cells.append(c)
        tau = episode.layout.tau
        mean_tau = float(np.mean([tau[r, c] for r, c in cells[1:]])) if len(cells) > 1 else None
        blocked = int(sum(bool(episode.layout.blocked[r, c]) for r, c in cells))
        return {
            "outcome": outcome,
            "success": outcome == "success",
            "detail": detail,
            "time_s": float(self.world.time_s - self.t0),
            "path_m": float(self.driven),
            "xte_mean_m": xte_mean,
            "xte_max_m": xte_max,
            "max_roll_deg": math.degrees(self.max_roll),
            "max_pitch_deg": math.degrees(self.max_pitch),
            "max_tilt_deg": math.degrees(self.max_tilt),
            "energy_j": float(self.meter.energy_j),
            "mean_tau": mean_tau,
            "blocked_cells_entered": blocked,
            "cells": [list(c) for c in cells],
            "path_xy": np.vstack([pos[::5], pos[-1:]]).round(2).tolist(),
            "end": None if outcome == "success" else self.end_context(episode, waypoints, target),
            **extra,
        }


def _sensed_tau8(drive: _Drive, env: TerrainNavEnv, cell: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(what the policy reads, the sensed values with NaN where unknown) for the 8 neighbours of ``cell``.

    The one neighbour-tau definition (mission.traversability.neighbour_tau) on the UGV's sensed map:
    off-grid and obstacle cells -1, a free neighbour not sensed yet ``unknown_tau``.
    """
    assert drive.sensor is not None  # a policy drive senses
    sensed = drive.sensor.neighbour_tau(
        cell, blocked=env.active_layout.blocked, grid_origin=(drive.pad, drive.pad), obstacle=OBSTACLE_OBS
    )
    return np.where(np.isnan(sensed), drive.cfg.unknown_tau, sensed), sensed


def _sensed_patch(drive: _Drive, env: TerrainNavEnv, cell: tuple[int, int], radius: int) -> np.ndarray:
    """The (2 radius + 1)^2 sensed tau window of the ``patch`` variant (obstacles/off-grid -1)."""
    assert drive.sensor is not None  # a policy drive senses
    return drive.sensor.tau_window(
        cell,
        radius,
        blocked=env.active_layout.blocked,
        grid_origin=(drive.pad, drive.pad),
        obstacle=OBSTACLE_OBS,
        unknown=drive.cfg.unknown_tau,
    )


def _observation(drive: _Drive, env: TerrainNavEnv, policy: Policy, stats: dict) -> np.ndarray:
    """The policy's observation at the env's cell, its tau read from the UGV's sensed map."""
    cell = env.cell
    if policy.variant == "patch":
        cfg = env.config
        here, sub, (gx, gy) = env.agent_xy(), env.subgoal_xy(), env.goal_xy()
        goal_d = math.hypot(gx - here[0], gy - here[1]) / env.cell_size
        return patch_observation(
            env.subgoal_angle(),
            math.hypot(sub[0] - here[0], sub[1] - here[1]) / env.cell_size,
            math.atan2(gy - here[1], gx - here[0]) if goal_d > 0 else 0.0,
            goal_d,
            _sensed_patch(drive, env, cell, cfg.patch_radius),
            env.last_action,
            lookahead_cells=cfg.lookahead_cells,
            size=cfg.size,
        )
    if policy.variant != "thesis":
        raise InputError(
            f"physics validation reads the 'thesis' or 'patch' state, not {policy.variant!r}",
            field="controller",
        )
    tau8, sensed = _sensed_tau8(drive, env, cell)
    true8 = env.neighbour_tau()
    free = true8 >= 0
    known = free & np.isfinite(sensed)
    stats["readings"] += int(free.sum())
    stats["unknown"] += int((free & ~np.isfinite(sensed)).sum())
    if known.any():
        stats["abs_err"] += float(np.abs(sensed[known] - true8[known]).sum())
        stats["known"] += int(known.sum())
    return thesis_observation(env.subgoal_angle(), tau8)


def drive_policy(episode: Episode, policy: Policy, cfg: ValidationConfig, rng: np.random.Generator) -> dict:
    """Drive a per-cell policy on the physics UGV (module docstring); returns the physics record."""
    env = TerrainNavEnv(
        nav_config(
            episode.source,
            cfg.size,
            obstacle_fraction=cfg.obstacle_fraction,
            path_planner=cfg.path_planner,
            variant=policy.variant,
        )
    )
    env.reset(seed=episode.seed)
    policy.reset(env)
    lay = env.active_layout
    if (lay.start, lay.goal) != (episode.layout.start, episode.layout.goal):
        raise InputError(f"lockstep env drew another episode for seed {episode.seed}", field="episode")
    drive = _Drive(episode, cfg, rng, env.subgoal_xy())
    drive.settle()
    limit = env.config.step_limit
    time_limit = limit * cfg.s_per_cell
    stats = {"readings": 0, "unknown": 0, "abs_err": 0.0, "known": 0}
    waypoints = [drive.xy_of(lay.start)]
    goal_xy = drive.xy_of(lay.goal)
    target: tuple[float, float] | None = None
    bumps = 0
    outcome = detail = None
    try:
        while outcome is None:
            x, y = drive._last
            if target is None or math.hypot(target[0] - x, target[1] - y) <= cfg.reach_m:
                if env.steps >= limit:
                    outcome, detail = "step_limit", f"{limit} decisions without reaching the goal"
                    break
                obs = _observation(drive, env, policy, stats)
                before = env.cell
                env.step(policy.act(obs, deterministic=True, rng=rng))
                if env.cell == before:
                    bumps += 1
                    continue
                target = drive.xy_of(env.cell)
                waypoints.append(target)
                drive.new_route([target])
            drive.tick()
            if drive.at_goal(goal_xy):
                outcome, detail = "success", f"goal reached after {drive.world.time_s - drive.t0:.1f} s"
                break
            end = drive.failure(time_limit)
            if end is not None:
                outcome, detail = end
    except PhysicsError as exc:
        outcome, detail = "diverged", str(exc)
    extra = {
        "decisions": int(env.steps),
        "bumps": bumps,
        "replans": int(env.replans),
        "tau8_mae": stats["abs_err"] / stats["known"] if stats["known"] else None,
        "unknown_share": stats["unknown"] / stats["readings"] if stats["readings"] else None,
    }
    return drive.record(outcome, detail, episode, waypoints, extra, target)


def drive_route(
    episode: Episode, points_xy: list[tuple[float, float]], cfg: ValidationConfig, rng: np.random.Generator
) -> dict:
    """Drive a route planned on the grid (grid-frame metres, start first) on the physics UGV.

    Success is the robot within ``goal_radius_m`` of the goal cell's centre; a route the grid planner
    did not bring to the goal is still driven and scored (it ends as ``route_end``).
    """
    off = cfg.pad_cells * 1.0
    pts = [(float(x) + off, float(y) + off) for x, y in points_xy]
    drive = _Drive(episode, cfg, rng, pts[1] if len(pts) > 1 else pts[0], sensing=False)
    drive.settle()
    gx, gy = drive.xy_of(episode.layout.goal)
    length = float(np.hypot(*np.diff(np.asarray(pts), axis=0).T).sum()) if len(pts) > 1 else 0.0
    time_limit = min(cfg.limits.max_time_s, 3.0 * length / cfg.speed_mps + 20.0)
    outcome = detail = None
    if len(pts) < 2:
        outcome, detail = "no_route", "the grid planner produced no step"
    try:
        if outcome is None:
            drive.new_route(pts[1:])
        while outcome is None:
            drive.tick()
            if drive.at_goal((gx, gy)):
                outcome, detail = "success", f"goal reached after {drive.world.time_s - drive.t0:.1f} s"
                break
            if drive.follower.done:
                x, y = drive._last
                outcome, detail = "route_end", f"route ended {math.hypot(gx - x, gy - y):.2f} m from the goal"
                break
            end = drive.failure(time_limit)
            if end is not None:
                outcome, detail = end
    except PhysicsError as exc:
        outcome, detail = "diverged", str(exc)
    return drive.record(
        outcome,
        detail,
        episode,
        pts,
        {"decisions": 0, "bumps": 0, "replans": 0, "tau8_mae": None, "unknown_share": None},
    )


def route_to_drive(
    episode: Episode, grid: dict, controller: str, cfg: ValidationConfig
) -> list[tuple[float, float]]:
    """The route (grid-frame metres, start first) a route controller's grid run hands the follower.

    The grid run's points (A*: its cell centres; GA: its walk, finished on the goal centre), made
    drivable (mission.route_shaping: loops and staircases out, no weaker cell crossed) unless
    ``cfg.raw_routes``.
    """
    pts = grid.get("points_xy") or [center_of(r, c, 1.0) for r, c in grid["cells"]]
    pts = [(float(x), float(y)) for x, y in pts]
    if controller == "ga" and grid["success"]:  # the walk stops within 1 m: finish on the goal
        pts = [*pts, center_of(*episode.layout.goal, 1.0)]
    if cfg.raw_routes:
        return pts
    lay = episode.layout
    return drivable_route(pts, lay.tau, 1.0, blocked=lay.blocked, tau_min=cfg.robot.tau_threshold)


# ------------------------------------------------------------------------------------------------------
# The whole run


def load_controllers(names: list[str], cfg: ValidationConfig) -> dict[str, Policy | None]:
    """Check every controller name and load the policies' weights up front (InputError on a missing one)."""
    weights = dict(cfg.weights)
    out: dict[str, Policy | None] = {}
    for name in names:
        check_controller(name)
        if name in out:
            raise InputError(f"controller {name!r} given twice", field="controller")
        if name == "astar":  # the oracle plans with the robot's limits, the grid twin's
            out[name] = AstarPolicy(limits=cfg.robot)
        else:
            out[name] = None if name == "ga" else load_policy(name, weights.get(name))
    return out


def _source_label(source: str) -> str:
    return Path(source).name if source not in ("procedural", "flat", "builtin", "eval", "train") else source


def validate(
    controllers: list[str],
    sources: list[str],
    config: ValidationConfig | None = None,
    *,
    progress=None,
) -> dict:
    """Run every controller on every source's seeded episodes, on the grid and in physics.

    Returns ``{"config", "controllers", "tiles", "rows", "episodes", "wall_s"}``: ``rows`` is
    :func:`policies.validation_grid.aggregate`'s table, ``episodes`` the paired records
    ``{"controller", "tile", "source", "index", "seed", "start", "goal", "grid", "physics"}``.
    ``progress`` is an optional callable ``(done, total, label)``.
    """
    cfg = config if config is not None else ValidationConfig()
    if not controllers:
        raise InputError("expected at least one controller", field="controller")
    if not sources:
        raise InputError("expected at least one terrain source", field="dem")
    policies = load_controllers(list(controllers), cfg)
    t0 = time.perf_counter()
    draws = {
        s: select_episodes(
            s,
            size=cfg.size,
            seed=cfg.seed,
            episodes=cfg.episodes,
            obstacle_fraction=cfg.obstacle_fraction,
            path_planner=cfg.path_planner,
            max_slope_p90=cfg.max_slope_p90,
        )
        for s in sources
    }
    total = len(sources) * cfg.episodes * len(policies)
    done = 0
    records = []
    for source, episodes in draws.items():
        envs: dict[str, TerrainNavEnv] = {}
        for ep in episodes:
            for name, policy in policies.items():
                rng = np.random.default_rng([cfg.seed, ep.index, CONTROLLERS.index(name)])
                if policy is None:
                    grid = ga_grid_run(ep, speed_mps=cfg.speed_mps, limits=cfg.robot)
                else:
                    env = envs.get(policy.variant)
                    if env is None:
                        env = envs[policy.variant] = TerrainNavEnv(
                            nav_config(
                                source,
                                cfg.size,
                                obstacle_fraction=cfg.obstacle_fraction,
                                path_planner=cfg.path_planner,
                                variant=policy.variant,
                            )
                        )
                    grid = policy_grid_run(
                        env,
                        policy,
                        ep,
                        speed_mps=cfg.speed_mps,
                        rng=np.random.default_rng([cfg.seed, ep.index, 99]),
                    )
                if name in ROUTE_CONTROLLERS:
                    pts = route_to_drive(ep, grid, name, cfg)
                    grid["route_xy"] = [[round(x, 3), round(y, 3)] for x, y in pts]
                    # the twin walks the route the robot is given (the same cells, fewer turns)
                    under = polyline_cells(pts, 1.0, ep.layout.tau.shape)
                    walked = {**grid, "cells": [list(c) for c in under]}
                    grid.update(twin_verdict(ep, walked, controller=name, limits=cfg.robot))
                    phys = drive_route(ep, pts, cfg, rng)
                else:
                    assert policy is not None  # only "ga" has no policy, and it drives a route
                    grid.update(twin_verdict(ep, grid, controller=name, limits=cfg.robot))
                    phys = drive_policy(ep, policy, cfg, rng)
                if phys["end"] is not None:
                    phys.update(failure_kind(phys["outcome"], phys["end"], cfg.robot))
                records.append(
                    {
                        "controller": name,
                        "tile": _source_label(source),
                        "source": source,
                        "index": ep.index,
                        "seed": ep.seed,
                        "start": list(ep.layout.start),
                        "goal": list(ep.layout.goal),
                        "shortest_steps": ep.layout.shortest_steps,
                        "slope_p90_deg": round(crop_slope_p90(ep.layout), 2),
                        "grid": grid,
                        "physics": phys,
                    }
                )
                done += 1
                if progress is not None:
                    progress(done, total, f"{name} {_source_label(source)} #{ep.index}")
    cfg_d = asdict(cfg)
    return {
        "config": cfg_d,
        "controllers": list(policies),
        "tiles": [{"tile": _source_label(s), "source": s} for s in sources],
        "rows": aggregate(records),
        "episodes": records,
        "wall_s": time.perf_counter() - t0,
    }


# ------------------------------------------------------------------------------------------------------
# Outputs


def write_validation(result: dict, out_dir: str | Path, *, command: str | None = None) -> dict[str, Path]:
    """Write validation.json, validation.md and the plots into ``out_dir``; returns their paths.

    validation.json and validation.md are written atomically, with SIGINT/SIGTERM held (models.signals).
    """
    with finalising():
        return _write_validation(result, prepare_out_dir(out_dir), command)


def _write_validation(result: dict, out: Path, command: str | None) -> dict[str, Path]:
    paths = {"json": out / "validation.json", "md": out / "validation.md"}
    doc = dict(result)
    if command is not None:
        doc["command"] = command
    write_json(paths["json"], doc, indent=1, allow_nan=False, default=_json_default)
    paths.update(_plots(result, out))
    cfg = result["config"]
    lines = [
        "# Policy validation: grid vs physics",
        "",
        f"{cfg['episodes']} episodes per tile, {cfg['size']}x{cfg['size']} cells of 1 m, seed {cfg['seed']}, "
        f"obstacle fraction {cfg['obstacle_fraction']}, speed {cfg['speed_mps']} m/s, LiDAR "
        f"`{cfg['lidar']}`; wall time {result['wall_s']:.0f} s.",
        "",
    ]
    if command is not None:
        lines += ["```", command, "```", ""]
    lim = cfg["robot"]
    lines += [
        "Grid twin limits (mission.robot_limits): tau >= "
        f"{lim['tau_threshold']:g}, climb <= {lim['max_climb_deg']:g} deg, descent <= "
        f"{lim['max_descent_deg']:g} deg, pivot turns (>= {lim['pivot_turn_deg']:.0f} deg) on cells <= "
        f"{lim['max_pivot_slope_deg']:g} deg.",
        "",
        markdown_table(result["rows"]),
        "Outcomes in physics:",
        "",
    ]
    for r in result["rows"]:
        oc = ", ".join(f"{k} {v}" for k, v in sorted(r["outcomes"].items()))
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(r["failure_kinds"].items())) or "none"
        rules = ", ".join(f"{k} {v}" for k, v in sorted(r["predicted_failures"].items())) or "none"
        lines.append(
            f"- {r['controller']} on {r['tile']}: {oc} (grid-only failures {r['grid_only']}, "
            f"physics-only successes {r['physics_only']}); failure kinds: {kinds}, of them within "
            f"the robot's limits {r['failures_within_limits']}; twin's predicted failures: {rules}"
        )
    lines.append("")
    for key, title in (
        ("success_plot", "Success"),
        ("tau_plot", "Tau along the paths"),
        ("paths_plot", "Paths of the first episode"),
    ):
        if key in paths:
            lines += [f"![{title}]({paths[key].name})", ""]
    write_text(paths["md"], "\n".join(lines))
    return paths


def _json_default(v: Any):
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


def _plots(result: dict, out: Path) -> dict[str, Path]:
    """success.png (grid, twin, physics per controller and tile), tau.png, paths.png (first episode)."""
    from matplotlib.figure import Figure

    rows = result["rows"]
    tiles = [t["tile"] for t in result["tiles"]]
    ctrls = result["controllers"]
    paths: dict[str, Path] = {}

    fig = Figure(figsize=(4.5 * len(tiles), 3.6))
    axes = fig.subplots(1, len(tiles), squeeze=False)
    for ax, tile in zip(axes[0], tiles, strict=True):
        rs = {r["controller"]: r for r in rows if r["tile"] == tile}
        x = np.arange(len(ctrls))
        ax.bar(x - 0.27, [rs[c]["success_grid"] for c in ctrls], 0.27, label="grid (perfect motion)")
        ax.bar(x, [rs[c]["success_predicted"] for c in ctrls], 0.27, label="grid twin (predicted)")
        ax.bar(x + 0.27, [rs[c]["success_physics"] for c in ctrls], 0.27, label="physics")
        ax.set_xticks(x, ctrls)
        ax.set_ylim(0, 1.05)
        ax.set_title(tile, fontsize=9)
        ax.set_ylabel("success rate")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    paths["success_plot"] = out / "success.png"
    fig.savefig(paths["success_plot"], dpi=110)

    fig = Figure(figsize=(5, 4.5))
    ax = fig.subplots()
    for c in ctrls:
        eps = [e for e in result["episodes"] if e["controller"] == c]
        g = [e["grid"]["mean_tau"] for e in eps]
        p = [e["physics"]["mean_tau"] for e in eps]
        ok = [(a, b) for a, b in zip(g, p, strict=True) if a is not None and b is not None]
        if ok:
            grid_tau, phys_tau = zip(*ok, strict=True)
            ax.scatter(grid_tau, phys_tau, s=18, label=c)
    ax.plot([0, 1], [0, 1], "k:", lw=0.8)
    ax.set_xlabel("mean tau along the grid path")
    ax.set_ylabel("mean tau along the executed (physics) path")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    paths["tau_plot"] = out / "tau.png"
    fig.savefig(paths["tau_plot"], dpi=110)

    fig = Figure(figsize=(4.8 * len(tiles), 4.6))
    axes = fig.subplots(1, len(tiles), squeeze=False)
    for ax, t in zip(axes[0], result["tiles"], strict=True):
        first = min((e["index"] for e in result["episodes"] if e["tile"] == t["tile"]), default=None)
        eps = [e for e in result["episodes"] if e["tile"] == t["tile"] and e["index"] == first]
        if not eps:
            continue
        from policies.validation_grid import draw_episodes as _draw

        cfg = result["config"]
        lay = _draw(
            t["source"],
            size=cfg["size"],
            seeds=[eps[0]["seed"]],
            obstacle_fraction=cfg["obstacle_fraction"],
            path_planner=cfg["path_planner"],
        )[0].layout
        n = lay.tau.shape[0]
        img = np.where(lay.blocked, np.nan, lay.tau)
        im = ax.imshow(img, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, extent=(0, n, 0, n))
        for k, e in enumerate(eps):
            color = f"C{k}"
            gc = np.asarray(e["grid"]["cells"], dtype=float).reshape(-1, 2) + 0.5
            ax.plot(gc[:, 1], gc[:, 0], color=color, lw=0.8, ls=":")
            pp = np.asarray(e["physics"]["path_xy"], dtype=float).reshape(-1, 2)
            if len(pp):
                ax.plot(
                    pp[:, 0],
                    pp[:, 1],
                    color=color,
                    lw=1.4,
                    label=f"{e['controller']} ({e['physics']['outcome']})",
                )
        s, g = eps[0]["start"], eps[0]["goal"]
        ax.plot(s[1] + 0.5, s[0] + 0.5, "ko")
        ax.plot(g[1] + 0.5, g[0] + 0.5, "k*", ms=12)
        ax.set_title(f"{t['tile']} episode 0 (dotted: grid, solid: physics)", fontsize=8)
        ax.legend(fontsize=7, loc="best")
        fig.colorbar(im, ax=ax, shrink=0.8, label="tau")
    fig.tight_layout()
    paths["paths_plot"] = out / "paths.png"
    fig.savefig(paths["paths_plot"], dpi=110)
    return paths


__all__ = [
    "ValidationConfig",
    "drive_policy",
    "drive_route",
    "load_controllers",
    "physics_terrain",
    "validate",
    "write_validation",
]
