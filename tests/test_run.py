"""`mps run`: the mission in physics on a tiny flat tile, the live helpers, the CLI and the default."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from run_scenarios import SMALL

from mission.bids import BidTask
from mission.comm import CommGraph
from mission.grid import Grid
from mission.legs import LegPlanner
from mission.live import LiveAgent, active_subgraph, reauction, route_gap
from mission.scenario import parse_scenario
from models.errors import InputError

SUMMARY_KEYS = {
    "scenario", "seed", "tasks_total", "tasks_completed", "mission_time_s", "wall_time_s",
    "allocation", "reruns", "min_ugv_separation_m", "agents",
}  # fmt: skip
AGENT_KEYS = {
    "kind", "completed", "distance_m", "max_roll_deg", "max_pitch_deg", "tipped", "stuck", "collisions",
}  # fmt: skip


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from sim.episode import RunOptions, run_mission

    out = tmp_path_factory.mktemp("tiny")
    summary = run_mission(parse_scenario(SMALL), out, RunOptions(render=False, quiet=True))
    return out, summary


def test_tiny_mission_completes_with_the_documented_summary(tiny_run):
    out, s = tiny_run
    assert SUMMARY_KEYS <= set(s)
    assert s["tasks_total"] == 2 and s["tasks_completed"] == 2
    assert s["success"] and s["stop_reason"] == "completed" and not s["interrupted"]
    assert s["allocation"] == {"ugv1": ["t_ugv"], "uav1": ["t_uav"]}
    for name, a in s["agents"].items():
        assert AGENT_KEYS <= set(a), name
        assert not a["tipped"] and not a["stuck"]
    assert s["agents"]["ugv1"]["completed"] == ["t_ugv"]
    assert s["agents"]["ugv1"]["controller"] == "astar" and s["agents"]["uav1"]["controller"] == "straight"
    # the UGV drove about the 7 m between start and task (within the radius of 1 m)
    assert 5.0 < s["agents"]["ugv1"]["distance_m"] < 9.0
    assert 0 < s["mission_time_s"] <= s["sim_time_s"] + 1e-9
    assert s["min_ugv_separation_m"] is None  # a single UGV
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["tasks_completed"] == 2
    assert (out / "map.png").stat().st_size > 10_000
    assert not (out / "run.mp4").exists()


def test_tiny_mission_mcap_has_the_mission_channels(tiny_run):
    from sim.mcap_inspect import inspect_mcap, read_messages

    out, s = tiny_run
    info = inspect_mcap(out / "run.mcap")
    assert info.complete
    topics = {c.topic for c in info.channels}
    need_all = ["/tf", "/imu/ugv1", "/tasks", "/allocation", "/mission", "/paths/ugv1", "/trails/ugv1"]
    for need in [*need_all, "/log", "/terrain", "/grid/blocked", "/plan", "/lidar/ugv1", "/tau/ugv1"]:
        assert need in topics, need
    done = [json.loads(m.data) for _, _, m in read_messages(out / "run.mcap", topics=["/mission"])]
    assert sorted(d["task"] for d in done if d["event"] == "task") == ["t_uav", "t_ugv"]
    grids = [(sch, m) for sch, _, m in read_messages(out / "run.mcap", topics=["/tau/ugv1"])]
    grid = _decode(*grids[-1])
    tau = np.frombuffer(grid.data, dtype="<f4")
    assert tau.size == grid.column_count**2 == 48 * 48
    assert np.isfinite(tau).sum() > 50 and np.nanmax(tau) <= 1.0  # a sensed patch, not the DEM's full tile
    assert np.isnan(tau).any()
    last_ns = max(c.last_ns for c in info.channels)
    assert abs(last_ns / 1e9 - s["sim_time_s"]) < 0.05  # sim time, not wall time


def _decode(schema, message):
    """Decode a protobuf MCAP message with its schema (a FileDescriptorSet)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(message.data)


def test_route_gap_and_relinked_subgraph():
    assert route_gap(0.0, 10.0, 10.0) == 0.0
    assert math.isclose(route_gap(4.0, 9.0, 10.0), 0.3)
    assert route_gap(5.0, 5.0, 0.0) == 0.0
    g = CommGraph(4, frozenset({(0, 1), (1, 2), (2, 3)}))
    sub, relinked = active_subgraph(g, [0, 2, 3])  # agent 1 (the relay) is gone
    assert relinked and sub.is_connected() and sub.n == 3
    sub2, relinked2 = active_subgraph(g, [1, 2, 3])
    assert not relinked2 and sub2.edges == frozenset({(0, 1), (1, 2)})


