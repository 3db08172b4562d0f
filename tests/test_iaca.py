"""IACA invariants on many seeded random instances; exact agreement with the greedy auction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from run_scenarios import scenario_text

from mission.bids import (
    BidAgent,
    BidTask,
    bid,
    bundle_score,
    can_take,
    euclidean,
    team_from_scenario,
)
from mission.comm import make_comm_graph
from mission.greedy import run_greedy
from mission.iaca import run_iaca
from mission.random_teams import random_team
from mission.scenario import parse_scenario
from models.errors import InputError, PlanningError

N_INSTANCES = 300


def random_instance(seed: int, max_agents: int = 6, max_tasks: int = 14, same_speed: bool = True):
    rng = np.random.default_rng(seed)
    speed = 1.0 if same_speed else (0.5, 3.0)
    agents, tasks, graph = random_team(
        rng, agents=(1, max_agents), tasks=(0, max_tasks), tile_m=60.0, speed=speed
    )
    return agents, tasks, graph, rng


def check_invariants(agents, tasks, res, *, dropped=()):
    by_name = {t.name: t for t in tasks}
    agent_by = {a.name: a for a in agents}
    held = [name for b in res.bundles.values() for name in b]
    assert len(held) == len(set(held)), "a task is assigned twice"
    assert set(held) | set(res.unassigned) == set(by_name)
    assert not set(held) & set(res.unassigned)
    for name, bundle in res.bundles.items():
        a = agent_by[name]
        assert len(bundle) <= a.bundle_limit
        assert all(can_take(a, by_name[t]) for t in bundle), "kind violated"
        if name in dropped:
            assert bundle == ()
    for t in res.unassigned:  # every takeable task is assigned while some capable agent has room
        for a in agents:
            if a.name not in dropped and can_take(a, by_name[t]):
                assert len(res.bundles[a.name]) == a.bundle_limit, (t, a.name)
    total = sum(
        bundle_score(agent_by[n], [by_name[t] for t in b], euclidean, 0.97) for n, b in res.bundles.items()
    )
    assert res.score == pytest.approx(total, rel=1e-12, abs=1e-12)


def test_invariants_and_greedy_agreement_on_many_instances():
    for seed in range(N_INSTANCES):
        agents, tasks, graph, rng = random_instance(seed)
        res = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng)
        check_invariants(agents, tasks, res)
        assert res.iterations <= len(tasks)
        ref = run_greedy(agents, tasks, euclidean, discount=0.97)
        assert res.bundles == ref.bundles, seed
        assert res.unassigned == ref.unassigned
        assert res.score == ref.score
        assert res.bids == ref.bids
        # at most one task per agent per iteration, and the history rebuilds the bundles
        rebuilt = {a.name: [] for a in agents}
        for rec in res.history:
            names = [w[0] for w in rec.winners]
            assert len(names) == len(set(names))
            for agent, task, _ in rec.winners:
                rebuilt[agent].append(task)
        assert {k: tuple(v) for k, v in rebuilt.items()} == res.bundles


def test_parallel_iterations_are_fewer_than_sequential_picks():
    agents, tasks, graph, rng = random_instance(0, max_agents=6, max_tasks=14)
    fewer = 0
    for seed in range(60):
        agents, tasks, graph, rng = random_instance(seed)
        res = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng)
        fewer += res.iterations < run_greedy(agents, tasks, euclidean, discount=0.97).iterations
    assert fewer > 10  # several agents win in the same iteration


def test_same_seed_gives_identical_results():
    for seed in range(40):
        runs = []
        for _ in range(2):
            agents, tasks, graph, rng = random_instance(seed)
            runs.append(run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng, loss=0.3))
        assert runs[0] == runs[1]


def test_agreement_holds_with_speeds_and_non_metric_distances():
    def noisy(agent, from_xy, task):
        # a deterministic, asymmetric +-70 % "estimate" that breaks the triangle inequality (without
        # the diminishing-bid rule of mission.bids.Bidder, 13 of these 300 instances disagree)
        h = math.sin(12.9898 * from_xy[0] + 78.233 * from_xy[1] + 37.719 * task.id + agent.id)
        return euclidean(agent, from_xy, task) * (1.0 + 0.7 * h)

    for seed in range(300):
        agents, tasks, graph, rng = random_instance(seed, same_speed=seed % 2 == 0)
        res = run_iaca(agents, tasks, noisy, graph, discount=0.97, rng=rng)
        ref = run_greedy(agents, tasks, noisy, discount=0.97)
        assert res.per_second == (len({a.speed for a in agents}) > 1)
        assert res.bundles == ref.bundles, seed
        assert res.score == ref.score


def test_bid_is_eq_2_9_and_decreases_with_distance():
    a = BidAgent(0, "u", "uav", (0.0, 0.0), speed=2.0)
    t = BidTask(0, "t", "any", (3.0, 4.0), profit=80.0)
    assert bid(a, 0.0, 0.0, t, 0.9) == 80.0
    assert bid(a, 7.0, 3.0, t, 1.0) == 80.0
    assert bid(a, 2.0, 3.0, t, 0.9) == pytest.approx(80.0 * 0.9**5)
    assert bid(a, 2.0, 3.0, t, 0.9, per_second=True) == pytest.approx(80.0 * 0.9**2.5)
    assert bid(a, 0.0, 9.0, t, 0.9) < bid(a, 0.0, 8.0, t, 0.9)
    assert euclidean(a, (0.0, 0.0), t) == 5.0
    t2 = BidTask(1, "t2", "uav", (3.0, 8.0), profit=50.0)
    # cumulative: 5 m to t, then 4 m more to t2
    assert bundle_score(a, [t, t2], euclidean, 0.9) == pytest.approx(80 * 0.9**5 + 50 * 0.9**9)


def test_kinds():
    uav = BidAgent(0, "u", "uav", (0.0, 0.0))
    ugv = BidAgent(1, "g", "ugv", (0.0, 0.0))
    for kind, ok_uav, ok_ugv in (("uav", True, False), ("ugv", False, True), ("any", True, True)):
        t = BidTask(0, "t", kind, (1.0, 1.0))
        assert can_take(uav, t) is ok_uav and can_take(ugv, t) is ok_ugv


def test_rounds_and_messages_follow_the_graph():
    rng = np.random.default_rng(3)
    agents = [BidAgent(i, f"a{i}", "uav", (10.0 * i, 0.0), bundle_limit=2) for i in range(5)]
    tasks = [BidTask(j, f"t{j}", "any", (10.0 * j + 1, 1.0), 100.0) for j in range(7)]
    graph = make_comm_graph("line", 5, rng=rng)
    res = run_iaca(agents, tasks, euclidean, graph, discount=0.95, rng=rng)
    assert all(rec.rounds == graph.diameter() == 4 for rec in res.history)
    assert res.consensus_rounds == 4 * res.iterations
    assert res.messages == res.consensus_rounds * 2 * len(graph.edges)
    assert res.extra_rounds == 0 and res.messages_lost == 0
    solo = run_iaca(agents[:1], tasks, euclidean, make_comm_graph("line", 1, rng=rng), discount=0.95, rng=rng)
    assert solo.consensus_rounds == 0 and solo.messages == 0
    assert len(solo.bundles["a0"]) == 2


def test_unreachable_tasks_get_no_bid():
    agents = [BidAgent(0, "g", "ugv", (0.0, 0.0), bundle_limit=3)]
    tasks = [BidTask(0, "near", "ugv", (1.0, 0.0)), BidTask(1, "walled", "ugv", (2.0, 0.0))]

    def walled(agent, from_xy, task):
        return math.inf if task.name == "walled" else euclidean(agent, from_xy, task)

    rng = np.random.default_rng(0)
    graph = make_comm_graph("complete", 1, rng=rng)
    res = run_iaca(agents, tasks, walled, graph, discount=0.9, rng=rng)
    assert res.bundles == {"g": ("near",)} and res.unassigned == ("walled",)


def test_bad_inputs_raise_named_errors():
    rng = np.random.default_rng(0)
    agents = [BidAgent(0, "a", "uav", (0.0, 0.0)), BidAgent(1, "b", "uav", (1.0, 0.0))]
    tasks = [BidTask(0, "t", "any", (1.0, 1.0))]
    graph = make_comm_graph("complete", 2, rng=rng)
    with pytest.raises(InputError, match="2 nodes for 1 agents"):
        run_iaca(agents[:1], tasks, euclidean, graph, discount=0.9, rng=rng)
    with pytest.raises(InputError, match="discount"):
        run_iaca(agents, tasks, euclidean, graph, discount=1.5, rng=rng)
    with pytest.raises(InputError, match="loss"):
        run_iaca(agents, tasks, euclidean, graph, discount=0.9, rng=rng, loss=1.0)
    with pytest.raises(InputError, match="duplicate agents ids"):
        run_iaca([agents[0], agents[0]], tasks, euclidean, graph, discount=0.9, rng=rng)
    with pytest.raises(InputError, match="bundle_limit"):
        BidAgent(2, "c", "uav", (0.0, 0.0), bundle_limit=0)
    with pytest.raises(InputError, match="kind"):
        BidTask(1, "x", "boat", (0.0, 0.0))
    with pytest.raises(InputError, match="profit"):
        BidTask(1, "x", "any", (0.0, 0.0), profit=-1.0)
    with pytest.raises(PlanningError, match="distance"):
        run_iaca(agents, tasks, lambda a, p, t: -1.0, graph, discount=0.9, rng=rng)


def test_max_iterations_stops_early():
    agents, tasks, graph, rng = random_instance(5, max_tasks=14)
    full = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng)
    assert full.iterations >= 2
    part = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng, max_iterations=1)
    assert part.iterations == 1
    assert sum(map(len, part.bundles.values())) < sum(map(len, full.bundles.values()))


def test_team_from_scenario():
    text = scenario_text("iaca_team")
    agents, tasks = team_from_scenario(parse_scenario(text))
    assert [(a.id, a.name, a.kind, a.speed, a.bundle_limit) for a in agents] == [
        (0, "g", "ugv", 2.0, 2),
        (1, "u", "uav", 1.0, 3),
    ]
    assert tasks[0].position == (10.5, 10.5) and tasks[0].profit == 50.0
