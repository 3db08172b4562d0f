"""Route followers: one per robot, each owning its low-level controller and writing its actuator commands.

Use: ``f = make_follower(world, "ugv1", speed=1.5)`` (or ``altitude=10.0`` for a UAV), ``f.set_route(xy)``,
then every control tick ``f.update()`` before ``world.step_control()``. ``done`` turns true once the last
route point has been passed (reached within the goal tolerance); the robot then holds there (UGV: wheel
brake; UAV: hover). A follower without a route holds too (a UAV that has not taken off stays on the ground).

Both kinds measure progress the same way: the route's ``RouteProgress`` (sim.control.route), an arc
length searched forward only and no further than the robot moved, with reversals as stops the robot must
reach. So a route that doubles back, revisits a point, repeats a loop or crosses itself is followed in
the order given; ``passed_waypoints`` lists every waypoint with the sim time it was passed. The wrappers
add only what differs by kind:

- ``UgvFollower``: pure pursuit (its lookahead never looks around a stop not yet reached) + slope-aware
  speed profile + closed yaw-rate loop (sim.control.ugv); at a reversal it brakes, reaches the point and
  turns on the spot, holding its place (on a slope the skidding wheels would let it slide downhill).
  ``stalled_s`` is how long it has been commanded forward without moving (> a few seconds: stuck);
  ``turn_blocked`` / ``blocked_reason``: a pivot it needs but cannot make here (sim.control.ugv
  ``pivot_limit`` / ``TurnMonitor``) with no room for an arc; it holds and reports instead of spinning.
- ``UavFollower``: takes off vertically to ``altitude_m`` above the ground under it, then flies the route
  at that height above the ground (terrain following: the higher of the ground under the robot and under
  its route point), with the cascaded controller (sim.control.quadrotor); it brakes to a stop at each
  reversal and flies back from there; it heads for a route point one velocity-loop lag ahead, so turns
  start in time. ``altitude_error_m`` is the vertical error.

``cross_track_error_m`` is the horizontal distance to the route around the progress point.

API: ``Follower`` (base: ``name``, ``set_route(points_xy)``, ``update()``, ``done``, ``cross_track_error_m``,
``max_cross_track_error_m``, ``current_target`` (x, y) m or (x, y, z) m, ``progress_m``, ``route``,
``passed_waypoints`` (``WaypointPassage`` records), ``tracking`` (sim.control.route.TrackingConfig));
``UgvFollower(world, name, *, speed=None, config=UgvControlConfig())``;
``UavFollower(world, name, *, altitude=10.0, speed=5.0, config=QuadrotorControlConfig())``;
``make_follower(world, name, *, speed=None, altitude=None, ugv_config=None, uav_config=None)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from models.errors import InputError
from models.quadrotor import QuadrotorParams
from models.terrain import Terrain
from models.ugv import UgvParams
from sim.control.mixer import Mixer
from sim.control.quadrotor import QuadrotorControlConfig, QuadrotorController
from sim.control.route import Projection, Route, TrackingConfig, corner_rule
from sim.control.ugv import SkidSteer, TurnMonitor, UgvControlConfig, pivot_limit, pursuit, slope_factor
from sim.world import World, quat_to_euler

DEFAULT_UGV_CONTROL = UgvControlConfig()
DEFAULT_UAV_CONTROL = QuadrotorControlConfig()
_MOTORS_OFF = (0.0, 0.0, 0.0, 0.0)
# UGV turning on the spot: it holds the spot, driving back along its heading at PIVOT_HOLD_GAIN m/s per
# metre slid (at most PIVOT_HOLD_MPS); pursuit keeps the pivot on down to UgvControlConfig.pivot_exit_rad
_PIVOT_HOLD_GAIN = 3.0  # 1/s
_PIVOT_HOLD_MPS = 0.5  # m/s
_UAV_CORNERS = corner_rule(0.2)  # UAV corner speed: cos(turn) of cruise, at least 20 %
_UAV_LEAD_S = 0.45  # s: the UAV heads for the route point this far ahead (~ 1 / velocity-loop gain)


class GroundProbe:
    """``terrain.height_at`` for one point in plain floats (metres), fast enough for 50 Hz.

    Tiles up to 1M cells are read from a list copy, bigger ones from the array.
    """

    def __init__(self, terrain: Terrain) -> None:
        self.cell = terrain.cell_size
        self.rows, self.cols = terrain.shape
        self.h = terrain.height.tolist() if terrain.height.size <= 1_000_000 else None
        self.terrain = terrain

    def __call__(self, x: float, y: float) -> float:
        """Bilinear ground height at (x, y) metres, clamped to the edge cell centres like height_at."""
        if self.h is None:
            return ground_height(self.terrain, x, y)
        c, rows, cols, h = self.cell, self.rows, self.cols, self.h
        # the clamps of ground_height, without the min/max calls (three probes per UAV per tick)
        fx, fy, hx, hy = x / c - 0.5, y / c - 0.5, cols - 1.0, rows - 1.0
        fx = 0.0 if fx < 0.0 else fx
        fx = hx if fx > hx else fx
        fy = 0.0 if fy < 0.0 else fy
        fy = hy if fy > hy else fy
        c0, r0 = int(fx), int(fy)
        if c0 > cols - 2:
            c0 = cols - 2
        if r0 > rows - 2:
            r0 = rows - 2
        tx, ty = fx - c0, fy - r0
        a, b = h[r0], h[r0 + 1]
        return (a[c0] * (1 - tx) + a[c0 + 1] * tx) * (1 - ty) + (b[c0] * (1 - tx) + b[c0 + 1] * tx) * ty


def ground_height(terrain: Terrain, x: float, y: float) -> float:
    """``terrain.height_at`` for one point in plain floats (metres)."""
    h, c = terrain.height, terrain.cell_size
    rows, cols = h.shape
    fx = min(max(x / c - 0.5, 0.0), cols - 1.0)
    fy = min(max(y / c - 0.5, 0.0), rows - 1.0)
    c0, r0 = min(int(fx), cols - 2), min(int(fy), rows - 2)
    tx, ty = fx - c0, fy - r0
    z00, z01, z10, z11 = (float(v) for v in (h[r0, c0], h[r0, c0 + 1], h[r0 + 1, c0], h[r0 + 1, c0 + 1]))
    return (z00 * (1 - tx) + z01 * tx) * (1 - ty) + (z10 * (1 - tx) + z11 * tx) * ty


class WaypointPassage(NamedTuple):
    """A waypoint of ``set_route`` passed: its index there, sim time (s), the robot's closest approach (m)."""

    index: int  # type: ignore[assignment]  # a field named like tuple.index, public API; shadowing is fine
    time_s: float
    closest_m: float


