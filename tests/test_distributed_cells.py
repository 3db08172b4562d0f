"""Cell-by-cell execution of CBCA over messages: the grid rules and the world carrying them out.

Grid level: a diagonal move never cuts the corner of a cell another robot stands in (the agents'
filter and pictures), and an agent whose robot is still between two cells finishes its move first.
World level (sim.distributed.world_node on a tiny flat tile, no agent processes: commands are
applied directly): a granted move is driven to the cell's centre even when a hold comes mid-move,
the robot is reported in the cell it leaves until it arrives, the keep-out reflex of a robot driven
cell by cell brakes only for imminent contact, and a next cell granted on arrival is driven on to
without a stop.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from run_scenarios import scenario_text

from mission.cbca import CbcaState
from mission.conflicts import corner_cells, corner_conflict, executed_conflicts, executed_corner_cuts
from mission.distributed.cbca_agent import COMMITTED, CbcaAgent
from mission.distributed.cbca_unjam import Picture, wait_cycle
from mission.distributed.messages import NextCellCommand, RobotState
from mission.distributed.team import run_cbca_over_messages

# -- grid level ---------------------------------------------------------------------------------


def test_corner_cells_and_corner_conflicts():
    assert corner_cells((0, 0), (1, 1)) == ((0, 1), (1, 0))
    assert corner_cells((0, 0), (0, 1)) == () and corner_cells((2, 2), (2, 2)) == ()
    assert corner_conflict((0, 0), (1, 1), (1, 0), (1, 0)) == "corner"  # a robot standing in a corner
    assert corner_conflict((0, 0), (1, 1), (2, 0), (1, 0)) == "corner"  # ... or entering one
    assert corner_conflict((0, 0), (1, 1), (1, 0), (2, 0)) is None  # leaving one: the filter's rule
    assert corner_conflict((1, 0), (1, 0), (0, 0), (1, 1)) == "corner"  # either way round
    assert corner_conflict((0, 0), (1, 1), (0, 1), (1, 0)) == "cross"
    assert corner_conflict((0, 0), (1, 1), (2, 2), (2, 3)) is None
    assert corner_conflict((0, 0), (0, 1), (1, 0), (1, 0)) is None  # a straight move passes beside it


def test_a_picture_plans_round_a_robot_in_a_corner_cell_the_in_process_state_cuts_it():
    blocked = np.zeros((5, 5), dtype=bool)
    paths = [[(1, 0), (2, 1), (3, 2)], [(2, 0)]]  # agent 1 parked in the corner cell of the first move
    plain = CbcaState(blocked, paths, danger_radius=2, window=4)
    assert plain.step()[0] == (2, 1)  # in process: the diagonal (its keep-out reflex covers it)
    pic = Picture(blocked, paths, danger_radius=2, window=4)
    nxt = pic.step()[0]
    assert nxt != (2, 1) and (2, 0) not in corner_cells((1, 0), nxt) and nxt != (2, 0)


def test_a_diagonal_held_by_a_robot_in_its_corner_cell_waits_for_that_robot():
    # 0 intends a diagonal past 1; 1 waits for 2's cell, 2 for 3's, 3 for 0's: a wait-for cycle
    cells = {0: (1, 0), 1: (1, 1), 2: (2, 1), 3: (2, 0)}
    intents = {0: (0, 1), 1: (2, 1), 2: (2, 0), 3: (1, 0)}
    assert wait_cycle(0, cells, intents) == [0, 1, 2, 3]
    assert wait_cycle(0, cells, {**intents, 0: (0, 0)}) is None  # a straight move to a free cell


@pytest.mark.parametrize(
    ("layout", "seed"),
    # measured: stuck for good without the corner wait (crossing 18), and with it while a member's
    # step-out could take the free cell another member intends (open 20)
    [("crossing", 18), ("open", 20)],
)
def test_8_ugv_jams_round_a_corner_wait_are_broken(layout, seed):
    from mission.astar import astar
    from mission.cbca_instances import make_instance

    inst = make_instance(np.random.default_rng(seed), layout=layout, size=12, n_agents=8)
    paths = [astar(inst.blocked, s, g).cells for s, g in zip(inst.starts, inst.goals, strict=True)]
    res = run_cbca_over_messages(inst.blocked, paths, danger_radius=3, window=5)
    assert res.finished and res.step_outs >= 1
    assert executed_conflicts(res.timed_paths) == [] and executed_corner_cuts(res.timed_paths) == []


@pytest.mark.parametrize("lossy", [False, True])
def test_agents_never_cut_a_corner_past_a_robot_and_still_arrive(lossy):
    from mission.distributed.network import NetworkSpec

    blocked = np.zeros((6, 6), dtype=bool)
    # 0 goes diagonally past 1, which stands still; 2 crosses 0's way on a diagonal too
    paths = [[(1, 0), (2, 1), (3, 2), (4, 3)], [(2, 0)], [(4, 1), (3, 2), (2, 3)]]
    spec = NetworkSpec(latency_ms=50.0, jitter_ms=20.0, loss=0.3) if lossy else None
    res = run_cbca_over_messages(blocked, paths, danger_radius=3, window=4, spec=spec, seed=4)
    assert res.finished
    assert executed_conflicts(res.timed_paths) == [] and executed_corner_cuts(res.timed_paths) == []
    assert [p[-1][:2] for p in res.timed_paths] == [(4, 3), (2, 0), (2, 3)]


def _state(name, cell, t):
    return RobotState(
        t=t,
        sender="world",
        robot=name,
        position=(0.0, 0.0, 0.0),
        quaternion=(1.0, 0.0, 0.0, 0.0),
        velocity=(0.0, 0.0, 0.0),
        angular_velocity=(0.0, 0.0, 0.0),
        cell=cell,
        braking=False,
    )


def test_an_agent_between_two_cells_finishes_its_move_with_the_top_key():
    blocked = np.zeros((3, 14), dtype=bool)
    a = CbcaAgent(
        0,
        ["a", "b"],
        blocked,
        [(0, 0), (0, 1), (0, 2)],
        [(0, 0), (2, 13)],
        danger_radius=2,
        window=3,
        run="r",
        tick_s=1.0,
    )
    a.wake(0.0)
    ((_, cmd),) = a.wake(0.6)
    assert isinstance(cmd, NextCellCommand) and cmd.cell == (0, 1) and not cmd.hold
    a.on_message(_state("a", (0, 0), 0.7), 0.7)  # the world: still leaving (0, 0)
    assert a.committed and a.anchor == (0, 1)
    ((_, share),) = a.wake(1.0)
    assert share.cell == (0, 0) and share.next_cell == (0, 1) and share.key[0] == COMMITTED
    out = [m for _, m in a.wake(1.6) if isinstance(m, NextCellCommand)]
    assert out and out[0].cell == (0, 1) and not out[0].hold  # the same move, not the next one
    a.on_message(_state("a", (0, 1), 1.8), 1.8)  # arrived
    assert not a.committed
    ((_, share),) = a.wake(2.0)
    assert share.cell == (0, 1) and share.next_cell == (0, 2) and share.key[0] != COMMITTED


# -- world level --------------------------------------------------------------------------------

# two UGVs on a flat 10 x 10 m tile, ugv2 at x = {x2} m (a str.format template)
TILE = scenario_text("cells_tile")


def _world(x2=8.5, **mission):
    from mission.distributed.transport import LoopbackBus
    from mission.plan import plan_mission
    from mission.scenario import parse_scenario
    from models.scene import RobotPlacement
    from sim.distributed.wire import ControlPlane
    from sim.distributed.world_node import WorldParticipant
    from sim.follower import make_follower
    from sim.mission_state import MissionConfig
    from sim.run_common import scenario_terrain
    from sim.world import World

    sc = parse_scenario(TILE.format(x2=x2))
    terrain = scenario_terrain(sc)
    rng = np.random.default_rng(sc.seed)
    plan = plan_mission(sc, rng=rng, terrain=terrain)
    placements = [RobotPlacement(a.name, a.kind, a.start[0], a.start[1], 0.0) for a in sc.agents]
    world = World.build(terrain, placements, [], blocked=plan.grid.blocked)
    followers = {a.name: make_follower(world, a.name, speed=a.speed) for a in sc.agents}
    plane = ControlPlane(LoopbackBus().transport("world"), "cells")
    node = WorldParticipant(plan, followers, plane, rng=rng, mission=MissionConfig(**mission))
    node.initialize_episode(world)
    for st in node.agents.values():
        st.bundle = ["t"]  # working robots (the keep-out reflex brakes only those)
    return world, node


def _run(world, node, seconds, watch=None):
    speeds = []
    end = world.time_s + seconds
    while world.time_s < end - 1e-9:
        node.before_step(world)
        world.step_control()
        node.after_step(world)
        if watch is not None:
            speeds.append(float(np.linalg.norm(world.twist(watch).linear[:2])))
    return speeds


def _move(world, node, name, cell):
    node._apply(
        world, name, NextCellCommand(t=world.time_s, sender=name, robot=name, tick=0, cell=cell, hold=False)
    )


def _off_centre(world, name, cell):
    x, y = world.pose(name).position[:2]
    return math.hypot(x - (cell[1] + 0.5), y - (cell[0] + 0.5))


def test_a_hold_mid_move_finishes_the_move_and_the_cell_changes_on_arrival():
    world, node = _world()
    _move(world, node, "ugv1", (2, 3))
    _run(world, node, 0.6)
    assert node._state(world, "ugv1").cell == (2, 2)  # still leaving its cell
    node._apply(
        world, "ugv1", NextCellCommand(t=0.6, sender="ugv1", robot="ugv1", tick=1, cell=(2, 2), hold=True)
    )
    _run(world, node, 3.0)
    assert _off_centre(world, "ugv1", (2, 3)) < 0.15  # at the granted cell's centre, not mid-way
    assert node._state(world, "ugv1").cell == (2, 3)
    assert node.cell_moves and node.cell_moves[0] < 3.6


@pytest.mark.parametrize("lane", ["contact", "in-process"])
def test_a_robot_follows_into_the_cell_behind_a_standing_one(lane):
    # ugv2 stands one cell beyond ugv1's target: CBCA grants the move; the in-process lane (1.3 m)
    # would brake ugv1 0.3 m short of its cell's centre, the cell-driven lane lets it arrive
    extra = {"contact_distance_m": 1.3, "contact_lane_m": 0.6} if lane == "in-process" else {}
    world, node = _world(x2=4.5, **extra)
    _move(world, node, "ugv1", (2, 3))
    _run(world, node, 3.5)
    if lane == "contact":
        assert node.safety_stops == 0 and _off_centre(world, "ugv1", (2, 3)) < 0.15
    else:
        assert node.safety_stops >= 1 and _off_centre(world, "ugv1", (2, 3)) > 0.2


def test_the_reflex_still_brakes_a_robot_about_to_touch_another():
    world, node = _world(x2=4.0)  # ugv2 stands where no cell centre is: 0.5 m beyond ugv1's target
    _move(world, node, "ugv1", (2, 3))
    _run(world, node, 4.0)
    x1, x2 = world.pose("ugv1").position[0], world.pose("ugv2").position[0]
    assert node.safety_stops >= 1 and x2 - x1 > 0.55
    assert sum(st.collisions for st in node.agents.values()) == 0


def test_a_next_cell_granted_on_arrival_is_driven_on_to_without_a_stop():
    world, node = _world()
    _move(world, node, "ugv1", (2, 3))
    while node._state(world, "ugv1").cell != (2, 3):  # reported there: within arrive_m, still moving
        _run(world, node, 0.1)
        assert world.time_s < 4.0
    _move(world, node, "ugv1", (2, 4))
    speeds = _run(world, node, 3.0, watch="ugv1")
    assert node.pipelined == 1 and _off_centre(world, "ugv1", (2, 4)) < 0.15
    assert min(speeds[:25]) > 0.1  # no stop at the first cell's centre (0.5 s at 50 Hz)
