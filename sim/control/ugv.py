"""UGV control at 50 Hz: pure pursuit on a route -> (speed, yaw rate) -> closed yaw-rate loop -> wheel speeds.

Why each part:

- **Pure pursuit** (``pursuit``): steer toward the route point one lookahead ahead of the closest point,
  curvature ``2 sin(alpha) / L``. The lookahead grows with speed (``lookahead_min_m + lookahead_time_s*v``,
  capped) so that it is smooth when fast and tight when slow. When the heading error exceeds
  ``turn_in_place_rad`` the robot stops and turns on the spot (a skid-steer can), proportional to the error.
- **Speed profile**: top speed scaled by the slope factor, braking (``max_decel_mps2``; ``goal_decel_mps2``
  onto the goal) to each corner's speed (sharper corners slower) and to zero at the goal, and the
  acceleration limit ``max_accel_mps2``.
- **Slope awareness**: full speed up to ``slope_slow_deg`` of tilt (max of |roll|, |pitch|), then a linear
  fall to ``slope_min_fraction`` at ``slope_crawl_deg`` and beyond.
- **Yaw-rate loop** (``SkidSteer``): a skid-steer reaches only a fraction of the yaw rate its wheel speed
  difference implies (the wheels slip sideways; a prototype reached a fifth, ours 0.12-0.24 open loop).
  A feedforward with an effective track ``slip_track_factor * track`` and a PI on the gyro's yaw rate close
  the gap. Traction priority: while the robot achieves less forward speed than commanded (stalled on a
  slope or a bump) the feedback part is scaled down and its integral bled, so the yaw loop never
  brakes one side of a stuck robot.
- **Wheel mixing with limits**: left/right rim speeds ``v -+ w_cmd * track_eff / 2``; when a side would
  exceed top speed the *forward speed* is reduced first and the turn kept (turning is what keeps the robot
  on the route); the turn part itself is capped at top speed. Limits are applied here on purpose, in the
  open, so that the actuator range is never hit.
- **Brake**: when holding still, each wheel is servoed back to the angle where it stopped
  (``brake_gain`` rad/s per rad), so a robot parked on a slope does not creep (a pure velocity servo at
  zero speed is only a damper). With one motor per side (models.ugv ``drive="side"``) the command is
  per side (the mean of its two wheels); the control vectors are 2 wide (left, right), else 4.
- **Turns** (as a skid-steer operator turns): a heading error above ``turn_in_place_rad`` is a pivot on
  flat ground; a pivot, once begun (``pivoting``), goes on until the error is below ``pivot_exit_rad``.
  From ``arc_slope_deg`` of tilt on, a turn of up to ``arc_max_heading_rad`` is begun as an arc (radius
  ``arc_radius_m`` at ``arc_speed_mps``) instead, where the route has ``arc_room_m`` left before the next
  stop and the next waypoint lies outside the arc's circle (inside it the arc would circle round the
  waypoint and miss it). ``pivot_limit`` says whether the drivetrain can pivot here at all (the
  skid-steer turning-resistance relation against the side motor torque and the lighter side's
  traction); where it cannot, or where ``TurnMonitor`` has seen the turn stall (the robot's heading
  turned less than ``turn_progress_rad`` toward the target in ``turn_stall_s``), the turn is an arc if
  there is room, else the command comes back with ``turn_blocked`` set and zero speeds: the follower
  holds and reports instead of spinning in place.

API: ``UgvControlConfig`` (frozen, documented gains), ``pursuit(..., tilt=0.0, pivot_ok=True,
pivoting=False) -> PursuitCommand`` (``turn_in_place``, ``arc``, ``turn_blocked``), ``slope_factor``,
``pivot_limit(tilt, params, cfg) -> PivotLimit(feasible, margin, need_nm, available_nm)``,
``pivot_rate(heading_error, cfg)``,
``TurnMonitor(cfg)`` with ``update(heading_error, yaw, dt) -> blocked``, ``reason``, ``reset()``;
``SkidSteer(config, params)`` with ``wheel_speeds(v, yaw_rate_ref, yaw_rate_meas, dt) -> (2,) | (4,)``
and ``brake(wheel_angle_errors (4,)) -> (2,) | (4,)`` (``wheel_speeds_list`` / ``brake_list``: the same
on plain floats), ``reset()``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from models.ugv import UgvParams
from sim.control.route import Route, corner_rule


@dataclass(frozen=True)
class UgvControlConfig:
    """Gains and limits of the UGV controller (metres, seconds, radians)."""

    rate_hz: float = 50.0  # the rate it is designed and tuned for (sim.rates.Rates.control_hz)
    max_speed_mps: float = 2.0  # capped by the platform's top speed
    max_accel_mps2: float = 1.0
    max_decel_mps2: float = 1.5
    goal_decel_mps2: float = 0.5  # gentler braking onto the last point (less overshoot)
    max_yaw_rate: float = 2.0  # rad/s
    lookahead_min_m: float = 0.35
    lookahead_time_s: float = 0.5  # lookahead grows by this many seconds of travel
    lookahead_max_m: float = 1.5
    turn_in_place_rad: float = 0.9  # ~52 deg: beyond this heading error, stop and turn
    turn_in_place_gain: float = 2.5  # yaw rate per radian of heading error when turning in place
    pivot_exit_rad: float = 0.3  # ~17 deg: a turn on the spot, once begun, goes on until the error is below
    corner_min_fraction: float = 0.15  # speed at a 90+ degree corner as a fraction of top speed
    goal_tolerance_m: float = 0.12  # done within this distance of the last point
    goal_pass_tolerance_m: float = 0.2  # ... or within this distance once past the last point
    slope_slow_deg: float = 10.0
    slope_crawl_deg: float = 30.0
    slope_min_fraction: float = 0.3
    slip_track_factor: float = 1.5  # effective track / geometric track (skid-steer feedforward)
    yaw_kp: float = 1.0  # extra yaw-rate command per rad/s of error
    yaw_ki: float = 4.0  # 1/s: integral of the yaw-rate error
    yaw_i_limit: float = 2.0  # rad/s: anti-windup bound of the integral term
    brake_gain: float = 5.0  # rad/s of wheel speed per rad of wheel angle error when holding
    # turning like a skid-steer operator (see "Turns" in the module docstring)
    arc_slope_deg: float = 8.0  # from this tilt on, heading errors up to arc_max_heading_rad are arcs
    arc_max_heading_rad: float = 1.75  # ~100 deg: beyond it even on a slope the robot pivots
    arc_radius_m: float = 0.6  # radius of an arc turn (tight: about 1.5 robot widths)
    arc_speed_mps: float = 0.4  # forward speed on an arc turn
    arc_room_m: float = 1.5  # an arc needs at least this much route left (else pivot onto the last leg)
    turn_mu: float = 0.9  # friction coefficient the pivot relation assumes (the scene's tyre/terrain)
    # pivot only where (light side's traction) / (need) is at least this: the relation's static check is
    # conservative, the model pivots (sliding downhill) down to a margin of 0.64 (40 deg; docs/robots.md)
    pivot_margin_min: float = 0.6
    turn_active_rad: float = 0.3  # a turn is under way while the heading error exceeds this (~17 deg)
    turn_progress_rad: float = 0.05  # a turn gaining less than this (~3 deg) of heading ...
    turn_stall_s: float = 2.0  # ... in this long is reported as a turn it cannot make
    # a pivot held in place (sim.follower) that turns less than pivot_hold_progress_rad in
    # pivot_hold_stall_s is turned on without the hold and with the whole yaw authority (it slides)
    pivot_hold_progress_rad: float = 0.1  # ~6 deg
    pivot_hold_stall_s: float = 1.0


class PursuitCommand(NamedTuple):
    """Output of ``pursuit``.

    Forward speed (m/s), yaw rate (rad/s), path curvature (1/m), the lookahead point, the heading error to
    it (rad) and whether the robot should turn on the spot.
    """

    speed: float
    yaw_rate: float
    curvature: float
    target: tuple[float, float]
    heading_error: float
    turn_in_place: bool
    turn_blocked: bool = False  # a pivot was needed but is not possible here and no arc fits: holding
    arc: bool = False  # the turn is driven as an arc instead of a pivot


class PivotLimit(NamedTuple):
    """What a turn on the spot needs and what the drivetrain has, per side (``pivot_limit``).

    ``need_nm``: wheel torque per side the turning resistance asks for; ``available_nm``: the smaller of
    the side motor's torque and what the lighter side's traction can pass; ``margin`` = available / need;
    ``feasible``: the motor covers the need, margin >= ``pivot_margin_min``, and the ground is not too
    steep to stand on.
    """

    feasible: bool
    margin: float
    need_nm: float
    available_nm: float


def slope_factor(roll: float, pitch: float, cfg: UgvControlConfig) -> float:
    """Speed fraction in (0, 1] for the current tilt (radians), see the module docstring."""
    tilt = math.degrees(max(abs(roll), abs(pitch)))
    if tilt <= cfg.slope_slow_deg:
        return 1.0
    if tilt >= cfg.slope_crawl_deg:
        return cfg.slope_min_fraction
    f = (tilt - cfg.slope_slow_deg) / (cfg.slope_crawl_deg - cfg.slope_slow_deg)
    return 1.0 - f * (1.0 - cfg.slope_min_fraction)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def pivot_limit(tilt: float, params: UgvParams, cfg: UgvControlConfig, g: float = 9.81) -> PivotLimit:
    """Whether the UGV can turn on the spot at ``tilt`` (rad) of ground slope, from the turning relation.

    Skid-steer turning resistance (Wong, *Theory of Ground Vehicles*, skid-steering; for wheels the load
    sits at the axles, so the moment arm is half the wheel base B): M = mu N B / 2 with N = m g cos(tilt).
    A pivot needs the thrust pair F = M / T on the two sides (track T), so each side needs
    ``need = mu N B / (2 T) * r`` of wheel torque. Each side can give at most its motor torque, and at most
    mu times its share of the load: across a slope the uphill side carries N / 2 - m g sin(tilt) h / T
    (h: centre of mass above ground). Feasible: the motor has the whole need (the relation is an upper
    bound on it), the traction margin is at least ``pivot_margin_min``, and tan(tilt) < mu (else the
    robot slides whatever the wheels do).
    """
    mu = cfg.turn_mu
    weight = params.mass_kg * g
    normal = weight * math.cos(tilt)
    r, track = params.wheel_radius_m, params.track_m
    need = mu * normal * params.wheel_base_m / (2.0 * track) * r
    h = params.wheel_radius_m + params.chassis_z_m
    light_side = 0.5 * normal - weight * math.sin(tilt) * h / track
    light_side = light_side if light_side > 0.0 else 0.0
    grip = mu * light_side * r
    available = grip if grip < params.side_torque_nm else params.side_torque_nm
    margin = available / need if need > 0 else math.inf
    feasible = params.side_torque_nm >= need and margin >= cfg.pivot_margin_min and math.tan(tilt) < mu
    return PivotLimit(feasible, margin, need, available)


def pivot_rate(heading_error: float, cfg: UgvControlConfig) -> float:
    """Yaw-rate command (rad/s) of a turn on the spot: proportional to the heading error, capped."""
    w = cfg.turn_in_place_gain * heading_error
    return max(-cfg.max_yaw_rate, min(cfg.max_yaw_rate, w))


class TurnMonitor:
    """Detects a turn the robot is not making (then ``blocked`` is set, with ``reason``).

    A turn is under way while the heading error to the pursuit target exceeds ``turn_active_rad``
    (pivoting, arcing or driving a curve: a stalled robot often alternates between them). It is stalled
    when the robot's heading has not turned ``turn_progress_rad`` further toward the target for
    ``turn_stall_s``: progress is the robot's own rotation, so a turn made slowly (a pivot held in place
    on a slope) or a curve tracked at a steady heading error (the target moves on as the robot turns)
    is not a stall, while wheels spinning under a robot that does not rotate are.
    ``update(heading_error, yaw, dt) -> blocked``; ``reset()`` clears it (a new route).
    """

    def __init__(self, cfg: UgvControlConfig) -> None:
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        """Forget the turn (a new route, or the turn is done)."""
        self.slow_s = 0.0
        self.mark: float | None = None  # heading (rad) at the last progress
        self.blocked = False
        self.reason = ""

    def update(self, heading_error: float, yaw: float, dt: float) -> bool:
        """Account one control tick of ``dt`` s: heading error (rad) and the robot's heading ``yaw`` (rad).

        Returns ``blocked``.
        """
        cfg = self.cfg
        err = abs(heading_error)
        if err < cfg.turn_active_rad:
            self.reset()
            return False
        if self.mark is None:
            self.mark = yaw
        if math.copysign(1.0, heading_error) * _wrap(yaw - self.mark) >= cfg.turn_progress_rad:
            self.mark = yaw
            self.slow_s = 0.0
        else:
            self.slow_s += dt
        if self.slow_s >= cfg.turn_stall_s and not self.blocked:
            self.blocked = True
            self.reason = (
                f"turn stalled: heading error {math.degrees(err):.0f} deg, less than "
                f"{math.degrees(cfg.turn_progress_rad):.0f} deg of progress in {self.slow_s:.1f} s"
            )
        return self.blocked


def _arc_reaches(route: Route, x: float, y: float, yaw: float, alpha: float, radius: float) -> bool:
    """Whether the route's next waypoint is outside the circle of an arc of ``radius`` m toward ``alpha``."""
    side = math.copysign(radius, alpha)  # the centre is this far to the left (+) of the robot
    cx, cy = x - side * math.sin(yaw), y + side * math.cos(yaw)
    k = min(route.progress.next_vertex, len(route.points) - 1)
    px, py = (float(v) for v in route.points[k])
    return math.hypot(px - cx, py - cy) >= radius


