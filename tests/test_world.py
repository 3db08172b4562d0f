"""The World: named accessors, rates, scene composition, bad input, divergence errors, determinism."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from models.errors import InputError, PhysicsError, RunError
from models.scene import RobotPlacement, TaskMarker, build_scene, resting_pose
from models.terrain import Terrain, flat, procedural
from sim.follower import make_follower
from sim.rates import Rates, compute_n_steps
from sim.world import World

TEAM = [
    RobotPlacement("ugv1", "ugv", 5.0, 5.0, 0.0),
    RobotPlacement("ugv2", "ugv", 8.0, 5.0, math.pi / 2),
    RobotPlacement("uav1", "uav", 12.0, 12.0, 0.3),
]


@pytest.fixture
def world() -> World:
    return World.build(flat(20, 20), TEAM, [TaskMarker("t1", "any", 15.0, 15.0, 1.0)])


def test_rates_derive_substeps_and_refuse_uneven_ones():
    r = Rates()
    assert (r.control_substeps, r.lidar_every) == (10, 5)
    assert r.control_dt == pytest.approx(0.02) and r.lidar_dt == pytest.approx(0.1)
    assert compute_n_steps(0.1, 0.02) == 5
    with pytest.raises(InputError, match=r"rates\.control_hz"):
        Rates(control_hz=30.0)
    with pytest.raises(InputError, match=r"rates\.lidar_hz"):
        Rates(lidar_hz=7.0)
    with pytest.raises(InputError, match=r"rates\.physics_dt"):
        Rates(physics_dt=-1.0)


def test_names_kinds_and_ids(world):
    assert world.robots == ("ugv1", "ugv2", "uav1")
    assert [world.kind(n) for n in world.robots] == ["ugv", "ugv", "uav"]
    geoms = [set(world.robot_geoms(n).tolist()) for n in world.robots]
    assert all(geoms) and not (geoms[0] & geoms[1]) and not (geoms[0] & geoms[2])
    assert all(world.model.geom(g).name.startswith("ugv1/") for g in geoms[0])
    assert not set(world.terrain_geoms().tolist()) & set().union(*geoms)
    assert world.model.site(world.lidar_site("ugv1")).name == "ugv1/lidar"
    with pytest.raises(InputError, match="no LiDAR"):
        world.lidar_site("uav1")
    with pytest.raises(InputError, match="unknown robot"):
        world.pose("ghost")
    # one motor per side, as the Jackal (models.ugv.SIDES)
    assert world.control_names("ugv2") == ("ugv2/motor_left", "ugv2/motor_right")


def test_robots_start_resting_on_the_terrain_with_their_heading(rng):
    terrain = procedural(24, 24, 1.0, rng=rng, relief_m=2.0)
    w = World.build(terrain, TEAM)
    for p in TEAM:
        pose = w.pose(p.name)
        assert pose.position[:2] == pytest.approx([p.x, p.y], abs=0.05)
        assert math.cos(pose.yaw - p.yaw) > 0.99
        params = w.params(p.name)
        clearance = pose.position[2] - terrain.height_at(p.x, p.y)
        assert params.rest_height_m - 0.05 < clearance < params.rest_height_m + 0.2
    _, quat = resting_pose(terrain, "ugv", 10.0, 10.0, 0.0)
    assert np.linalg.norm(quat) == pytest.approx(1.0)


def test_pose_twist_imu_at_rest(world):
    for _ in range(50):
        world.step_control()
    assert world.time_s == pytest.approx(1.0)
    imu = world.imu("ugv1")
    assert imu.accel[2] == pytest.approx(9.81, abs=0.05)  # specific force: gravity reaction
    assert np.abs(imu.gyro).max() < 1e-3
    pose = world.pose("ugv1")
    assert abs(abs(float(np.dot(imu.orientation, pose.quat))) - 1.0) < 1e-6
    assert np.linalg.norm(world.twist("ugv1").linear) < 1e-3
    assert world.pose("ugv2").yaw == pytest.approx(math.pi / 2, abs=1e-3)


def test_task_markers_are_sites_that_rays_pass_through(world):
    assert world.model.site("task_t1").id >= 0
    gid = np.zeros(1, np.int32)
    dist = mujoco.mj_ray(
        world.model, world.data, np.array([15.0, 15.0, 5.0]), np.array([0, 0, -1.0]), None, 1, -1, gid
    )
    assert dist == pytest.approx(5.0, abs=1e-6)
    assert world.model.geom(int(gid[0])).name == "terrain"


@pytest.mark.parametrize(
    ("robots", "match"),
    [
        ([RobotPlacement("r1", "tank", 5.0, 5.0)], "unknown robot kind 'tank'"),
        ([RobotPlacement("r1", "ugv", 50.0, 5.0)], "off the"),
        ([RobotPlacement("r1", "ugv", 5.0, 5.0), RobotPlacement("r1", "uav", 8.0, 8.0)], "duplicate"),
        ([RobotPlacement("a/b", "ugv", 5.0, 5.0)], "robot name"),
        ([RobotPlacement("r1", "ugv", float("nan"), 5.0)], "finite"),
    ],
)
def test_bad_placements_raise_input_error(robots, match):
    with pytest.raises(InputError, match=match):
        build_scene(flat(20, 20), robots)


def test_route_off_the_tile_is_refused(world):
    f = make_follower(world, "ugv1")
    with pytest.raises(InputError, match=r"ugv1.waypoints\[1\]"):
        f.set_route([[10.0, 10.0], [25.0, 10.0]])


def test_out_of_range_controls_are_refused_not_clipped(world):
    with pytest.raises(RunError, match="uav1"):
        world.set_controls("uav1", [14.0, 0.0, 0.0, 0.0])
    with pytest.raises(RunError, match="ugv1"):
        world.set_controls("ugv1", [float("nan")] * 2)
    with pytest.raises(RunError, match="expected 2"):
        world.set_controls("ugv1", [0.0, 0.0, 0.0, 0.0])


def test_nan_state_raises_physics_error_naming_the_body(world):
    world.step_control()
    dof = world.model.jnt_dofadr[world.model.joint("ugv2/root/").id]
    world.data.qvel[dof + 2] = np.nan
    with pytest.raises(PhysicsError, match="ugv2"):
        world.step_control()


def test_nan_state_on_the_heightfield_raises_every_time_instead_of_rewinding_silently(rng):
    # MuJoCo's auto-reset rewinds a bad state before it reaches the heightfield collider (4.1 crashes
    # there on a NaN pose); the rewind must still raise, also when the same warning was seen before
    w = World.build(procedural(30, 30, 1.0, rng=rng, relief_m=2.0), TEAM)
    w.step_control()
    dof = w.model.jnt_dofadr[w.model.joint("ugv1/root/").id]
    for _ in range(2):
        w.data.qvel[dof + 2] = np.nan
        with pytest.raises(PhysicsError, match=r"ugv1.*before the step"):
            w.step_control()
    w.reset()
    w.step_control()  # a reset world steps on
    assert np.isfinite(w.data.qpos).all()


def test_bad_acceleration_is_rewound_by_mujoco_and_still_raises_naming_the_body(rng):
    w = World.build(procedural(30, 30, 1.0, rng=rng, relief_m=2.0), TEAM)
    w.step_control()
    w.data.xfrc_applied[w.base_body("ugv2")] = [0.0, 0.0, 1e305, 0.0, 0.0, 0.0]  # qacc overflows
    with pytest.raises(PhysicsError, match=r"t=0\.020 s: .*ugv2.*BADQACC"):
        w.step_control()


def test_runaway_raises_physics_error_naming_the_body(world):
    world.data.xfrc_applied[world.base_body("uav1")] = [0.0, 0.0, 1e9, 0.0, 0.0, 0.0]
    with pytest.raises(PhysicsError, match="uav1"):
        for _ in range(50):
            world.step_control()


def _trajectory(seed: int) -> np.ndarray:
    terrain = procedural(30, 30, 1.0, rng=np.random.default_rng(seed), relief_m=2.0)
    w = World.build(
        terrain, [RobotPlacement("ugv1", "ugv", 5.0, 5.0), RobotPlacement("uav1", "uav", 10.0, 10.0)]
    )
    fs = [make_follower(w, "ugv1", speed=1.5), make_follower(w, "uav1", altitude=4.0)]
    fs[0].set_route([[20.0, 8.0], [20.0, 20.0]])
    fs[1].set_route([[25.0, 25.0]])
    out = []
    for _ in range(200):
        for f in fs:
            f.update()
        w.step_control()
        out.append(w.data.qpos.copy())
    return np.array(out)


def test_same_inputs_give_the_same_trajectory():
    a, b = _trajectory(3), _trajectory(3)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, _trajectory(4))  # and the terrain does matter


def test_reset_returns_to_the_start(world):
    start = world.data.qpos.copy()
    world.set_controls("ugv1", [5.0] * 2)
    for _ in range(20):
        world.step_control()
    assert not np.allclose(world.data.qpos, start)
    world.reset()
    assert world.time_s == 0.0 and np.allclose(world.data.qpos, start)


def test_world_timestep_follows_rates():
    w = World.build(flat(10, 10), [RobotPlacement("u", "ugv", 5.0, 5.0)], rates=Rates(physics_dt=0.001))
    assert w.model.opt.timestep == pytest.approx(0.001) and w.rates.control_substeps == 20
    w.step_control()
    assert w.time_s == pytest.approx(0.02)


def test_tiled_terrain_world(rng):
    from models.scene import SceneOptions

    terrain = Terrain(np.zeros((40, 40)), 1.0)
    w = World.build(terrain, [RobotPlacement("u", "ugv", 20.0, 20.0)], options=SceneOptions(tile_cells=16))
    assert len(w.terrain_geoms()) == 9
    for _ in range(25):
        w.step_control()
    assert w.pose("u").position[2] == pytest.approx(0.098, abs=0.003)


# -- speed paths (sim.world contact culling and sensor pass; route tracking: tests/test_routes.py) -----


def _flight(options):
    """Two UAVs fly crossing legs over rough ground next to a driving UGV; returns world and qpos history."""
    terrain = procedural(40, 40, 1.0, rng=np.random.default_rng(5), relief_m=3.0)
    team = [
        RobotPlacement("ugv1", "ugv", 10.0, 10.0, 0.0),
        RobotPlacement("uav1", "uav", 12.0, 20.0, 0.0),
        RobotPlacement("uav2", "uav", 28.0, 20.0, math.pi),
    ]
    w = World.build(terrain, team, options=options)
    fs = [make_follower(w, "ugv1", speed=1.5), make_follower(w, "uav1", altitude=3.0, speed=4.0)]
    fs.append(make_follower(w, "uav2", altitude=3.0, speed=4.0))
    fs[0].set_route([[20.0, 10.0]])
    fs[1].set_route([[30.0, 20.0]])
    fs[2].set_route([[10.0, 20.0]])
    modes, out = [], []
    for _ in range(150):
        for f in fs:
            f.update()
        w.step_control()
        modes.append((w.airborne("uav1"), w.airborne("uav2")))
        out.append(w.data.qpos.copy())
    return w, np.array(out), modes


def test_airborne_uavs_skip_terrain_contacts_without_changing_the_trajectory():
    from dataclasses import replace

    from models.scene import SceneOptions

    culled, a, modes = _flight(SceneOptions())
    plain, b, plain_modes = _flight(replace(SceneOptions(), airborne_clearance_m=None))
    assert np.array_equal(a, b)  # nothing could touch them: bit-identical physics
    assert not any(any(m) for m in plain_modes)
    assert not modes[0][0] and any(m[0] for m in modes) and any(m[1] for m in modes)  # on the ground first
    uav = culled.robot_geoms("uav1")
    colliding = [g for g in uav if culled.model.geom_contype[g] or culled.model.geom_conaffinity[g]]
    assert colliding and all(culled.model.geom_contype[g] == 5 for g in colliding)  # airborne bits now
    culled.reset()
    assert not culled.airborne("uav1")
    assert all(culled.model.geom_contype[g] == plain.model.geom_contype[g] for g in colliding)


def test_airborne_uavs_still_collide_with_each_other():
    from models.scene import SceneOptions

    terrain = flat(20, 20)
    w = World.build(
        terrain,
        [RobotPlacement("uav1", "uav", 10.0, 10.0), RobotPlacement("uav2", "uav", 10.0, 10.6)],
        options=SceneOptions(),
    )
    for n, z in (("uav1", 5.0), ("uav2", 5.0)):
        w.data.qpos[w._robot(n).qpos_adr + 2] = z
    w.data.qpos[w._robot("uav2").qpos_adr + 1] = 10.2  # overlapping airframes, both far above the ground
    mujoco.mj_forward(w.model, w.data)
    w._cull.update()
    assert w.airborne("uav1") and w.airborne("uav2")
    mujoco.mj_collision(w.model, w.data)
    owners = {int(g): n for n in w.robots for g in w.robot_geoms(n)}
    pairs = {(owners.get(int(c.geom1)), owners.get(int(c.geom2))) for c in w.data.contact[: w.data.ncon]}
    assert pairs & {("uav1", "uav2"), ("uav2", "uav1")}
    assert not any(None in p for p in pairs)  # and nothing with the terrain


def test_sensors_read_as_after_a_plain_step(world):
    f = make_follower(world, "ugv1", speed=1.0)
    f.set_route([[9.0, 5.0]])
    twin = mujoco.MjData(world.model)
    for _ in range(10):
        f.update()
        mujoco.mj_copyData(twin, world.model, world.data)
        world.step_control()
        mujoco.mj_step(world.model, twin, world.rates.control_substeps)
        np.testing.assert_array_equal(world.data.qpos, twin.qpos)
        np.testing.assert_array_equal(world.data.sensordata, twin.sensordata)


def test_set_controls_fast_path_still_refuses_bad_values(world):
    for bad in ([float("nan"), 0.0], [0.0, float("inf")], [0.0, 30.0]):
        with pytest.raises(RunError, match="outside"):
            world.set_controls("ugv1", bad)
    world.set_controls("ugv1", [1.0, -1.0])
    world.set_controls("uav1", world.ctrl_range("uav1")[1])  # the range's own ends are accepted
