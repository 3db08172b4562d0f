"""Physics trials: drive the UGV across a terrain patch and classify what happened.

The calibration of the fuzzy traversability model (issue 4, docs/calibration.md) needs ground truth
from the physics UGV itself: can *our* robot cross this ground? :func:`drive_patch` places one UGV
(models.ugv, the Jackal-class skid-steer) at ``start`` facing ``goal``, lets the standard route
follower (sim.follower) drive the straight line, and stops at the first of

* ``success``  - the follower reports the goal reached;
* ``tipover``  - |roll| or |pitch| past ``TrialLimits.tip_deg`` (or the body z axis more than that
  from vertical);
* ``stuck``    - the distance to the goal has not shrunk by ``stuck_progress_m`` within ``stuck_s``;
* ``off_patch``- the robot slid or drove within ``edge_margin_m`` of the patch border;
* ``timeout``  - ``max_time_s`` of sim time without any of the above (bounded: no hangs);
* ``diverged`` - MuJoCo's state went non-finite (reported, never hidden).

Energy is the mechanical work of the wheel actuators, ``sum_i |force_i * speed_i| dt`` over every
physics step (joules): ``data.actuator_force`` of each drive motor (N m; one per side, or one per
wheel in the four-servo model) times its ``actuator_velocity`` (rad/s: the side's mean wheel speed,
or the wheel's), added after every physics step (World.step_control's hook) so the integral is exact
to the step. The trial is a task of the one stepping loop (sim.runner.Runner).

API: ``TrialLimits`` (frozen settings), ``TrialResult`` (frozen outcome),
``drive_patch(terrain_patch, *, rng, start, goal, limits=TrialLimits()) -> TrialResult``, and
``WheelMeter(world)`` (wheel work in J and tilt extremes; also used by sim.validation).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import mujoco
import numpy as np

from models.errors import InputError, PhysicsError
from models.scene import RobotPlacement
from models.terrain import Terrain
from sim.follower import make_follower
from sim.runner import Runner
from sim.world import World, quat_to_euler

OUTCOMES = ("success", "tipover", "stuck", "off_patch", "timeout", "diverged")
"""Every value :attr:`TrialResult.outcome` can take; only ``success`` counts as traversed."""

_ROBOT = "ugv1"


@dataclass(frozen=True)
class TrialLimits:
    """Settings of one trial (degrees, seconds, metres, m/s).

    Attributes:
        tip_deg: |roll| or |pitch| (or body tilt from vertical) beyond this is a tip-over. The UGV's
            static tipping angles are about 41 deg (pitch, wheel base 0.262 m, centre of mass ~0.15 m
            up) and 51 deg (roll); a robot past 60 deg does not come back.
        stuck_s: window over which the distance to the goal must shrink by ``stuck_progress_m``.
        stuck_progress_m: the progress that counts as "moving" within ``stuck_s``.
        max_time_s: hard bound on sim time.
        edge_margin_m: closer than this to the patch border counts as ``off_patch``.
        speed_mps: cruise speed requested from the follower (it slows on slopes by itself).
        yaw_jitter_rad: the start heading is the goal direction plus a uniform draw in +- this
            (from ``rng``), so repeated trials do not all start perfectly aligned.
        settle_s: the robot stands braked this long before the route is given (settles on its wheels).

    """

    tip_deg: float = 60.0
    stuck_s: float = 4.0
    stuck_progress_m: float = 0.15
    max_time_s: float = 60.0
    edge_margin_m: float = 0.3
    speed_mps: float = 1.0
    yaw_jitter_rad: float = 0.05
    settle_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("tip_deg", "stuck_s", "stuck_progress_m", "max_time_s", "speed_mps"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"expected a positive number, got {v!r}", field=f"limits.{name}")
        for name in ("edge_margin_m", "yaw_jitter_rad", "settle_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise InputError(f"expected a number >= 0, got {v!r}", field=f"limits.{name}")
        if self.tip_deg >= 180.0:
            raise InputError(
                f"expected a tip angle below 180 deg, got {self.tip_deg}", field="limits.tip_deg"
            )


@dataclass(frozen=True)
class TrialResult:
    """What one drive across a patch did (SI units; angles in degrees).

    Attributes:
        outcome: one of :data:`OUTCOMES`.
        time_s: sim time when the trial ended (after the settle time).
        route_m: straight-line length from start to goal.
        progress_m: how much closer to the goal the robot got (route_m at success).
        distance_m: path length actually driven (xy).
        energy_j: wheel actuator work, sum |torque x joint speed| dt.
        max_roll_deg, max_pitch_deg, max_tilt_deg: largest |roll|, |pitch| and body-z tilt seen.
        final_xy: where the robot ended (m).
        detail: one line saying why the trial ended.

    """

    outcome: str
    time_s: float
    route_m: float
    progress_m: float
    distance_m: float
    energy_j: float
    max_roll_deg: float
    max_pitch_deg: float
    max_tilt_deg: float
    final_xy: tuple[float, float]
    detail: str

    @property
    def success(self) -> bool:
        """True when the robot reached the goal."""
        return self.outcome == "success"

    def to_dict(self) -> dict:
        """Plain data (JSON-ready)."""
        d = asdict(self)
        d["final_xy"] = list(self.final_xy)
        return d


def _check_point(terrain: Terrain, xy: Any, field: str, margin: float) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in xy)
    except (TypeError, ValueError) as exc:
        raise InputError(f"expected an (x, y) pair of metres, got {xy!r}", field=field) from exc
    w, d = terrain.extent_m
    inside = margin <= x <= w - margin and margin <= y <= d - margin
    if not (math.isfinite(x) and math.isfinite(y) and inside):
        raise InputError(
            f"({x}, {y}) m is not inside the {w:g} x {d:g} m patch with a {margin:g} m margin", field=field
        )
    return x, y


def drive_patch(
    terrain_patch: Terrain,
    *,
    rng: np.random.Generator,
    start: tuple[float, float],
    goal: tuple[float, float],
    limits: TrialLimits | None = None,
) -> TrialResult:
    """Drive the physics UGV from ``start`` to ``goal`` (tile-frame metres) across ``terrain_patch``.

    The robot starts at rest on the ground facing the goal (plus the ``rng`` heading jitter), settles
    braked for ``limits.settle_s``, then follows the straight route. Returns at the first end condition
    of the module docstring; never runs past ``limits.max_time_s`` of sim time.
    """
    lim = limits if limits is not None else TrialLimits()
    margin = lim.edge_margin_m + 0.35  # the robot's half-length must fit inside too
    sx, sy = _check_point(terrain_patch, start, "start", margin)
    gx, gy = _check_point(terrain_patch, goal, "goal", margin)
    route_m = math.hypot(gx - sx, gy - sy)
    if route_m < 0.5:
        raise InputError(f"start and goal are {route_m:.2f} m apart; expected >= 0.5 m", field="goal")
    yaw = math.atan2(gy - sy, gx - sx) + float(rng.uniform(-lim.yaw_jitter_rad, lim.yaw_jitter_rad))
    world = World.build(terrain_patch, [RobotPlacement(_ROBOT, "ugv", sx, sy, yaw)])
    follower = make_follower(world, _ROBOT, speed=lim.speed_mps)
    return _run(world, follower, (gx, gy), route_m, lim)


class WheelMeter:
    """Wheel work and tilt extremes, updated every physics step / control tick."""

    def __init__(self, world: World) -> None:
        m = world.model
        names = world.control_names(_ROBOT)
        self.act = np.array([m.actuator(n).id for n in names], dtype=np.int64)
        self.energy_j = 0.0
        self.max_roll = self.max_pitch = self.max_tilt = 0.0
        self._dt = float(m.opt.timestep)

    def power_w(self, data: mujoco.MjData) -> float:
        """Total mechanical power of the wheel actuators, W (sum of |force x actuator speed|).

        The actuator speed is the joint's (one motor per wheel) or the side tendon's (one motor per side),
        so force x speed is the motor's output power either way.
        """
        return float(np.abs(data.actuator_force[self.act] * data.actuator_velocity[self.act]).sum())

    def on_physics_step(self, world: World) -> None:
        """Add the last physics step's wheel work (World.step_control's per-step hook)."""
        self.energy_j += self.power_w(world.data) * self._dt


class _Trial:
    """The runner's task of one trial: the follower drives; once armed, the end conditions are checked."""

    def __init__(
        self, world: World, follower: object, goal: tuple[float, float], lim: TrialLimits, meter: WheelMeter
    ) -> None:
        self.follower = follower
        self.goal = goal
        self.lim = lim
        self.meter = meter
        self.extent = world.terrain.extent_m
        self.tip = math.radians(lim.tip_deg)
        self.n_window = max(1, round(lim.stuck_s / world.rates.control_dt))
        self.armed = False
        self.detail = f"no end condition within {lim.max_time_s:g} s"

    def arm(self, world: World) -> None:
        """Give the route (after the settle time) and start the bookkeeping and the end checks."""
        gx, gy = self.goal
        self.follower.set_route([[gx, gy]])  # type: ignore[attr-defined]
        self.meter.energy_j = 0.0
        self.t0 = world.time_s
        (x, y, *_), _ = world.root_state(_ROBOT)
        self.d0 = self.dist = math.hypot(gx - x, gy - y)
        self.best = [self.d0]  # best distance to goal at each tick (for the stuck window)
        self.x, self.y = x, y
        self.driven = 0.0
        self.roll = self.pitch = self.tilt = 0.0
        self.armed = True

    def initialize_episode(self, world: World) -> None:
        """The robot stands braked (no route) until :meth:`arm`."""

    def before_step(self, world: World) -> None:
        """The follower writes the wheel commands."""
        self.follower.update()  # type: ignore[attr-defined]

    def after_step(self, world: World) -> None:
        """Driven length, roll / pitch / tilt extremes and the best distance to the goal."""
        if not self.armed:
            return
        qpos, _ = world.root_state(_ROBOT)
        x, y = qpos[0], qpos[1]
        self.driven += math.hypot(x - self.x, y - self.y)
        self.x, self.y = x, y
        roll, pitch, _ = quat_to_euler(qpos[3:7])
        qx, qy = qpos[4], qpos[5]
        tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))
        self.roll, self.pitch, self.tilt = roll, pitch, tilt
        m = self.meter
        m.max_roll = max(m.max_roll, abs(roll))
        m.max_pitch = max(m.max_pitch, abs(pitch))
        m.max_tilt = max(m.max_tilt, tilt)
        gx, gy = self.goal
        self.dist = math.hypot(gx - x, gy - y)
        self.best.append(min(self.best[-1], self.dist))

    def termination(self, world: World) -> str | None:
        """The first end condition of the module docstring that holds (``detail`` says why)."""
        if not self.armed:
            return None
        lim, x, y, dist = self.lim, self.x, self.y, self.dist
        elapsed = world.time_s - self.t0
        roll, pitch, tip = self.roll, self.pitch, self.tip
        if self.follower.done:  # type: ignore[attr-defined]
            self.detail = f"goal reached after {elapsed:.1f} s"
            return "success"
        if abs(roll) > tip or abs(pitch) > tip or self.tilt > tip:
            self.detail = (
                f"roll {math.degrees(roll):.0f} deg, pitch {math.degrees(pitch):.0f} deg at {elapsed:.1f} s"
            )
            return "tipover"
        e = lim.edge_margin_m
        w, dep = self.extent
        if not (e <= x <= w - e and e <= y <= dep - e):
            self.detail = f"left the patch at ({x:.1f}, {y:.1f}) m after {elapsed:.1f} s"
            return "off_patch"
        best, n = self.best, self.n_window
        if len(best) > n and best[-1 - n] - best[-1] < lim.stuck_progress_m:
            self.detail = f"< {lim.stuck_progress_m:g} m of progress in {lim.stuck_s:g} s, {dist:.1f} m short"
            return "stuck"
        if elapsed >= lim.max_time_s:
            self.detail = f"{dist:.1f} m short after {elapsed:.1f} s"
            return "timeout"
        return None


