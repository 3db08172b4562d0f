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
  mission.distributed.cbca_agent.CbcaAgent, ticking every mission tick (cell size / the slowest
  UGV's speed, as in process). Its RouteCommand then carries the tasks and no waypoints, and the
  CbcaAgent drives the robot cell by cell (NextCellCommand: move or hold). A new route enters the
  CbcaAgent's plan at the start of its next tick (never inside a tick, whose decision was made on
  the old plan); without tasks its plan is its cell, so a parked UGV is still avoided. UGVs
  driven by a learned policy or the GA are outside this CBCA: their route is the approximate
  path of their onboard local planner (sim.distributed.world_node), and the onboard keep-out
  reflex is all that keeps them apart.
- The agent builds its grid itself from the scenario (mission.plan.load_terrain / build_grid with
  the scenario's seed), as every robot loaded with the same mission file would.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mission.distributed import keys
from mission.distributed.messages import CbcaShare, Message, RobotState, RouteCommand


def scenario_grid(scenario: Any) -> Any:
    """The scenario's grid, built as mission.plan.plan_mission builds it for ``mps run``.

    The terrain from ``default_rng(seed)`` (sim.run_common.scenario_terrain), the grid from the
    plan's second stream of the same seed.
    """
    from mission.plan import build_grid, load_terrain

    terrain = load_terrain(scenario, np.random.default_rng(scenario.seed))
    _, r_grid, *_ = np.random.default_rng(scenario.seed).spawn(5)
    return build_grid(scenario, terrain, r_grid)


def plan_distance(scenario: Any, grid: Any, reauction: int = 0) -> Any:
    """The bid distance of mission.plan.plan_mission's first auction (same estimator, same seed).

    ``reauction`` k > 0: the distance of the k-th re-auction, as in process the estimator budget
    ``estimator_budget_s * 2^k``, its seed drawn from (scenario seed, k).
    """
    from mission.bids import euclidean
    from mission.plan import UgvEstimator

    alloc = scenario.allocation
    r_est = np.random.default_rng(scenario.seed).spawn(5)[3] if not reauction else None
    if r_est is None:
        r_est = np.random.default_rng([scenario.seed, reauction])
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
        self.grid = scenario_grid(sc)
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
        ugvs = [a for a in sc.agents if a.kind == "ugv" and a.controller == "astar"]  # policy UGVs: outside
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
                tick_s=self.grid.cell_size / min(a.speed for a in ugvs),
            )
            self.period_s = self.cbca.period_s
        self.agreements: list[float] = []  # sim s of every agreement this agent saw
        self.state: RobotState | None = None
        self.sent: tuple[str, ...] | None = None
        self.routes = 0

    # -- Brain ----------------------------------------------------------------------------------------
    def subscriptions(self) -> list[str]:
        """The team's IACA (and CBCA) messages and its robot's state."""
        extra = [keys.cbca(self.run, "*")] if self.cbca is not None else []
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
        if todo == self.sent:
            return out
        self.sent = todo
        self.routes += 1
        return [*out, (keys.command(self.run, self.name), self._command(now, todo))]

    def _command(self, now: float, todo: tuple[str, ...]) -> RouteCommand:
        assert self.state is not None
        pts = [self.tasks[n].position for n in todo]
        tasks = todo
        if self.kind == "ugv" and self.cbca is not None:  # CBCA drives it cell by cell
            here = _cell(self.cbca.cell)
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