def test_reauction_gives_remaining_tasks_to_the_active_agents(rng):
    blocked = np.zeros((12, 12), dtype=bool)
    blocked[5, 0:10] = True  # a wall with a gap at the east end
    grid = Grid.from_blocked(blocked, 1.0)
    graph = CommGraph(3, frozenset({(0, 1), (1, 2), (0, 2)}))
    agents = [
        LiveAgent(0, "ugv_a", "ugv", (1.5, 1.5), 1.0, room=1),
        LiveAgent(2, "uav_c", "uav", (1.5, 10.5), 2.0, room=2),
    ]
    tasks = [BidTask(0, "south", "ugv", (8.5, 1.5), 100.0), BidTask(1, "north", "any", (1.5, 8.5), 100.0)]
    res = reauction(grid, agents, tasks, graph, {"ugv_a": 0, "ugv_b": 1, "uav_c": 2}, discount=0.95,
                    estimator="dijkstra", budget_s=0.01, seed=1, rng=rng)  # fmt: skip
    assert res.result.bundles["ugv_a"] == ("south",)
    assert res.result.bundles["uav_c"] == ("north",)
    assert math.isclose(res.estimates_m["ugv_a"], 7.0)
    assert math.isclose(res.estimates_m["uav_c"], 2.0)
    legs = LegPlanner(grid)
    cells, reached, dropped, length = legs.route((0, 1), [("north", (8, 1)), ("south", (1, 8))])
    assert reached == ["north", "south"] and not dropped
    assert cells[0] == (0, 1)
    assert any(r == 5 and c >= 10 for r, c in cells)  # around the wall's east end
    assert length > 2 * 9.0


def test_sensing_controllers_are_refused_without_lidar(tmp_path):
    from sim.episode import RunOptions, run_mission

    for controller in ("a2c", "ga"):
        text = SMALL.replace("speed = 1.5\n", f'speed = 1.5\ncontroller = "{controller}"\n', 1)
        with pytest.raises(InputError, match="sensing"):  # they read the sensed tau
            run_mission(parse_scenario(text), tmp_path, RunOptions(render=False, quiet=True, sensing=False))
    assert not (tmp_path / "run.mcap").exists()


def test_ga_ugv_steps_to_its_task(tmp_path):
    from sim.episode import RunOptions, run_mission

    ga = SMALL.replace("speed = 1.5\n", 'speed = 1.5\ncontroller = "ga"\n', 1)
    s = run_mission(parse_scenario(ga), tmp_path, RunOptions(render=False, quiet=True))
    assert s["policy"]["agents"] == {"ugv1": "ga"} and s["agents"]["ugv1"]["controller"] == "ga"
    assert s["policy"]["decisions"] >= 7  # steps of 0.5..1 m over the 7 m
    assert s["agents"]["ugv1"]["completed"] == ["t_ugv"], s["stop_reason"]


@pytest.mark.parametrize("policy", ["a2c", "dqn"])  # the thesis state and the patch state (DQN)
def test_policy_ugv_reaches_its_task_from_sensed_tau(tmp_path, policy):
    from sim.episode import RunOptions, run_mission

    text = SMALL.replace("speed = 1.5\n", f'speed = 1.5\ncontroller = "{policy}"\n', 1)
    s = run_mission(parse_scenario(text), tmp_path, RunOptions(render=False, quiet=True))
    assert s["policy"]["agents"] == {"ugv1": policy} and s["agents"]["ugv1"]["controller"] == policy
    assert s["policy"]["decisions"] >= 5  # about one per cell on the 7-cell way
    assert s["agents"]["ugv1"]["completed"] == ["t_ugv"], s["stop_reason"]


def test_builtin_scenario_is_the_fig_3_20_team():
    from sim.episode import builtin_scenario

    s = builtin_scenario()
    kinds = sorted(a.kind for a in s.agents)
    assert kinds == ["uav", "uav", "ugv", "ugv"]
    assert s.terrain.source == "builtin" and s.terrain.size == (50, 50)
    assert sorted(t.kind for t in s.tasks) == ["any", "any", "uav", "uav", "ugv", "ugv"]
    assert s.comm.topology == "random"
    # as the thesis ran it: A2C UGVs on partially known terrain, with situation-assessment re-auctions
    assert [a.controller for a in s.agents if a.kind == "ugv"] == ["a2c", "a2c"]
    assert s.allocation.sa_threshold is not None and s.allocation.sa_threshold > 0


def test_cli_bad_input_exits_2(tmp_path, capsys):
    from scripts.mps import main

    rc = main(["run", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o"), "--no-render", "--quiet"])
    assert rc == 2
    assert "missing.toml" in capsys.readouterr().err
    rc = main(["run", "--out", str(tmp_path / "o"), "--duration", "-1", "--quiet"])
    assert rc == 2
