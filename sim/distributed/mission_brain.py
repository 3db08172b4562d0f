"""An agent's whole mission brain in a distributed run: asynchronous IACA plus its robot's routes.

A mission.distributed.node.Brain (what sim.distributed.agent_node runs in each agent process)::

    brain = make(name, setup)           # setup: the scenario, the run id (sim.distributed.session)

- **Allocation**: a mission.distributed.iaca_agent.IacaAgent over the scenario's agents and
  tasks with the bids of mission.plan.plan_mission (UAV: straight-line metres; UGV: the
  scenario's ``allocation.ugv_estimator`` on the grid, seeded as the plan seeds it), so with a
  perfect network the agents agree on the in-process allocation.
- **Execution**: on each RobotState of its robot, the tasks the world credited its robot with
  (``RobotState.done``: it came within the task's radius while its route visited it) are reported
  done (``IacaAgent.credit``); whenever the locked, not-done tasks change
  the brain sends its robot a RouteCommand: a UAV flies straight to them, a UGV drives the A*
  cells of mission.legs.LegPlanner.route from its cell (tasks A* cannot reach are dropped from the route).
- **Collision avoidance** (two or more A*-driven UGVs; ``setup["cbca"] = False`` turns it off,
  leaving the onboard keep-out reflex): such a UGV's brain also holds a
  mission.distributed.cbca_agent.CbcaAgent, ticking every half mission tick (cell size / the
  slowest UGV's speed / 2; a move spans several ticks). Its RouteCommand then carries the tasks
  and no waypoints, and the CbcaAgent drives the robot cell by cell (NextCellCommand: move or
  hold). A new route enters the CbcaAgent's plan at the start of its next tick (never inside a
  tick, whose decision was made on the old plan); without tasks its plan is its cell, so a
  parked UGV is still avoided.
- **Policy UGVs** (a learned policy: sim.distributed.onboard_policy): the brain builds the robot's
  local map from the world's LidarScans and runs the policy itself. Its route is the approximate
  path the policy's subgoals lie on (its RouteCommand carries only the tasks); the policy's next
  cell is the robot's horizon in the CbcaAgent (its plan: its cell, then that cell; no milestones),
  so a conflict is repaired by the windowed planner or held as for an A* UGV (sim.mission_policy's
  in-process rule), and the policy is asked again once the robot stands in the cell it committed
  to. Without CBCA (a lone UGV, or ``cbca`` off) the brain sends the policy's cells as
  NextCellCommands itself, each once the robot is within ``policy_reach_m`` of the last. A GA UGV's
  local planner runs here too (its points go as one-point RouteCommands); it stays outside CBCA,
  as in process.
- The agent builds its grid itself from the scenario (mission.plan.load_terrain / build_grid with
  the scenario's seed), as every robot loaded with the same mission file would.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mission.distributed import keys
from mission.distributed.messages import (
    CbcaShare,
    LidarScan,
    Message,
    NextCellCommand,
    RobotState,
    RouteCommand,
)


def scenario_grid(scenario: Any) -> Any:
    """The scenario's grid, built as mission.plan.plan_mission builds it for ``mps run``."""
    return scenario_terrain_grid(scenario)[1]


def scenario_terrain_grid(scenario: Any) -> tuple[Any, Any]:
    """(terrain, grid) of the scenario, as mission.plan.plan_mission builds them for ``mps run``.

    The terrain from ``default_rng(seed)`` (sim.run_common.scenario_terrain), the grid from the
    plan's second stream of the same seed.
    """
    from mission.plan import build_grid, load_terrain

    terrain = load_terrain(scenario, np.random.default_rng(scenario.seed))
    _, r_grid, *_ = np.random.default_rng(scenario.seed).spawn(5)
    return terrain, build_grid(scenario, terrain, r_grid)


def plan_distance(scenario: Any, grid: Any, reauction: int = 0) -> Any:
    """The bid distance of mission.plan.plan_mission's first auction (same estimator, same seed).

    ``reauction`` k > 0: the distance of the k-th re-auction, as in process the estimator budget
    ``estimator_budget_s * 2^k``, its seed drawn from (scenario seed, k).
    """
    from mission.bids import euclidean
    from mission.plan import UgvEstimator

    alloc = scenario.allocation
    if reauction:
        r_est = np.random.default_rng([scenario.seed, reauction])
    else:  # the plan's estimator stream
        r_est = np.random.default_rng(scenario.seed).spawn(5)[3]
    budget = alloc.estimator_budget_s * (2.0**reauction)
    ugv = UgvEstimator(grid, alloc.ugv_estimator, budget_s=budget, seed=int(r_est.integers(2**31 - 2)))

    def distance(agent: Any, from_xy: tuple[float, float], task: Any) -> float:
        return euclidean(agent, from_xy, task) if agent.kind == "uav" else ugv(agent, from_xy, task)

    return distance


