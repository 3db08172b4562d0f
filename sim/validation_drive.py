"""One physics episode of ``mps validate`` (sim.validation): a controller drives the physics UGV on a crop.

One module (over 500 lines) because it is one algorithm, the physics episode: the padded tile, the
drive as a runner task, its end conditions, the policy look-ahead and the physics record share the
drive's state.

The crop is the middle of a physics tile padded by :attr:`ValidationConfig.pad_cells` on every side
(the real tile's own neighbours where the crop has them, the edge heights repeated otherwise), so the
robot fits on the crop's border cells; grid cell (r, c) is physics cell (r + pad, c + pad). The drive
(:class:`_Drive`) is a task of the one stepping loop (sim.runner.Runner). The robot settles braked,
faces its first waypoint and then, by controller kind:

* policies (``a2c``, ``dqn``, ``q``, ``greedy``, ``random``): the policy stays
  :attr:`ValidationConfig.route_cells` chosen cells ahead of the robot and the follower drives the cells
  chosen and not yet reached as one route; each cell the robot reaches (passed on the route, or within
  ``reach_m`` of its centre) lets it pick one more (1 = the thesis's execution: pick at each cell
  arrival, drive to that cell). The robot stands facing its first chosen cell. It picks from the
  **sensed** state: the 8 neighbour taus (or the 5x5 patch) of the UGV's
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

API: ``physics_terrain(episode, pad) -> Terrain``; ``drive_policy(episode, policy, cfg, rng) -> dict`` and
``drive_route(episode, points_xy, cfg, rng) -> dict`` (the physics records); ``_Drive(episode, cfg, rng,
first_xy)`` (world, follower, sensor, meters; ``runner``, ``settle()``, ``arm(...)``, ``tick()``,
``new_route(points)``, ``record(...)``), also the physics Gymnasium env's; ``_observation(drive, env, ...)``
and ``_sensed_tau8`` (the policy's sensed state).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mission.features import slope_map_deg
from mission.ga import closest_point_on_polyline
from mission.grid import center_of
from models.errors import InputError, PhysicsError, RunError
from models.scene import RobotPlacement
from models.terrain import Terrain
from policies.env import OBSTACLE_OBS, TerrainNavEnv, patch_observation, thesis_observation
from policies.policy import Policy
from policies.validation_grid import Episode, nav_config
from sim.follower import make_follower
from sim.runner import RateCallback, Runner
from sim.sensing import TerrainSensor
from sim.trials import WheelMeter
from sim.world import World, quat_to_euler

if TYPE_CHECKING:
    from sim.validation import ValidationConfig

_ROBOT = "ugv1"  # sim.trials' meter reads this robot's wheels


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
    """World, follower, sensor and meters of one physics episode, stepped by a :class:`sim.runner.Runner`.

    The drive is the runner's task: ``before_step`` runs the follower, ``after_step`` keeps the pose
    bookkeeping, callbacks log the position (10 Hz) and scan (the LiDAR's rate), and ``termination`` is
    the episode's end (goal, route end, :meth:`failure`) once :meth:`arm` has set the goal after the
    settle time. ``self.runner.run(until=...)`` drives; the wheel work is integrated per physics step.
    """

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
        self.positions: list[tuple[float, float]] = [(sx, sy)]
        self.driven = 0.0
        self._last = (sx, sy)
        self.max_roll = self.max_pitch = self.max_tilt = 0.0
        self.roll = self.pitch = self.tilt = 0.0
        self.yaw = yaw
        self.progress_base = 0.0  # route progress of the routes already finished (m)
        self.progress_hist: list[float] = []
        self.t0 = 0.0
        self.goal_xy: tuple[float, float] | None = None  # set by arm(): the episode's end conditions hold
        self.time_limit_s = math.inf
        self.end_at_route_end = False
        self.detail: str | None = None  # the line saying why the episode ended
        callbacks = [RateCallback(10.0, self._log_position, "positions", at_start=False)]
        if self.sensor is not None:
            callbacks.append(
                RateCallback(self.sensor.lidar.config.rate_hz, self._scan, "lidar", at_start=False)
            )
        self.runner = Runner(self.world, self, callbacks, on_physics_step=self.meter.on_physics_step)
        self.runner.reset()

    @property
    def ticks(self) -> int:
        """Control ticks since the world was built."""
        return self.runner.ticks

    def tick(self) -> str | None:
        """One control period on the runner; once armed, the end reason when the episode has ended."""
        return self.runner.tick()

    def xy_of(self, cell: tuple[int, int]) -> tuple[float, float]:
        """Physics-tile metres of a grid cell's centre."""
        return center_of(cell[0] + self.pad, cell[1] + self.pad, self.cell)

    def grid_cell(self, x: float, y: float) -> tuple[int, int]:
        """The grid cell under physics-tile point (x, y) (may lie off the grid)."""
        return math.floor(y / self.cell) - self.pad, math.floor(x / self.cell) - self.pad

    # -- the runner's task (sim.runner.Task) ---------------------------------------------------------
    def initialize_episode(self, world: World) -> None:
        """Nothing to set up: the world is fresh and the robot stands braked until a route is given."""

    def before_step(self, world: World) -> None:
        """The follower writes the wheel commands."""
        self.follower.update()

    def after_step(self, world: World) -> None:
        """Pose bookkeeping: driven length, roll / pitch / tilt and their maxima, route progress."""
        qpos, _ = world.root_state(_ROBOT)
        x, y = float(qpos[0]), float(qpos[1])
        self.driven += math.hypot(x - self._last[0], y - self._last[1])
        self._last = (x, y)
        self.roll, self.pitch, self.yaw = quat_to_euler(qpos[3:7])
        qx, qy = qpos[4], qpos[5]
        self.tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))
        self.max_roll = max(self.max_roll, abs(self.roll))
        self.max_pitch = max(self.max_pitch, abs(self.pitch))
        self.max_tilt = max(self.max_tilt, self.tilt)
        self.progress_hist.append(self.progress_base + self.follower.progress_m)

    def termination(self, world: World) -> str | None:
        """Once armed: ``success`` at the goal, ``route_end`` (routes), else :meth:`failure`'s outcome."""
        if self.goal_xy is None:
            return None
        if self.at_goal(self.goal_xy):
            self.detail = f"goal reached after {world.time_s - self.t0:.1f} s"
            return "success"
        if self.end_at_route_end and self.follower.done:
            x, y = self._last
            gx, gy = self.goal_xy
            self.detail = f"route ended {math.hypot(gx - x, gy - y):.2f} m from the goal"
            return "route_end"
        end = self.failure(self.time_limit_s)
        if end is None:
            return None
        outcome, self.detail = end
        return outcome

    def _log_position(self, world: World, t: float) -> None:
        self.positions.append(self._last)

    def _scan(self, world: World, t: float) -> None:
        self.sensing.update(self.rng)

    @property
    def sensing(self) -> TerrainSensor:
        """The UGV's LiDAR sensor (a policy drive's); a route drive has none (``sensing=False``)."""
        if self.sensor is None:
            raise RunError("this drive was built without sensing (a route drive)")
        return self.sensor

    # -- the episode -------------------------------------------------------------------------------
    def settle(self) -> None:
        """Stand braked for the settle time, then take a first scan."""
        if self.world.time_s < self.cfg.limits.settle_s:
            self.runner.run(until=lambda: self.world.time_s >= self.cfg.limits.settle_s)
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

    def arm(
        self, goal_xy: tuple[float, float], time_limit_s: float, *, end_at_route_end: bool = False
    ) -> None:
        """From now on the episode ends at the goal, at a failure or (``end_at_route_end``) the route end."""
        self.goal_xy = goal_xy
        self.time_limit_s = time_limit_s
        self.end_at_route_end = end_at_route_end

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
    sensed = drive.sensing.neighbour_tau(
        cell, blocked=env.active_layout.blocked, grid_origin=(drive.pad, drive.pad), obstacle=OBSTACLE_OBS
    )
    return np.where(np.isnan(sensed), drive.cfg.unknown_tau, sensed), sensed


