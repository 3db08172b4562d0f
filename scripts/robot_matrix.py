"""Turn / climb matrix of the UGV on inclined planes (docs/robots.md, "Drivetrain test matrix").

Per drivetrain (``--drive side`` (default model, one motor per side) and/or ``--drive wheel`` (four
independent wheel servos, the earlier model)):

- **pivot turns** of 90 and 180 degrees on planes of 0, 5, 10, ..., 40 degrees, starting uphill,
  across and downhill, driven by the controller's own pivot path (``sim.control.ugv.pivot_rate`` ->
  ``SkidSteer``, with the ``TurnMonitor``); success = heading within 3 degrees of the goal within 6 s
  (90) / 10 s (180);
- **arc turns** of 90 degrees (radius ``arc_radius_m`` at ``arc_speed_mps``) on the same planes, to
  compare how far the robot slides sideways when it pivots and when it drives an arc;
- **straight climbs** of 6 m straight up planes of 0, 5, 10, ... degrees with the standard follower at
  top speed, until two slopes in a row fail; success = the follower is done within 25 s;
- **straight descents**, the same 6 m straight down, until two slopes in a row fail; success = done
  within 25 s, never more than 1 m past the goal and never faster than 1.1 x the top speed (a robot
  that reaches the goal faster than its wheels can drive slid there, out of control);
- the **limits** the grid twin applies (``mission.robot_limits.limits_from_matrix``: the steepest plane
  up to which every climb, every descent, every pivot succeeded), written as ``robot_limits.json`` in
  the format of ``mps validate --robot-limits``;
- a **twisted-ground** pivot (a 0.4 m^-1 saddle, z = k x y: 2 cm of twist across the wheel diagonal),
  the mechanism of the "stuck while turning" failures on DEM tiles.

Per cell: success, time (s), energy (J: wheel work, sum over the wheels of |torque x speed| dt at each
control tick), the centre's sideways slide (m: integral of its speed off its heading), and for pivots the
mean side torque while turning against the turning-resistance relation of ``pivot_limit``.

Usage (writes robot_matrix.json and robot_matrix.md to --out)::

    python -m scripts.robot_matrix --out out/robot_matrix [--drive side] [--drive wheel] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mission.robot_limits import limits_from_matrix
from models.errors import InputError
from models.scene import RobotPlacement, SceneOptions
from models.terrain import Terrain
from models.ugv import DRIVES, UgvParams
from sim.control.ugv import SkidSteer, TurnMonitor, UgvControlConfig, pivot_limit, pivot_rate
from sim.follower import make_follower
from sim.world import World

SLOPES_DEG = (0, 5, 10, 15, 20, 25, 30, 35, 40)  # the 0-25, then on to the sliding limit
HEADINGS = {"uphill": 0.0, "across": math.pi / 2, "downhill": math.pi}
TURNS_DEG = (90, 180)
TURN_TOL = math.radians(3.0)
NAME = "ugv1"


def plane(deg: float, n: int = 24, cell: float = 1.0) -> Terrain:
    """A plane rising along +x at ``deg`` degrees, n x n cells."""
    xs = (np.arange(n) + 0.5) * cell
    return Terrain(np.tile(xs * math.tan(math.radians(deg)), (n, 1)), cell, name=f"plane{deg:g}")


def twisted(k: float, n: int = 60, cell: float = 0.1) -> Terrain:
    """A saddle z = k x y (1/m) centred on the tile: the ground twists under the wheel diagonals."""
    xs = (np.arange(n) + 0.5) * cell - 0.5 * n * cell
    x, y = np.meshgrid(xs, xs)
    return Terrain(k * x * y + 5.0, cell, name=f"twist{k:g}")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _world(terrain: Terrain, params: UgvParams, x: float, y: float, yaw: float) -> World:
    return World.build(
        terrain, [RobotPlacement(NAME, "ugv", x, y, yaw)], options=SceneOptions(ugv_params=params)
    )


class _Meter:
    """Wheel work, sideways slide and side torques, sampled once per control tick."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.energy_j = 0.0
        self.slide_m = 0.0
        self.side_torques: list[float] = []

    def tick(self, turning: bool) -> None:
        w, dt = self.world, self.world.rates.control_dt
        tau, speed = w.joint_torques(NAME), w.joint_velocities(NAME)
        self.energy_j += float(np.abs(tau * speed).sum()) * dt
        pose, lin = w.pose(NAME), w.twist(NAME).linear
        hx, hy = math.cos(pose.yaw), math.sin(pose.yaw)
        along = lin[0] * hx + lin[1] * hy
        self.slide_m += math.hypot(lin[0] - along * hx, lin[1] - along * hy) * dt
        if turning:  # WHEELS order fl, fr, rl, rr: per side = front + rear
            self.side_torques.append(0.5 * (abs(tau[0] + tau[2]) + abs(tau[1] + tau[3])))


