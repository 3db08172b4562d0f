"""Situation assessment and the stuck rule in distributed runs (agent processes over Zenoh).

A UGV brain whose route turns out longer than its bid opens a re-auction in asynchronous IACA
(sim.distributed.assessment, mission.distributed.iaca_agent rule 7); a UGV the world sees make no
progress for ``run.stuck_timeout_s`` fails, and the others re-auction its tasks.
"""

from __future__ import annotations

import itertools
import sys

import numpy as np
import pytest

from mission.scenario import parse_scenario
from tests.test_distributed_run import OPTS, TEAM, _each_task_once, _scenario

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals, /proc")


LOSSY = "loss = 0.3\nlatency_ms = 50.0\njitter_ms = 20.0"


@pytest.mark.parametrize("comm", ["", LOSSY], ids=["ideal", "lossy"])
def test_a_route_longer_than_its_bid_reauctions_and_every_task_is_done_once(tmp_path, monkeypatch, comm):
    from sim.distributed import session
    from sim.episode import run_mission

    monkeypatch.setattr(session, "DEFAULT_BRAIN", "tests.distributed_stubs:make_long_routes")
    s = run_mission(_scenario(comm), tmp_path / "sa", OPTS)
    sa = s["reauctions"]
    assert 1 <= len(sa) <= 3  # max_reruns 3
    assert [r["index"] for r in sa] == list(range(1, len(sa) + 1))
    assert all(r["reason"].startswith("assessment: ugv") for r in sa)
    assert all(later["time_s"] - earlier["time_s"] >= 5.0 - 1e-6 for earlier, later in itertools.pairwise(sa))
    assert sa[0]["budget_s"] > 0.01  # the estimator budget doubles per re-auction
    assert s["reruns"] == s["plan_reruns"] + len(sa)
    first = sa[0]
    assert first["agreed_s"] is not None and first["agreed_s"] >= first["time_s"]
    assert set(first["bundles"]) == {"ugv1", "ugv2", "uav1"}  # every agent bid again
    undone = {t for t, r in s["tasks"].items() if r["done_at_s"] > first["agreed_s"]}
    held = {t for b in first["bundles"].values() for t in b}
    assert undone and held >= undone and first["unassigned"] == []  # every task left went to someone
    assert all(s["tasks"][t]["done_at_s"] > first["time_s"] for t in held)  # and no task done before
    assert s["stop_reason"] == "completed"
    _each_task_once(s)


# the two UGVs of tests/test_distributed_run.py's team, ugv2 nearer, one task each; stuck after 2 s
STUCK = (
    TEAM.format(comm='transport = "zenoh"', fail="")
    .split('[[agents]]\nname = "uav1"')[0]
    .replace("start = [2.5, 17.5]", "start = [2.5, 8.5]")
    .replace("time_limit_s = 90.0", "time_limit_s = 60.0\nstuck_timeout_s = 2.0")
    + '[[tasks]]\nname = "a"\nkind = "ugv"\nposition = [8.5, 2.5]\n'
    + '[[tasks]]\nname = "c"\nkind = "ugv"\nposition = [8.5, 8.5]\n'
)


def test_a_ugv_blocked_by_a_wall_the_plan_does_not_know_fails_and_another_does_its_task():
    from mission.plan import plan_mission
    from models.scene import RobotPlacement
    from models.terrain import Terrain
    from sim.distributed.session import DistributedSession
    from sim.follower import make_follower
    from sim.run_common import scenario_terrain
    from sim.world import World

    sc = parse_scenario(STUCK)
    terrain = scenario_terrain(sc)
    rng = np.random.default_rng(sc.seed)
    plan = plan_mission(sc, rng=rng, terrain=terrain)
    h = np.array(terrain.height)
    h[0:6, 5:7] += 2.0  # a 2 m wall across ugv1's way east to a (x 5-6 m, y 0-5 m): on no grid
    placements = [RobotPlacement(a.name, a.kind, a.start[0], a.start[1], 0.0) for a in sc.agents]
    world = World.build(Terrain(h, terrain.cell_size, name="flat+wall"), placements, [])
    followers = {a.name: make_follower(world, a.name, speed=a.speed) for a in sc.agents}
    with DistributedSession(sc, brain="sim.distributed.mission_brain:make") as ds:
        node = ds.world(plan, followers, rng=rng)
        node.initialize_episode(world)
        while node.stop_reason is None and world.time_s < 60.0:
            node.before_step(world)
            world.step_control()
            node.after_step(world)
        codes = ds.group.exit_codes()
    ugv1 = node.agents["ugv1"]
    assert ugv1.stuck and ugv1.failed and ugv1.failure.startswith("stuck for 2.")
    assert not ugv1.tipped and float(world.pose("ugv1").position[0]) < 5.0  # held by the wall
    assert codes["ugv1"] == 0  # its agent withdrew (braking state) before the run's end
    assert node.stop_reason == "completed"
    assert node.done_by == {"a": "ugv2", "c": "ugv2"}  # its task re-auctioned and done by ugv2
    assert node.done_twice == []
