"""The mission rules of ``mps run`` as a task object with hooks, kept apart from the stepping code.

Like dm_control's ``Task``, :class:`MissionTask` never steps physics itself; the runner
(sim.runner.Runner, set up by sim.episode) calls, per control tick (50 Hz)::

    task.initialize_episode(world)   # once: routes from the plan, CBCA state, allocation event
    task.before_step(world)          # every tick: followers write their actuator commands
    world.step_control()
    task.after_step(world)           # every tick: stats, task completion, failures; at the
                                     # mission tick: live CBCA and the situation assessment
    task.termination(world)          # task.stop_reason: None while the mission goes on

and drains :meth:`MissionTask.drain_events` into the log. The rules:

- **Completion.** A task is done when an agent holding it in its bundle comes within the task's
  ``radius`` (2-D distance in the x-y plane: a UAV at cruise altitude over the task counts).
- **Routes.** UAVs fly straight legs through their bundle at their ``altitude``; UGVs follow the
  planned cells (cell centres as waypoints) through sim.follower.
- **Policy and GA UGVs** (Fig. 3.19): a learned policy (``policies``) or :class:`GaDriver` picks the
  next cell / point from the UGV's sensed tau (sim.sensing) and a subgoal on its approximate A*
  path, each time the robot has reached the last one. A policy UGV is inside live CBCA: its
  horizon (the cell it stands in, then its committed next cell; mission.cbca.CbcaState.commit)
  is its plan there; when it must yield it holds (no new policy step) or drives the windowed
  repair to its committed cell, then returns to its policy. GA UGVs are outside CBCA; the
  keep-out applies to all.
- **Live CBCA, every mission tick** (the time a UGV crosses one cell at nominal speed, the slowest
  UGV's): :meth:`mission.cbca.CbcaState.step` with every active UGV's actual cell (its last free
  cell when it stands on a blocked one). CBCA only acts between UGVs within the danger radius;
  a repair gives the follower the new cells; a hold brakes the UGV for that tick. Conflicts,
  repairs and holds become events.
- **Situation assessment, every mission tick** (Fig. 3.19): per UGV, ``gap = (executed + remaining
  planned - estimate) / estimate`` (mission.live.route_gap; executed = 2-D metres driven since
  the bundle was bid). When a gap exceeds ``allocation.sa_threshold`` and has grown since the bid
  (the planner's own assessment accepted the starting gap), IACA re-runs for the tasks not yet
  done, from the agents' current positions (mission.live.reauction) with the estimator budget
  doubled per re-run; at most ``allocation.max_reruns`` such re-runs.
- **Failures.** A robot whose roll or pitch passes ``tip_limit_deg`` has tipped; a UGV that moved
  less than ``stuck_radius_m`` in ``run.stuck_timeout_s`` while it had work (CBCA holds excluded;
  keep-out stops count, so a UGV blocked for good by a parked or failed one fails) is stuck.
  Either marks it failed: it brakes, and its remaining tasks go back to an auction among the
  others (not counted in ``max_reruns``).
- **End.** ``completed`` when every task is done; ``unassignable`` when tasks remain that no
  active agent holds (nobody could reach them, or every capable agent failed); ``time_limit``
  when the mission time limit passes (the runner checks it).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mission.bids import BidTask
from mission.cbca import CbcaState
from mission.grid import center_of
from mission.legs import LegPlanner, polyline_m
from mission.live import LiveAgent, reauction, route_gap
from mission.plan import Plan
from models.errors import InputError, PlanningError
from sim.run_common import TIP_LIMIT_DEG

if TYPE_CHECKING:
    from sim.world import World

Cell = tuple[int, int]


class GaDriver:
    """The thesis's GA local planner (mission.ga, section 3.3.3) as a per-step UGV driver.

    Each step builds a :class:`mission.ga.LocalProblem` at the robot's position: the 8 sector taus
    from the UGV's sensed map (blocked neighbours 0), the remaining approximate path, the blocked
    cells within 2 cells as obstacles (eq. 3.9), and the flat penalty of ``mission.ga.walk`` for a
    search point in a blocked or off-grid cell; :func:`mission.ga.run_ga` picks ``[r, theta]``
    (0.5..1 m) and the follower drives to that point. A step that would end within 1 m of the task
    goes to the task itself.
    """

    name = "ga"

    def __init__(self, weights: tuple[float, float] = (0.5, 0.5), epsilon_cells: float = 0.75) -> None:
        from mission.ga import GAConfig

        self.config = GAConfig()
        self.weights = weights
        self.epsilon_cells = epsilon_cells
        self.blocked_penalty = 1000.0

    def step(
        self,
        xy: tuple[float, float],
        path_xy: np.ndarray,
        tau8: np.ndarray,
        grid: Any,
        goal_xy: tuple[float, float],
        rng: np.random.Generator,
    ) -> tuple[float, float]:
        """Return the next point (x, y) metres."""
        from mission.ga import LocalProblem, run_ga
        from mission.grid import NEIGHBOURS

        if math.hypot(goal_xy[0] - xy[0], goal_xy[1] - xy[1]) <= 1.0:
            return (float(goal_xy[0]), float(goal_xy[1]))
        cell = grid.cell_size
        rows, cols = grid.shape
        angles = np.array([math.atan2(dr, dc) for dr, dc in NEIGHBOURS])
        order = np.argsort(np.mod(angles, 2 * math.pi))  # sector 0 = E, counter-clockwise
        r, c = grid.cell_of(*xy)
        rr, cc = np.mgrid[r - 2 : r + 3, c - 2 : c + 3]
        inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
        is_obs = ~inside
        is_obs[inside] = grid.blocked[rr[inside], cc[inside]]
        obs = np.stack([(cc[is_obs] + 0.5) * cell, (rr[is_obs] + 0.5) * cell], axis=1)
        problem = LocalProblem(
            position=(float(xy[0]), float(xy[1])),
            path_xy=np.asarray(path_xy, dtype=np.float64),
            sector_tau=np.asarray(tau8, dtype=np.float64)[order],
            obstacles=obs,
            weights=self.weights,
            epsilon=self.epsilon_cells * cell,
        )

        def objective(x: np.ndarray) -> np.ndarray:
            pts = problem.search_points(x)
            pr = np.floor(pts[:, 1] / cell).astype(np.int64)
            pc = np.floor(pts[:, 0] / cell).astype(np.int64)
            off = (pr < 0) | (pr >= rows) | (pc < 0) | (pc >= cols)
            hit = off.copy()
            hit[~off] = grid.blocked[pr[~off], pc[~off]]
            return problem(x) + self.blocked_penalty * hit

        res = run_ga(objective, self.config, rng)
        pts = problem.search_points(np.array([res.x]))[0]
        w, d = grid.extent_m
        return (float(min(max(pts[0], 0.0), w - 1e-6)), float(min(max(pts[1], 0.0), d - 1e-6)))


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


class MissionTask:
    """The mission of one ``mps run`` (module docstring): allocation, completion, CBCA, SA, failures.

    Args:
        plan: the planned mission (mission.plan.plan_mission) the run starts from.
        followers: name -> sim.follower follower of every robot.
        config: :class:`MissionConfig`.
        rng: the generator of live re-auctions (message loss, estimator seeds).
        timer: optional callable ``timer(section)`` returning a context manager that times the
            planning work (the runner's per-section timer).
        sensors: name -> sim.sensing.TerrainSensor of the UGVs (the runner scans them).
        policies: name -> policies.policy.Policy of the policy-driven UGVs; each needs a sensor.


    """

    def __init__(
        self,
        plan: Plan,
        followers: dict[str, Any],
        *,
        config: MissionConfig | None = None,
        rng: np.random.Generator,
        timer: Callable[[str], Any] | None = None,
        sensors: dict[str, Any] | None = None,
        policies: dict[str, Any] | None = None,
    ) -> None:
        self.plan = plan
        self.scenario = plan.scenario
        # agents.fail_at_s (scenario extension): injected failures, for robustness studies
        self._fail_at = {a.name: a.fail_at_s for a in self.scenario.agents if a.fail_at_s is not None}
        self.grid = plan.grid
        self.followers = followers
        self.cfg = config or MissionConfig()
        self.rng = rng
        self._timer = timer
        self.sensors = dict(sensors or {})
        self.policies = dict(policies or {})
        self.policy_target: dict[str, tuple[float, float] | None] = dict.fromkeys(self.policies)
        self.policy_last_action: dict[str, int | None] = dict.fromkeys(self.policies)  # the patch state's
        self.policy_decisions = 0
        self.policy_overrides = 0
        self.legs = LegPlanner(plan.grid)
        sc = self.scenario
        self.tasks = {t.name: t for t in sc.tasks}
        self.task_cells = {t.name: self.grid.cell_of(*t.position) for t in sc.tasks}
        self.agent_index = {a.name: k for k, a in enumerate(sc.agents)}
        self.agents: dict[str, AgentState] = {}
        for a in sc.agents:
            ap = plan.agents[a.name]
            self.agents[a.name] = AgentState(
                a.name, a.kind, a.id, a.speed, a.bundle_limit, list(ap.bundle), estimate_m=ap.estimate_m
            )
        self.ugvs = [a.name for a in sc.agents if a.kind == "ugv"]
        speeds = [a.speed for a in sc.agents if a.kind == "ugv"]
        cell = self.grid.cell_size
        self.tick_s = self.cfg.tick_s or (cell / min(speeds) if speeds else 1.0)
        self.unassigned: list[str] = list(plan.unassigned)
        self.done_at: dict[str, float] = {}
        self.done_by: dict[str, str] = {}
        self.stop_reason: str | None = None
        self.events: list[tuple[float, str, dict]] = []
        self.reauctions: list[dict] = []
        self.sa_reruns = 0
        self.cbca: CbcaState | None = None
        self._cbca_names: list[str] = []
        self._cbca_seen = 0
        self.cbca_totals = {"conflicts": 0, "replans": 0, "holds": 0, "promotions": 0, "rebuilds": 0}
        self._next_tick_s = 0.0
        self._last_sa_s = -math.inf
        self.min_ugv_separation_m = math.inf
        self._geom_owner: np.ndarray | None = None
        self._touching: set[tuple[int, int]] = set()
        self._last_touch: dict[tuple[int, int], float] = {}
        self.safety_stops = 0
        self.mission_time_s: float | None = None

    # -- helpers ------------------------------------------------------------------------------------
    def _section(self, name: str) -> Any:
        if self._timer is None:
            import contextlib

            return contextlib.nullcontext()
        return self._timer(name)

    def _emit(self, t: float, kind: str, payload: dict) -> None:
        self.events.append((t, kind, payload))

    def drain_events(self) -> list[tuple[float, str, dict]]:
        """Return and forget the events since the last call: (sim s, kind, payload)."""
        out, self.events = self.events, []
        return out

    def active(self, name: str) -> bool:
        """The agent has not failed."""
        return not self.agents[name].failed

    def task_state(self, name: str) -> tuple[str, str | None]:
        """State of a task for /tasks: (pending | assigned | done | failed, agent or None)."""
        if name in self.done_at:
            return "done", self.done_by[name]
        for a in self.agents.values():
            if name in a.bundle and not a.failed:
                return "assigned", a.name
        return ("failed" if name in self.unassigned else "pending"), None

    def _cell_here(self, world: World, name: str) -> Cell:
        st = self.agents[name]
        x, y = (float(v) for v in world.pose(name).position[:2])
        rc = self.grid.cell_of(x, y)
        if not self.grid.blocked[rc]:
            st.free_cell = rc
        return st.free_cell if st.free_cell is not None else rc

    # -- routes -------------------------------------------------------------------------------------
    def _route_for(self, world: World, name: str) -> None:
        """Plan and hand the follower a fresh route through the agent's bundle from where it is."""
        st = self.agents[name]
        f = self.followers[name]
        if st.kind == "uav":
            pts = [self.tasks[t].position for t in st.bundle]
            x, y = (float(v) for v in world.pose(name).position[:2])
            here = (x, y)
            st.route_xy = [here, *pts]
            if pts or getattr(f, "flying", False):
                f.set_route(pts or [here])  # no task left: hover where it is (a landed UAV stays landed)
            self._emit(world.time_s, "path", {"agent": name, "xy": st.route_xy})
            return
        here = self._cell_here(world, name)
        goals = [(t, self.task_cells[t]) for t in st.bundle]
        cells, _reached, dropped, _ = self.legs.route(here, goals)
        for t in dropped:
            st.bundle.remove(t)
            self.unassigned.append(t)
            self._emit(world.time_s, "log", {"level": "warning", "text": f"{name}: {t} unreachable by A*"})
        self._give_cells(world, name, cells)

    def _give_cells(self, world: World, name: str, cells: list[Cell]) -> None:
        st = self.agents[name]
        st.route_cells = list(cells)
        pts = [center_of(r, c, self.grid.cell_size) for r, c in cells]
        st.route_xy = pts
        if name in self.policies:  # the approximate path: subgoals come from it, moves from the policy
            self.policy_target[name] = None
            st.repair = False
            self._emit(world.time_s, "path", {"agent": name, "xy": pts})
            return
        f = self.followers[name]
        todo = pts[1:] if len(pts) > 1 else pts
        if st.bundle or len(pts) > 1:
            f.set_route(todo)
            if st.safety:  # keep braking until the way is clear; resume on this route
                st.paused_route, f.route = f.route, None
        else:  # nothing left to do: park where it stands
            f.route, st.paused_route = None, None
        self._emit(world.time_s, "path", {"agent": name, "xy": pts})

    def _in_cbca(self) -> list[str]:
        """The UGVs live CBCA runs over: the active ones but GA-driven (they steer to points)."""
        return [n for n in self.ugvs if self.active(n) and not isinstance(self.policies.get(n), GaDriver)]

    def _horizon(self, name: str, here: Cell) -> list[Cell]:
        """A policy UGV's CBCA horizon: ``here``, then the cell its policy sent it to (if adjacent)."""
        target = self.policy_target.get(name)
        if target is None:
            return [here]
        nxt = self.grid.cell_of(*target)
        return [here, nxt] if max(abs(nxt[0] - here[0]), abs(nxt[1] - here[1])) == 1 else [here]

    def _build_cbca(self, world: World) -> None:
        names = self._in_cbca()
        self.cbca, self._cbca_names, self._cbca_seen = None, [], 0
        if len(names) < 2:
            return
        paths: list[list[Cell]] = []
        milestones: list[list[Cell]] = []
        for n in names:
            st = self.agents[n]
            here = self._cell_here(world, n)
            if n in self.policies:  # its horizon; no milestones (the policy finds its tasks)
                st.repair = False
                paths.append(self._horizon(n, here))
                milestones.append([])
                continue
            cells = st.route_cells if st.route_cells and st.route_cells[0] == here else [here]
            paths.append(cells)
            milestones.append([self.task_cells[t] for t in st.bundle] or [cells[-1]])
        sc = self.scenario.avoidance
        try:
            self.cbca = CbcaState(
                self.grid.blocked,
                paths,
                danger_radius=sc.danger_radius,
                window=sc.window,
                milestones=milestones,
            )
        except PlanningError as exc:  # e.g. two UGVs reported in one cell: retry next tick
            self._emit(world.time_s, "log", {"level": "warning", "text": f"CBCA not started: {exc}"})
            return
        self._cbca_names = names

    # -- hooks --------------------------------------------------------------------------------------
    def initialize_episode(self, world: World) -> None:
        """Give every robot its planned route, start CBCA, and record the allocation."""
        t = world.time_s
        for n, st in self.agents.items():
            p = world.pose(n)
            st.last_xyz = p.position.copy()
            st.anchor_xy, st.anchor_t = (float(p.position[0]), float(p.position[1])), t
            ap = self.plan.agents[n]
            if st.kind == "ugv":
                self._cell_here(world, n)
                cells = [(r, c) for r, c, _ in ap.cells]
                dedup = [cells[0]] if cells else []
                for c in cells[1:]:
                    if c != dedup[-1]:
                        dedup.append(c)
                self._give_cells(world, n, dedup or [self._cell_here(world, n)])
                st.gap_at_bid = route_gap(0.0, polyline_m(st.route_xy), st.estimate_m)
            else:
                self._route_for(world, n)
        self._build_cbca(world)
        self._emit(
            t,
            "allocation",
            {
                "reason": "plan",
                "bundles": {n: list(s.bundle) for n, s in self.agents.items()},
                "unassigned": list(self.unassigned),
                "estimates_m": {n: round(s.estimate_m, 3) for n, s in self.agents.items()},
            },
        )
        self._next_tick_s = t + self.tick_s
        self._check_end(t)

    def termination(self, world: World) -> str | None:
        """The mission's end (``stop_reason``: completed, unassignable); None while it goes on."""
        return self.stop_reason

    def before_step(self, world: World) -> None:
        """Every control tick: each follower writes its commands (failed robots brake)."""
        for f in self.followers.values():
            f.update()

    def after_step(self, world: World) -> None:
        """Every control tick: stats, completion, failures; at mission ticks CBCA and the assessment."""
        t = world.time_s
        poses = {n: world.pose(n) for n in self.agents}
        self._track(poses)
        for n, st in self.agents.items():
            if st.failed:
                continue
            p = poses[n]
            roll, pitch = abs(math.degrees(p.roll)), abs(math.degrees(p.pitch))
            fail_at = self._fail_at.get(n)
            if fail_at is not None and t + 1e-9 >= fail_at:
                self._fail(world, n, f"injected failure at {fail_at:g} s (agents.fail_at_s)")
                continue
            if max(roll, pitch) > self.cfg.tip_limit_deg:
                st.tipped = True
                self._fail(world, n, f"tipped over (roll {roll:.0f}, pitch {pitch:.0f} deg)")
                continue
            for tname in list(st.bundle):
                tx, ty = self.tasks[tname].position
                if math.hypot(p.position[0] - tx, p.position[1] - ty) <= self.tasks[tname].radius:
                    self._complete(world, n, tname)
            if st.kind == "ugv":
                self._check_stuck(world, n, p)
                if n in self.policies and st.bundle and not st.safety and not st.held:
                    self._policy_move(world, n, p)
        self._reflexes(world, poses)
        if t + 1e-9 >= self._next_tick_s:
            self._next_tick_s += self.tick_s
            with self._section("planning"):
                self._mission_tick(world)
        self._check_end(t)

    def _track(self, poses: dict[str, Any]) -> None:
        """Every control tick: each agent's metres driven (3-D; 2-D since its bid), max roll and pitch."""
        for n, st in self.agents.items():
            p = poses[n]
            step = p.position - st.last_xyz
            st.distance_m += float(np.linalg.norm(step))
            st.executed_m += float(math.hypot(step[0], step[1]))
            st.last_xyz = p.position.copy()
            roll, pitch = abs(math.degrees(p.roll)), abs(math.degrees(p.pitch))
            st.max_roll_deg, st.max_pitch_deg = max(st.max_roll_deg, roll), max(st.max_pitch_deg, pitch)

    def _reflexes(self, world: World, poses: dict[str, Any]) -> None:
        """Every control tick: UGV contacts, the keep-out reflex, the closest UGV-UGV distance."""
        self._ugv_contacts(world)
        self._keep_out(world, poses)
        if len(self.ugvs) >= 2:
            xy = np.array([poses[n].position[:2] for n in self.ugvs])
            d = np.sqrt(((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1))
            np.fill_diagonal(d, np.inf)
            self.min_ugv_separation_m = min(self.min_ugv_separation_m, float(d.min()))

    # -- rules --------------------------------------------------------------------------------------
    def _complete(self, world: World, name: str, task: str) -> None:
        st, t = self.agents[name], world.time_s
        st.bundle.remove(task)
        st.completed.append(task)
        self.done_at[task], self.done_by[task] = t, name
        if self.cbca is not None and name in self._cbca_names:
            todo = self.cbca.todo[self._cbca_names.index(name)]
            cell = self.task_cells[task]
            if cell in todo:
                todo.remove(cell)
        self._emit(t, "task", {"task": task, "agent": name, "state": "done"})
        if not st.bundle and st.kind == "ugv":
            self.followers[name].route = None  # park: brake on the spot (a UAV hovers at its last point)

    def _check_stuck(self, world: World, name: str, pose: Any) -> None:
        st, t = self.agents[name], world.time_s
        x, y = float(pose.position[0]), float(pose.position[1])
        moved = math.hypot(x - st.anchor_xy[0], y - st.anchor_xy[1]) > self.cfg.stuck_radius_m
        if moved or not st.bundle or st.held:  # keep-out stops count: a robot blocked for good is stuck
            st.anchor_xy, st.anchor_t = (x, y), t
            return
        if t - st.anchor_t > self.scenario.run.stuck_timeout_s:
            st.stuck = True
            self._fail(world, name, f"stuck for {t - st.anchor_t:.1f} s within {self.cfg.stuck_radius_m} m")

    def _fail(self, world: World, name: str, why: str) -> None:
        st, t = self.agents[name], world.time_s
        st.failure, st.failed_at_s = why, t
        f = self.followers[name]
        if st.kind == "ugv":
            f.route = None  # brake where it stands
        else:
            f.set_route([tuple(world.pose(name).position[:2])])  # a failed UAV hovers where it is
        left = list(st.bundle)
        st.bundle.clear()
        self._emit(t, "failure", {"agent": name, "reason": why, "tasks_returned": left})
        self._build_cbca(world)
        if left:
            with self._section("planning"):
                self._reauction(world, reason=f"{name} failed", tasks=None)

    def _ugv_contacts(self, world: World) -> None:
        """Count UGV-UGV collisions: each new touching pair of two UGVs' geoms is one collision."""
        if len(self.ugvs) < 2:
            return
        if self._geom_owner is None:
            owner = np.full(world.model.ngeom, -1, dtype=np.int64)
            for k, n in enumerate(self.ugvs):
                owner[world.robot_geoms(n)] = k
            self._geom_owner = owner
        d = world.data
        now: set[tuple[int, int]] = set()
        if d.ncon:
            g1 = self._geom_owner[d.contact.geom1[: d.ncon]]
            g2 = self._geom_owner[d.contact.geom2[: d.ncon]]
            hit = (g1 >= 0) & (g2 >= 0) & (g1 != g2)
            for a, b in zip(g1[hit].tolist(), g2[hit].tolist(), strict=True):
                now.add((min(a, b), max(a, b)))
        t = world.time_s
        for a, b in now - self._touching:
            if t - self._last_touch.get((a, b), -math.inf) > self.cfg.collision_gap_s:
                for k in (a, b):
                    self.agents[self.ugvs[k]].collisions += 1
                self._emit(t, "collision", {"agents": [self.ugvs[a], self.ugvs[b]]})
        for pair in now:
            self._last_touch[pair] = t
        self._touching = now

    # -- policy-driven UGVs (Fig. 3.19) -----------------------------------------------------------
    def _progress(self, name: str, cell: Cell) -> int:
        """Index on the approximate path nearest to ``cell`` (Chebyshev distance, first on ties)."""
        route = self.agents[name].route_cells
        d = [max(abs(r - cell[0]), abs(c - cell[1])) for r, c in route]
        return int(np.argmin(d)) if d else 0

    def _subgoal(self, name: str, cell: Cell) -> tuple[float, float]:
        st = self.agents[name]
        route = st.route_cells
        k = self._progress(name, cell)
        j = min(k + self.cfg.policy_lookahead_cells, len(route) - 1)
        nxt = self.task_cells[st.bundle[0]]
        if nxt in route[k : j + 1]:
            j = k + route[k : j + 1].index(nxt)
        if route[j] == cell and nxt != cell:  # at the subgoal already: aim at the task itself
            return self.tasks[st.bundle[0]].position
        return center_of(route[j][0], route[j][1], self.grid.cell_size)

    def _tau8(self, name: str, cell: Cell) -> np.ndarray:
        """tau_1..tau_8 (N, NE, ... NW) from the UGV's sensed map; blocked/off-grid -1, unknown filled.

        The one neighbour-tau definition (mission.traversability.neighbour_tau) the policies were
        trained on, applied to the sensed map (sim.sensing.TerrainSensor.neighbour_tau).
        """
        from policies.env import OBSTACLE_OBS

        return self.sensors[name].neighbour_tau(
            cell, blocked=self.grid.blocked, obstacle=OBSTACLE_OBS, unknown=self.cfg.unknown_tau
        )

    def _policy_observation(self, name: str, cell: Cell, variant: str) -> np.ndarray:
        """The policy's state at ``cell`` from the UGV's sensing: eq. 3.20 (``thesis``) or ``patch``.

        The subgoal is on the agent's approximate path (:meth:`_subgoal`), the goal is its next task;
        the ``patch`` window is the sensed tau around the cell (blocked and off-grid -1, unsensed
        ``unknown_tau``), its distances scaled by the subgoal look-ahead and the grid's side as in
        training (policies.env.patch_observation).
        """
        from policies.env import OBSTACLE_OBS, patch_observation, thesis_observation

        sx, sy = self._subgoal(name, cell)
        cx, cy = center_of(cell[0], cell[1], self.grid.cell_size)
        if variant == "thesis":
            return thesis_observation(math.atan2(sy - cy, sx - cx), self._tau8(name, cell))
        if variant != "patch":
            raise InputError(f"UGV {name!r}: mps run reads the thesis or patch state, not {variant!r}")
        cs = self.grid.cell_size
        gx, gy = self.tasks[self.agents[name].bundle[0]].position
        goal_d = math.hypot(gx - cx, gy - cy) / cs
        window = self.sensors[name].tau_window(
            cell, 2, blocked=self.grid.blocked, obstacle=OBSTACLE_OBS, unknown=self.cfg.unknown_tau
        )
        return patch_observation(
            math.atan2(sy - cy, sx - cx),
            math.hypot(sx - cx, sy - cy) / cs,
            math.atan2(gy - cy, gx - cx) if goal_d > 0 else 0.0,
            goal_d,
            window,
            self.policy_last_action.get(name),
            lookahead_cells=self.cfg.policy_lookahead_cells,
            size=max(self.grid.shape),
        )

    def _policy_move(self, world: World, name: str, pose: Any) -> None:
        """Ask the policy for the next cell once the robot has reached the last one it was sent to."""
        from policies.grid4 import MOVES

        target = self.policy_target.get(name)
        x, y = float(pose.position[0]), float(pose.position[1])
        if target is not None and math.hypot(target[0] - x, target[1] - y) > self.cfg.policy_reach_m:
            return
        cell = self._cell_here(world, name)
        driver = self.policies[name]
        if isinstance(driver, GaDriver):
            tau8 = np.maximum(self._tau8(name, cell), 0.0)  # the GA reads obstacles as tau 0
            st = self.agents[name]
            k = self._progress(name, cell)
            path = np.array(
                [(x, y), *st.route_xy[k + 1 :]] if k + 1 < len(st.route_xy) else [(x, y), st.route_xy[-1]]
            )
            goal = self.tasks[st.bundle[0]].position
            tx, ty = driver.step((x, y), path, tau8, self.grid, goal, self.rng)
            self.policy_decisions += 1
            self.policy_target[name] = (tx, ty)
            self.followers[name].set_route([(tx, ty)])
            return
        action = driver.act(self._policy_observation(name, cell, driver.variant), deterministic=True)
        self.policy_last_action[name] = action
        nxt = (cell[0] + MOVES[action][0], cell[1] + MOVES[action][1])
        self.policy_decisions += 1
        rows, cols = self.grid.shape
        if not (0 <= nxt[0] < rows and 0 <= nxt[1] < cols) or self.grid.blocked[nxt]:
            route = self.agents[name].route_cells
            k = self._progress(name, cell)
            fallback = route[min(k + 1, len(route) - 1)]
            self.policy_overrides += 1
            self._emit(
                world.time_s,
                "log",
                {"level": "warning", "text": f"{name}: policy chose blocked/off-grid {nxt}; took {fallback}"},
            )
            nxt = fallback
        self.policy_target[name] = center_of(nxt[0], nxt[1], self.grid.cell_size)
        self.agents[name].repair = False
        self.followers[name].set_route([self.policy_target[name]])

    def _keep_out(self, world: World, poses: dict[str, Any]) -> None:
        """Physical keep-out under CBCA (every control tick).

        CBCA reasons in cells and ticks and lets a robot enter a cell the tick another leaves it;
        real robots lag their schedule, so a UGV also brakes while another UGV stands in its lane
        (ahead by less than ``safety_distance_m``, within ``safety_lane_m`` of its heading line) and
        resumes its route once the lane is clear. Of two UGVs in each other's lanes only one
        brakes: the one CBCA holds, else the later one (higher id).
        """
        if len(self.ugvs) < 2:
            return
        ahead: dict[str, set[str]] = {n: set() for n in self.ugvs}
        for n in self.ugvs:
            p = poses[n]
            hx, hy = math.cos(p.yaw), math.sin(p.yaw)
            for m in self.ugvs:
                if m == n:
                    continue
                dx, dy = poses[m].position[0] - p.position[0], poses[m].position[1] - p.position[1]
                along, across = dx * hx + dy * hy, abs(-dx * hy + dy * hx)
                if 0.0 < along < self.cfg.safety_distance_m and across < self.cfg.safety_lane_m:
                    ahead[n].add(m)
        for n in self.ugvs:
            st = self.agents[n]
            if st.failed:
                continue
            blockers = {m for m in ahead[n] if not (n in ahead[m] and self._yields(m, n))}
            if blockers and st.bundle and not st.safety:
                f = self.followers[n]
                st.safety, st.paused_route = True, f.route
                f.route = None
                self.safety_stops += 1
                self._emit(world.time_s, "cbca", {"kind": "keep_out", "agents": [n, *sorted(blockers)]})
            elif not blockers and st.safety:
                st.safety = False
                f = self.followers[n]
                if f.route is None and not st.held and st.paused_route is not None:
                    f.route = st.paused_route
                    f.steer.reset()
                st.paused_route = None

    def _yields(self, a: str, b: str) -> bool:
        """Of two UGVs in each other's lanes, does ``a`` brake for ``b``? (CBCA-held first, then id)."""
        sa, sb = self.agents[a], self.agents[b]
        if sa.held != sb.held:
            return sa.held
        return sa.id > sb.id

    def _timed_cell(self, world: World, name: str) -> Cell:
        """The UGV's CBCA cell: where its position plus ``velocity * lookahead_s`` falls (free cell)."""
        p = world.pose(name).position
        v = world.twist(name).linear
        la = self.cfg.lookahead_s
        x, y = float(p[0] + v[0] * la), float(p[1] + v[1] * la)
        w, d = self.grid.extent_m
        x, y = min(max(x, 0.0), w - 1e-6), min(max(y, 0.0), d - 1e-6)
        here = self._cell_here(world, name)  # also records the last free cell
        rc = self.grid.cell_of(x, y)
        return here if self.grid.blocked[rc] else rc

    def _mission_tick(self, world: World) -> None:
        if self.cbca is None and len(self._in_cbca()) >= 2:
            self._build_cbca(world)
        if self.cbca is not None:
            self._cbca_tick(world)
        self._assess(world)

    def _cbca_tick(self, world: World) -> None:
        st_cb, names = self.cbca, self._cbca_names
        assert st_cb is not None  # ticked only while a CBCA state is live (_mission_tick)
        positions = {i: self._timed_cell(world, n) for i, n in enumerate(names)}
        cur = [positions[i] for i in range(len(names))]
        for i, n in enumerate(names):
            if n not in self.policies:
                self._unwind(st_cb, i, cur[i], self.agents[n].route_cells)
            elif not self.agents[n].repair:  # its committed horizon enters the state
                h = self._horizon(n, cur[i])
                st_cb.commit(i, h[0], h[1] if len(h) > 1 else None)
        try:
            nxt = st_cb.step(positions)
        except PlanningError as exc:
            self.cbca_totals["rebuilds"] += 1
            self._emit(
                world.time_s, "log", {"level": "warning", "text": f"CBCA re-anchor failed ({exc}); rebuilt"}
            )
            for n in names:
                self._route_for(world, n)
            self._build_cbca(world)
            return
        repaired: set[int] = set()
        for ev in st_cb.events[self._cbca_seen :]:
            if ev.kind == "replan":
                repaired.update(ev.agents)
            kind = {"replan": "replans", "conflict": "conflicts", "hold": "holds", "promote": "promotions"}
            if ev.kind in kind:
                self.cbca_totals[kind[ev.kind]] += 1
            self._emit(
                world.time_s,
                "cbca",
                {
                    "tick": ev.tick,
                    "kind": ev.kind,
                    "agents": [names[i] for i in ev.agents],
                    "cell": list(ev.cell) if ev.cell is not None else None,
                    "detail": ev.detail,
                },
            )
        self._cbca_seen = len(st_cb.events)
        for i, n in enumerate(names):
            st = self.agents[n]
            plan = st_cb.plans[i]
            if n in self.policies and i in repaired and st.bundle:
                st.repair = True  # drive the repair to the committed cell, then the policy again
            held = nxt[i] == cur[i] and len(plan) > 1 and not st_cb.done(i)
            if held:
                st.held = True
                self.followers[n].route = None  # CBCA hold: brake for this tick
                continue
            old = st.route_cells
            resumed = st.held
            st.held = False
            if not st.bundle:
                continue
            if n in self.policies:
                if resumed or i in repaired:
                    self._drive_horizon(n, plan)
                continue
            if resumed or len(plan) > len(old) or old[len(old) - len(plan) :] != plan:
                self._give_cells(world, n, [cur[i], *plan] if plan[0] != cur[i] else list(plan))

    def _drive_horizon(self, name: str, plan: list[Cell]) -> None:
        """A policy UGV resumes after a hold or takes a repair: drive its CBCA plan's cells."""
        st, f = self.agents[name], self.followers[name]
        if self.policy_target.get(name) is None:  # no policy step yet: the policy starts it
            return
        cells = [c for k, c in enumerate(plan) if k == 0 or c != plan[k - 1]]
        f.set_route([center_of(r, c, self.grid.cell_size) for r, c in cells])
        if st.safety:  # keep braking until the way is clear; resume on this route
            st.paused_route, f.route = f.route, None

    @staticmethod
    def _unwind(cb: CbcaState, i: int, cell: Cell, route: list[Cell]) -> None:
        """Put back the route cells a lagging robot has not reached yet in front of its CBCA plan.

        CBCA advances a plan one cell per tick; a robot slower than nominal (starting, turning,
        climbing) is then behind its plan's first cell. When the robot is still on the route the
        follower drives, the cells from its actual cell up to the plan are restored, so the plan
        is re-anchored where the robot really is instead of being re-searched every tick.
        """
        plan = cb.plans[i]
        if cell == plan[0] or cell in plan[: cb.window + 1]:
            return
        b = len(route) - len(plan)
        if b <= 0 or route[b:] != plan:
            return
        head = route[:b]
        if cell not in head:
            return
        a = len(head) - 1 - head[::-1].index(cell)
        cb.plans[i] = route[a:b] + plan

    def _assess(self, world: World) -> None:
        alloc = self.scenario.allocation
        t = world.time_s
        if self.sa_reruns >= alloc.max_reruns or t - self._last_sa_s < self.cfg.sa_min_interval_s:
            return
        worst, worst_gap = None, 0.0
        for n in self.ugvs:
            st = self.agents[n]
            if st.failed or not st.bundle:
                continue
            if n in self.policies:  # Fig. 3.19: its distance from the approximate path
                x, y = (float(v) for v in world.pose(n).position[:2])
                dev = min((math.hypot(px - x, py - y) for px, py in st.route_xy), default=0.0)
                gap = dev / max(st.estimate_m, 2.0 * self.grid.cell_size / alloc.sa_threshold)
                if gap > alloc.sa_threshold and gap > worst_gap:
                    worst, worst_gap = n, gap
                continue
            f = self.followers[n]
            remaining = max(0.0, f.route.length_m - f.progress_m) if f.route is not None else 0.0
            gap = route_gap(st.executed_m, remaining, st.estimate_m)
            if gap > alloc.sa_threshold and gap > st.gap_at_bid + 1e-9 and gap > worst_gap:
                worst, worst_gap = n, gap
        if worst is not None:
            self.sa_reruns += 1
            self._last_sa_s = t
            self._reauction(world, reason=f"assessment: {worst} gap {worst_gap:.2f} > {alloc.sa_threshold:g}")

    def _reauction(self, world: World, *, reason: str, tasks: list[str] | None = None) -> None:
        """Re-run IACA for every task not done among the active agents, from where they are."""
        t = world.time_s
        sc = self.scenario
        live, order = [], []
        for a in sc.agents:
            st = self.agents[a.name]
            room = st.bundle_limit - len(st.completed)
            if st.failed or room < 1:
                continue
            if st.kind == "ugv":
                cell = self._cell_here(world, a.name)
                pos = center_of(cell[0], cell[1], self.grid.cell_size)
            else:
                x, y = (float(v) for v in world.pose(a.name).position[:2])
                pos = (x, y)
            live.append(LiveAgent(a.id, a.name, a.kind, pos, a.speed, room))
            order.append(a.name)
        remaining = [
            BidTask(tk.id, tk.name, tk.kind, tk.position, tk.profit)
            for tk in sc.tasks
            if tk.name not in self.done_at
        ]
        k = len(self.reauctions) + 1
        budget = sc.allocation.estimator_budget_s * (2.0**k)
        t0 = time.perf_counter()
        try:
            res = reauction(
                self.grid,
                live,
                remaining,
                self.plan.graph,
                self.agent_index,
                discount=sc.allocation.discount,
                estimator=sc.allocation.ugv_estimator,
                budget_s=budget,
                seed=int(self.rng.integers(2**31 - 2)),
                rng=self.rng,
                loss=sc.comm.loss,
            )
        except PlanningError as exc:
            self.unassigned = [tk.name for tk in remaining]
            for st in self.agents.values():
                st.bundle.clear()
            self._emit(t, "log", {"level": "error", "text": f"re-auction impossible: {exc}"})
            return
        self.unassigned = list(res.result.unassigned)
        for st in self.agents.values():
            if not st.failed:
                st.bundle = list(res.result.bundles.get(st.name, ()))
                st.estimate_m = res.estimates_m.get(st.name, 0.0)
                st.executed_m = 0.0
        for n in order:
            self._route_for(world, n)
            st = self.agents[n]
            if st.kind == "ugv":
                st.gap_at_bid = route_gap(0.0, polyline_m(st.route_xy), st.estimate_m)
        self._build_cbca(world)
        rec = {
            "index": k,
            "time_s": round(t, 3),
            "reason": reason,
            "bundles": {n: list(self.agents[n].bundle) for n in order},
            "unassigned": list(self.unassigned),
            "estimates_m": {n: round(v, 3) for n, v in res.estimates_m.items()},
            "budget_s": budget,
            "iterations": res.result.iterations,
            "messages": res.result.messages,
            "relinked_comm": res.relinked,
            "wall_s": round(time.perf_counter() - t0, 4),
        }
        self.reauctions.append(rec)
        self._emit(t, "allocation", {**rec, "reason": reason})

    def _check_end(self, t: float) -> None:
        if self.stop_reason is not None:
            return
        left = [n for n in self.tasks if n not in self.done_at]
        if not left:
            self.stop_reason = "completed"
            self.mission_time_s = max(self.done_at.values(), default=t)
            return
        held = {n for st in self.agents.values() if not st.failed for n in st.bundle}
        if not any(n in held for n in left):
            self.stop_reason = "unassignable"
            self.mission_time_s = t
