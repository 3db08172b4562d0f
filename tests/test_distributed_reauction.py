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


def _locked_pair(spec=None):
    """Two agents that agreed over a loopback (default perfect): both bundles locked."""
    agents, tasks = _team(n_agents=2, n_tasks=4)
    brains = [IacaAgent(a, agents, tasks, euclidean, discount=0.97, run="r") for a in agents]
    team = LoopbackTeam(brains, spec or NetworkSpec(), seed=0, run="r")
    team.advance(1.0)
    assert all(b.locked == len(b.bundle) > 0 for b in brains)
    return team, brains


def test_a_task_credited_after_the_agent_joined_a_reauction_is_done_once():
    team, (a0, a1) = _locked_pair(NetworkSpec(latency_ms=50.0))
    mine = a1.route()[0]
    team.nodes["a0"].send(a0.reauction(1.0))
    team.advance(1.06)  # a1 joined (one delay), not agreed yet (another two): it dropped its locks
    assert a1.epoch == 1 and a1.route() == [] and a0.route() == []
    team.nodes["a1"].send(a1.credit(mine.id, 1.5))  # its robot was there as it joined (the world says)
    assert a1.credit(mine.id, 1.5) == []  # once
    team.advance(3.0)
    assert a1.epoch == 1 and all(b.locked == len(b.bundle) for b in (a0, a1))
    held = [t.name for b in (a0, a1) for t in b.route()]
    assert mine.name not in held  # nobody goes there again
    assert sorted([*held, mine.name]) == sorted(t.name for t in a0.tasks)  # the rest all held, once


def test_a_locked_task_someone_reported_done_leaves_the_route():
    team, (a0, a1) = _locked_pair()
    theirs = a1.route()[0]
    a1.done.add(a1.index[theirs.id])  # as after a credit to a1 for a task a0 had locked
    team.nodes["a1"].send([a1._report(1.0)])
    a0.bundle.append(a0.index[theirs.id])
    a0.bids.append(0.0)
    a0.locked = len(a0.bundle)
    team.advance(1.2)
    assert theirs.name not in [t.name for t in a0.route()]


def test_the_assessment_rule_fires_past_zeta_and_only_when_grown_since_the_bid():
    from mission.live import assessment_fires, deviation_gap

    assert assessment_fires(0.3, 0.25) and not assessment_fires(0.2, 0.25)
    assert not assessment_fires(0.4, 0.25, gap_at_bid=0.4)  # the bid accepted it
    assert assessment_fires(0.5, 0.25, gap_at_bid=0.4)
    assert deviation_gap(2.0, 40.0, 1.0, 0.25) == 2.0 / 40.0
    assert deviation_gap(2.0, 1.0, 1.0, 0.25) == 2.0 / 8.0  # at least 2 cells / zeta


def test_the_world_logs_one_record_per_reauction_from_the_agents_reports():
    from sim.distributed.assessment import merge_reauctions

    reports = {
        "u1": {
            "epochs": [
                {"index": 1, "time_s": 4.0, "by": "u1", "agreed_s": 4.5, "bundle": ["a"], "estimate_m": 3.0}
            ],
            "opened": [{"index": 1, "time_s": 4.0, "reason": "assessment: u1 gap 0.90 > 0.25"}],
        },
        "u2": {"epochs": [{"index": 1, "time_s": 4.0, "by": "u1", "agreed_s": 4.7, "bundle": ["b"]}]},
        "u3": {"epochs": [{"index": 1, "time_s": 4.0, "by": "u1", "agreed_s": None}]},
    }
    (rec,) = merge_reauctions(reports, {"c": 2.0, "d": 5.0}, ["a", "b", "c", "d", "e"], 0.01)
    assert rec["index"] == 1 and rec["by"] == "u1" and rec["reason"].startswith("assessment: u1")
    assert rec["bundles"] == {"u1": ["a"], "u2": ["b"]} and rec["budget_s"] == 0.02
    assert rec["unassigned"] == ["d", "e"]  # c was done before it; d after, and nobody held it
    assert rec["agreed_s"] is None  # u3 has not agreed yet
    reports["u3"]["epochs"][0]["agreed_s"] = 4.6
    assert merge_reauctions(reports, {}, ["a"], 0.01)[0]["agreed_s"] == 4.7
