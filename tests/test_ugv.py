"""The UGV model and its controller: waypoint and L-path tracking, the closed yaw-rate loop, parking on a
slope (no sinking, no jitter, no creep), speed limits, a drive over a real DEM tile, the side-coupled
drivetrain, the pivot limit, arcs on slopes and the report of a turn it cannot make."""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.scene import RobotPlacement, SceneOptions
from models.terrain import Terrain, flat
from models.ugv import UgvParams, build_ugv
from sim.control.route import Route
from sim.control.ugv import SkidSteer, UgvControlConfig, pivot_limit, pursuit, slope_factor
from sim.follower import UgvFollower, make_follower
from sim.world import World


def _drive(world: World, follower, limit_s: float, every=None) -> None:
    for _ in range(round(limit_s / world.rates.control_dt)):
        follower.update()
        world.step_control()
        if every is not None:
            every()
        if follower.done:
            return


def _slope(deg: float, n: int = 24) -> Terrain:
    xs = (np.arange(n) + 0.5) * 1.0
    return Terrain(np.tile(xs * math.tan(math.radians(deg)), (n, 1)), 1.0, name=f"slope{deg}")


def test_model_matches_jackal_numbers():
    p = UgvParams()
    root = build_ugv("r", p)
    # the Jackal has two motors, one per side, each driving both wheels of its side
    assert [a.name for a in root.find_all("actuator")] == ["motor_left", "motor_right"]
    assert {e.name for e in root.find_all("equality")} == {"coupling_left", "coupling_right"}
    old = build_ugv("r", UgvParams(drive="wheel"))
    assert {a.name for a in old.find_all("actuator")} == {"motor_fl", "motor_fr", "motor_rl", "motor_rr"}
    world = World.build(flat(10, 10), [RobotPlacement("ugv1", "ugv", 5.0, 5.0)])
    assert world.mass("ugv1") == pytest.approx(17.0, rel=1e-6)
    lo, hi = world.ctrl_range("ugv1")
    np.testing.assert_allclose(hi, 2.0 / 0.098)
    np.testing.assert_allclose(lo, -2.0 / 0.098)


def test_reaches_10m_waypoint_on_flat_ground():
    world = World.build(flat(30, 20), [RobotPlacement("ugv1", "ugv", 5.0, 10.0, 0.0)])
    f = make_follower(world, "ugv1")
    f.set_route([[15.0, 10.0]])
    _drive(world, f, 15.0)
    assert f.done
    err = float(np.hypot(*(world.pose("ugv1").position[:2] - [15.0, 10.0])))
    assert err < 0.25
    assert world.time_s < 10.0  # 10 m at up to 2 m/s with braking


def test_follows_l_path_with_small_cross_track_error():
    world = World.build(flat(30, 30), [RobotPlacement("ugv1", "ugv", 5.0, 5.0, 0.0)])
    f = make_follower(world, "ugv1", speed=1.5)
    f.set_route([[15.0, 5.0], [15.0, 15.0]])
    _drive(world, f, 25.0)
    assert f.done
    assert f.max_cross_track_error_m < 0.3
    assert float(np.hypot(*(world.pose("ugv1").position[:2] - [15.0, 15.0]))) < 0.25


def _mean_yaw_rate(cfg: UgvControlConfig, v: float, w_ref: float) -> float:
    world = World.build(flat(30, 30), [RobotPlacement("ugv1", "ugv", 15.0, 15.0)])
    steer = SkidSteer(cfg, world.params("ugv1"))
    rates = []
    for _ in range(150):
        gyro = float(world.twist("ugv1").angular[2])
        world.set_controls("ugv1", steer.wheel_speeds(v, w_ref, gyro, world.rates.control_dt))
        world.step_control()
        if world.time_s > 1.5:
            rates.append(gyro)
    return float(np.mean(rates))


def test_yaw_rate_loop_reaches_command_where_open_loop_does_not():
    open_loop = UgvControlConfig(yaw_kp=0.0, yaw_ki=0.0, slip_track_factor=1.0)
    assert _mean_yaw_rate(open_loop, 0.5, 1.0) < 0.5  # skid-steer slips: far below the command
    assert _mean_yaw_rate(UgvControlConfig(), 0.5, 1.0) == pytest.approx(1.0, abs=0.08)
    assert _mean_yaw_rate(UgvControlConfig(), 0.0, -0.8) == pytest.approx(-0.8, abs=0.08)


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2])
def test_parked_on_slope_neither_sinks_nor_jitters(yaw):
    world = World.build(_slope(20.0), [RobotPlacement("ugv1", "ugv", 12.0, 12.0, yaw)])
    f = make_follower(world, "ugv1")  # no route: the wheel brake holds it
    zs, speeds, xy = [], [], []

    def sample():
        if world.time_s > 1.0:
            p = world.pose("ugv1")
            zs.append(p.position[2])
            xy.append(p.position[:2].copy())
            speeds.append(np.linalg.norm(world.twist("ugv1").linear))

    _drive(world, f, 6.0, sample)  # 1 s to settle, then 5 s measured
    zs = np.array(zs)
    assert zs.max() - zs.min() < 0.003  # no sinking: chassis height within 3 mm over 5 s
    assert max(speeds) < 0.005  # no jitter: below 5 mm/s throughout
    assert np.linalg.norm(xy[-1] - xy[0]) < 0.005  # no creep down the slope
    resting = world.pose("ugv1").position[2] - world.terrain.height_at(12.0, 12.0)
    assert 0.08 < resting < 0.12  # the wheels (r = 0.098 m) carry it: it did not sink into the ground


