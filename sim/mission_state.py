"""What the mission rules of ``mps run`` are set with and know about the agents (sim.mission_task)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mission.grid import Grid
from mission.scenario_schema import Scenario, TaskSpec
from sim.run_common import TIP_LIMIT_DEG

if TYPE_CHECKING:
    from sim.world import World

Cell = tuple[int, int]  # (row, column) of the mission grid


@dataclass(frozen=True)
class MissionConfig:
    """Settings of the mission rules (seconds, metres, degrees).

    Attributes:
        tick_s: mission tick; None = cell size / the slowest UGV's speed (1 s without UGVs).
        stuck_radius_m: a UGV that stays within this radius for ``run.stuck_timeout_s`` is stuck.
        tip_limit_deg: roll or pitch beyond this is a tip-over.
        sa_min_interval_s: the least sim time between two assessment-triggered re-auctions.
        safety_distance_m, safety_lane_m: the physical keep-out under CBCA: a UGV brakes while
            another UGV's centre is ahead of it by less than ``safety_distance_m`` and within
            ``safety_lane_m`` of its heading line (0.6 m: half a width plus half a length, 0.47 m,
            plus margin).
        contact_distance_m, contact_lane_m: the keep-out lane of a UGV that CBCA over messages
            drives cell by cell (sim.distributed.world_node): only imminent contact. Two Jackals
            (0.51 x 0.43 m) touch side by side at 0.43 m between centres and can touch at an angle
            from 0.67 m (twice the 0.33 m from centre to corner); robots standing at neighbouring
            cell centres (1 m cells) are at least 0.76 m apart (1 m less the follower's 0.12 m stop
            tolerance each), a corner-cell robot 0.71 m across a diagonal mover's line: neither
            brakes it. 0.75 m ahead within 0.45 m of the heading line brakes only a robot about to
            touch (0.08 m of stopping from 0.5 m/s at 1.5 m/s^2).
        lookahead_s: CBCA places a moving UGV in the cell of ``position + velocity * lookahead_s``
            (its "timed cell": where it will be by the time a hold has stopped it).
        policy_lookahead_cells: a policy-driven UGV's subgoal lies this many cells ahead of its
            progress along its approximate (A*) path, never past its next task.
        policy_reach_m: a policy-driven UGV asks its policy for the next cell once it is this close
            to the centre of the cell it was sent to.
        unknown_tau: the tau a policy sees for a neighbour cell its LiDAR has not sensed yet (the
            blind ring around the sensor); blocked or off-grid cells are obstacles (-1).
        collision_gap_s: contacts of one pair closer in time than this count as one collision.

    """

    tick_s: float | None = None
    stuck_radius_m: float = 0.3
    tip_limit_deg: float = TIP_LIMIT_DEG
    sa_min_interval_s: float = 5.0
    safety_distance_m: float = 1.3
    safety_lane_m: float = 0.6
    contact_distance_m: float = 0.75
    contact_lane_m: float = 0.45
    lookahead_s: float = 0.35
    policy_lookahead_cells: int = 3
    policy_reach_m: float = 0.45
    unknown_tau: float = 0.5
    collision_gap_s: float = 1.0


@dataclass
class AgentState:
    """What the mission knows about one agent (mutable during the run)."""

    name: str
    kind: str
    id: int
    speed: float
    bundle_limit: int
    bundle: list[str]
    estimate_m: float = 0.0
    executed_m: float = 0.0  # 2-D metres since the current bundle was bid
    gap_at_bid: float = 0.0
    completed: list[str] = field(default_factory=list)
    distance_m: float = 0.0  # 3-D metres over the whole run
    max_roll_deg: float = 0.0
    max_pitch_deg: float = 0.0
    tipped: bool = False
    stuck: bool = False
    failed_at_s: float | None = None
    failure: str | None = None
    collisions: int = 0
    free_cell: Cell | None = None
    anchor_xy: tuple[float, float] = (0.0, 0.0)
    anchor_t: float = 0.0
    route_cells: list[Cell] = field(default_factory=list)
    route_xy: list[tuple[float, float]] = field(default_factory=list)
    last_xyz: np.ndarray | None = None
    held: bool = False
    safety: bool = False
    paused_route: Any = None
    repair: bool = False  # a policy UGV drives a CBCA windowed repair to its committed cell

    @property
    def failed(self) -> bool:
        """True once the agent tipped over or got stuck."""
        return self.failure is not None


class MissionParts:
    """The state the parts of :class:`sim.mission_task.MissionTask` share, declared for mypy.

    The mixins (sim.mission_policy, sim.mission_cbca, sim.mission_reauction) derive from it; every
    attribute is set, and every method defined, by ``MissionTask`` itself.
    """

    scenario: Scenario
    agents: dict[str, AgentState]
    ugvs: list[str]
    cfg: MissionConfig
    grid: Grid
    tasks: dict[str, TaskSpec]
    task_cells: dict[str, Cell]
    followers: dict[str, Any]
    policies: dict[str, Any]
    policy_target: dict[str, tuple[float, float] | None]
    rng: np.random.Generator
    _cell_here: Callable[[World, str], Cell]
    _emit: Callable[[float, str, dict], None]
    _route_for: Callable[[World, str], None]
