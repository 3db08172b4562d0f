"""The plan pipeline: plan.json's contract, its invariants, determinism, re-runs and CBCA."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from run_scenarios import CORRIDOR_TEAM, DEAD_CORRIDOR, HAIRPIN, scenario_text

from mission.bids import BidAgent, BidTask, bundle_score
from mission.conflicts import executed_conflicts
from mission.grid import center_of
from mission.legs import bresenham, polyline_m
from mission.plan import plan_mission
from mission.plan_json import plan_to_json
from mission.scenario import parse_scenario
from models.errors import PlanningError, ScenarioError

TOP_KEYS = {
    "scenario",
    "seed",
    "allocation",
    "unassigned",
    "score",
    "iaca",
    "agents",
    "avoidance",
    "wall_time_s",
}
AGENT_KEYS = {"kind", "bundle", "estimate_m", "length_m", "path", "cells"}

TEAM = scenario_text("plan_team")


def _scenario(estimator="dijkstra", extra="", team=TEAM, seed=5, size=(32, 32), obstacles=None):
    obstacles = obstacles or "rects = [[14, 4, 16, 26]]\nrandom_fraction = 0.05"
    text = f"""
name = "tiny"
seed = {seed}
[terrain]
source = "flat"
size = [{size[0]}, {size[1]}]
[obstacles]
{obstacles}
[comm]
topology = "random"
[allocation]
ugv_estimator = "{estimator}"
estimator_budget_s = 0.01
{extra}
{team}
"""
    return parse_scenario(text)


def _check_plan(plan, doc):
    sc = plan.scenario
    assert TOP_KEYS <= set(doc)
    assert set(doc["iaca"]) >= {"iterations", "consensus_rounds", "messages", "reruns"}
    assert set(doc["avoidance"]) >= {"conflicts", "replans"}
    assert doc["scenario"] == sc.name and doc["seed"] == sc.seed
    kinds = {t.name: t.kind for t in sc.tasks}
    seen = []
    for name, bundle in doc["allocation"].items():
        agent = sc.agent(name)
        assert len(bundle) <= agent.bundle_limit
        for t in bundle:
            assert kinds[t] in ("any", agent.kind)
        seen += bundle
    assert len(seen) == len(set(seen))
    assert sorted(seen + doc["unassigned"]) == sorted(kinds)
    assert set(doc["agents"]) == {a.name for a in sc.agents}
    grid = plan.grid
    ugv_cells = []
    for a in sc.agents:
        d = doc["agents"][a.name]
        assert AGENT_KEYS <= set(d)
        assert d["kind"] == a.kind
        assert d["bundle"] == doc["allocation"].get(a.name, [])
        assert d["length_m"] == pytest.approx(polyline_m(d["path"]), abs=1e-3)
        cells = d["cells"]
        assert [t for _, _, t in cells] == list(range(len(cells)))
        for (r0, c0, _), (r1, c1, _) in itertools.pairwise(cells):
            assert max(abs(r1 - r0), abs(c1 - c0)) <= 1
        if a.kind == "ugv":
            assert not any(grid.blocked[r, c] for r, c, _ in cells)
            assert tuple(cells[0][:2]) == grid.cell_of(*a.start)
            visited = [tuple(c[:2]) for c in cells]
            k = 0
            for t in d["bundle"]:  # tasks visited in bundle order
                cell = grid.cell_of(*sc.task(t).position)
                k = visited.index(cell, k)
            centres = [list(center_of(r, c, grid.cell_size)) for r, c, _ in cells]
            assert all(p in centres for p in d["path"])
            ugv_cells.append([tuple(c) for c in cells])
        else:
            assert d["path"][0] == list(a.start)
            assert d["path"][1:] == [list(sc.task(t).position) for t in d["bundle"]]
    assert executed_conflicts(ugv_cells) == []


def test_plan_json_contract_and_invariants():
    plan = plan_mission(_scenario())
    doc = plan_to_json(plan)
    _check_plan(plan, doc)
    assert doc["unassigned"] == []  # capacity 6 for 6 tasks, all reachable
    # the score is eq. 2.9 along the executed bundles (A* legs for UGVs, straight for UAVs)
    sc = plan.scenario
    per_second = len({a.speed for a in sc.agents}) > 1
    total = 0.0
    for a in sc.agents:
        d = doc["agents"][a.name]
        agent = BidAgent(a.id, a.name, a.kind, a.start, a.speed, a.bundle_limit)
        tasks = [
            BidTask(t.id, t.name, t.kind, t.position, t.profit) for t in (sc.task(n) for n in d["bundle"])
        ]
        legs = iter(_leg_lengths(plan, a, d))
        total += bundle_score(
            agent, tasks, lambda *_a, _legs=legs: next(_legs), sc.allocation.discount, per_second=per_second
        )
    assert doc["score"] == pytest.approx(total, rel=1e-6)
    assert doc["assessment"]["reruns"] == [] and doc["iaca"]["reruns"] == 0  # exact estimator


def _leg_lengths(plan, a, d):
    from mission.astar import astar

    here = a.start
    out = []
    for t in d["bundle"]:
        pos = plan.scenario.task(t).position
        if a.kind == "uav":
            out.append(math.dist(here, pos))
        else:
            p = astar(plan.grid.blocked, plan.grid.cell_of(*here), plan.grid.cell_of(*pos))
            out.append(p.length * plan.grid.cell_size)
        here = pos
    return out


def test_same_scenario_same_plan_json():
    a = plan_to_json(plan_mission(_scenario()))
    b = plan_to_json(plan_mission(_scenario()))
    a.pop("wall_time_s"), b.pop("wall_time_s")
    a["estimator"].pop("time_s"), b["estimator"].pop("time_s")
    assert a == b
    c = plan_to_json(plan_mission(_scenario(seed=6)))
    assert c["comm"] != a["comm"] or c["agents"] != a["agents"]  # the seed matters


def test_rrtstar_reruns_double_the_budget_and_are_recorded():
    plan = plan_mission(_scenario("rrtstar", "sa_threshold = 0.0\nmax_reruns = 2"))
    doc = plan_to_json(plan)
    _check_plan(plan, doc)
    reruns = doc["assessment"]["reruns"]
    assert doc["iaca"]["reruns"] == len(reruns) == 2  # RRT* never matches A* exactly
    assert [r["budget_s"] for r in reruns] == pytest.approx([0.02, 0.04])
    assert doc["estimator"]["budget_s"] == pytest.approx(0.04)
    assert doc["iaca"]["auctions"] == 3
    for r in reruns:
        assert r["agent"] in r["exceeded"] and abs(r["gap"]) > 0
    # with the exact estimator the same threshold never triggers
    assert plan_to_json(plan_mission(_scenario("dijkstra", "sa_threshold = 0.0")))["iaca"]["reruns"] == 0


def test_cbca_moves_a_parked_ugv_out_of_the_corridor():
    sc = _scenario(
        team=CORRIDOR_TEAM, size=(3, 20), obstacles="rects = [[0, 0, 0, 19], [2, 0, 2, 4], [2, 6, 2, 19]]"
    )
    plan = plan_mission(sc)
    doc = plan_to_json(plan)
    _check_plan(plan, doc)
    assert doc["allocation"] == {"ugv1": ["east"], "ugv2": ["here"]}
    av = doc["avoidance"]
    assert av["conflicts"] >= 1 and av["replans"] >= 1 and av["success"]
    cells2 = [tuple(c[:2]) for c in doc["agents"]["ugv2"]["cells"]]
    assert (2, 5) in cells2 and cells2[-1] == (1, 5)  # stepped into the bay and came back
    assert doc["agents"]["ugv1"]["cells"][-1][:2] == [1, 19]


def test_a_lone_ugv_whose_route_leads_away_from_its_task_gets_the_whole_route():
    plan = plan_mission(parse_scenario(HAIRPIN))
    doc = plan_to_json(plan)
    _check_plan(plan, doc)
    ugv = doc["agents"]["ugv1"]
    assert doc["avoidance"]["status"] == "ok" and doc["warnings"] == []
    assert ugv["cells"][-1][:2] == [2, 0]
    assert ugv["length_m"] == pytest.approx(ugv["astar_m"]) and ugv["length_m"] > 2 * 59


def test_a_truncated_plan_is_an_error_naming_the_agents_and_tasks():
    with pytest.raises(PlanningError) as exc:
        plan_mission(parse_scenario(DEAD_CORRIDOR))
    msg = str(exc.value)
    assert "\n" not in msg
    assert "deadlock" in msg and "ugv1" in msg and "'east'" in msg and "truncated" in msg, msg


def test_bad_placements_raise_scenario_errors():
    team = TEAM.replace("start = [28.5, 2.5]", "start = [2.7, 2.2]")  # same cell as ugv1
    with pytest.raises(ScenarioError, match=r"agents\[2\]\.start"):
        plan_mission(_scenario(team=team))
    team = TEAM.replace("start = [2.5, 2.5]", "start = [10.5, 15.5]")  # inside the rect
    with pytest.raises(ScenarioError, match=r"agents\[1\]\.start"):
        plan_mission(_scenario(team=team))


def test_bresenham_is_8_connected_and_ends_right():
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = tuple(int(v) for v in rng.integers(0, 30, 2))
        b = tuple(int(v) for v in rng.integers(0, 30, 2))
        line = bresenham(a, b)
        assert line[0] == a and line[-1] == b
        assert len(line) == max(abs(a[0] - b[0]), abs(a[1] - b[1])) + 1
        for p, q in itertools.pairwise(line):
            assert max(abs(p[0] - q[0]), abs(p[1] - q[1])) == 1
