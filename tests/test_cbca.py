"""CBCA: conflict-free execution, the yielding rule, bounded failure, the per-tick API."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mission.astar import astar
from mission.cbca import CbcaState
from mission.cbca_instances import LAYOUTS, make_instance
from mission.cbca_run import run_cbca
from mission.conflicts import executed_conflicts, move_conflict
from models.errors import PlanningError


def _check_valid(blocked, timed, start, goal=None):
    """Start at start, one 8-connected move or wait per tick, never blocked, no corner cut."""
    assert timed[0][:2] == tuple(start)
    for k, (r, c, t) in enumerate(timed):
        assert t == k
        assert not blocked[r, c]
        if k:
            r0, c0, _ = timed[k - 1]
            assert max(abs(r - r0), abs(c - c0)) <= 1
            if r != r0 and c != c0:
                assert not blocked[r0, c] and not blocked[r, c0]
    if goal is not None:
        assert timed[-1][:2] == tuple(goal)


def _corridor_with_bay(length=12):
    """A 3-row grid: a 1-cell corridor on row 1 and one bay on row 2 in the middle."""
    blocked = np.ones((3, length), dtype=bool)
    blocked[1, :] = False
    blocked[2, length // 2] = False
    return blocked


def test_move_conflict_kinds():
    assert move_conflict((0, 0), (0, 1), (0, 2), (0, 1)) == "vertex"
    assert move_conflict((0, 0), (0, 1), (0, 1), (0, 0)) == "swap"
    assert move_conflict((0, 0), (1, 1), (0, 1), (1, 0)) == "cross"
    assert move_conflict((0, 0), (1, 1), (1, 0), (0, 1)) == "cross"
    assert move_conflict((0, 0), (0, 1), (0, 1), (0, 2)) is None  # following is fine
    assert move_conflict((0, 0), (0, 0), (1, 1), (1, 1)) is None


def test_executed_conflicts_finds_each_kind():
    a = [(0, 0, 0), (0, 1, 1)]
    b = [(0, 1, 0), (0, 0, 1)]
    assert [k for k, *_ in executed_conflicts([a, b])] == ["swap"]
    c = [(0, 2, 0), (0, 1, 1)]
    assert [k for k, *_ in executed_conflicts([a, c])] == ["vertex"]
    # a path that ended stays on its last cell
    d = [(0, 3, 0), (0, 2, 1), (0, 1, 2)]
    assert ("vertex", 0, 1, 2) in executed_conflicts([a, d])


def test_head_on_corridor_swap_uses_the_bay():
    blocked = _corridor_with_bay()
    n = blocked.shape[1]
    paths = [astar(blocked, (1, 0), (1, n - 1)).cells, astar(blocked, (1, n - 1), (1, 0)).cells]
    res = run_cbca(blocked, paths, danger_radius=3, window=5)
    assert res.success and res.status == "ok"
    assert executed_conflicts(res.timed_paths) == []
    assert res.conflicts >= 1 and res.replans >= 1
    for p, s, g in zip(res.timed_paths, [(1, 0), (1, n - 1)], [(1, n - 1), (1, 0)], strict=True):
        _check_valid(blocked, p, s, g)
    assert any((2, n // 2) == cell[:2] for p in res.timed_paths for cell in p)  # someone stepped aside
    assert res.sum_of_costs > sum(len(p) - 1 for p in paths)  # avoidance costs something


def test_shorter_remaining_path_yields_and_ties_go_to_higher_id():
    blocked = np.zeros((9, 9), dtype=bool)
    # crossing at (4, 4) on the same tick; agent 1 has the longer path (starts further out)
    long_path = [(4, c) for c in range(0, 9)]
    short_path = [(r, 4) for r in range(0, 7)]  # both reach (4, 4) at tick 4
    res = run_cbca(blocked, [short_path, long_path], danger_radius=3, window=4)
    first = next(e for e in res.events if e.kind == "conflict")
    assert first.agents[0] == 0  # shorter remaining path yields
    assert executed_conflicts(res.timed_paths) == []
    # equal lengths: a head-on swap on an open row, the higher id yields
    a = [(4, c) for c in range(1, 8)]
    b = list(reversed(a))
    res = run_cbca(blocked, [a, b], danger_radius=3, window=4)
    first = next(e for e in res.events if e.kind == "conflict")
    assert first.agents == (1, 0)
    assert res.success and executed_conflicts(res.timed_paths) == []
    assert res.timed_paths[0] == tuple((r, c, t) for t, (r, c) in enumerate(a))  # keeper unchanged


def test_head_on_in_a_dead_corridor_ends_in_an_explicit_deadlock():
    blocked = np.ones((3, 10), dtype=bool)
    blocked[1, :] = False  # no bay: the swap is impossible
    paths = [[(1, c) for c in range(10)], [(1, c) for c in range(9, -1, -1)]]
    res = run_cbca(blocked, paths, danger_radius=3, window=5, max_ticks=200)
    assert not res.success and res.status == "deadlock"
    assert res.ticks < 200
    assert res.done == (False, False)
    assert res.events[-1].kind == "deadlock"
    assert executed_conflicts(res.timed_paths) == []


def _hairpin(arm=60):
    """A 3-row grid: rows 0 and 2 joined only around the east end of a wall on row 1.

    From (0, 0) to (2, 0) the route runs ``arm`` cells *away* from its goal (two cells apart in a
    straight line) before it turns back: longer than the default stall limit of 46 ticks.
    """
    blocked = np.zeros((3, arm + 2), dtype=bool)
    blocked[1, :arm] = True
    return blocked


def test_a_lone_agent_on_a_route_that_leads_away_is_never_deadlocked():
    blocked = _hairpin()
    path = astar(blocked, (0, 0), (2, 0)).cells
    for stall in (None, 1):  # the default limit (46 ticks) and the tightest one
        res = run_cbca(blocked, [path], danger_radius=3, window=5, stall_ticks=stall)
        assert res.success and res.status == "ok" and res.done == (True,)
        assert res.timed_paths[0] == tuple((r, c, t) for t, (r, c) in enumerate(path))  # untouched
        assert res.ticks == len(path) - 1 and res.events == ()


def test_progress_is_measured_along_the_agents_own_route():
    blocked = _hairpin()
    path = astar(blocked, (0, 0), (2, 0)).cells
    st = CbcaState(blocked, [path], danger_radius=3, window=5)
    seen = [st.progress(0)]
    while not st.all_done:
        st.step()
        seen.append(st.progress(0))
    assert all(b > a for a, b in itertools.pairwise(seen))  # every move is progress
    assert seen[0] == -(len(path) - 1) and seen[-1] == 0  # ticks left along the route


def test_agents_within_reach_on_routes_that_lead_away_are_not_deadlocked():
    # two hairpins on top of each other, separated by one wall row: the agents stay within each
    # other's danger region (3 cells) while both routes lead away from their goals
    one = _hairpin()
    blocked = np.ones((7, one.shape[1]), dtype=bool)
    blocked[0:3], blocked[4:7] = one, one[::-1]
    paths = [astar(blocked, (0, 0), (2, 0)).cells, astar(blocked, (6, 0), (4, 0)).cells]
    res = run_cbca(blocked, paths, danger_radius=3, window=5)
    assert res.success and res.status == "ok" and res.holds == 0
    assert [len(p) - 1 for p in res.timed_paths] == [len(p) - 1 for p in paths]


def test_a_mover_boxed_in_by_a_parked_agent_ends_in_an_explicit_deadlock():
    blocked = np.ones((3, 10), dtype=bool)
    blocked[1, :] = False  # a dead 1-cell corridor; agent 1 parks in it for good
    res = run_cbca(blocked, [[(1, c) for c in range(10)], [(1, 5)]], danger_radius=3, window=5)
    assert not res.success and res.status == "deadlock" and not res.done[0]
    assert res.events[-1].kind == "deadlock" and 0 in res.events[-1].agents
    assert res.tasks_left[0] == 1
    assert executed_conflicts(res.timed_paths) == []


def test_max_ticks_bounds_the_run():
    blocked = np.zeros((1, 30), dtype=bool)
    res = run_cbca(blocked, [[(0, c) for c in range(30)]], danger_radius=3, window=5, max_ticks=10)
    assert res.status == "max_ticks" and not res.success and res.ticks == 10


def test_milestones_survive_a_replan():
    blocked = _corridor_with_bay(14)
    n = blocked.shape[1]
    task = (1, 10)
    # agent 0 goes right to `task` and back to (1, 3); agent 1 crosses right to left
    there = astar(blocked, (1, 0), task).cells
    back = astar(blocked, task, (1, 3)).cells
    p0 = list(there) + list(back[1:])
    p1 = astar(blocked, (1, n - 1), (1, 0)).cells
    res = run_cbca(blocked, [p0, p1], danger_radius=3, window=4, milestones=[[task, (1, 3)], [(1, 0)]])
    assert res.success
    assert task in [cell[:2] for cell in res.timed_paths[0]]
    assert res.timed_paths[0][-1][:2] == (1, 3)
    assert executed_conflicts(res.timed_paths) == []


def test_step_api_reanchors_to_actual_positions():
    blocked = np.zeros((8, 8), dtype=bool)
    st = CbcaState(blocked, [[(0, c) for c in range(8)]], danger_radius=2, window=3)
    assert st.step() == [(0, 1)]
    # the robot slipped to (1, 1) instead of reaching (0, 2): the plan is rebuilt from there
    nxt = st.step({0: (1, 1)})
    assert max(abs(nxt[0][0] - 1), abs(nxt[0][1] - 1)) <= 1
    while not st.all_done:
        st.step()
    assert st.cells() == [(0, 7)]


def test_bad_inputs_raise():
    blocked = np.zeros((4, 4), dtype=bool)
    with pytest.raises(PlanningError, match="same cell"):
        CbcaState(blocked, [[(0, 0)], [(0, 0)]], danger_radius=2, window=3)
    with pytest.raises(PlanningError, match="not 8-neighbours"):
        CbcaState(blocked, [[(0, 0), (0, 2)]], danger_radius=2, window=3)
    blocked[0, 1] = True
    with pytest.raises(PlanningError, match="blocked"):
        CbcaState(blocked, [[(0, 0), (0, 1)]], danger_radius=2, window=3)
    with pytest.raises(PlanningError, match="window"):
        CbcaState(blocked, [[(0, 0)]], danger_radius=2, window=0)


def _instances(count, seed):
    rng = np.random.default_rng(seed)
    for k in range(count):
        layout = LAYOUTS[k % len(LAYOUTS)]
        size = int(rng.integers(20, 65))
        n_agents = int(rng.integers(2, 9))
        yield make_instance(rng, layout=layout, size=size, n_agents=n_agents)


def test_make_instance_is_seeded_and_solvable():
    a = make_instance(np.random.default_rng(3), layout="corridor", size=30, n_agents=6)
    b = make_instance(np.random.default_rng(3), layout="corridor", size=30, n_agents=6)
    assert a.starts == b.starts and a.goals == b.goals and np.array_equal(a.blocked, b.blocked)
    assert len(set(a.starts)) == 6 and len(set(a.goals)) == 6
    with pytest.raises(PlanningError, match="layout"):
        make_instance(np.random.default_rng(0), layout="maze", size=20, n_agents=2)


def test_thousand_random_instances_have_zero_conflicts():
    """1,000 seeded instances, 2-8 UGVs, 20x20..64x64 grids of every layout: no conflict."""
    by_layout: dict[str, list[bool]] = {name: [] for name in LAYOUTS}
    for inst in _instances(1000, seed=2026):
        paths = [astar(inst.blocked, s, g).cells for s, g in zip(inst.starts, inst.goals, strict=True)]
        res = run_cbca(inst.blocked, paths, danger_radius=3, window=5)
        assert executed_conflicts(res.timed_paths) == [], inst.layout
        for p, s, g, done in zip(res.timed_paths, inst.starts, inst.goals, res.done, strict=True):
            _check_valid(inst.blocked, p, s, g if done else None)
        assert res.success == all(res.done)
        by_layout[inst.layout].append(res.success)
    rates = {k: float(np.mean(v)) for k, v in by_layout.items()}
    # open maps, swaps and 2-cell crossings always resolve; 1-cell corridors with bays rarely jam
    assert rates["open"] == 1.0 and rates["swap"] == 1.0 and rates["crossing"] == 1.0, rates
    assert rates["corridor"] >= 0.95, rates


def test_same_instance_same_result():
    inst = make_instance(np.random.default_rng(11), layout="crossing", size=24, n_agents=8)
    paths = [astar(inst.blocked, s, g).cells for s, g in zip(inst.starts, inst.goals, strict=True)]
    a = run_cbca(inst.blocked, paths, danger_radius=3, window=5)
    b = run_cbca(inst.blocked, paths, danger_radius=3, window=5)
    assert a == b


def test_reanchor_never_skips_a_task_cell():
    blocked = np.zeros((3, 10), dtype=bool)
    path = [(0, c) for c in range(10)]
    st = CbcaState(blocked, [path], danger_radius=2, window=4, milestones=[[(0, 3), (0, 9)]])
    st.step()
    seen = [st.cells()[0]]
    st.step({0: (0, 6)})  # the robot overshot the task at (0, 3)
    seen.append(st.cells()[0])
    for _ in range(40):
        if st.all_done:
            break
        st.step()
        seen.append(st.cells()[0])
    assert st.all_done and (0, 3) in seen[1:] and seen[-1] == (0, 9)
