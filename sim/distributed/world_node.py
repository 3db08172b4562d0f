"""The physics world as one participant of a distributed run: it publishes robot states, applies commands.

One module (over 500 lines) because it is one participant: the world's side of the protocol (states
out, commands in, acks, liveliness, braking, the completion referee) shares one sync state.

API (the runner calls the same hooks as on sim.mission_task.MissionTask)::

    node = WorldParticipant(plan, followers, plane, rng=rng, config=WorldConfig())
    node.wait_ready()                 # every agent process has declared its liveliness token
    node.initialize_episode(world)    # sync point 0: first states out, first commands in
    node.before_step(world); world.step_control(); node.after_step(world)   # every control tick
    node.stop_reason                  # None while the mission goes on

What the world does (docs/distributed.md "World participant"):

- **States.** At every sync point (each ``sync_s`` of sim time) it publishes each live robot's
  ``RobotState`` (mission.distributed.messages) to ``mps/<run>/robot/<robot>/state``: sim time,
  position, quaternion, velocities, its grid cell (a UGV: its last free cell; one driven cell by
  cell: the cell it is leaving until its centre is within ``arrive_m`` of the next cell's centre),
  ``braking`` once the world has stopped it.
- **Commands.** An agent sends ``RouteCommand`` (waypoints, the tasks they visit; none: park) or
  ``NextCellCommand`` (the next cell, or hold) on ``mps/<run>/robot/<robot>/cmd``. A robot driven
  by NextCellCommand (a CBCA brain) takes a RouteCommand as its new tasks only. A granted next
  cell is driven to its centre, however many ticks that takes, and a hold never stops a robot
  between two cells: it finishes the move under way and stops at that cell's centre; a next cell
  granted while it is still driving into its cell is driven on to without a stop. The robot's
  onboard follower (sim.follower, 50 Hz) drives it; the keep-out reflex of MissionTask (a UGV
  brakes while another stands in its lane) stays on board, as on a real robot, with the
  imminent-contact lane (``_lane``) for a robot driven cell by cell. A UGV driven by
  a learned policy or the GA has its local planner in its agent process
  (sim.distributed.onboard_policy): the world publishes its LiDAR scans (``LidarScan`` on
  ``mps/<run>/robot/<robot>/lidar``, at the LiDAR rate, sim.distributed.scan_feed) and executes
  what comes back (a policy's NextCellCommands, the GA's one-point routes).
- **Synchronisation.** After publishing the states of a sync point (sim time t) the world waits
  until every live agent has acknowledged t (``mps/<run>/sim/ack/<agent>``, sent after its
  commands), at most ``ack_timeout_s`` wall seconds (the first point: ``startup_timeout_s``); a
  late agent is counted (``late_acks``) and the world goes on. Commands are applied at the sync
  point, each agent's latest, in the order of the agents' names: the physics never runs more
  than ``sync_s`` ahead of a brain that keeps up.
- **Liveliness.** An agent whose token vanishes (its process died, or it withdrew after a
  failure) is lost: its robot brakes where it stands (a UAV hovers), it is marked failed with the
  detection delay (wall and sim seconds after the world killed it, else after its last ack),
  and its remaining tasks are for the others to re-auction: the world never reassigns anything.
- **Referee.** A task is done when a robot comes within its radius while its agent's route
  visits it (MissionTask's rule); a robot reaching a task another already did, with the task
  still on its route, counts in ``done_twice``. A tip-over is a physics fact: the world brakes
  the robot and its state says ``braking``, upon which the agent withdraws. ``agents.fail_at_s``
  kills the agent's *process* (SIGKILL, through ``kill``) at that sim time: the failure the
  others must detect by liveliness (without ``kill``: treated like a tip-over). A UGV that makes no
  progress for ``run.stuck_timeout_s`` while it has tasks is stuck (MissionTask's rule; time its
  CBCA brain holds it, the latest NextCellCommand a hold, does not count): it fails like a
  tip-over, its agent withdraws and the others re-auction its tasks. Every sync point at
  which two UGVs stand in one grid cell is recorded (``same_cell``). The end: ``completed``
  when every task is done; ``unassignable`` when tasks not done have had no live holder for
  ``orphan_grace_s`` of sim time.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mission.distributed.messages import (
    MessageError,
    NextCellCommand,
    RobotState,
    RouteCommand,
    decode,
    encode,
)
from mission.grid import center_of
from sim.distributed.wire import ControlPlane
from sim.mission_state import MissionConfig
from sim.mission_task import MissionTask

if TYPE_CHECKING:
    from mission.plan import Plan
    from sim.world import World


@dataclass(frozen=True)
class WorldConfig:
    """Settings of the world participant (sim seconds unless noted).

    Attributes:
        sync_s: sim time between two sync points (a whole number of control ticks, at least one).
        ack_timeout_s: wall seconds the world waits for an agent's ack at a sync point.
        startup_timeout_s: wall seconds for every agent to declare its token and ack sync point 0.
        orphan_grace_s: tasks left with no live holder for this long end the run as unassignable.
        arrive_m: metres: a UGV driven cell by cell is reported in the cell it was sent to once its
            centre is this close to that cell's centre (before: in the cell it is leaving). Its
            footprint (0.33 m from centre to corner) then reaches at most 0.18 m into the cell it
            leaves (1 m cells), which a robot granted that cell reaches only after crossing from
            its own cell's centre, and the follower has not yet stopped (about 0.6 m/s left at its
            0.5 m/s^2 onto the goal), so a next cell granted soon is driven on to without a stop
            (docs/distributed.md, "Cell execution").
    """

    sync_s: float = 0.1
    ack_timeout_s: float = 5.0
    startup_timeout_s: float = 180.0
    orphan_grace_s: float = 15.0
    arrive_m: float = 0.35


class WorldParticipant(MissionTask):
    """The world's side of a distributed run (module docstring).

    It keeps MissionTask's statistics, keep-out reflex, contact counting and summary fields, and
    replaces its centralised rules (allocation, CBCA, assessment, re-auctions) by the agents'
    messages.

    Args:
        plan: the scenario's plan: the grid, the tasks and the agents (its allocation is only the
            in-process reference; the agents make their own).
        followers: name -> follower of every robot.
        plane: the control plane over the world's transport (sim.distributed.wire.ControlPlane).
        config: :class:`WorldConfig`; ``mission`` the MissionConfig of the reflexes and limits.
        rng: generator (unused by the world's rules; MissionTask's signature).
    """

    def __init__(
        self,
        plan: Plan,
        followers: dict[str, Any],
        plane: ControlPlane,
        *,
        config: WorldConfig | None = None,
        mission: MissionConfig | None = None,
        rng: np.random.Generator,
        pids: dict[str, int] | None = None,
        sensors: dict[str, Any] | None = None,
        policies: dict[str, Any] | None = None,
        kill: Any = None,
    ) -> None:
        self.agent_policies = dict(policies or {})  # each runs in its agent process, not here
        super().__init__(plan, followers, config=mission, rng=rng, sensors=sensors, policies={})
        self.kill = kill  # kill(agent): SIGKILL its process (agents.fail_at_s); None: brake only
        self.killed: dict[str, float] = {}
        self._kill_wall: dict[str, float] = {}
        self._cell_driven: set[str] = set()  # robots whose agent sends NextCellCommand (CBCA)
        self._cbca_hold: dict[str, bool] = {}  # robot -> its latest NextCellCommand was a hold
        self._cell_target: dict[str, tuple[float, float]] = {}
        self._cell_from: dict[str, tuple[int, int]] = {}  # the cell a cell-driven UGV is leaving
        self._reported: dict[str, tuple[int, int]] = {}  # the cell in its last RobotState
        self._move_t0: dict[str, float] = {}  # sim s at which its current move was commanded
        self.cell_moves: list[float] = []  # sim s from command to arrival of every finished cell move
        self.pipelined = 0  # cell moves begun while the robot was still driving into its last cell
        self.same_cell: list[dict] = []
        self.plane = plane
        self.wcfg = config or WorldConfig()
        self.pids = dict(pids or {})
        for st in self.agents.values():
            st.bundle = []  # the agents' consensus fills the bundles
        self.unassigned = []
        self._inbox: deque[tuple[str, str, dict]] = deque()
        self._cv = threading.Condition()
        self._acks: dict[str, float] = {}  # agent -> sim time of its latest ack
        self._alive: set[str] = set()
        self._ever_alive: set[str] = set()
        self._lost: dict[str, float] = {}  # agent -> wall time its token vanished
        self._last_ack_wall: dict[str, float] = {}
        self._last_ack_t: dict[str, float] = {}
        self._applied_seq: dict[str, int] = {}
        self._now = 0.0
        self._every = 1
        self._ticks = 0
        self.late_acks = 0
        self.sync_points = 0
        self.sync_wait_s = 0.0
        self.done_twice: list[dict] = []
        self.detections: dict[str, dict] = {}
        self.traffic: dict[str, dict] = {}  # agent -> its latest message counts (sent, received, lost)
        self.consensus: dict[str, dict] = {}  # agent -> its brain's consensus figures
        self.first_bundles: dict[str, list[str]] = {}
        self._orphan_since: float | None = None
        self.scans_sent = 0
        self.scan_bytes = 0  # the largest LidarScan message sent (bytes)
        keys = plane.keys
        plane.on(keys.ack("*"), lambda a, m: self._post("ack", a, m))
        plane.transport.subscribe(keys.cmd("*"), self._on_command)
        plane.on_alive(self._on_alive)

    # -- transport callbacks -------------------------------------------------------------------------
    def _on_command(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(payload)
        except MessageError as exc:
            self._emit(self._now, "log", {"level": "warning", "text": f"{key}: {exc}"})
            return
        if isinstance(msg, RouteCommand | NextCellCommand) and msg.robot == msg.sender:
            self._post("cmd", msg.robot, msg)

    def _post(self, kind: str, agent: str, msg: Any) -> None:
        if agent not in self.agents:
            return
        with self._cv:
            if kind == "ack":
                self._acks[agent] = max(self._acks.get(agent, -1.0), float(msg.get("t", -1.0)))
                self._last_ack_wall[agent] = time.monotonic()
                if isinstance(msg.get("traffic"), dict):
                    self.traffic[agent] = msg["traffic"]
                if isinstance(msg.get("consensus"), dict):
                    self.consensus[agent] = msg["consensus"]
            else:
                self._inbox.append((kind, agent, msg))
            self._cv.notify_all()

    def _on_alive(self, agent: str, alive: bool) -> None:
        if agent not in self.agents:
            return
        with self._cv:
            if alive:
                self._alive.add(agent)
                self._ever_alive.add(agent)
            else:
                self._alive.discard(agent)
                self._lost.setdefault(agent, time.monotonic())
            self._cv.notify_all()

    # -- start ---------------------------------------------------------------------------------------
    def wait_ready(self, timeout_s: float | None = None, *, alive: Any = None) -> None:
        """Block until every agent has declared its liveliness token.

        RunError after ``timeout_s`` (default ``startup_timeout_s``), or as soon as ``alive()``
        (optional) returns a reason: an agent process that ended first.
        """
        from models.errors import RunError

        limit = self.wcfg.startup_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + limit
        while not self._wait(
            lambda: self._ever_alive == set(self.agents), min(deadline, time.monotonic() + 0.5)
        ):
            dead = alive() if alive is not None else None
            if dead:
                raise RunError(f"distributed run: {dead}")
            if time.monotonic() >= deadline:
                missing = sorted(set(self.agents) - self._ever_alive)
                raise RunError(f"distributed run: agents {missing} never came up within {limit:g} s")

    def _wait(self, done: Any, deadline: float) -> bool:
        """Run the transport's callbacks until ``done()`` or ``deadline`` (monotonic s); return done()."""
        while True:
            ran = self.plane.poll()
            with self._cv:
                if done():
                    return True
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                if not ran:  # callbacks on other threads notify; a polled transport is polled again soon
                    self._cv.wait(min(left, 0.001))

    # -- hooks ---------------------------------------------------------------------------------------
    def initialize_episode(self, world: World) -> None:
        """Sync point 0: publish the first states, wait for every agent's first commands."""
        dt = world.rates.control_dt
        self._every = max(1, round(self.wcfg.sync_s / dt))
        for n, st in self.agents.items():
            p = world.pose(n)
            st.last_xyz = p.position.copy()
            st.anchor_xy, st.anchor_t = (float(p.position[0]), float(p.position[1])), world.time_s
            if st.kind == "ugv":
                self._cell_here(world, n)
            self.followers[n].route = None
        self._sync(world, first=True)

    # MissionTask.after_step's steps, as the world participant takes them: it referees completions
    # (the agents decide), an injected failure kills the agent's process, and sync points replace the
    # mission tick.
    def _inject_failure(self, world: World, name: str, fail_at: float) -> bool:
        """The agent's process dies (liveliness tells the world); without processes the robot is lost."""
        if self.kill is None:
            self._lose(world, name, f"injected failure at {fail_at:g} s (agents.fail_at_s)")
            return True
        if name not in self.killed:
            self.killed[name] = world.time_s
            self._kill_wall[name] = time.monotonic()
            self.kill(name)
            return True
        return False  # killed already: the robot drives on until its token is gone

    def _lose_agent(self, world: World, name: str, why: str) -> None:
        self._lose(world, name, why)

    def _agent_step(self, world: World, name: str, pose: Any) -> None:
        self._referee(world, name, pose)

    def _on_tick(self, world: World, t: float) -> None:
        self._ticks += 1
        if self._ticks % self._every == 0:
            self._sync(world)

    # -- the exchange --------------------------------------------------------------------------------
    def _state(self, world: World, name: str) -> RobotState:
        st, p = self.agents[name], world.pose(name)
        tw = world.twist(name)
        x, y = float(p.position[0]), float(p.position[1])
        cell = self._cell_here(world, name) if st.kind == "ugv" else self.grid.cell_of(x, y)
        target = self._cell_target.get(name)
        if target is not None:  # cell by cell: the cell it leaves until it has reached the next
            if math.hypot(x - target[0], y - target[1]) <= self.wcfg.arrive_m:
                cell = self.grid.cell_of(*target)
                t0 = self._move_t0.pop(name, None)
                if t0 is not None:
                    self.cell_moves.append(world.time_s - t0)
            else:
                cell = self._cell_from.get(name, cell)
        self._reported[name] = (int(cell[0]), int(cell[1]))
        return RobotState(
            t=round(world.time_s, 6),
            sender="world",
            robot=name,
            position=_vec3(p.position),
            quaternion=(float(p.quat[0]), float(p.quat[1]), float(p.quat[2]), float(p.quat[3])),
            velocity=_vec3(tw.linear),
            angular_velocity=_vec3(tw.angular),
            cell=(int(cell[0]), int(cell[1])),
            braking=st.failed,
            done=tuple(st.completed),
        )

    def _sync(self, world: World, *, first: bool = False) -> None:
        """Publish sync point k's states, wait for the live agents' acks, apply what came in."""
        self._handle_lost(world)
        self._now = t_now = round(world.time_s, 6)
        self._check_cells(world)
        live = [n for n in self.agents if n in self._alive and n not in self._lost]
        for n in live:
            self.plane.transport.publish(self.plane.keys.state(n), encode(self._state(world, n)))
        limit = self.wcfg.startup_timeout_s if first else self.wcfg.ack_timeout_s
        t0 = time.monotonic()
        deadline = t0 + limit

        def waiting() -> list[str]:
            return [n for n in live if self._acks.get(n, -1.0) < t_now and n in self._alive]

        self._wait(lambda: not waiting(), deadline)
        with self._cv:
            self.late_acks += len(waiting())
            inbox = list(self._inbox)
            self._inbox.clear()
        self.sync_wait_s += time.monotonic() - t0
        for n in live:
            if self._acks.get(n, -1.0) >= t_now:
                self._last_ack_t[n] = world.time_s
        self.sync_points += 1
        # each agent's latest command of each kind (its route, then its next cell), in the order of
        # the agents' names
        latest: dict[tuple[str, bool], Any] = {}
        for _kind, agent, msg in inbox:
            latest[agent, isinstance(msg, NextCellCommand)] = msg
        for key in sorted(latest):
            self._apply(world, key[0], latest[key])
        self._handle_lost(world)
        self._log_reauctions()

    def _log_reauctions(self) -> None:
        """The agents' re-auctions, as they report them, in summary.json's ``reauctions`` (and ``reruns``)."""
        from sim.distributed.assessment import merge_reauctions

        with self._cv:
            reports = dict(self.consensus)
        budget = self.scenario.allocation.estimator_budget_s
        self.reauctions = merge_reauctions(reports, self.done_at, list(self.tasks), budget)
        self.sa_reruns = len(self.reauctions)

    def _check_cells(self, world: World) -> None:
        """Record every sync point at which two UGVs stand in one grid cell (``same_cell``)."""
        cells: dict[tuple[int, int], str] = {}
        for n in self.ugvs:
            p = world.pose(n).position
            rc = self.grid.cell_of(float(p[0]), float(p[1]))
            if rc in cells:
                self.same_cell.append(
                    {"time_s": round(world.time_s, 3), "agents": [cells[rc], n], "cell": list(rc)}
                )
            cells[rc] = n

    def _apply(self, world: World, name: str, cmd: RouteCommand | NextCellCommand) -> None:
        """Hand the robot's follower the agent's route (RouteCommand) or next cell (NextCellCommand)."""
        st = self.agents[name]
        if st.failed:
            return
        f = self.followers[name]
        if isinstance(cmd, NextCellCommand):
            self._cbca_hold[name] = cmd.hold
        if isinstance(cmd, RouteCommand):
            st.bundle = [b for b in cmd.tasks if b in self.tasks and b not in self.done_at]
            if st.bundle:
                self.first_bundles.setdefault(name, list(st.bundle))
            xy = [(float(x), float(y)) for x, y in cmd.waypoints]
            if not xy and name in self._cell_driven:
                return  # tasks only: its CBCA brain drives it cell by cell (NextCellCommand)
        elif cmd.hold:  # a move under way is finished: the follower stops at the cell's centre
            self._cell_driven.add(name)
            return
        else:
            self._cell_driven.add(name)
            target = center_of(cmd.cell[0], cmd.cell[1], self.grid.cell_size)
            if self._cell_target.get(name) == target and (f.route is not None or st.paused_route):
                return  # already on its way there
            if not f.done and f.route is not None:
                self.pipelined += 1  # granted on before it stopped: it drives on without a stop
            self._cell_from[name] = self._reported.get(name, self._cell_here(world, name))
            self._cell_target[name] = target
            self._move_t0[name] = world.time_s
            xy = [target]
        if not xy:
            self._brake(world, name)
            st.paused_route = None
        else:
            f.set_route(xy)
            if st.safety:  # the keep-out reflex holds it until the lane is clear, then this route
                st.paused_route, f.route = f.route, None
        if isinstance(cmd, RouteCommand):
            pos = world.pose(name).position
            st.route_xy = [(float(pos[0]), float(pos[1])), *xy]
            self._emit(world.time_s, "path", {"agent": name, "xy": st.route_xy})

    def _lane(self, name: str) -> tuple[float, float]:
        """Keep-out lane: a UGV that CBCA over messages drives brakes only for imminent contact.

        Its agents never let it enter a cell another robot stands in or cut that cell's corner, so
        the in-process lane (1.3 m ahead, 0.6 m across) would veto granted moves past robots in
        neighbouring cells; MissionConfig.contact_distance_m / contact_lane_m have the numbers.
        """
        if name in self._cell_driven:
            return self.cfg.contact_distance_m, self.cfg.contact_lane_m
        return super()._lane(name)

    def on_scan(self, world: World, name: str, scan: Any) -> None:
        """A LiDAR scan of ``name`` (sim.mission_logs.LidarLog): published when its agent runs its policy."""
        if name in self.agent_policies and name in self._alive and not self.agents[name].failed:
            from mission.distributed import keys
            from sim.distributed.scan_feed import scan_message

            payload = encode(scan_message(scan, world.time_s))
            self.plane.transport.publish(keys.lidar(self.plane.keys.run, name), payload)
            self.scans_sent += 1
            self.scan_bytes = max(self.scan_bytes, len(payload))

    def _brake(self, world: World, name: str) -> None:
        f = self.followers[name]
        if self.agents[name].kind == "ugv":
            f.route = None
        else:  # a UAV hovers where it is
            f.set_route([tuple(float(v) for v in world.pose(name).position[:2])])

    def _referee(self, world: World, name: str, pose: Any) -> None:
        """A task is done when a robot comes within its radius while its agent's route visits it.

        The first robot there completes it; another robot reaching a task already done while its
        own route still lists it is a task done twice (``done_twice``): the agents disagreed.
        """
        st, t = self.agents[name], world.time_s
        x, y = float(pose.position[0]), float(pose.position[1])
        for task in list(st.bundle):
            tk = self.tasks[task]
            if math.hypot(x - tk.position[0], y - tk.position[1]) > tk.radius:
                continue
            st.bundle.remove(task)
            if task in self.done_at:
                if self.done_by[task] != name:
                    self.done_twice.append(
                        {"task": task, "agent": name, "first": self.done_by[task], "time_s": t}
                    )
                    self._emit(t, "log", {"level": "error", "text": f"{name} did {task} again"})
                continue
            self.done_at[task], self.done_by[task] = t, name
            st.completed.append(task)
            self._emit(t, "task", {"task": task, "agent": name, "state": "done"})

    def _handle_lost(self, world: World) -> None:
        with self._cv:
            lost = [(n, w) for n, w in self._lost.items() if not self.agents[n].failed]
        for n, wall in lost:
            # from the kill when the world killed it (agents.fail_at_s), else from its last ack
            t_from = self.killed.get(n, self._last_ack_t.get(n, 0.0))
            wall_from = self._kill_wall.get(n, self._last_ack_wall.get(n, wall))
            self.detections[n] = {
                "detected_at_s": round(world.time_s, 3),
                "since": "kill" if n in self.killed else "last ack",
                "last_ack_s": round(self._last_ack_t.get(n, 0.0), 3),
                "detect_delay_sim_s": round(world.time_s - t_from, 3),
                "detect_delay_wall_s": round(max(0.0, wall - wall_from), 4),
            }
            self._fail_robot(world, n, "agent process lost (liveliness token gone)")

    def _lose(self, world: World, name: str, why: str) -> None:
        """A physics failure: the robot brakes; its agent learns it in its next state and withdraws."""
        self._fail_robot(world, name, why)

    # -- the stuck rule (MissionTask's): a UGV without progress fails like a tip-over -----------------
    def _failed_now(self, world: World, name: str, pose: Any, t: float) -> bool:
        """MissionTask's failures (injected, tip-over), then its stuck rule for a UGV."""
        if super()._failed_now(world, name, pose, t):
            return True
        if self.agents[name].kind == "ugv":
            self._check_stuck(world, name, pose)  # a stuck UGV fails through _fail
        return self.agents[name].failed

    def _fail(self, world: World, name: str, why: str) -> None:
        """A stuck UGV: lost like a tip-over (its agent withdraws, the others re-auction)."""
        self._lose(world, name, why)

    def _cbca_held(self, name: str) -> bool:
        return self._cbca_hold.get(name, False)

    def _fail_robot(self, world: World, name: str, why: str) -> None:
        st, t = self.agents[name], world.time_s
        if st.failed:
            return
        st.failure, st.failed_at_s = why, t
        self._brake(world, name)
        st.paused_route = None
        left = list(st.bundle)
        st.bundle.clear()
        self._emit(t, "failure", {"agent": name, "reason": why, "tasks_returned": left})

    def _check_end(self, t: float) -> None:
        left = self._tasks_left(t)
        if not left:
            return
        held = self._held_tasks()
        live = [n for n, st in self.agents.items() if not st.failed]
        if live and any(n in held for n in left):
            self._orphan_since = None
            return
        if self._orphan_since is None:
            self._orphan_since = t
        elif t - self._orphan_since >= self.wcfg.orphan_grace_s or not live:
            self.stop_reason = "unassignable"
            self.mission_time_s = t

    # -- summary -------------------------------------------------------------------------------------
    def summary_extras(self) -> dict[str, Any]:
        """What a distributed run adds to summary.json (docs/distributed.md "summary.json").

        ``messages``: the agents' radio traffic summed (each agent's counts at its last ack);
        ``consensus``: the slowest agent's consensus time and each agent's figures (None when the
        brains report none); ``allocation``: each agent's first non-empty commanded route's tasks
        (the tasks it locked first; None before any).
        """
        totals = {"sent": 0, "received": 0, "lost": 0}
        for counts in self.traffic.values():
            for k in totals:
                totals[k] += int(counts.get(k, 0))
        consensus = None
        if self.consensus:
            times = [float(c["time_s"]) for c in self.consensus.values() if c.get("time_s") is not None]
            consensus = {"time_s": max(times) if times else None, "agents": dict(self.consensus)}
        policy = {"decisions": 0, "overrides": 0}
        for c in self.consensus.values():
            for k in policy:
                policy[k] += int((c.get("policy") or {}).get(k, 0))
        return {
            "policy": {
                "agents": {n: p.name for n, p in self.agent_policies.items()},
                "decisions": policy["decisions"],
                "overrides": policy["overrides"],
                "in_agents": sorted(self.agent_policies),
                "scans_sent": self.scans_sent,
                "scan_bytes": self.scan_bytes,
            },
            "messages": {**totals, "agents": dict(self.traffic)},
            "consensus": consensus,
            "allocation": {n: b for n, b in self.first_bundles.items() if b} if self.first_bundles else None,
            "sync": {
                "sync_s": self.wcfg.sync_s,
                "points": self.sync_points,
                "late_acks": self.late_acks,
                "wait_wall_s": round(self.sync_wait_s, 3),
            },
            "done_twice": list(self.done_twice),
            "same_cell": list(self.same_cell),
            "cell_driven": sorted(self._cell_driven),
            "cell_moves": {
                "moves": len(self.cell_moves),
                "pipelined": self.pipelined,
                "mean_s": round(float(np.mean(self.cell_moves)), 3) if self.cell_moves else None,
                "max_s": round(max(self.cell_moves), 3) if self.cell_moves else None,
            },
            "killed": {n: round(t, 3) for n, t in self.killed.items()},
            "detections": dict(self.detections),
        }


def _vec3(v: Any) -> tuple[float, float, float]:
    """Three floats of a vector (metres, m/s or rad/s)."""
    return float(v[0]), float(v[1]), float(v[2])