def test_wheel_commands_respect_limits():
    p = UgvParams()
    steer = SkidSteer(UgvControlConfig(), p)
    top = p.top_speed_mps / p.wheel_radius_m
    for v, w in [(5.0, 0.0), (2.0, 3.0), (-2.0, -3.0), (0.0, 10.0)]:
        wheels = steer.wheel_speeds(v, w, 0.0, 0.02)
        assert np.all(np.abs(wheels) <= top + 1e-9)
    wheels = steer.wheel_speeds(2.0, 1.0, 0.0, 0.02)
    assert wheels[1] > wheels[0]  # turning left (positive yaw) speeds the right side up
    assert steer.brake(np.array([0.1, -0.1, 0.0, 0.0]))[0] < 0


def test_slope_factor_slows_on_steep_ground():
    cfg = UgvControlConfig()
    values = [slope_factor(0.0, math.radians(d), cfg) for d in (0, 10, 15, 20, 30, 40)]
    assert values[0] == values[1] == 1.0
    assert values[1] > values[2] > values[3] > values[4]
    assert values[4] == pytest.approx(cfg.slope_min_fraction) and values[5] == cfg.slope_min_fraction


def test_speed_request_above_top_speed_is_capped():
    world = World.build(flat(10, 40), [RobotPlacement("ugv1", "ugv", 3.0, 5.0, 0.0)])
    f = UgvFollower(world, "ugv1", speed=5.0)
    assert f.speed_mps == pytest.approx(2.0)
    f.set_route([[37.0, 5.0]])
    peak = []
    _drive(world, f, 25.0, lambda: peak.append(np.linalg.norm(world.twist("ugv1").linear)))
    assert f.done and 1.8 < max(peak) < 2.1


def test_drives_20m_over_real_dem_without_flipping(dem_dir):
    rasterio = pytest.importorskip("rasterio")
    path = dem_dir / "pypi_lidar" / "dem.tif"
    if not path.exists():
        pytest.skip(f"{path} is absent")
    with rasterio.open(path) as ds:
        raster = ds.read(1).astype(np.float64)[::-1]  # north-up raster -> row 0 south
    tile = Terrain(raster - raster.min(), 1.0, name="pypi_lidar").crop(0, 200, 40, 40)
    assert tile.relief_m > 2.0
    world = World.build(tile, [RobotPlacement("ugv1", "ugv", 10.0, 8.0, math.pi / 4)])
    f = make_follower(world, "ugv1")
    goal = np.array([10.0 + 20.0 / math.sqrt(2), 8.0 + 20.0 / math.sqrt(2)])
    f.set_route([goal])
    tilt = []
    _drive(
        world, f, 30.0, lambda: tilt.append(max(abs(world.pose("ugv1").roll), abs(world.pose("ugv1").pitch)))
    )
    assert f.done, f"stopped {np.hypot(*(world.pose('ugv1').position[:2] - goal)):.2f} m short"
    assert math.degrees(max(tilt)) < 45.0  # upright all the way (it reaches ~15-20 degrees here)
    assert math.degrees(max(tilt)) > 5.0  # and the tile is not flat


def test_side_motor_drives_both_wheels_of_its_side_together():
    world = World.build(flat(30, 20), [RobotPlacement("ugv1", "ugv", 5.0, 10.0, 0.0)])
    assert world.control_names("ugv1") == ("ugv1/motor_left", "ugv1/motor_right")
    for _ in range(50):  # a left turn while driving: the sides differ, each side's wheels do not
        world.set_controls("ugv1", [4.0, 12.0])
        world.step_control()
    fl, fr, rl, rr = world.joint_positions("ugv1")
    assert abs(fl - rl) < 0.01 and abs(fr - rr) < 0.01
    assert fr - fl > 5.0
    tau = world.joint_torques("ugv1")
    assert np.all(np.abs(tau[[0, 2]].sum()) <= UgvParams().side_torque_nm + 1e-6)


def test_pivot_on_twisted_ground_fails_with_four_wheel_servos_but_not_with_side_motors():
    """Rigid chassis on 2 cm of diagonal twist: two diagonal wheels carry the robot. Four independent
    servos lose the torque of the unloaded pair (the 'stuck while turning' failure of docs/validation.md);
    one motor per side passes its torque to whichever wheel of the side grips."""
    from scripts.robot_matrix import pivot_trial, twisted

    ground = twisted(0.4)
    old = pivot_trial(ground, UgvParams(drive="wheel"), 0.0, 90, xy=(3.0, 3.0))
    new = pivot_trial(ground, UgvParams(drive="side"), 0.0, 90, xy=(3.0, 3.0))
    assert not old["success"] and "turn stalled" in old["blocked"]
    assert new["success"] and new["time_s"] < 2.5


