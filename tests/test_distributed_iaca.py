"""Asynchronous IACA over the loopback: the synchronous allocation, loss, partitions, failures."""

from __future__ import annotations

import pytest

from mission.bids import BidAgent, BidTask, euclidean
from mission.distributed.iaca_agent import IacaAgent
from mission.distributed.network import NetworkSpec, Partition
from mission.distributed.team import LoopbackTeam, run_async_iaca, summarise
from mission.iaca import run_iaca
from tests.test_iaca import random_instance

LOSSY = NetworkSpec(latency_ms=50.0, jitter_ms=20.0, loss=0.3)
TEAMS = [s for s in range(60) if len(random_instance(s)[0]) >= 2][:20]  # 20 seeded teams of 2 to 6


def _reference(seed):
    agents, tasks, graph, rng = random_instance(seed)
    return agents, tasks, run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng)


@pytest.mark.parametrize(
    "spec", [NetworkSpec(), NetworkSpec(latency_ms=50.0, jitter_ms=20.0)], ids=["ideal", "delay"]
)
def test_a_perfect_network_ends_at_the_synchronous_allocation_on_20_teams(spec):
    for seed in TEAMS:
        agents, tasks, ref = _reference(seed)
        res = run_async_iaca(agents, tasks, euclidean, discount=0.97, spec=spec, seed=seed, until_s=4.0)
        assert res.bundles == ref.bundles, seed
        assert res.agreed and res.consensus_time_s is not None
        assert all(res.locked[a] == len(b) for a, b in res.bundles.items())  # everything agreed is locked


def test_convergence_time_stays_under_the_documented_bound():
    spec = NetworkSpec(latency_ms=50.0, jitter_ms=20.0)
    for seed in range(20):
        agents, tasks, _, _ = random_instance(seed, max_agents=8, max_tasks=20)
        res = run_async_iaca(
            agents, tasks, euclidean, discount=0.97, spec=spec, seed=seed, until_s=20.0, heartbeat_s=1000.0
        )  # no heartbeats: the bound is on messages
        n = sum(len(b) for b in res.bundles.values())
        assert res.consensus_time_s <= (2 * n + 4) * spec.max_delay_s, seed


def test_30_percent_loss_with_latency_assigns_every_task_to_exactly_one_agent():
    lost = 0
    for seed in TEAMS:
        agents, tasks, ref = _reference(seed)
        res = run_async_iaca(agents, tasks, euclidean, discount=0.97, spec=LOSSY, seed=seed, until_s=15.0)
        owners = res.owners()
        assert all(len(v) == 1 for v in owners.values()), (seed, owners)
        assert set(owners) | set(res.unassigned) == {t.name for t in tasks}
        assert res.unassigned == ref.unassigned and res.agreed, seed
        lost += res.traffic.lost
    assert lost > 0


def _team(n_agents=4, n_tasks=8):
    agents = [BidAgent(i, f"a{i}", "uav", (10.0 * i, 0.0), 1.0, 3) for i in range(n_agents)]
    tasks = [BidTask(j, f"t{j}", "uav", (5.0 * j, 20.0 + (j % 3)), 100.0) for j in range(n_tasks)]
    return agents, tasks


class _Executor:
    """Each live agent completes the first task of its locked route every ``period`` s."""

    def __init__(self, team, brains, period=0.5):
        self.team, self.brains, self.period, self.done = team, brains, period, []
        team.clock.call_at(period, self.tick)

    def tick(self):
        now = self.team.clock.now()
        for b in self.brains:
            node = self.team.nodes[b.name]
            route = b.route()
            if route and not node.stopped:
                self.done.append((route[0].name, b.name, now))
                node.send(b.complete(route[0].id, now))
        self.team.clock.call_at(now + self.period, self.tick)


def _run(agents, tasks, spec, *, until, kills=(), seed=1):
    brains = [IacaAgent(a, agents, tasks, euclidean, discount=0.97, run="p") for a in agents]
    team = LoopbackTeam(brains, spec, seed=seed, run="p")
    for name, t in kills:
        team.kill_at(name, t)
    ex = _Executor(team, brains)
    return team, brains, ex