def pursuit(
    route: Route,
    s: float,
    x: float,
    y: float,
    yaw: float,
    speed_now: float,
    v_max: float,
    cfg: UgvControlConfig,
    tilt: float = 0.0,
    pivot_ok: bool = True,
    pivoting: bool = False,
) -> PursuitCommand:
    """Pure pursuit toward the point one lookahead past arc length ``s`` (m) on ``route``.

    ``speed_now`` (m/s) sets the lookahead; ``v_max`` (m/s) already includes the slope factor. ``tilt``
    (rad, max of |roll|, |pitch|) and ``pivot_ok`` (``pivot_limit(...).feasible`` and no stalled pivot)
    choose between a pivot and an arc for a large heading error; ``pivoting``: the last tick's command was
    a pivot, which then goes on down to ``pivot_exit_rad`` (module docstring, "Turns").
    """
    look = cfg.lookahead_min_m + cfg.lookahead_time_s * abs(speed_now)
    look = cfg.lookahead_max_m if cfg.lookahead_max_m < look else look  # min() without the call
    tx, ty = route.lookahead_point(s, look)
    dx, dy = tx - x, ty - y
    dist = math.hypot(dx, dy)
    alpha = _wrap(math.atan2(dy, dx) - yaw) if dist > 1e-6 else 0.0

    fractions = route.corner_fractions(corner_rule(cfg.corner_min_fraction))
    v = route.speed_limit_scaled(s, v_max, cfg.max_decel_mps2, fractions, cfg.goal_decel_mps2)
    if abs(alpha) > (cfg.pivot_exit_rad if pivoting else cfg.turn_in_place_rad):
        room = route.progress.horizon_s - s >= cfg.arc_room_m  # to the next stop (a reversal pivots)
        # an arc begins a turn on a slope; a pivot under way goes on as one
        sloped = not pivoting and tilt >= math.radians(cfg.arc_slope_deg)
        if (
            room
            and _arc_reaches(route, x, y, yaw, alpha, cfg.arc_radius_m)
            and (not pivot_ok or (sloped and abs(alpha) <= cfg.arc_max_heading_rad))
        ):
            v = min(v, cfg.arc_speed_mps)
            curvature = math.copysign(1.0 / cfg.arc_radius_m, alpha)
            return PursuitCommand(v, v * curvature, curvature, (tx, ty), alpha, False, arc=True)
        if not pivot_ok:
            return PursuitCommand(0.0, 0.0, 0.0, (tx, ty), alpha, True, turn_blocked=True)
        return PursuitCommand(0.0, pivot_rate(alpha, cfg), 0.0, (tx, ty), alpha, True)
    ca = math.cos(alpha)
    v *= ca if ca > 0.0 else 0.0
    curvature = 2.0 * math.sin(alpha) / (dist if dist > 1e-3 else 1e-3)
    w = v * curvature
    if abs(w) > cfg.max_yaw_rate:  # too tight for this speed: slow down to keep the curvature
        v *= cfg.max_yaw_rate / abs(w)
        w = math.copysign(cfg.max_yaw_rate, w)
    return PursuitCommand(v, w, curvature, (tx, ty), alpha, False)