class MissionBrain:
    """IACA consensus plus route commands for one robot (module docstring)."""

    def __init__(self, name: str, setup: dict[str, Any]) -> None:
        from mission.distributed.iaca_agent import IacaAgent
        from mission.legs import LegPlanner
        from mission.plan import bid_agents, bid_tasks

        sc = setup["scenario"]
        self.name = name
        self.run = setup["run"]
        terrain, self.grid = scenario_terrain_grid(sc)
        self.legs = LegPlanner(self.grid)
        team = bid_agents(sc)
        me = next(a for a in team if a.name == name)
        self.kind = me.kind
        self.tasks = {t.name: t for t in sc.tasks}
        self.iaca = IacaAgent(
            me,
            team,
            bid_tasks(sc),
            plan_distance(sc, self.grid),
            discount=sc.allocation.discount,
            run=self.run,
            reopen=self._reopen,
        )
        self.scenario = sc
        self.sa = _assessment(name, sc, self.legs) if self.kind == "ugv" else None
        self.period_s = self.iaca.period_s
        self._heartbeat_due = 0.0
        self.cbca: Any = None
        self._pending: tuple[list, list] | None = None  # (cells, milestone cells) for the next CBCA tick
        from sim.distributed.onboard_policy import OnboardPolicy, onboard_controllers

        onboard = onboard_controllers(sc)
        self.onboard: OnboardPolicy | None = None
        if name in onboard:
            self.onboard = OnboardPolicy(name, sc, self.grid, terrain.cell_size, setup.get("onboard"))
        self._target: tuple[float, float] | None = None  # the last cell centre / GA point sent without CBCA
        self._route_tasks: tuple[str, ...] = ()  # the tasks on the policy's approximate path
        in_cbca = {n for n, c in onboard.items() if c != "ga"}  # the GA steers to points: outside CBCA
        ugvs = [a for a in sc.agents if a.kind == "ugv" and (a.controller == "astar" or a.name in in_cbca)]
        if setup.get("cbca", True) and name in {a.name for a in ugvs} and len(ugvs) >= 2:
            from mission.distributed.cbca_agent import CbcaAgent

            names = [a.name for a in ugvs]
            starts = [self.grid.cell_of(*a.start) for a in ugvs]
            i = names.index(name)
            self.cbca = CbcaAgent(
                i,
                names,
                self.grid.blocked,
                [starts[i]],
                starts,
                danger_radius=sc.avoidance.danger_radius,
                window=sc.avoidance.window,
                run=self.run,
                # half a cell's time at speed: a move spans ticks (CbcaAgent.committed), and a
                # shorter tick decides the next cell sooner after the robot arrives
                tick_s=self.grid.cell_size / min(a.speed for a in ugvs) / 2,
            )
            self.period_s = self.cbca.period_s
            if self.onboard is not None:
                self.cbca.todo = []  # no milestones: the policy finds its tasks
        self.agreements: list[float] = []  # sim s of every agreement this agent saw
        self.state: RobotState | None = None
        self.sent: tuple[str, ...] | None = None
        self.routes = 0

    # -- Brain ----------------------------------------------------------------------------------------
    def subscriptions(self) -> list[str]:
        """The team's IACA (and CBCA) messages and its robot's state."""
        extra = [keys.cbca(self.run, "*")] if self.cbca is not None else []
        if self.onboard is not None:
            extra.append(keys.lidar(self.run, self.name))
        return [*self.iaca.subscriptions(), *extra, keys.robot_state(self.run, self.name)]

    def start(self, now: float) -> list:
        """First claims."""
        self._heartbeat_due = now + self.iaca.period_s
        return self.iaca.start(now)

    def on_message(self, msg: Message, now: float) -> list:
        """Its robot's state: completions and routes (and CBCA's cell); IACA and CBCA messages."""
        if isinstance(msg, RobotState):
            self.state = msg
            if self.cbca is not None:
                self.cbca.on_message(msg, now)
            return self._execute(now) + self._assess(now)
        if isinstance(msg, CbcaShare):
            return self.cbca.on_message(msg, now) if self.cbca is not None else []
        if isinstance(msg, LidarScan):
            if self.onboard is not None and msg.robot == self.name:
                self.onboard.on_scan(msg)
            return []
        return self.iaca.on_message(msg, now) + self._execute(now)

    def on_peer(self, name: str, alive: bool, now: float) -> list:
        """A peer's token came or went (IACA re-auctions a lost one's tasks; CBCA parks it)."""
        out = self.iaca.on_peer(name, alive, now)
        if self.cbca is not None:
            out += self.cbca.on_peer(name, alive, now)
        return out + self._execute(now)

    def wake(self, now: float) -> list:
        """IACA's heartbeat (every ``heartbeat_s``) and CBCA's sub-ticks."""
        out: list = []
        if now + 1e-9 >= self._heartbeat_due:
            self._heartbeat_due = now + self.iaca.period_s
            out += self.iaca.wake(now)
        if self.cbca is not None:
            from mission.distributed.cbca_agent import SUBTICKS

            k = round(now / self.cbca.period_s) // SUBTICKS
            if self._pending is not None and k > self.cbca.tick:  # a new route, at a tick's start
                cells, todo = self._pending
                self._pending = None
                self.cbca.plan, self.cbca.todo = list(cells), list(todo)
                self.cbca._pop_milestones()
            if self.onboard is not None and k > self.cbca.tick:
                self._policy_horizon()
            out += self.cbca.wake(now)
        return out + self._execute(now)

    def consensus_report(self) -> dict[str, Any]:
        """For summary.json: when this agent first saw agreement (``time_s``), every agreement, its claims."""
        return {
            "time_s": self.agreements[0] if self.agreements else None,
            "agreements_s": list(self.agreements),
            "version": self.iaca.version,
            "locked": self.iaca.locked,
            "epochs": list(self.iaca.epochs),  # the re-auctions it joined (sim.distributed.assessment)
            "opened": list(self.sa.opened) if self.sa is not None else [],
            "bundle": list(self.iaca.bundle_names()),
            "routes": self.routes,
            "cbca_holds": self.cbca.holds if self.cbca is not None else None,
            **({"policy": self.onboard.report()} if self.onboard is not None else {}),
        }

    # -- situation assessment (sim.distributed.assessment) ----------------------------------------
    def _assess(self, now: float) -> list:
        """Its robot's gap (the in-process rule); when it fires, open a re-auction in IACA."""
        st = self.state
        if self.sa is None or st is None or st.braking:
            return []
        self.sa.observe(st)
        if self.sa.check(self.iaca, st, now) is None:
            return []
        return self.iaca.reauction(now) + self._execute(now)

    def _reopen(self, epoch: int) -> tuple[tuple[float, float], Any]:
        """Its bid position in re-auction ``epoch`` (a UGV: its cell's centre) and that auction's distance."""
        st = self.state
        if st is None:
            xy = self.iaca.me.position
        elif self.kind == "ugv":
            from mission.grid import center_of

            xy = center_of(int(st.cell[0]), int(st.cell[1]), self.grid.cell_size)
        else:
            xy = (float(st.position[0]), float(st.position[1]))
        return xy, plan_distance(self.scenario, self.grid, reauction=epoch)

    # -- execution ------------------------------------------------------------------------------------
    def _execute(self, now: float) -> list:
        agreed = self.iaca.agreed_at
        if agreed is not None and (not self.agreements or self.agreements[-1] != agreed):
            self.agreements.append(agreed)
        st = self.state
        if st is None or st.braking:
            return []
        out: list = []
        for name in st.done:  # what the world credited its robot with: done, whatever it holds now
            out += self.iaca.credit(self.tasks[name].id, now)
        todo = tuple(t.name for t in self.iaca.route())
        if todo != self.sent:
            self.sent = todo
            self.routes += 1
            out.append((keys.command(self.run, self.name), self._command(now, todo)))
        elif self.onboard is not None and self.cbca is None:
            out += self._policy_step(now)
        return out

    # -- a policy UGV (sim.distributed.onboard_policy) --------------------------------------------------
    def _policy_route(self, here: tuple[int, int], todo: tuple[str, ...]) -> tuple[str, ...]:
        """Give the onboard policy its approximate path from ``here`` through ``todo``; the tasks on it."""
        assert self.onboard is not None
        goals = [(n, self.grid.cell_of(*self.tasks[n].position)) for n in todo]
        cells, reached, _dropped, _ = self.legs.route(here, goals) if goals else ([here], [], [], None)
        self.onboard.set_route(cells, [(g, self.tasks[n].position) for n, g in goals if n in reached])
        self._target = None
        self._route_tasks = tuple(reached)
        return self._route_tasks

    def _policy_horizon(self) -> None:
        """At a CBCA tick's start: the policy's next cell becomes the robot's plan once it stands in the last.

        While the plan still holds cells (a committed cell not reached, or a windowed repair being
        driven to it) the policy is not asked; a new route makes it decide anew from the robot's cell.
        """
        cb, ob = self.cbca, self.onboard
        assert cb is not None and ob is not None
        cell = _cell(cb.anchor)  # where it stands, or the cell it is moving into (committed)
        if not ob.tasks:
            cb.plan, cb.todo = [cell], []
            return
        if ob.fresh or (len(cb.plan) == 1 and cb.plan[0] == cell):
            nxt = ob.decide(cell)
            moves = nxt is not None and max(abs(nxt[0] - cell[0]), abs(nxt[1] - cell[1])) == 1
            cb.plan, cb.todo = ([cell, nxt] if moves else [cell]), []

    def _policy_step(self, now: float) -> list:
        """Without CBCA: the policy's next cell, or the GA's next point, once the robot reached the last.

        A cell goes as a NextCellCommand, a GA point as a one-point RouteCommand with the route's
        tasks; "reached" is within ``policy_reach_m`` (as in process).
        """
        from mission.grid import center_of

        ob, st = self.onboard, self.state
        assert ob is not None and st is not None
        if not ob.tasks:
            return []
        if not ob.fresh and self._target is not None and not ob.reached(st.position, self._target):
            return []
        # the world reports the cell being left until the robot is within arrive_m of the next centre;
        # once within policy_reach_m of its target the robot is deciding from that target's cell
        here = self.grid.cell_of(*self._target) if self._target is not None else st.cell
        cell, key = _cell(here), keys.command(self.run, self.name)
        if ob.is_ga:
            pt = ob.point(cell, (float(st.position[0]), float(st.position[1])))
            if pt is None:
                return []
            self._target = (float(pt[0]), float(pt[1]))
            cmd = RouteCommand(
                t=now, sender=self.name, robot=self.name, waypoints=(self._target,), tasks=self._route_tasks
            )
            return [(key, cmd)]
        nxt = ob.decide(cell)
        if nxt is None:
            return []
        self._target = center_of(nxt[0], nxt[1], self.grid.cell_size)
        return [(key, NextCellCommand(t=now, sender=self.name, robot=self.name, tick=ob.decisions, cell=nxt))]

    def _command(self, now: float, todo: tuple[str, ...]) -> RouteCommand:
        assert self.state is not None
        pts = [self.tasks[n].position for n in todo]
        tasks = todo
        if self.onboard is not None:  # its policy drives it cell by cell (with or without CBCA)
            here = _cell(self.cbca.cell if self.cbca is not None else self.state.cell)
            planned = self._policy_route(here, todo)
            return RouteCommand(t=now, sender=self.name, robot=self.name, waypoints=(), tasks=planned)
        if self.kind == "ugv" and self.cbca is not None:  # CBCA drives it cell by cell
            here = self.cbca.anchor  # where it stands, or the cell it is moving into
            goals = [(n, self.grid.cell_of(*self.tasks[n].position)) for n in todo]
            cells, reached, _dropped, _ = self.legs.route(here, goals)
            self._pending = (cells, [g for n, g in goals if n in reached])
            return RouteCommand(t=now, sender=self.name, robot=self.name, waypoints=(), tasks=tuple(reached))
        if self.kind == "ugv" and todo:
            from mission.grid import center_of

            goals = [(n, self.grid.cell_of(*self.tasks[n].position)) for n in todo]
            cells, reached, _dropped, _ = self.legs.route(_cell(self.state.cell), goals)
            pts = [center_of(r, c, self.grid.cell_size) for r, c in cells[1:]]
            tasks = tuple(reached)
            if tasks and not pts:  # already in the task's cell
                pts = [self.tasks[tasks[-1]].position]
        waypoints = tuple((float(px), float(py)) for px, py in pts)
        return RouteCommand(t=now, sender=self.name, robot=self.name, waypoints=waypoints, tasks=tasks)


def _cell(rc: Any) -> tuple[int, int]:
    """A (row, col) cell as a tuple of two ints."""
    return int(rc[0]), int(rc[1])


def _assessment(name: str, scenario: Any, legs: Any) -> Any:
    """A UGV brain's sim.distributed.assessment.RouteAssessment (policy rule unless A*-driven)."""
    from sim.distributed.assessment import RouteAssessment
    from sim.mission_state import MissionConfig

    agent = next(a for a in scenario.agents if a.name == name)
    return RouteAssessment(
        name,
        scenario,
        legs,
        policy=agent.controller != "astar",
        min_interval_s=MissionConfig().sa_min_interval_s,
    )


def make(name: str, setup: dict[str, Any]) -> MissionBrain:
    """Factory named by ``setup["brain"] = "sim.distributed.mission_brain:make"``."""
    return MissionBrain(name, setup)