def _settle(world: World, params: UgvParams, ticks: int = 25) -> None:
    for _ in range(ticks):
        world.set_controls(NAME, [0.0] * params.n_controls)
        world.step_control()


def pivot_trial(terrain: Terrain, params: UgvParams, yaw0: float, turn_deg: float, xy=(12.0, 12.0)) -> dict:
    """Turn on the spot by ``turn_deg`` (left) with the controller's pivot path."""
    cfg = UgvControlConfig()
    world = _world(terrain, params, xy[0], xy[1], yaw0)
    _settle(world, params)
    steer, monitor, meter = SkidSteer(cfg, params), TurnMonitor(cfg), _Meter(world)
    start = world.pose(NAME)
    goal = _wrap(start.yaw + math.radians(turn_deg))
    turned, last = 0.0, start.yaw
    limit_s = 6.0 if turn_deg <= 90 else 10.0
    t0, dt = world.time_s, world.rates.control_dt
    tilt0 = max(abs(start.roll), abs(start.pitch))
    ok = False
    while world.time_s - t0 < limit_s:
        pose = world.pose(NAME)
        turned += _wrap(pose.yaw - last)
        last = pose.yaw
        remaining = math.radians(turn_deg) - turned
        if abs(remaining) < TURN_TOL:
            ok = True
            break
        w_ref = pivot_rate(remaining, cfg)
        gyro = float(world.twist(NAME).angular[2])
        if monitor.update(remaining, pose.yaw, dt):
            break
        world.set_controls(NAME, steer.wheel_speeds(0.0, w_ref, gyro, dt))
        world.step_control()
        meter.tick(abs(gyro) > 0.5)
    end = world.pose(NAME)
    lim = pivot_limit(tilt0, params, cfg)
    return {
        "success": ok,
        "time_s": round(world.time_s - t0, 2),
        "energy_j": round(meter.energy_j, 1),
        "drift_m": round(float(np.linalg.norm(end.position[:2] - start.position[:2])), 3),
        "slide_m": round(meter.slide_m, 3),
        "heading_error_deg": round(math.degrees(abs(_wrap(goal - end.yaw))), 1),
        "blocked": monitor.reason,
        "side_torque_nm": round(float(np.mean(meter.side_torques)), 2) if meter.side_torques else None,
        "relation_need_nm": round(lim.need_nm, 2),
        "relation_margin": round(lim.margin, 2),
        "relation_feasible": lim.feasible,
    }


def arc_trial(terrain: Terrain, params: UgvParams, yaw0: float, turn_deg: float = 90.0) -> dict:
    """Drive a left arc of ``arc_radius_m`` at ``arc_speed_mps`` until the heading has turned ``turn_deg``."""
    cfg = UgvControlConfig()
    world = _world(terrain, params, 12.0, 12.0, yaw0)
    _settle(world, params)
    steer, meter = SkidSteer(cfg, params), _Meter(world)
    v = cfg.arc_speed_mps
    w_ref = v / cfg.arc_radius_m
    turned, last = 0.0, world.pose(NAME).yaw
    t0, dt = world.time_s, world.rates.control_dt
    ok = False
    while world.time_s - t0 < 3.0 * math.radians(turn_deg) / w_ref:
        pose = world.pose(NAME)
        turned += _wrap(pose.yaw - last)
        last = pose.yaw
        if turned >= math.radians(turn_deg) - TURN_TOL:
            ok = True
            break
        _, qvel = world.root_state(NAME)
        forward = qvel[0] * math.cos(pose.yaw) + qvel[1] * math.sin(pose.yaw)
        world.set_controls(NAME, steer.wheel_speeds(v, w_ref, qvel[5], dt, forward))
        world.step_control()
        meter.tick(False)
    return {
        "success": ok,
        "time_s": round(world.time_s - t0, 2),
        "energy_j": round(meter.energy_j, 1),
        "slide_m": round(meter.slide_m, 3),
    }


def climb_trial(deg: float, params: UgvParams, length_m: float = 6.0, limit_s: float = 25.0) -> dict:
    """Drive ``length_m`` straight up a plane of ``deg`` with the standard follower at top speed."""
    return _straight_trial(deg, params, +1.0, length_m, limit_s)


def descent_trial(deg: float, params: UgvParams, length_m: float = 6.0, limit_s: float = 25.0) -> dict:
    """Drive ``length_m`` straight down a plane of ``deg`` with the standard follower at top speed."""
    return _straight_trial(deg, params, -1.0, length_m, limit_s)


