"""IACA under faults: message loss, agents dropping out, and a time-bounded bid-inflation attack."""

from __future__ import annotations

import numpy as np
import pytest

from mission.bids import BidAgent, BidTask, can_take, euclidean
from mission.comm import make_comm_graph
from mission.greedy import run_greedy
from mission.iaca import Attack, run_iaca
from mission.random_teams import random_team
from models.errors import InputError, PlanningError


def random_instance(seed: int, min_agents: int = 2, max_agents: int = 6, max_tasks: int = 14):
    rng = np.random.default_rng(1000 + seed)
    agents, tasks, graph = random_team(
        rng, agents=(min_agents, max_agents), tasks=(1, max_tasks), tile_m=60.0
    )
    return agents, tasks, graph, rng


def valid(agents, tasks, res, dropped=()):
    by = {t.name: t for t in tasks}
    held = [x for b in res.bundles.values() for x in b]
    assert len(held) == len(set(held))
    for a in agents:
        b = res.bundles[a.name]
        assert len(b) <= a.bundle_limit and all(can_take(a, by[x]) for x in b)
        if a.name in dropped:
            assert b == ()
    for x in res.unassigned:
        for a in agents:
            if a.name not in dropped and can_take(a, by[x]):
                assert len(res.bundles[a.name]) == a.bundle_limit


@pytest.mark.parametrize("loss", [0.1, 0.4, 0.8])
def test_message_loss_gives_the_loss_free_allocation(loss):
    extra = lost = 0
    for seed in range(80):
        agents, tasks, graph, rng = random_instance(seed)
        clean = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng)
        lossy = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng, loss=loss)
        valid(agents, tasks, lossy)
        assert lossy.bundles == clean.bundles and lossy.score == clean.score, seed
        assert lossy.iterations == clean.iterations
        assert lossy.consensus_rounds == clean.consensus_rounds + lossy.extra_rounds
        extra += lossy.extra_rounds
        lost += lossy.messages_lost
    assert extra > 0 and lost > 0  # the loss really happened and cost rounds


def test_loss_is_seeded():
    agents, tasks, graph, _ = random_instance(3)
    a = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=np.random.default_rng(9), loss=0.5)
    b = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=np.random.default_rng(9), loss=0.5)
    assert a == b


def _row_team(n_agents: int, n_tasks: int, topology: str, **agent_kw):
    """UAVs 5 m apart on y = 0 and ``any`` tasks 5 m apart on y = 3; (rng seeded 0, agents, tasks, graph)."""
    rng = np.random.default_rng(0)
    agents = [BidAgent(i, f"a{i}", "uav", (5.0 * i, 0.0), **agent_kw) for i in range(n_agents)]
    tasks = [BidTask(j, f"t{j}", "any", (5.0 * j, 3.0)) for j in range(n_tasks)]
    return rng, agents, tasks, make_comm_graph(topology, n_agents, rng=rng)


def test_unconverged_consensus_raises_instead_of_guessing():
    rng, agents, tasks, graph = _row_team(8, 8, "line")
    with pytest.raises(PlanningError, match="did not agree"):
        run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng, loss=0.9, max_extra_rounds=0)


def test_dropout_returns_its_tasks_to_the_auction():
    checked = 0
    for seed in range(150):
        agents, tasks, graph, rng = random_instance(seed, min_agents=3)
        clean = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng)
        if clean.iterations < 2:
            continue
        k = 1 + seed % (clean.iterations - 1) if clean.iterations > 2 else 1
        held = {}  # what each agent holds before iteration k
        for rec in clean.history[:k]:
            for agent, task, _ in rec.winners:
                held.setdefault(agent, []).append(task)
        victims = [a for a in agents if held.get(a.name)]
        on = [True] * len(agents)
        victim = next(
            (a for a in victims if graph.is_connected([on_i and i != a.id for i, on_i in enumerate(on)])),
            None,
        )
        if victim is None:
            continue
        res = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng, dropouts={k: [victim.id]})
        valid(agents, tasks, res, dropped=(victim.name,))
        assert res.dropped == (victim.name,)
        if len(res.history) > k:  # else nobody could bid after the dropout
            assert res.history[k].dropped == (victim.name,)
        for task in held[victim.name]:  # back in the auction: re-won, or nobody capable has room
            owner = res.owner(task)
            assert owner != victim.name
            if owner is None:
                assert task in res.unassigned
        checked += 1
    assert checked > 30


def test_dropout_before_the_first_iteration_equals_a_team_without_it():
    for seed in range(60):
        agents, tasks, graph, rng = random_instance(seed, min_agents=3)
        gone = agents[-1]
        if not graph.is_connected([a.id != gone.id for a in agents]):
            continue
        res = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng, dropouts={0: [gone.id]})
        ref = run_greedy(agents[:-1], tasks, euclidean, discount=0.97)
        assert {k: v for k, v in res.bundles.items() if k != gone.name} == ref.bundles
        assert res.bundles[gone.name] == ()


def test_dropout_that_splits_the_graph_is_refused():
    rng, agents, tasks, star = _row_team(4, 6, "star")
    with pytest.raises(PlanningError, match="disconnect"):
        run_iaca(agents, tasks, euclidean, star, discount=0.97, rng=rng, dropouts={1: [0]})
    with pytest.raises(InputError, match="dropout agent id"):
        run_iaca(agents, tasks, euclidean, star, discount=0.97, rng=rng, dropouts={1: [7]})


def test_attack_is_harmless_after_it_stops():
    stalled = 0
    for seed in range(150):
        agents, tasks, graph, rng = random_instance(seed)
        clean = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng)
        attacker = agents[seed % len(agents)].id
        attack = Attack(agent=attacker, rounds=1 + seed % 9, start_round=seed % 4)
        hit = run_iaca(
            agents,
            tasks,
            euclidean,
            graph,
            discount=0.97,
            rng=rng,
            attack=attack,
            loss=0.2 if seed % 3 == 0 else 0.0,
        )
        valid(agents, tasks, hit)
        assert hit.bundles == clean.bundles and hit.score == clean.score, seed
        assert hit.unassigned == clean.unassigned
        stalled += hit.iterations > clean.iterations
        if clean.consensus_rounds > attack.start_round:
            assert any(rec.attacked for rec in hit.history)
    assert stalled > 20  # the forged bids really blocked iterations


def test_attack_blocks_everything_while_it_lasts():
    rng, agents, tasks, graph = _row_team(4, 6, "complete", bundle_limit=2)
    res = run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng, attack=Attack(agent=2, rounds=5))
    attacked = [rec for rec in res.history if rec.attacked]
    assert attacked == list(res.history[: len(attacked)])  # the first iterations, from round 0
    assert sum(rec.rounds for rec in attacked) >= 5
    assert all(rec.winners == () for rec in attacked)  # forged on every task: nothing validates
    assert (
        res.iterations
        == len(attacked) + run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng).iterations
    )
    assert res.bundles == run_greedy(agents, tasks, euclidean, discount=0.97).bundles
    with pytest.raises(InputError, match="attacker"):
        run_iaca(agents, tasks, euclidean, graph, discount=0.97, rng=rng, attack=Attack(9, 1))
