"""CBCA over messages: every UGV holds its own CbcaState; with loss and latency no two share a cell."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mission.astar import astar
from mission.cbca_instances import make_instance
from mission.conflicts import executed_conflicts, executed_corner_cuts
from mission.distributed.network import NetworkSpec
from mission.distributed.team import run_cbca_over_messages

LOSSY = NetworkSpec(latency_ms=50.0, jitter_ms=20.0, loss=0.3)


def _instance(layout, seed, n=4, size=12):
    inst = make_instance(np.random.default_rng(seed), layout=layout, size=size, n_agents=n)
    return inst, [astar(inst.blocked, s, g).cells for s, g in zip(inst.starts, inst.goals, strict=True)]


@pytest.mark.parametrize("layout", ["open", "corridor", "crossing", "swap"])
def test_loss_and_latency_never_put_two_ugvs_in_one_cell(layout):
    for seed in range(4):
        inst, paths = _instance(layout, seed)
        res = run_cbca_over_messages(inst.blocked, paths, danger_radius=3, window=5, spec=LOSSY, seed=seed)
        assert executed_conflicts(res.timed_paths) == [], (layout, seed)
        assert executed_corner_cuts(res.timed_paths) == [], (layout, seed)
        for p, goal in zip(res.timed_paths, inst.goals, strict=True):
            assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= 1 for a, b in itertools.pairwise(p))
            assert p[-1][:2] == goal or not res.finished
        assert res.finished, (layout, seed)  # measured: 32 of 32 instances finish (docs/distributed.md)
        assert res.traffic.lost > 0


def test_a_perfect_network_needs_no_more_ticks_than_a_lossy_one():
    inst, paths = _instance("corridor", 3)
    ideal = run_cbca_over_messages(inst.blocked, paths, danger_radius=3, window=5)
    lossy = run_cbca_over_messages(inst.blocked, paths, danger_radius=3, window=5, spec=LOSSY, seed=3)
    assert ideal.finished and executed_conflicts(ideal.timed_paths) == []
    assert ideal.holds <= lossy.holds and ideal.ticks <= lossy.ticks


def test_a_dead_ugv_is_a_parked_obstacle_and_the_others_go_round_it():
    inst, paths = _instance("open", 2)
    res = run_cbca_over_messages(
        inst.blocked, paths, danger_radius=3, window=5, spec=LOSSY, seed=2, kills={0: 2}
    )
    assert executed_conflicts(res.timed_paths) == []
    dead = res.timed_paths[0]
    assert {c[:2] for c in dead[3:]} == {dead[2][:2]}  # it stopped where it was
    assert res.finished  # the three live ones reached their goals


# The instances that stalled before robots broke wait-for cycles (docs/distributed.md, 6 UGVs): the
# first two on a perfect network as well (crossing seed 4: three robots in the crossing's 2 x 2 centre
# each waiting for the next one's cell), swap seed 21: a finished robot parked in a one-cell gap.
STALLED = [("corridor", 6), ("crossing", 4), ("corridor", 1), ("crossing", 2), ("swap", 21)]


@pytest.mark.parametrize(("layout", "seed"), STALLED)
@pytest.mark.parametrize("network", ["ideal", "lossy"])
def test_the_instances_that_stalled_now_finish_without_a_conflict(layout, seed, network):
    inst, paths = _instance(layout, seed, n=6)
    spec = LOSSY if network == "lossy" else None
    res = run_cbca_over_messages(inst.blocked, paths, danger_radius=3, window=5, spec=spec, seed=seed)
    assert executed_conflicts(res.timed_paths) == [], (layout, seed, network)
    assert executed_corner_cuts(res.timed_paths) == [], (layout, seed, network)
    assert res.finished, (layout, seed, network)
    assert [p[-1][:2] for p in res.timed_paths] == list(inst.goals)


def test_the_rotation_in_the_crossing_is_broken_by_a_robot_stepping_out():
    # crossing seed 4's rotation (three robots, one of them on a diagonal) is gone with the corner
    # rule (no diagonal past a robot); seed 8 still has a wait-for cycle, broken by a step-out
    inst, paths = _instance("crossing", 8, n=6)
    res = run_cbca_over_messages(inst.blocked, paths, danger_radius=3, window=5)
    assert res.finished and res.step_outs >= 1
    assert executed_conflicts(res.timed_paths) == [] and executed_corner_cuts(res.timed_paths) == []