def _straight_trial(deg: float, params: UgvParams, sign: float, length_m: float, limit_s: float) -> dict:
    """Up (``sign`` +1, from x = 4 m) or down (-1, from x = 20 m) the plane along x; see the callers."""
    world = _world(plane(deg), params, 4.0 if sign > 0 else 20.0, 12.0, 0.0 if sign > 0 else math.pi)
    follower = make_follower(world, NAME)
    _settle(world, params)
    x0 = world.pose(NAME).position[0]
    follower.set_route([[x0 + sign * length_m * math.cos(math.radians(deg)), 12.0]])
    meter = _Meter(world)
    t0 = world.time_s
    peak, overshoot = 0.0, False
    while world.time_s - t0 < limit_s and not follower.done:
        follower.update()
        world.step_control()
        meter.tick(False)
        peak = max(peak, float(np.linalg.norm(world.twist(NAME).linear)))
        along = sign * float(world.pose(NAME).position[0] - x0)
        if follower.stalled_s > 3.0 or along < -1.0:
            break  # stalled, or sliding back down (before it slides off the tile)
        if along > length_m * math.cos(math.radians(deg)) + 1.0 or peak > 1.1 * params.top_speed_mps:
            overshoot = True  # sliding faster than the wheels drive, or past the goal: out of control
            break
    t = world.time_s - t0
    moved = sign * float(world.pose(NAME).position[0] - x0) / math.cos(math.radians(deg))
    return {
        "slope_deg": deg,
        "success": bool(follower.done) and not overshoot,
        "time_s": round(t, 2),
        "distance_m": round(moved, 2),
        "mean_speed_mps": round(moved / t, 3) if t > 0 else 0.0,
        "peak_speed_mps": round(peak, 3),
        "energy_j": round(meter.energy_j, 1),
        "j_per_m": round(meter.energy_j / moved, 1) if moved > 0.1 else None,
        "stalled": follower.stalled_s > 3.0,
        "slid_back": moved < -1.0,
        "overshoot": overshoot,
    }


def run(drives: list[str], slopes=SLOPES_DEG, max_climb_deg: float = 60.0) -> dict:
    """The whole matrix for each drivetrain: {"drives": {drive: {"pivot", "arc", "climb", "twisted"}}}."""
    out: dict = {
        "slopes_deg": list(slopes),
        "headings": list(HEADINGS),
        "turns_deg": list(TURNS_DEG),
        "drives": {},
    }
    t0 = time.perf_counter()
    for drive in drives:
        params = UgvParams(drive=drive)
        pivots, arcs = [], []
        for deg in slopes:
            terrain = plane(deg)
            for head, yaw in HEADINGS.items():
                for turn in TURNS_DEG:
                    pivots.append(
                        {"slope_deg": deg, "heading": head, "turn_deg": turn}
                        | pivot_trial(terrain, params, yaw, turn)
                    )
                arcs.append(
                    {"slope_deg": deg, "heading": head, "turn_deg": 90} | arc_trial(terrain, params, yaw)
                )
        climbs = _until_two_fail(climb_trial, params, max_climb_deg)
        descents = _until_two_fail(descent_trial, params, max_climb_deg)
        twist = twisted(0.4)
        tw = [
            {"heading": head, "turn_deg": 90} | pivot_trial(twist, params, yaw, 90, xy=(3.0, 3.0))
            for head, yaw in (("x", 0.0), ("diagonal", math.pi / 4))
        ]
        out["drives"][drive] = {
            "pivot": pivots,
            "arc": arcs,
            "climb": climbs,
            "descent": descents,
            "twisted": tw,
        }
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    return out


def _until_two_fail(trial, params: UgvParams, max_deg: float) -> list[dict]:
    """``trial(deg, params)`` at 0, 5, 10, ... degrees until two slopes in a row fail (or ``max_deg``)."""
    rows, fails, deg = [], 0, 0.0
    while fails < 2 and deg <= max_deg:
        r = trial(deg, params)
        rows.append(r)
        fails = 0 if r["success"] else fails + 1
        deg += 5.0
    return rows


def _cell(r: dict) -> str:
    if not r["success"]:
        why = "blocked" if r.get("blocked") else f"{r.get('heading_error_deg', '?')} deg short"
        return f"**fail** ({why})"
    return f"{r['time_s']:.1f} s, {r['energy_j']:.0f} J"


def _straight_result(c: dict) -> str:
    if c["success"]:
        return "yes"
    if c.get("overshoot"):
        return "slid (out of control)"
    return "slid back" if c["slid_back"] else "stalled" if c["stalled"] else "no"