class SkidSteer:
    """Closed yaw-rate loop and wheel-speed mixing for a 4-wheel skid-steer (see the module docstring)."""

    def __init__(self, config: UgvControlConfig, params: UgvParams) -> None:
        self.cfg = config
        self.params = params
        self.half_track_eff = 0.5 * params.track_m * config.slip_track_factor
        self.v_top = min(params.top_speed_mps, config.max_speed_mps)
        self._sides = params.n_controls == 2  # one motor per side (models.ugv.SIDES) or one per wheel
        self._i = 0.0

    def reset(self) -> None:
        """Clear the yaw-rate integrator."""
        self._i = 0.0

    def wheel_speeds(
        self, v: float, yaw_rate_ref: float, yaw_rate_meas: float, dt: float, speed_meas: float | None = None
    ) -> np.ndarray:
        """Wheel speeds (4,) rad/s in models.ugv.WHEELS order for forward speed ``v`` (m/s) and yaw rate.

        ``speed_meas`` (m/s, forward) enables traction priority: while driving (``|v| > 0.1``) the feedback
        part of the yaw loop is scaled by the fraction of the commanded speed actually achieved (and the
        feedforward by at least a quarter), so a robot stalled on a slope or a bump pushes with all four
        wheels instead of braking one side to turn.
        """
        return np.array(self.wheel_speeds_list(v, yaw_rate_ref, yaw_rate_meas, dt, speed_meas))

    def wheel_speeds_list(
        self, v: float, yaw_rate_ref: float, yaw_rate_meas: float, dt: float, speed_meas: float | None = None
    ) -> list[float]:
        """``wheel_speeds`` as a list of plain floats (the 50 Hz path: no numpy on 4 values)."""
        cfg = self.cfg
        err = yaw_rate_ref - yaw_rate_meas
        authority = 1.0
        if speed_meas is not None and (v > 0.1 or v < -0.1):
            authority = speed_meas / v
            authority = 0.0 if authority < 0.0 else 1.0 if authority > 1.0 else authority
        lim = cfg.yaw_i_limit
        i = self._i + authority * cfg.yaw_ki * err * dt
        i = -lim if i < -lim else lim if i > lim else i
        if authority <= 0.5:
            i *= 0.9  # bleed the integral while stalled
        self._i = i
        w_cmd = (authority if authority > 0.25 else 0.25) * yaw_rate_ref + authority * (cfg.yaw_kp * err + i)
        diff = w_cmd * self.half_track_eff
        v_top = self.v_top
        if abs(diff) > v_top:  # turn part alone is too much: cap it, no forward motion
            if (diff > 0) == (err > 0):
                self._i -= authority * cfg.yaw_ki * err * dt  # anti-windup: undo this tick's integration
            diff = math.copysign(v_top, diff)
        room = v_top - abs(diff)
        v = -room if v < -room else room if v > room else v
        r = self.params.wheel_radius_m
        left, right = (v - diff) / r, (v + diff) / r
        return [left, right] if self._sides else [left, right, left, right]

    def brake(self, angle_error: np.ndarray) -> np.ndarray:
        """Wheel speeds (4,) rad/s that servo each wheel back by ``angle_error`` (rad, angle - hold angle)."""
        return np.array(self.brake_list([float(e) for e in np.asarray(angle_error).ravel()]))

    def brake_list(self, angle_error: list[float]) -> list[float]:
        """``brake`` on plain floats (the 50 Hz path).

        ``angle_error`` is per wheel (models.ugv.WHEELS order); with one motor per side the result is per
        side (models.ugv.SIDES), servoing the mean of the side's two wheels.
        """
        w_top = self.v_top / self.params.wheel_radius_m
        k = -self.cfg.brake_gain
        if self._sides:
            fl, fr, rl, rr = angle_error
            angle_error = [0.5 * (fl + rl), 0.5 * (fr + rr)]
        return [max(-w_top, min(w_top, k * e)) for e in angle_error]
