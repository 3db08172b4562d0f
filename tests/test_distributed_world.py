"""sim.distributed.world_node with real agent processes (scripted brains): sync, commands, liveliness.

The brains here drive fixed bundles (sim.distributed.scripted_brain) so that what is under test is
the world participant: states out and commands in at each sync point, tasks reported done, and
an agent process killed by SIGKILL seen through its liveliness token, its robot braked.
"""

from __future__ import annotations

import signal
import sys
import time

import numpy as np
import pytest
from run_scenarios import SMALL

from mission.plan import plan_mission
from mission.scenario import parse_scenario
from sim.distributed.session import DistributedSession
from sim.distributed.world_node import WorldConfig

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals, /proc")
BRAIN = "sim.distributed.scripted_brain:make"
# SMALL with the UGV's task far east: a 13 m drive, long enough to kill its brain on the way
LONG = SMALL.replace("[9.5, 2.5]", "[15.5, 2.5]")


def _world(text: str):
    from models.scene import RobotPlacement
    from sim.follower import make_follower
    from sim.run_common import scenario_terrain
    from sim.world import World

    sc = parse_scenario(text)
    terrain = scenario_terrain(sc)
    rng = np.random.default_rng(sc.seed)
    plan = plan_mission(sc, rng=rng, terrain=terrain)
    placements = [RobotPlacement(a.name, a.kind, a.start[0], a.start[1], 0.0) for a in sc.agents]
    world = World.build(terrain, placements, [], blocked=plan.grid.blocked)
    followers = {
        a.name: make_follower(world, a.name, speed=a.speed, altitude=a.altitude if a.kind == "uav" else None)
        for a in sc.agents
    }
    return sc, plan, world, followers, rng


def _step(node, world) -> None:
    node.before_step(world)
    world.step_control()
    node.after_step(world)


def test_agents_drive_their_bundles_and_report_them_done():
    sc, plan, world, followers, rng = _world(SMALL)
    bundles = {"ugv1": ["t_ugv"], "uav1": ["t_uav"]}
    with DistributedSession(sc, brain=BRAIN, extra={"bundles": bundles}) as ds:
        node = ds.world(plan, followers, rng=rng)
        node.wait_ready(60.0)
        node.initialize_episode(world)
        while node.stop_reason is None and world.time_s < 30.0:
            _step(node, world)
        pids = ds.pids
    assert node.stop_reason == "completed"
    assert node.done_by == {"t_ugv": "ugv1", "t_uav": "uav1"}
    assert node.done_twice == []
    assert len(set(pids.values())) == 2
    assert node.sync_points >= world.time_s / 0.1 - 1 and node.late_acks == 0


def test_a_killed_agent_is_detected_and_its_robot_brakes():
    sc, plan, world, followers, rng = _world(LONG)
    bundles = {"ugv1": ["t_ugv"], "uav1": ["t_uav"]}
    cfg = WorldConfig(orphan_grace_s=2.0)
    with DistributedSession(sc, brain=BRAIN, extra={"bundles": bundles}) as ds:
        node = ds.world(plan, followers, rng=rng, config=cfg)
        node.wait_ready(60.0)
        node.initialize_episode(world)
        while world.time_s < 3.0:
            _step(node, world)
        speed = float(np.hypot(*world.twist("ugv1").linear[:2]))
        assert speed > 0.3  # it drives its route
        ds.group.kill("ugv1", signal.SIGKILL)
        t_kill, wall_kill = world.time_s, time.monotonic()
        while not node.agents["ugv1"].failed and time.monotonic() - wall_kill < 10.0:
            _step(node, world)
        assert node.agents["ugv1"].failed
        assert "liveliness" in node.agents["ugv1"].failure
        detected = node.detections["ugv1"]
        assert detected["detect_delay_wall_s"] < 2.0 and world.time_s - t_kill <= 0.2 + 1e-9
        x_stop = float(world.pose("ugv1").position[0])
        while node.stop_reason is None and world.time_s < 20.0:
            _step(node, world)
        assert float(np.hypot(*world.twist("ugv1").linear[:2])) < 0.05  # braked
        assert abs(float(world.pose("ugv1").position[0]) - x_stop) < 0.6
        assert ds.group.exit_codes()["ugv1"] == -signal.SIGKILL
    assert node.done_by.get("t_uav") == "uav1" and "t_ugv" not in node.done_at
    assert node.stop_reason == "unassignable"  # nobody re-auctions in a scripted team
