"""The exact optimum of the bid model: MILP == exhaustive search, and IACA never beats it."""

from __future__ import annotations

import numpy as np
import pytest

from mission.bids import BidAgent, BidTask, bundle_score, can_take, euclidean
from mission.comm import make_comm_graph
from mission.iaca import run_iaca
from mission.optimum import optimum_exhaustive, optimum_milp
from mission.random_teams import random_team
from models.errors import InputError


def small_instance(seed: int):
    rng = np.random.default_rng(5000 + seed)
    agents, tasks, graph = random_team(
        rng,
        agents=(1, 4),
        tasks=(1, 6),
        tile_m=40.0,
        speed=[1.0, 1.0, 2.0],
        bundle_limit=(1, 3),
        topology="random",
    )
    return agents, tasks, graph, rng


def feasible_score(agents, tasks, bundles, per_second):
    by = {t.name: t for t in tasks}
    held = [x for b in bundles.values() for x in b]
    assert len(held) == len(set(held))
    total = 0.0
    for a in agents:
        b = [by[x] for x in bundles[a.name]]
        assert len(b) <= a.bundle_limit and all(can_take(a, t) for t in b)
        total += bundle_score(a, b, euclidean, 0.95, per_second=per_second)
    return total


def test_milp_agrees_with_exhaustive_and_iaca_is_bounded_by_both():
    ratios = []
    for seed in range(120):
        agents, tasks, graph, rng = small_instance(seed)
        per_second = len({a.speed for a in agents}) > 1
        ex = optimum_exhaustive(agents, tasks, euclidean, discount=0.95)
        mi = optimum_milp(agents, tasks, euclidean, discount=0.95)
        assert mi.score == pytest.approx(ex.score, rel=1e-9), seed
        assert feasible_score(agents, tasks, ex.bundles, per_second) == pytest.approx(ex.score)
        assert feasible_score(agents, tasks, mi.bundles, per_second) == pytest.approx(mi.score)
        res = run_iaca(agents, tasks, euclidean, graph, discount=0.95, rng=rng)
        assert res.score <= ex.score * (1 + 1e-12) + 1e-12
        if ex.score > 0:  # else no agent may take any task
            ratios.append(res.score / ex.score)
    ratios = np.array(ratios)
    assert ratios.min() > 0.3
    assert (ratios < 1 - 1e-9).any()  # the greedy auction is not always optimal here
    assert (ratios > 1 - 1e-9).mean() > 0.5  # but it usually is


def test_optimum_reorders_bundles_where_the_auction_cannot():
    # the nearer task is worth much less, so the auction takes the far rich task first and walks
    # back, while the optimum visits the near task on the way
    a = BidAgent(0, "u", "uav", (0.0, 0.0), bundle_limit=2)
    near = BidTask(0, "near", "any", (2.0, 0.0), profit=10.0)
    far = BidTask(1, "far", "any", (10.0, 0.0), profit=100.0)
    rng = np.random.default_rng(0)
    res = run_iaca([a], [near, far], euclidean, make_comm_graph("line", 1, rng=rng), discount=0.9, rng=rng)
    ex = optimum_exhaustive([a], [near, far], euclidean, discount=0.9)
    assert res.bundles["u"] == ("far", "near")
    assert ex.bundles["u"] == ("near", "far")
    assert ex.score > res.score


def test_empty_and_oversized_instances():
    a = BidAgent(0, "u", "uav", (0.0, 0.0))
    only_ugv = [BidTask(0, "g", "ugv", (1.0, 1.0))]
    assert optimum_milp([a], only_ugv, euclidean, discount=0.9).score == 0.0
    assert optimum_exhaustive([a], only_ugv, euclidean, discount=0.9).score == 0.0
    many = [BidTask(j, f"t{j}", "any", (float(j), 0.0)) for j in range(9)]
    with pytest.raises(InputError, match="too large"):
        optimum_exhaustive([a], many, euclidean, discount=0.9)


def test_optimum_by_method_matches_the_named_solvers_and_refuses_an_unknown_method():
    from mission.optimum import optimum

    agents, tasks, _, _ = small_instance(3)
    milp_res = optimum_milp(agents, tasks, euclidean, discount=0.95)
    assert optimum(agents, tasks, euclidean, discount=0.95) == milp_res
    assert optimum(agents, tasks, euclidean, discount=0.95, method="exhaustive").score == pytest.approx(
        milp_res.score
    )
    with pytest.raises(InputError, match="unknown optimum method 'lp'"):
        optimum(agents, tasks, euclidean, discount=0.95, method="lp")
