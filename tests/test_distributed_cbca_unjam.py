"""Wait-for cycles of CBCA over messages: found from the shares, broken by one agreed robot."""

from __future__ import annotations

import itertools

import numpy as np

from mission.distributed.cbca_unjam import Picture, breaker, free_steps, wait_cycle

# three robots in a 2 x 2 block, each intending the cell of the next: a rotation
CELLS = {0: (0, 0), 1: (0, 1), 2: (1, 1)}
ROTATION = {0: (0, 1), 1: (1, 1), 2: (0, 0)}


def test_a_rotation_is_a_cycle_from_every_member_and_a_chain_is_not():
    for me in CELLS:
        cycle = wait_cycle(me, CELLS, ROTATION)
        assert cycle is not None and cycle[0] == me and sorted(cycle) == [0, 1, 2]
    chain = {0: (0, 1), 1: (1, 1), 2: (1, 0)}  # 2 moves to a free cell: the others just wait for it
    assert all(wait_cycle(me, CELLS, chain) is None for me in CELLS)
    assert wait_cycle(0, CELLS, {0: (0, 0), 1: (0, 0), 2: (0, 1)}) is None  # 0 waits for nobody


def test_a_robot_on_a_tail_into_a_cycle_is_not_a_member():
    cells = {**CELLS, 3: (1, 0)}
    intents = {**ROTATION, 3: (1, 1)}
    assert wait_cycle(3, cells, intents) is None
    assert sorted(wait_cycle(0, cells, intents) or []) == [0, 1, 2]


def test_the_breaker_is_the_lowest_key_with_a_free_cell_whoever_computes_it():
    blocked = np.zeros((2, 3), dtype=bool)
    keys = {0: (0, 5, 0), 1: (0, 3, -1), 2: (0, 9, -2)}
    occupied = set(CELLS.values())
    assert breaker([0, 1, 2], keys, CELLS, blocked, occupied) == 1  # (0, 2) and (1, 2) are free
    assert breaker([2, 0, 1], keys, CELLS, blocked, occupied) == 1
    boxed = blocked.copy()
    boxed[0, 2] = True  # with a fourth robot on (1, 0), 0 and 1 are boxed in (1 -> (1, 2) cuts a corner)
    crowded = occupied | {(1, 0)}
    assert free_steps(boxed, (0, 1), crowded) == [] and free_steps(boxed, (0, 0), crowded) == []
    assert breaker([0, 1, 2], keys, CELLS, boxed, crowded) == 2
    assert breaker([0, 1, 2], keys, CELLS, boxed, crowded | {(1, 2)}) is None


def test_step_out_leaves_the_cell_avoids_the_cycle_and_rejoins_the_plan():
    blocked = np.zeros((3, 3), dtype=bool)
    # agent 0 at (0, 1) wants (1, 1) where agent 1 stands, agent 1 wants (1, 0) where agent 2 stands,
    # agent 2 wants (0, 1); agent 0's plan continues to (2, 1)
    paths = [[(0, 1), (1, 1), (2, 1)], [(1, 1), (1, 0)], [(1, 0), (0, 1)]]
    pic = Picture(blocked, paths, danger_radius=3, window=4)
    assert pic.step_out((0, 1), [1, 2], parked=[(1, 1), (1, 0)])
    plan = pic.plans[0]
    assert plan[0] == (0, 1) and plan[1] != (0, 1) and plan[-1] == (2, 1)
    assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= 1 for a, b in itertools.pairwise(plan))
    assert not {(1, 1), (1, 0)} & set(plan[1:5])  # the cycle's cells stay free for the window
    walled = np.ones((3, 3), dtype=bool)
    walled[0, 1] = walled[1, 1] = walled[1, 0] = False
    pic = Picture(walled, [[(0, 1), (1, 1)], [(1, 1), (1, 0)], [(1, 0), (0, 1)]], danger_radius=3, window=4)
    assert not pic.step_out((0, 1), [1, 2], parked=[(1, 1), (1, 0)])  # nowhere to go