def test_a_partition_isolating_one_agent_does_no_task_twice_and_heals():
    agents, tasks = _team()
    spec = NetworkSpec(latency_ms=50.0, jitter_ms=20.0, partitions=(Partition(0.1, 5.0, frozenset({"a2"})),))
    team, brains, ex = _run(agents, tasks, spec, until=12.0)
    team.advance(4.9)
    mid = summarise(team, brains)
    assert any(len(who) > 1 for who in mid.owners().values())  # cut off mid-auction: both sides claim
    assert all(b.locked == 0 for b in brains) and ex.done == []  # so nobody may lock or start
    team.advance(12.0)
    end = summarise(team, brains)
    done = [t for t, _, _ in ex.done]
    assert len(done) == len(set(done)), ex.done  # no task done twice
    assert sorted(done) == sorted(t.name for t in tasks)  # the healed allocation did them all
    assert end.agreed and end.traffic.cut > 0
    healed = [t for t, _, when in ex.done if when > 5.0]
    assert healed, "nothing was left to do after the partition: the test does not test healing"


def test_a_partition_after_agreement_lets_locked_work_go_on():
    agents, tasks = _team(n_agents=4, n_tasks=12)  # three tasks each: work left when the cut starts
    spec = NetworkSpec(latency_ms=50.0, jitter_ms=20.0, partitions=(Partition(0.8, 4.0, frozenset({"a1"})),))
    team, _, ex = _run(agents, tasks, spec, until=8.0)
    team.advance(8.0)
    done = [t for t, _, _ in ex.done]
    assert len(done) == len(set(done)) and sorted(done) == sorted(t.name for t in tasks)
    assert any(who == "a1" and 0.8 < when < 4.0 for _, who, when in ex.done)  # a1 worked while cut off


def test_a_failed_agent_s_tasks_are_re_auctioned_and_done_by_the_others():
    agents, tasks = _team(n_agents=4, n_tasks=8)
    team, brains, ex = _run(agents, tasks, LOSSY, until=20.0, kills=[("a1", 1.2)])
    team.advance(20.0)
    res = summarise(team, brains)
    done = {t: who for t, who, _ in ex.done}
    assert len(done) == len(ex.done) == len(tasks), ex.done  # every task once
    by_a1 = [t for t, who, when in ex.done if who == "a1"]
    assert all(when <= 1.2 for _, who, when in ex.done if who == "a1")
    assert res.bundles["a1"] == () and res.agreed
    held_before = brains[1].bundle_names()
    assert set(held_before) - set(by_a1), "a1 held nothing undone at its death: nothing was re-auctioned"
    for t in set(held_before) - set(by_a1):
        assert done[t] != "a1"


def test_the_same_brains_agree_over_zenoh_sessions_with_their_own_clocks():
    import time

    from mission.distributed.clock import ManualClock
    from mission.distributed.network import NetworkModel
    from mission.distributed.node import Node
    from mission.distributed.zenoh_transport import ZenohTransport

    agents, tasks, ref = _reference(TEAMS[3])
    model = NetworkModel(NetworkSpec(latency_ms=20.0, jitter_ms=10.0, loss=0.2), seed=5)
    first = None
    nodes = []
    try:
        for a in agents:
            z = ZenohTransport(a.name, connect=[first.endpoint] if first else [])
            first = first or z
            clock = ManualClock()
            brain = IacaAgent(a, agents, tasks, euclidean, discount=0.97, run="zi", heartbeat_s=0.1)
            nodes.append(Node(brain, model.wrap(z, clock), clock, run="zi"))
        t0 = time.monotonic()
        for n in nodes:
            n.start()
        while time.monotonic() - t0 < 30.0:
            now = time.monotonic() - t0  # each participant's own clock follows wall time here
            for n in nodes:
                n.transport.poll()
                n.clock.advance(now)
            if all(n.brain.agreed_at is not None for n in nodes):
                break
            time.sleep(0.005)
        bundles = {n.brain.name: n.brain.bundle_names() for n in nodes}
        assert bundles == ref.bundles
        assert all(n.brain.agreed_at is not None for n in nodes)
    finally:
        for n in nodes:
            n.stop()
