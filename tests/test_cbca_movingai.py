"""CBCA on the MovingAI maze and room maps (../shared/data/movingai; skipped when absent).

Issue 12: the stall detector measured progress as the straight-line distance to the next task, so a
lone UGV whose route leads away from its goal for longer than the stall limit was "deadlocked" and
its plan truncated. These tests pin the fixed behaviour on the maps where that happened: a single
UGV's plan is exactly the published optimal route, and teams of 2-4 UGVs finish.
"""

from __future__ import annotations

import numpy as np
import pytest

from mission.astar import astar
from mission.cbca_run import run_cbca
from mission.conflicts import executed_conflicts
from mission.movingai import ScenRow, load_map, load_scen
from mission.plan import plan_mission
from mission.scenario import parse_scenario

MAPS = ("maze-32-32-2", "maze-32-32-4", "room-32-32-4")
LONGEST = 6  # scenario rows per map: the longest routes, the ones that lead away from their goal


def _xy(cell: tuple[int, int]) -> str:
    """A cell's centre as a TOML point (cell size 1 m): x = col + 0.5, y = row + 0.5."""
    return f"[{cell[1] + 0.5}, {cell[0] + 0.5}]"


def _scenario(map_path, starts, goals):
    agents = "".join(
        f'[[agents]]\nname = "ugv{k + 1}"\nkind = "ugv"\nstart = {_xy(s)}\nbundle_limit = 1\n'
        for k, s in enumerate(starts)
    )
    tasks = "".join(
        f'[[tasks]]\nname = "t{k + 1}"\nkind = "ugv"\nposition = {_xy(g)}\n' for k, g in enumerate(goals)
    )
    text = f"""
name = "movingai-cbca"
seed = 1
[terrain]
source = "flat"
size = [32, 32]
[obstacles]
map = "{map_path}"
[comm]
topology = "line"
[allocation]
ugv_estimator = "dijkstra"
{agents}{tasks}"""
    return parse_scenario(text)


def _longest(rows: tuple[ScenRow, ...], k: int) -> list[ScenRow]:
    return sorted(rows, key=lambda r: (-r.optimal_length, r.start, r.goal))[:k]


@pytest.mark.parametrize("name", MAPS)
def test_single_ugv_plans_equal_the_published_optimal_lengths(movingai_dir, name):
    rows = load_scen(movingai_dir / f"{name}-even-10.scen")
    for row in _longest(rows, LONGEST):
        plan = plan_mission(_scenario(movingai_dir / f"{name}.map", [row.start], [row.goal]))
        ugv = plan.agents["ugv1"]
        assert plan.avoidance is not None and plan.avoidance.status == "ok", (name, row)
        assert ugv.bundle == ("t1",)
        assert tuple(ugv.cells[-1][:2]) == row.goal
        assert ugv.length_m == pytest.approx(row.optimal_length, abs=1e-6), (name, row)
        assert ugv.astar_m == pytest.approx(row.optimal_length, abs=1e-6)
        assert plan.avoidance.ticks == len(ugv.cells) - 1  # one move per tick, no wait


def _groups(rows, size: int, count: int, rng: np.random.Generator) -> list[list[ScenRow]]:
    """``count`` seeded groups of ``size`` scenario rows whose starts and goals are all distinct."""
    out = []
    while len(out) < count:
        group = [rows[int(i)] for i in rng.choice(len(rows), size, replace=False)]
        cells = [r.start for r in group] + [r.goal for r in group]
        if len(set(cells)) == 2 * size:
            out.append(group)
    return out


@pytest.mark.parametrize("name", MAPS)
def test_two_to_four_ugvs_on_maze_and_room_maps_end_without_false_deadlocks(movingai_dir, name):
    blocked = load_map(movingai_dir / f"{name}.map").blocked
    rows = load_scen(movingai_dir / f"{name}-even-10.scen")
    rng = np.random.default_rng(7)
    for size in (2, 3, 4):
        for group in _groups(rows, size, 30, rng):
            paths = [astar(blocked, r.start, r.goal).cells for r in group]
            res = run_cbca(blocked, paths, danger_radius=3, window=5)
            where = (name, [(r.start, r.goal) for r in group])
            assert res.success and res.status == "ok", (res.status, res.done, where)
            assert executed_conflicts(res.timed_paths) == [], where
            assert [p[-1][:2] for p in res.timed_paths] == [r.goal for r in group]


@pytest.mark.parametrize("name", MAPS)
def test_team_plans_on_maze_and_room_maps_are_complete(movingai_dir, name):
    """The whole pipeline (IACA + A* + CBCA) for 3 UGVs and 3 tasks: no deadlock, every task visited."""
    rows = _longest(load_scen(movingai_dir / f"{name}-even-10.scen"), 40)
    group = _groups(rows, 3, 1, np.random.default_rng(3))[0]
    plan = plan_mission(
        _scenario(movingai_dir / f"{name}.map", [r.start for r in group], [r.goal for r in group])
    )
    assert plan.avoidance is not None and plan.avoidance.success
    assert plan.unassigned == ()
    for ap in plan.agents.values():
        visited = [tuple(c[:2]) for c in ap.cells]
        for t in ap.bundle:
            assert plan.grid.cell_of(*plan.scenario.task(t).position) in visited
