"""Policy UGVs in their agent process: LiDAR scans over the wire, the agent's local map, CBCA over messages.

The world publishes each policy UGV's scans (``LidarScan`` v2, sim.distributed.scan_feed); the agent
rebuilds the local map from them (sim.sensed_map.SensedMap, the map sim.sensing.TerrainSensor keeps in
process), runs the policy and puts its next cell into its CbcaAgent (sim.distributed.mission_brain).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from mission.distributed.messages import LidarScan, MessageError, decode, encode
from models.scene import RobotPlacement
from models.terrain import procedural
from sim.distributed.scan_feed import ScanReader, scan_message
from sim.sensed_map import SensedMap
from sim.sensing import TerrainSensor
from sim.world import World


def test_agent_map_from_published_scans_is_the_in_process_map(rng):
    terrain = procedural(40, 40, 1.0, rng=np.random.default_rng(4), relief_m=3.0)
    world = World.build(terrain, [RobotPlacement("ugv1", "ugv", 12.3, 15.6, yaw=0.4)])
    from sim.follower import make_follower

    follower = make_follower(world, "ugv1", speed=1.0)
    follower.set_route([(18.5, 17.5), (20.5, 24.5)])
    sensor = TerrainSensor(world, "ugv1", map_shape=(33, 33))  # in process: the world's map
    agent = SensedMap((33, 33), 1.0, (12.3, 15.6), model=sensor.model)  # the agent's, from messages
    reader = ScanReader()
    sizes = []
    for k in range(60):
        follower.update()
        world.step_control()
        if k % sensor.every:
            continue
        scan = sensor.update(rng)
        payload = encode(scan_message(scan, world.time_s))
        sizes.append(len(payload))
        msg = decode(payload)
        assert isinstance(msg, LidarScan) and msg.robot == "ugv1" and msg.t == pytest.approx(world.time_s)
        agent.add_scan(*reader.points(msg))
    assert agent.scans == sensor.scans == 12
    lm, am = sensor.map, agent.map
    assert am.origin_cell == lm.origin_cell  # recentred on the same sensor positions
    assert lm.known.sum() > 300
    np.testing.assert_array_equal(am.count, lm.count)  # every point in the same cell
    np.testing.assert_allclose(am.height, lm.height, atol=1e-5, equal_nan=True)  # float32 ranges
    t_in, t_agent = sensor.tau(), agent.tau()
    np.testing.assert_array_equal(np.isnan(t_agent), np.isnan(t_in))
    np.testing.assert_allclose(t_agent, t_in, atol=1e-4, equal_nan=True)
    blocked = np.zeros(terrain.shape, dtype=bool)
    for cell in [(17, 18), (20, 19), (23, 20)]:  # what the policy reads there (the one tau function)
        np.testing.assert_allclose(
            agent.neighbour_tau(cell, blocked=blocked, obstacle=-1.0, unknown=0.5),
            sensor.neighbour_tau(cell, blocked=blocked, obstacle=-1.0, unknown=0.5),
            atol=1e-4,
        )
    # 16 x 360 float32 ranges and the pose: about 23 kB a scan (1.9 Mbit/s at 10 Hz)
    assert 16 * 360 * 4 < max(sizes) < 16 * 360 * 4 + 600


def test_lidar_scan_v1_is_refused():
    import msgpack

    old = msgpack.packb(
        {"schema": "lidar_scan", "v": 1, "t": 0.0, "sender": "world", "robot": "u", "angle_min": 0.0,
         "angle_step": 0.1, "ranges": [1.0]},
    )  # fmt: skip
    with pytest.raises(MessageError, match="version 1"):
        decode(old)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="agent processes")
def test_two_a2c_ugvs_crossing_in_their_agent_processes_never_meet(tmp_path):
    """The in-process crossing (tests/test_policy_cbca.py) with each policy in its agent process."""
    from test_policy_cbca import _crossing

    from mission.scenario import parse_scenario
    from sim.episode import RunOptions, run_mission

    text = _crossing(["ugv_w", "ugv_n"]).replace("[comm]\n", '[comm]\ntransport = "zenoh"\n')
    s = run_mission(parse_scenario(text), tmp_path, RunOptions(render=False, quiet=True))
    assert s["success"], s["stop_reason"]
    assert s["agents"]["ugv_w"]["completed"] == ["east"] and s["agents"]["ugv_n"]["completed"] == ["south"]
    pol, dist = s["policy"], s["distributed"]
    assert pol["agents"] == {"ugv_w": "a2c", "ugv_n": "a2c"}
    assert pol["in_agents"] == ["ugv_n", "ugv_w"] and pol["decisions"] >= 30  # the agents decided
    assert pol["scans_sent"] > 100  # the world published their scans
    assert dist["cell_driven"] == ["ugv_n", "ugv_w"]  # the world only executed their cells
    cons = s["consensus"]["agents"]
    assert all(cons[n]["cbca_holds"] is not None for n in ("ugv_w", "ugv_n"))  # both in CBCA
    assert dist["same_cell"] == [] and dist["done_twice"] == []
    assert all(a["collisions"] == 0 for a in s["agents"].values())
    # never in one cell (sync points above) and never closer than neighbours in two cells: 1.11 m
    # measured; with CBCA off (only the keep-out reflex) the same crossing came within 0.59 m
    assert s["min_ugv_separation_m"] > 0.8


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="agent processes")
def test_a_ga_ugv_plans_in_its_agent_process(tmp_path):
    """The GA local planner (sim.mission_policy.ga_point) runs in the agent; the world sends scans only."""
    from test_distributed_run import TEAM

    from mission.scenario import parse_scenario
    from sim.episode import RunOptions, run_mission

    text = TEAM.format(comm='transport = "zenoh"', fail='controller = "ga"')
    s = run_mission(parse_scenario(text), tmp_path, RunOptions(render=False, quiet=True))
    assert s["success"], s["stop_reason"]
    assert s["tasks_completed"] == s["tasks_total"] and s["distributed"]["done_twice"] == []
    pol = s["policy"]
    assert pol["agents"] == {"ugv1": "ga"} and pol["in_agents"] == ["ugv1"]
    assert pol["decisions"] >= 20 and pol["scans_sent"] > 50  # its GA steps, from the scans the world sent
    assert s["consensus"]["agents"]["ugv1"]["policy"]["decisions"] == pol["decisions"]