def markdown(res: dict, command: str) -> str:
    """Tables of the matrix (what docs/robots.md quotes)."""
    lines = [f"Command: `{command}` ({res['wall_s']} s wall)", ""]
    for drive, d in res["drives"].items():
        lines += [f"### drive = {drive}", ""]
        for turn in res["turns_deg"]:
            lines += [f"Pivot {turn} deg (time, energy; drift / side torque, relation need):", ""]
            lines += [
                "| slope | "
                + " | ".join(res["headings"])
                + " | drift (m) | side torque / relation (N m) | relation margin |",
                "| --- |" + " --- |" * (len(res["headings"]) + 3),
            ]
            for deg in res["slopes_deg"]:
                rows = [r for r in d["pivot"] if r["slope_deg"] == deg and r["turn_deg"] == turn]
                drift = max(r["drift_m"] for r in rows)
                tq = [r["side_torque_nm"] for r in rows if r["side_torque_nm"] is not None]
                rel, margin = rows[0]["relation_need_nm"], rows[0]["relation_margin"]
                feas = "" if rows[0]["relation_feasible"] else " (no pivot)"
                lines.append(
                    f"| {deg} deg | "
                    + " | ".join(_cell(r) for r in rows)
                    + f" | {drift:.2f} | {np.mean(tq):.1f} / {rel:.1f} | {margin:.2f}{feas} |"
                )
            lines.append("")
        lines += [
            "Sideways slide of the centre per 90 deg turn, pivot vs arc (m, worst heading):",
            "",
            "| slope | pivot | arc | arc time, energy |",
            "| --- | --- | --- | --- |",
        ]
        for deg in res["slopes_deg"]:
            piv = [r for r in d["pivot"] if r["slope_deg"] == deg and r["turn_deg"] == 90]
            arc = [r for r in d["arc"] if r["slope_deg"] == deg]
            lines.append(
                f"| {deg} deg | {max(r['slide_m'] for r in piv):.2f} | {max(r['slide_m'] for r in arc):.2f}"
                f" | {np.mean([r['time_s'] for r in arc]):.1f} s,"
                f" {np.mean([r['energy_j'] for r in arc]):.0f} J |"
            )
        for key, title in (("climb", "climbs"), ("descent", "descents")):
            lines += [
                "",
                f"Straight {title} (6 m, follower at top speed):",
                "",
                "| slope | success | time | mean / peak speed | energy | J/m |",
                "| --- | --- | --- | --- | --- | --- |",
            ]
            for c in d.get(key, []):
                lines.append(
                    f"| {c['slope_deg']:g} deg | {_straight_result(c)} ({c['distance_m']:.1f} m) | "
                    f"{c['time_s']:.1f} s | {c['mean_speed_mps']:.2f} / {c['peak_speed_mps']:.2f} m/s | "
                    f"{c['energy_j']:.0f} J | {c['j_per_m'] if c['j_per_m'] is not None else '-'} |"
                )
        lines += ["", f"Limits (every trial succeeded up to): {limits_from_matrix(res, drive)}"]
        lines += ["", "Pivot 90 deg on twisted ground (saddle k = 0.4 / m, 2 cm of diagonal twist):", ""]
        lines += [
            f"- heading {r['heading']}: {_cell(r)}" + (f" — {r['blocked']}" if r["blocked"] else "")
            for r in d["twisted"]
        ]
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """CLI: run the matrix, write JSON + markdown; exit 2 on a bad --drive."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/robot_matrix", help="output folder")
    ap.add_argument("--drive", action="append", help=f"drivetrain(s): {list(DRIVES)} (default: both)")
    ap.add_argument("--quick", action="store_true", help="slopes 0 and 15 only, climbs to 10 deg")
    a = ap.parse_args(argv)
    drives = a.drive or list(DRIVES)
    try:
        for d in drives:
            replace(UgvParams(), drive=d)
    except InputError as e:
        print(e, file=sys.stderr)
        return 2
    res = run(drives, (0, 15), 10.0) if a.quick else run(drives)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python -m scripts.robot_matrix " + " ".join(argv if argv is not None else sys.argv[1:])
    res["command"] = command
    (out / "robot_matrix.json").write_text(json.dumps(res, indent=1))
    (out / "robot_matrix.md").write_text(markdown(res, command))
    if "side" in res["drives"]:  # the model's drivetrain: the limits the grid twin applies
        limits = limits_from_matrix(res, "side")
        (out / "robot_limits.json").write_text(json.dumps(limits, indent=1) + "\n")
        print(f"limits of the model (drive = side): {limits}")
    print(f"wrote {out / 'robot_matrix.md'} ({res['wall_s']} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