def _run(
    world: World, follower: object, goal: tuple[float, float], route_m: float, lim: TrialLimits
) -> TrialResult:
    meter = WheelMeter(world)
    trial = _Trial(world, follower, goal, lim, meter)
    runner = Runner(world, trial, on_physics_step=meter.on_physics_step)
    outcome = "timeout"
    try:
        runner.reset()
        if world.time_s < lim.settle_s:
            runner.run(until=lambda: world.time_s >= lim.settle_s)
        trial.arm(world)
        outcome = runner.run() or outcome
        detail = trial.detail
        elapsed = world.time_s - trial.t0
        driven, x, y, dist, d0 = trial.driven, trial.x, trial.y, trial.dist, trial.d0
    except PhysicsError as exc:
        outcome, detail = "diverged", str(exc)
        elapsed = world.time_s - lim.settle_s
        driven = float("nan")
        x, y = (float("nan"), float("nan"))
        dist = float("nan")
        d0 = route_m
    progress = route_m if outcome == "success" else max(0.0, d0 - dist) if math.isfinite(dist) else 0.0
    return TrialResult(
        outcome=outcome,
        time_s=float(elapsed),
        route_m=float(route_m),
        progress_m=float(progress),
        distance_m=float(driven),
        energy_j=float(meter.energy_j),
        max_roll_deg=math.degrees(meter.max_roll),
        max_pitch_deg=math.degrees(meter.max_pitch),
        max_tilt_deg=math.degrees(meter.max_tilt),
        final_xy=(float(x), float(y)),
        detail=detail,
    )