def _sensed_patch(drive: _Drive, env: TerrainNavEnv, cell: tuple[int, int], radius: int) -> np.ndarray:
    """The (2 radius + 1)^2 sensed tau window of the ``patch`` variant (obstacles/off-grid -1)."""
    return drive.sensing.tau_window(
        cell,
        radius,
        blocked=env.active_layout.blocked,
        grid_origin=(drive.pad, drive.pad),
        obstacle=OBSTACLE_OBS,
        unknown=drive.cfg.unknown_tau,
    )


def _observation(drive: _Drive, env: TerrainNavEnv, variant: str, stats: dict) -> np.ndarray:
    """The observation of ``variant`` at the env's cell, its tau read from the UGV's sensed map."""
    cell = env.cell
    if variant == "patch":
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
    if variant != "thesis":
        raise InputError(
            f"physics validation reads the 'thesis' or 'patch' state, not {variant!r}",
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


def drive_policy(
    episode: Episode,
    policy: Policy,
    cfg: ValidationConfig,
    rng: np.random.Generator,
    *,
    route_cells: int | None = None,
) -> dict:
    """Drive a per-cell policy on the physics UGV (module docstring); returns the physics record.

    The policy stays ``route_cells`` (default ``cfg.route_cells``) cells ahead of the robot: the cells
    it chose and the robot has not reached yet go to the follower as one route, and each cell the
    robot reaches (passed on the route, or within ``cfg.reach_m``) lets the policy choose one more.
    1 is the thesis's execution, one cell at a time.
    """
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
    limit = env.config.step_limit
    time_limit = limit * cfg.s_per_cell
    stats = {"readings": 0, "unknown": 0, "abs_err": 0.0, "known": 0}
    horizon = route_cells if route_cells is not None else cfg.route_cells
    pending: list[tuple[float, float]] = []  # cells the policy chose that the robot has not reached
    bumps = 0

    def choose(drive: _Drive) -> bool:
        """Let the policy choose cells until it is ``horizon`` ahead (or done); True if it chose any."""
        nonlocal bumps
        chose = False
        while len(pending) < horizon and env.cell != lay.goal and env.steps < limit:
            obs = _observation(drive, env, policy.variant, stats)
            before = env.cell
            env.step(policy.act(obs, deterministic=True, rng=rng))
            if env.cell == before:
                bumps += 1
                continue
            pending.append(drive.xy_of(env.cell))
            chose = True
        return chose

    # the first choice from a scan where the robot stands (the LiDAR sees all round); then the robot
    # stands facing its first chosen cell, as a route driver faces its first waypoint
    drive = _Drive(episode, cfg, rng, env.subgoal_xy())
    drive.sensing.update(rng)
    choose(drive)
    if pending:
        drive = _Drive(episode, cfg, rng, pending[0])
    drive.settle()
    waypoints = [drive.xy_of(lay.start), *pending]
    goal_xy = drive.xy_of(lay.goal)
    outcome = detail = None
    drive.arm(goal_xy, time_limit)
    try:
        if pending:
            drive.new_route(list(pending))
        while outcome is None:
            x, y = drive._last
            passed = [w.index for w in drive.follower.passed_waypoints] if pending else []
            done = max(passed) + 1 if passed else 0
            while done < len(pending) and math.dist(pending[done], (x, y)) <= cfg.reach_m:
                done += 1
            del pending[:done]
            n = len(pending)
            if choose(drive):
                waypoints.extend(pending[n:])
            if not pending and env.steps >= limit:
                outcome, detail = "step_limit", f"{limit} decisions without reaching the goal"
                break
            if (done or len(pending) > n) and pending:
                drive.new_route(list(pending))
            outcome = drive.tick()  # the runner's termination: goal, else a failure (arm above)
            detail = drive.detail
    except PhysicsError as exc:
        outcome, detail = "diverged", str(exc)
    extra = {
        "decisions": int(env.steps),
        "bumps": bumps,
        "replans": int(env.replans),
        "tau8_mae": stats["abs_err"] / stats["known"] if stats["known"] else None,
        "unknown_share": stats["unknown"] / stats["readings"] if stats["readings"] else None,
    }
    return drive.record(outcome, detail, episode, waypoints, extra, pending[0] if pending else None)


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
            drive.arm((gx, gy), time_limit, end_at_route_end=True)
            outcome = drive.runner.run()  # armed: it ends, at the latest at the time limit
            detail = drive.detail
    except PhysicsError as exc:
        outcome, detail = "diverged", str(exc)
    assert outcome is not None
    return drive.record(
        outcome,
        detail,
        episode,
        pts,
        {"decisions": 0, "bumps": 0, "replans": 0, "tau8_mae": None, "unknown_share": None},
    )
