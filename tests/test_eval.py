"""Evaluation: eval.json fields, the 4-connected optimum, baselines, same episodes for every policy."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from policies.evaluate import aggregate, evaluate
from policies.grid4 import cheapest_path, shortest_path, step_distances
from policies.policy import load_policy
from scripts.mps import main


def test_step_distances_and_paths_on_a_wall():
    blocked = np.zeros((5, 5), bool)
    blocked[0:4, 2] = True
    d = step_distances(blocked, (0, 0))
    assert d[0, 4] == 12 and d[4, 2] == 6 and np.isinf(d[0, 2])
    p = shortest_path(blocked, (0, 0), (0, 4))
    assert p[0] == (0, 0) and p[-1] == (0, 4) and len(p) - 1 == 12
    assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in itertools.pairwise(p))
    assert all(not blocked[c] for c in p)
    blocked[4, 2] = True
    assert cheapest_path(blocked, (0, 0), (0, 4), np.ones((5, 5))) is None


def test_cheapest_path_trades_length_for_tau():
    cost = np.ones((3, 5))
    cost[0, 1:4] = 10.0  # expensive straight row
    p = cheapest_path(np.zeros((3, 5), bool), (0, 0), (0, 4), cost)
    assert len(p) - 1 == 6 and all(c[0] == 1 for c in p[1:-1])


def test_mps_eval_writes_eval_json(tmp_path):
    out = tmp_path / "ev"
    args = "eval --policy greedy --dem procedural --size 12 --episodes 4 --seed 3 --quiet --out"
    rc = main([*args.split(), str(out)])
    assert rc == 0
    data = json.loads((out / "eval.json").read_text())
    assert data["policy"] == "greedy" and data["mode"] == "deterministic" and len(data["episodes"]) == 4
    for ep in data["episodes"]:
        assert set(ep) >= {"start", "goal", "blocked", "path", "success", "steps", "shortest_steps"}
        assert ep["path"][0] == ep["start"] and len(ep["path"]) == ep["steps"] + 1
        for a, b in zip(ep["path"][:-1], ep["path"][1:], strict=False):
            assert abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1
        blocked = {tuple(c) for c in ep["blocked"]}
        assert not blocked & {tuple(c) for c in ep["path"]}
        assert (ep["path"][-1] == ep["goal"]) == ep["success"]
        grid = np.zeros((12, 12), bool)
        for r, c in ep["blocked"]:
            grid[r, c] = True
        assert ep["shortest_steps"] == step_distances(grid, tuple(ep["start"]))[tuple(ep["goal"])]
    agg = data["aggregate"]
    for key in (
        "success_rate",
        "mean_steps",
        "mean_steps_over_shortest",
        "spl",
        "mean_tau_path",
        "mean_tau_shortest",
    ):
        assert key in agg
    assert 0.0 <= agg["spl"] <= agg["success_rate"] <= 1.0


def test_mps_eval_bad_policy_exits_2(tmp_path, capsys):
    assert main(["eval", "--policy", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "greedy" in err and "a2c" in err


def test_oracle_beats_random_and_every_policy_sees_the_same_episodes():
    kw = {"source": "procedural", "size": 14, "episodes": 6, "seed": 11}
    oracle = evaluate(load_policy("astar"), **kw)
    rand = evaluate(load_policy("random"), deterministic=False, **kw)
    greedy = evaluate(load_policy("greedy"), **kw)
    key = [(e["start"], e["goal"], e["blocked"]) for e in oracle["episodes"]]
    assert key == [(e["start"], e["goal"], e["blocked"]) for e in rand["episodes"]]
    assert key == [(e["start"], e["goal"], e["blocked"]) for e in greedy["episodes"]]
    a = oracle["aggregate"]
    assert a["success_rate"] == 1.0 and a["mean_steps_over_shortest"] >= 1.0
    assert a["mean_return"] >= greedy["aggregate"]["mean_return"] - 1e-9
    assert a["mean_return"] > rand["aggregate"]["mean_return"]
    assert rand["aggregate"]["success_rate"] < 1.0


def test_aggregate_spl():
    recs = [
        {
            "success": True,
            "steps": 20,
            "shortest_steps": 10,
            "mean_tau_path": 0.5,
            "mean_tau_shortest": 0.4,
            "return": 1.0,
            "hits": 0,
        },
        {
            "success": False,
            "steps": 50,
            "shortest_steps": 10,
            "mean_tau_path": 0.3,
            "mean_tau_shortest": 0.4,
            "return": -9.0,
            "hits": 3,
        },
    ]
    a = aggregate(recs)
    assert a["success_rate"] == 0.5 and a["spl"] == pytest.approx(0.25)
    assert a["mean_steps_over_shortest"] == pytest.approx(2.0) and a["mean_steps"] == pytest.approx(35.0)
    assert a["mean_tau_path"] == pytest.approx(0.5)


@pytest.mark.parametrize("name", ["q", "dqn"])
def test_mps_eval_runs_the_shipped_q_and_dqn(tmp_path, name):
    out = tmp_path / name
    args = ["eval", "--policy", name, "--dem", "eval", "--size", "20", "--episodes", "3", "--seed", "1"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    data = json.loads((out / "eval.json").read_text())
    assert data["policy"] == name and len(data["episodes"]) == 3