def test_pivot_limit_follows_the_turning_resistance_relation():
    p, cfg = UgvParams(), UgvControlConfig()
    flat_ground = pivot_limit(0.0, p, cfg)
    want = cfg.turn_mu * p.mass_kg * 9.81 * p.wheel_base_m / (2 * p.track_m) * p.wheel_radius_m
    assert flat_ground.need_nm == pytest.approx(want)
    assert flat_ground.feasible and flat_ground.margin > 1.2
    margins = [pivot_limit(math.radians(d), p, cfg).margin for d in (0, 10, 20, 30)]
    assert margins == sorted(margins, reverse=True)  # the light side loses grip as the slope grows
    assert pivot_limit(math.radians(30.0), p, cfg).margin < 1.0  # the static check is conservative ...
    assert pivot_limit(math.radians(30.0), p, cfg).feasible  # ... the model pivots there (sliding)
    assert not pivot_limit(math.radians(43.0), p, cfg).feasible  # past atan(mu) it cannot even stand
    weak = UgvParams(side_torque_nm=0.5 * want)  # a motor too weak to pivot at all
    assert not pivot_limit(0.0, weak, cfg).feasible


def test_pursuit_arcs_on_slopes_pivots_on_flat_and_reports_an_impossible_turn():
    cfg = UgvControlConfig()
    route = Route(np.array([[0.0, 0.0], [0.0, 5.0]]))  # straight north; the robot faces east
    flat_cmd = pursuit(route, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, cfg)
    assert flat_cmd.turn_in_place and not flat_cmd.arc and flat_cmd.yaw_rate > 0
    slope_cmd = pursuit(route, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, cfg, tilt=math.radians(12.0))
    assert slope_cmd.arc and slope_cmd.speed == pytest.approx(cfg.arc_speed_mps)
    assert slope_cmd.curvature == pytest.approx(1.0 / cfg.arc_radius_m)
    short = Route(np.array([[0.0, 0.0], [0.0, 1.0]]))  # no room for an arc
    blocked = pursuit(short, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, cfg, pivot_ok=False)
    assert blocked.turn_blocked and blocked.speed == 0.0 and blocked.yaw_rate == 0.0


def test_follower_reports_a_turn_it_cannot_make_and_holds_instead_of_spinning():
    from scripts.robot_matrix import twisted

    params = UgvParams(drive="wheel")  # the drivetrain that cannot pivot here
    world = World.build(
        twisted(0.4), [RobotPlacement("ugv1", "ugv", 3.0, 3.0, 0.0)], options=SceneOptions(ugv_params=params)
    )
    f = make_follower(world, "ugv1")
    _drive(world, f, 0.2)  # land first (no route: it holds), as the matrix's pivot trial settles first
    f.set_route([[3.0, 4.0]])  # 90 deg to the left, 1 m away: a pivot, no room for an arc
    # the held pivot stalls, is turned on without the hold and stalls again: reported after ~4.5 s
    _drive(world, f, 6.0)
    assert f.turn_blocked and "turn stalled" in f.blocked_reason
    assert not f.done
    speeds = []
    _drive(world, f, 1.0, lambda: speeds.append(np.abs(world.joint_velocities("ugv1")).max()))
    assert max(speeds) < 0.5  # braked: the wheels no longer spin in place


def test_a_held_pivot_that_barely_turns_on_real_steep_ground_is_turned_on_unheld(dem_dir):
    """Greedy's first turn of gabilan 30 x 30 episode 1 (docs/robots.md): 118 deg facing down 27 deg.

    Held in place, that pivot crept at 1-3 deg/s and was then reported; turned on unheld it is made.
    """
    from policies.validation_grid import select_episodes
    from sim.validation import physics_terrain

    source = dem_dir / "lsdtopotools_ExampleTopoDatasets" / "gabilan.bil"
    if not source.exists():
        pytest.skip("gabilan tile not in the shared data")
    ep = select_episodes(str(source), size=30, seed=0, episodes=2)[1]
    r, c = ep.layout.start
    x, y = c + 3.5, r + 3.5  # the physics tile pads the crop by 3 cells
    world = World.build(physics_terrain(ep, 3), [RobotPlacement("ugv1", "ugv", x, y, math.radians(-168.0))])
    f = make_follower(world, "ugv1", speed=1.0)
    _drive(world, f, 0.5)
    f.set_route([[x, y + 1.0]])  # the next cell north: 118 deg clockwise from the start heading
    unheld = []
    _drive(world, f, 15.0, lambda: unheld.append(f._full_pivot))
    assert any(unheld)  # the held pivot stalled and was turned on without the hold
    assert f.done and not f.turn_blocked
