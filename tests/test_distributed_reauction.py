"""Re-auctions in asynchronous IACA (mission.distributed.iaca_agent, rule 7): epochs, stale claims."""

from __future__ import annotations

from mission.bids import euclidean
from mission.distributed.iaca_agent import IacaAgent
from mission.distributed.messages import IacaBids, decode, encode
from mission.distributed.network import NetworkSpec
from mission.distributed.team import LoopbackTeam, summarise
from tests.test_distributed_iaca import LOSSY, _Executor, _team


def _team_run(spec, *, reopen_at, opener="a2", n_agents=4, n_tasks=12, until=20.0, seed=1):
    agents, tasks = _team(n_agents=n_agents, n_tasks=n_tasks)
    brains = [IacaAgent(a, agents, tasks, euclidean, discount=0.97, run="r") for a in agents]
    team = LoopbackTeam(brains, spec, seed=seed, run="r")
    ex = _Executor(team, brains)
    who = next(b for b in brains if b.name == opener)
    team.clock.call_at(reopen_at, lambda: team.nodes[opener].send(who.reauction(team.clock.now())))
    team.advance(until)
    return tasks, brains, team, ex


def test_a_reauction_mid_mission_does_every_task_once_under_loss():
    tasks, brains, team, ex = _team_run(LOSSY, reopen_at=1.6)
    done = [t for t, _, _ in ex.done]
    assert len(done) == len(set(done)), ex.done  # no task twice
    assert sorted(done) == sorted(t.name for t in tasks)  # none lost
    assert all(b.epoch == 1 and b.epoch_by == "a2" for b in brains)  # everyone joined it
    before = [t for t, _, when in ex.done if when < 1.6]
    after = [t for t, _, when in ex.done if when > 1.6]
    assert before and after  # the re-auction came with work done and work left
    assert all(b.epochs and b.epochs[-1].get("agreed_s") is not None for b in brains)
    assert summarise(team, brains).agreed


def test_reopening_before_any_work_ends_at_the_same_allocation():
    spec = NetworkSpec(latency_ms=50.0, jitter_ms=20.0)
    agents, tasks = _team(n_agents=4, n_tasks=12)
    plain = [IacaAgent(a, agents, tasks, euclidean, discount=0.97, run="r") for a in agents]
    LoopbackTeam(plain, spec, seed=3, run="r").advance(3.0)
    brains = [IacaAgent(a, agents, tasks, euclidean, discount=0.97, run="r") for a in agents]
    team = LoopbackTeam(brains, spec, seed=3, run="r")
    team.clock.call_at(0.05, lambda: team.nodes["a1"].send(brains[1].reauction(0.05)))
    team.advance(3.0)
    assert [b.bundle_names() for b in brains] == [b.bundle_names() for b in plain]
    assert all(b.epoch == 1 and b.locked == len(b.bundle) for b in brains)


def test_claims_of_an_older_epoch_are_ignored():
    agents, tasks = _team(n_agents=2, n_tasks=4)
    a0, a1 = (IacaAgent(a, agents, tasks, euclidean, discount=0.97, run="r") for a in agents)
    a0.start(0.0)
    a1.start(0.0)
    a0.reauction(0.5)  # a0 is in epoch 1
    stale = a1._report(0.6)[1]  # a1 still bids in epoch 0
    assert stale.epoch == 0
    a0.on_message(stale, 0.6)
    assert a0._claims() == {}  # its claims count for nothing in epoch 1
    assert not a0._agreed()
    fresh = decode(encode(a1.reauction(0.7)[0][1]))  # the message survives the wire, v2
    assert isinstance(fresh, IacaBids) and fresh.epoch == 1 and fresh.epoch_by == "a1"