class Follower:
    """Common part: route validation, progress along the route (one tracker for every kind), errors."""

    kind = ""

    def __init__(self, world: World, name: str, goal_tolerance_m: float, tracking: TrackingConfig) -> None:
        if world.kind(name) != self.kind:
            raise InputError(f"robot {name!r} is a {world.kind(name)!r}, not a {self.kind!r}", field="robot")
        self.world = world
        self.name = name
        self.goal_tolerance_m = goal_tolerance_m
        self.tracking = tracking
        self.route: Route | None = None
        self.done = False
        self.cross_track_error_m = 0.0
        self.max_cross_track_error_m = 0.0
        self.progress_m = 0.0
        self.current_target: tuple[float, ...] | None = None

    def _validate(self, points_xy: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
        pts = np.asarray(points_xy, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 1:
            raise InputError(
                f"route must be a list of [x, y] points in metres, got shape {pts.shape}",
                field=f"{self.name}.waypoints",
            )
        terrain = self.world.terrain
        w, d = terrain.extent_m
        for i, (x, y) in enumerate(pts):
            if not (math.isfinite(x) and math.isfinite(y)) or not terrain.contains(x, y):
                raise InputError(
                    f"waypoint {i} ({x}, {y}) m is off the {w:g} x {d:g} m tile",
                    field=f"{self.name}.waypoints[{i}]",
                )
        return pts

    def set_route(self, points_xy: Sequence[Sequence[float]] | np.ndarray) -> None:
        """Follow these (x, y) points (metres), starting from where the robot is now."""
        pts = self._validate(points_xy)
        here = self.world.pose(self.name).position[:2]
        self.route = Route(np.vstack([here, pts]), self.tracking)
        self.done = False
        self.progress_m = 0.0
        self.max_cross_track_error_m = 0.0
        self._on_route()

    def _on_route(self) -> None:
        """Hook: reset controller state for a new route."""

    def _track(self, route: Route, x: float, y: float) -> Projection:
        """Advance the route's progress to the robot at (x, y) m and update the error figures."""
        proj, cross = route.progress.update(x, y, self.world.time_s)
        self.progress_m = proj.s
        self.cross_track_error_m = cross
        if cross > self.max_cross_track_error_m:
            self.max_cross_track_error_m = cross
        return proj

    @property
    def passed_waypoints(self) -> list[WaypointPassage]:
        """The waypoints of the current route passed so far, in the order passed (empty without a route)."""
        if self.route is None:
            return []
        by_vertex: dict[int, list[int]] = {}
        for i, v in enumerate(self.route.vertex_of[1:]):  # input 0 is where the robot started
            by_vertex.setdefault(v, []).append(i)
        return [
            WaypointPassage(i, p.time_s, p.closest_m)
            for p in self.route.progress.passed
            for i in by_vertex.get(p.vertex, [])
        ]

    def update(self) -> None:
        """Compute and write this control tick's actuator commands."""
        raise NotImplementedError


class UgvFollower(Follower):
    """Drives a UGV along its route (see the module docstring)."""

    kind = "ugv"

    def __init__(
        self,
        world: World,
        name: str,
        *,
        speed: float | None = None,
        config: UgvControlConfig = DEFAULT_UGV_CONTROL,
    ) -> None:
        tracking = TrackingConfig(
            stop_radius_m=config.goal_tolerance_m, pass_radius_m=config.goal_pass_tolerance_m
        )
        super().__init__(world, name, config.goal_tolerance_m, tracking)
        params = world.params(name)
        if not isinstance(params, UgvParams):
            raise InputError(f"{name!r} is not a UGV: a UGV follower needs one", field="name")
        top = min(params.top_speed_mps, config.max_speed_mps)
        if speed is not None and not (math.isfinite(speed) and 0 < speed):
            raise InputError(f"speed must be > 0 m/s, got {speed!r}", field=f"{name}.speed")
        self.speed_mps = min(top, speed) if speed is not None else top
        self.cfg = config
        self.steer = SkidSteer(config, params)
        self.dt = world.rates.control_dt
        self._v = 0.0
        self._hold: list[float] | None = None  # wheel angles (rad) to hold while braking
        self._turning = False
        self._pivot_xy = (0.0, 0.0)  # where the current turn on the spot began (m)
        self.stalled_s = 0.0  # how long it has been commanded to move but has not (s); a "stuck" signal
        self.last_command: tuple[float, float] = (0.0, 0.0)  # (speed m/s, yaw rate rad/s)
        self.turns = TurnMonitor(config)
        self.turn_blocked = False  # a turn it cannot make here (see blocked_reason); it holds instead
        self.blocked_reason = ""
        # a held pivot that barely turns is turned on with the whole yaw authority and no hold (below)
        self._full_pivot = False
        self._hold_turns = TurnMonitor(
            replace(
                config,
                turn_stall_s=config.pivot_hold_stall_s,
                turn_progress_rad=config.pivot_hold_progress_rad,
            )
        )

    def _on_route(self) -> None:
        self.steer.reset()
        self.turns.reset()
        self.turn_blocked = False
        self.blocked_reason = ""
        self._hold = None
        self._full_pivot = False
        self._hold_turns.reset()

    def _brake(self) -> None:
        angles = self.world.joint_positions(self.name).tolist()
        if self._hold is None:
            self._hold = angles
        self._v = 0.0
        self.last_command = (0.0, 0.0)
        err = [a - h for a, h in zip(angles, self._hold, strict=True)]
        self.world.set_controls(self.name, self.steer.brake_list(err))

    def update(self) -> None:
        """One control tick: pursuit -> speed profile -> yaw-rate loop -> wheel speeds (or brake)."""
        route = self.route
        if route is None:
            self._brake()
            return
        qpos, qvel = self.world.root_state(self.name)
        x, y = qpos[0], qpos[1]
        cfg = self.cfg
        proj = self._track(route, x, y)
        if route.progress.finished:
            self.done = True
        if self.done:
            self.current_target = route.end
            self._brake()
            return
        self._hold = None
        roll, pitch, yaw = quat_to_euler(qpos[3:7])
        v_max = self.speed_mps * slope_factor(roll, pitch, cfg)
        tilt = max(abs(roll), abs(pitch))
        limit = pivot_limit(tilt, self.steer.params, cfg)
        if self._turning and not self._full_pivot and (self.turns.blocked or self._hold_turns.blocked):
            # a held pivot that barely turns: on a steep slope holding the spot (driving back against the
            # slide) takes the traction the turn needs. Turn on as a plain pivot, sliding as it turns.
            self._full_pivot = True
            self.turns.reset()
        pivot_ok = limit.feasible and not self.turns.blocked
        cmd = pursuit(route, proj.s, x, y, yaw, self._v, v_max, cfg, tilt, pivot_ok, self._turning)
        self.turn_blocked = cmd.turn_blocked
        if cmd.turn_blocked:  # report the turn instead of spinning in place
            self.blocked_reason = self.turns.reason or (
                f"pivot needs {limit.need_nm:.1f} N m per side, {limit.available_nm:.1f} available "
                f"at {math.degrees(tilt):.0f} deg of tilt"
            )
            self.current_target = cmd.target
            self._brake()
            return
        self.turns.update(cmd.heading_error, yaw, self.dt)
        turning = cmd.turn_in_place
        if turning:
            if not self._turning:
                self._pivot_xy = (x, y)
            # hold the spot: drive back along the heading toward where the turn began. On a slope the
            # skidding wheels let the robot slide downhill; the sweeping heading takes the slide back, and
            # the yaw loop's traction priority slows the turn while the robot cannot hold its place.
            px, py = self._pivot_xy
            back = (px - x) * math.cos(yaw) + (py - y) * math.sin(yaw)
            v_target = _PIVOT_HOLD_GAIN * back
            v_target = _PIVOT_HOLD_MPS if _PIVOT_HOLD_MPS < v_target else v_target
            v_target = v_target if v_target > -_PIVOT_HOLD_MPS else -_PIVOT_HOLD_MPS
            if self._full_pivot:
                v_target = 0.0
        else:
            creep = v_max if v_max < 0.15 else 0.15
            v_target = creep if creep > cmd.speed else cmd.speed  # creep: never stall short of the goal
        dv = v_target - self._v
        lo, hi = -cfg.max_decel_mps2 * self.dt, cfg.max_accel_mps2 * self.dt
        self._v += lo if dv < lo else hi if dv > hi else dv
        v = self._v
        if turning:
            w_ref = cmd.yaw_rate
        else:  # keep the pursuit curvature at the speed actually commanded
            w_ref, w_max = cmd.curvature * v, cfg.max_yaw_rate
            w_ref = w_max if w_max < w_ref else w_ref
            w_ref = w_ref if w_ref > -w_max else -w_max
        if turning != self._turning:  # a new mode starts with a clean yaw integrator
            self.steer.reset()
            self._turning = turning
        forward = qvel[0] * math.cos(yaw) + qvel[1] * math.sin(yaw)
        self.current_target = cmd.target
        self.last_command = (v, w_ref)
        if v > 0.1 and abs(forward) < 0.05 and not turning:
            self.stalled_s += self.dt
        else:
            self.stalled_s = 0.0
        if not turning:
            self._full_pivot = False
            self._hold_turns.reset()
        elif not self._full_pivot:
            self._hold_turns.update(cmd.heading_error, yaw, self.dt)
        # the retried pivot turns with the whole yaw authority (no traction priority)
        meas = None if self._full_pivot else forward
        wheels = self.steer.wheel_speeds_list(v, w_ref, qvel[5], self.dt, meas)
        self.world.set_controls(self.name, wheels)


class UavFollower(Follower):
    """Flies a quadrotor along its route at a height above ground (see the module docstring)."""

    kind = "uav"

    def __init__(
        self,
        world: World,
        name: str,
        *,
        altitude: float = 10.0,
        speed: float = 5.0,
        goal_tolerance_m: float = 0.2,
        config: QuadrotorControlConfig = DEFAULT_UAV_CONTROL,
    ) -> None:
        tracking = TrackingConfig(stop_radius_m=goal_tolerance_m, pass_radius_m=goal_tolerance_m)
        super().__init__(world, name, goal_tolerance_m, tracking)
        if not (math.isfinite(altitude) and altitude > 0):
            raise InputError(
                f"altitude must be > 0 m above ground, got {altitude!r}", field=f"{name}.altitude"
            )
        if not (math.isfinite(speed) and speed > 0):
            raise InputError(f"speed must be > 0 m/s, got {speed!r}", field=f"{name}.speed")
        self.altitude_m = float(altitude)
        self.speed_mps = min(float(speed), config.max_speed_xy)
        self.cfg = config
        params = world.params(name)
        if not isinstance(params, QuadrotorParams):
            raise InputError(f"{name!r} is not a UAV: a UAV follower needs one", field="name")
        self.ctrl = QuadrotorController(
            config, world.mass(name), world.inertia(name), Mixer.from_params(params)
        )
        self.dt = world.rates.control_dt
        self.decel = 0.375 * config.max_accel_xy  # m/s^2: braking of the route speed profile (corners, end)
        self.accel = 0.5 * config.max_accel_xy  # m/s^2: speed ramp along the route
        self.lateral_accel = 0.25 * config.max_accel_xy  # m/s^2: cap on v^2 / r round a corner
        self.flying = False
        self.phase = "landed"  # landed -> takeoff -> route -> hold
        self.altitude_error_m = 0.0
        self.yaw_ref = world.pose(name).yaw
        self._hold_xy: tuple[float, float] | None = None
        self._v_cmd = 0.0  # route speed of the last tick, m/s
        self._horizon = 0.0  # arc length (m) of the next stop at the last tick
        self._probe = GroundProbe(world.terrain)

    def _ground(self, x: float, y: float) -> float:
        return self._probe(x, y)

    def _profile(self, route: Route, s: float) -> float:
        """Route speed (m/s) at arc length s: cruise, braking for corners (slower the sharper) and the end."""
        fractions = route.corner_fractions(_UAV_CORNERS, self.speed_mps, self.lateral_accel)
        return route.speed_limit_scaled(s, self.speed_mps, self.decel, fractions)

    def _on_route(self) -> None:
        pose = self.world.pose(self.name)
        lin = self.world.twist(self.name).linear
        self._v_cmd = math.hypot(float(lin[0]), float(lin[1])) if self.flying else 0.0  # keep the speed
        self._hold_xy = (float(pose.position[0]), float(pose.position[1]))
        self._horizon = self.route.progress.horizon_s if self.route is not None else 0.0
        if not self.flying:
            self.ctrl.reset()
            self.flying = True
            self.phase = "takeoff"
        else:
            self.phase = "route"

    def update(self) -> None:
        """One control tick: choose the reference point on the route and run the cascade."""
        if not self.flying:
            self.world.set_controls(self.name, _MOTORS_OFF)
            return
        w = self.world
        qpos, qvel = w.root_state(self.name)
        x, y, z = qpos[0], qpos[1], qpos[2]
        route = self.route
        v_ff = [0.0, 0.0, 0.0]
        a_ff = (0.0, 0.0, 0.0)
        if self.phase == "takeoff":
            hx, hy = self._hold_xy  # type: ignore[misc]
            ref = (hx, hy, self._ground(hx, hy) + self.altitude_m)
            if abs(ref[2] - z) < 0.3:
                self.phase = "route"
            self.cross_track_error_m = math.hypot(hx - x, hy - y)
        if self.phase == "route" and route is not None:
            proj = self._track(route, x, y)
            prog = route.progress
            horizon = prog.horizon_s
            if horizon != self._horizon:  # a stop passed: speed up again from the speed along the new leg
                self._horizon = horizon
                tx, ty = route.tangent_at(proj.s)
                along = qvel[0] * tx + qvel[1] * ty
                self._v_cmd = along if along > 0.0 else 0.0
            to_stop = horizon - proj.s
            if to_stop < 0.05:  # at the next stop (a reversal or the end): hold there until reached
                px, py = route.point_at(horizon)
                self._v_cmd = 0.0
            else:  # along the route: feedforward speed profile, position loop on the cross-track error
                px, py = proj.x, proj.y
                prof = self._profile(route, proj.s)
                ramp = self._v_cmd + self.accel * self.dt
                v = ramp if ramp < prof else prof  # ramp up
                self._v_cmd = v
                # heading: toward the route point one velocity-loop lag ahead, so turns start in time
                lead = _UAV_LEAD_S * v
                ax_, ay_ = route.lookahead_point(proj.s, lead if lead > 0.3 else 0.3)
                tx, ty = ax_ - x, ay_ - y
                n = math.hypot(tx, ty)
                tx, ty = (tx / n, ty / n) if n > 0.05 else route.tangent_at(proj.s)
                v_ff = [v * tx, v * ty, 0.0]
                ds = to_stop if to_stop < 0.05 else 0.05
                # acceleration feedforward: the ramp, or v dv/ds of the profile when braking
                along = prof * (self._profile(route, proj.s + ds) - prof) / ds if v >= prof else self.accel
                a_ff = (along * tx, along * ty, 0.0)
            ahead = route.point_at(proj.s + 2.0)
            probe = self._probe
            g0, g1, g2 = probe(x, y), probe(px, py), probe(ahead[0], ahead[1])
            g0 = g1 if g1 > g0 else g0  # max() of the three, without the call
            ground = g2 if g2 > g0 else g0
            ref = (px, py, ground + self.altitude_m)
            slow = math.hypot(qvel[0], qvel[1]) < 0.3
            end = route.end
            near = math.hypot(end[0] - x, end[1] - y) <= self.goal_tolerance_m
            if prog.finished and near and abs(ref[2] - z) < 0.3 and slow:
                self.done = True
                self.phase = "hold"
        if self.phase == "hold" and route is not None:
            end = route.end
            ex, ey = float(end[0]), float(end[1])
            ref = (ex, ey, self._ground(ex, ey) + self.altitude_m)
            self.cross_track_error_m = math.hypot(end[0] - x, end[1] - y)
        self.altitude_error_m = float(ref[2] - z)
        self.current_target = (float(ref[0]), float(ref[1]), float(ref[2]))
        # position and velocity are read from their first three entries: no slices needed
        out = self.ctrl.update(ref, v_ff, self.yaw_ref, qpos, qpos[3:7], qvel, qvel[3:6], self.dt, a_ff)
        w.set_controls(self.name, out.thrusts)


def make_follower(
    world: World,
    name: str,
    *,
    speed: float | None = None,
    altitude: float | None = None,
    ugv_config: UgvControlConfig | None = None,
    uav_config: QuadrotorControlConfig | None = None,
) -> Follower:
    """The follower of ``name``'s kind.

    ``speed`` m/s (default: UGV top speed, UAV 5 m/s), ``altitude`` m above ground (UAV only, default 10 m).
    """
    kind = world.kind(name)
    if kind == "ugv":
        return UgvFollower(world, name, speed=speed, config=ugv_config or UgvControlConfig())
    if kind == "uav":
        return UavFollower(
            world,
            name,
            altitude=10.0 if altitude is None else altitude,
            speed=5.0 if speed is None else speed,
            config=uav_config or QuadrotorControlConfig(),
        )
    raise InputError(f"no follower for robot kind {kind!r}; expected 'ugv' or 'uav'", field="kind")
