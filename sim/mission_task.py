"""The mission rules of ``mps run`` as a task object with hooks, kept apart from the stepping code.

Like dm_control's ``Task``, :class:`MissionTask` never steps physics itself; the runner
(sim.runner.Runner, set up by sim.episode) calls, per control tick (50 Hz)::

    task.initialize_episode(world)   # once: routes from the plan, CBCA state, allocation event
    task.before_step(world)          # every tick: followers write their actuator commands
    world.step_control()
    task.after_step(world)           # every tick: stats, task completion, failures; at the
                                     # mission tick: live CBCA and the situation assessment
    task.termination(world)          # task.stop_reason: None while the mission goes on

and drains :meth:`MissionTask.drain_events` into the log. The hooks, completion, failures, contacts
and keep-out live here; the other rules in the mixins :class:`MissionTask` inherits, named per rule
below (settings and per-agent state: sim.mission_state). The rules:

- **Completion.** A task is done when an agent holding it in its bundle comes within the task's
  ``radius`` (2-D distance in the x-y plane: a UAV at cruise altitude over the task counts;
  :meth:`MissionTask.after_step`, :meth:`MissionTask._complete`).
- **Routes.** UAVs fly straight legs through their bundle at their ``altitude``; UGVs follow the
  planned cells (cell centres as waypoints) through sim.follower (:meth:`MissionTask._route_for`).
- **Policy and GA UGVs** (Fig. 3.19; sim.mission_policy, sim.ga_driver): a learned policy
  (``policies``) or :class:`sim.ga_driver.GaDriver` picks the next cell / point from the UGV's
  sensed tau (sim.sensing) and a subgoal on its approximate A* path, each time the robot has
  reached the last one. A policy UGV is inside live CBCA: its
  horizon (the cell it stands in, then its committed next cell; mission.cbca.CbcaState.commit)
  is its plan there; when it must yield it holds (no new policy step) or drives the windowed
  repair to its committed cell, then returns to its policy. GA UGVs are outside CBCA; the
  keep-out applies to all.
- **Live CBCA, every mission tick** (sim.mission_cbca; the time a UGV crosses one cell at nominal
  speed, the slowest UGV's): :meth:`mission.cbca.CbcaState.step` with every active UGV's actual
  cell (its last free cell when it stands on a blocked one). CBCA only acts between UGVs within
  the danger radius; a repair gives the follower the new cells; a hold brakes the UGV for that
  tick. Conflicts, repairs and holds become events.
- **Situation assessment, every mission tick** (Fig. 3.19; sim.mission_reauction): per UGV,
  ``gap = (executed + remaining planned - estimate) / estimate`` (mission.live.route_gap;
  executed = 2-D metres driven since the bundle was bid). When a gap exceeds
  ``allocation.sa_threshold`` and has grown since the bid (the planner's own assessment accepted
  the starting gap), IACA re-runs for the tasks not yet done, from the agents' current positions
  (mission.live.reauction) with the estimator budget doubled per re-run; at most
  ``allocation.max_reruns`` such re-runs.
- **Failures.** A robot whose roll or pitch passes ``tip_limit_deg`` has tipped; a UGV that moved
  less than ``stuck_radius_m`` in ``run.stuck_timeout_s`` while it had work (CBCA holds excluded;
  keep-out stops count, so a UGV blocked for good by a parked or failed one fails) is stuck.
  Either marks it failed: it brakes, and its remaining tasks go back to an auction among the
  others (not counted in ``max_reruns``; :meth:`MissionTask._fail`).
- **Keep-out, every control tick** (:meth:`MissionTask._keep_out`): a UGV brakes while another
  UGV stands in its lane (``MissionConfig.safety_distance_m`` ahead, ``safety_lane_m`` across).
- **End.** ``completed`` when every task is done; ``unassignable`` when tasks remain that no
  active agent holds (nobody could reach them, or every capable agent failed); ``time_limit``
  when the mission time limit passes (the runner checks it; :meth:`MissionTask._check_end`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from mission.cbca import CbcaState
from mission.grid import center_of
from mission.legs import LegPlanner
from mission.plan import Plan
from sim.mission_cbca import LiveCbca
from sim.mission_policy import PolicyDriving
from sim.mission_reauction import SituationAssessment
from sim.mission_state import AgentState, Cell, MissionConfig

if TYPE_CHECKING:
    from sim.world import World


class MissionTask(PolicyDriving, LiveCbca, SituationAssessment):
    """The mission of one ``mps run`` (module docstring): allocation, completion, CBCA, SA, failures.

    Its parts: the policy steps (sim.mission_policy.PolicyDriving), live CBCA
    (sim.mission_cbca.LiveCbca) and the assessment and re-auction
    (sim.mission_reauction.SituationAssessment); the state they share is set up here.

    Args:
        plan: the planned mission (mission.plan.plan_mission) the run starts from.
        followers: name -> sim.follower follower of every robot.
        config: :class:`MissionConfig`.
        rng: the generator of live re-auctions (message loss, estimator seeds).
        timer: optional callable ``timer(section)`` returning a context manager that times the
            planning work (the runner's per-section timer).
        sensors: name -> sim.sensing.TerrainSensor of the UGVs (the runner scans them).
        policies: name -> policies.policy.Policy of the policy-driven UGVs (or
            sim.ga_driver.GaDriver); each needs a sensor.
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
                self._bid_gap(n)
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
            if st.failed or self._failed_now(world, n, poses[n], t):
                continue
            self._agent_step(world, n, poses[n])
        self._reflexes(world, poses)
        self._on_tick(world, t)
        self._check_end(t)

    def _failed_now(self, world: World, name: str, pose: Any, t: float) -> bool:
        """Whether agent ``name`` fails at this tick: its injected failure time, or tipped over."""
        st = self.agents[name]
        fail_at = self._fail_at.get(name)
        if fail_at is not None and t + 1e-9 >= fail_at and self._inject_failure(world, name, fail_at):
            return True
        roll, pitch = abs(math.degrees(pose.roll)), abs(math.degrees(pose.pitch))
        if max(roll, pitch) > self.cfg.tip_limit_deg:
            st.tipped = True
            self._lose_agent(world, name, f"tipped over (roll {roll:.0f}, pitch {pitch:.0f} deg)")
            return True
        return False

    def _inject_failure(self, world: World, name: str, fail_at: float) -> bool:
        """``agents.fail_at_s`` has come for ``name``: it fails (True: nothing more for it this tick)."""
        self._lose_agent(world, name, f"injected failure at {fail_at:g} s (agents.fail_at_s)")
        return True

    def _lose_agent(self, world: World, name: str, why: str) -> None:
        """Agent ``name`` is lost (:meth:`_fail`: it brakes, its tasks are re-auctioned)."""
        self._fail(world, name, why)

    def _agent_step(self, world: World, name: str, pose: Any) -> None:
        """A working agent's tick: the tasks it reaches, the stuck check, its policy's next move."""
        st = self.agents[name]
        for tname in list(st.bundle):
            tx, ty = self.tasks[tname].position
            if math.hypot(pose.position[0] - tx, pose.position[1] - ty) <= self.tasks[tname].radius:
                self._complete(world, name, tname)
        if st.kind == "ugv":
            self._check_stuck(world, name, pose)
            if name in self.policies and st.bundle and not st.safety and not st.held:
                self._policy_move(world, name, pose)

    def _on_tick(self, world: World, t: float) -> None:
        """After the agents: at each mission tick, live CBCA and the situation assessment."""
        if t + 1e-9 >= self._next_tick_s:
            self._next_tick_s += self.tick_s
            with self._section("planning"):
                self._mission_tick(world)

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
        if moved or not st.bundle or self._cbca_held(name):  # keep-out stops count: blocked for good is stuck
            st.anchor_xy, st.anchor_t = (x, y), t
            return
        if t - st.anchor_t > self.scenario.run.stuck_timeout_s:
            st.stuck = True
            self._fail(world, name, f"stuck for {t - st.anchor_t:.1f} s within {self.cfg.stuck_radius_m} m")

    def _cbca_held(self, name: str) -> bool:
        """Whether CBCA holds UGV ``name`` now (its time held does not count towards stuck)."""
        return self.agents[name].held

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

    # -- keep-out and the mission tick -----------------------------------------------------------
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
            distance, lane = self._lane(n)
            for m in self.ugvs:
                if m == n:
                    continue
                dx, dy = poses[m].position[0] - p.position[0], poses[m].position[1] - p.position[1]
                along, across = dx * hx + dy * hy, abs(-dx * hy + dy * hx)
                if 0.0 < along < distance and across < lane:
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

    def _lane(self, name: str) -> tuple[float, float]:
        """The keep-out lane of UGV ``name``: (metres ahead, metres either side of its heading line)."""
        return self.cfg.safety_distance_m, self.cfg.safety_lane_m

    def _yields(self, a: str, b: str) -> bool:
        """Of two UGVs in each other's lanes, does ``a`` brake for ``b``? (CBCA-held first, then id)."""
        sa, sb = self.agents[a], self.agents[b]
        if sa.held != sb.held:
            return sa.held
        return sa.id > sb.id

    def _mission_tick(self, world: World) -> None:
        """Every mission tick: live CBCA (started once two UGVs are in it), then the assessment."""
        if self.cbca is None and len(self._in_cbca()) >= 2:
            self._build_cbca(world)
        if self.cbca is not None:
            self._cbca_tick(world)
        self._assess(world)

    def _check_end(self, t: float) -> None:
        left = self._tasks_left(t)
        if left and not any(n in self._held_tasks() for n in left):
            self.stop_reason = "unassignable"
            self.mission_time_s = t

    def _tasks_left(self, t: float) -> list[str]:
        """The tasks not done yet (none once the mission has ended); none left ends it as completed."""
        if self.stop_reason is not None:
            return []
        left = [n for n in self.tasks if n not in self.done_at]
        if not left:
            self.stop_reason = "completed"
            self.mission_time_s = max(self.done_at.values(), default=t)
        return left

    def _held_tasks(self) -> set[str]:
        """The tasks in the bundles of the agents that have not failed."""
        return {n for st in self.agents.values() if not st.failed for n in st.bundle}
