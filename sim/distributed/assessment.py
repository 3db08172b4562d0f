"""Situation assessment in an agent's brain (a distributed run): the in-process rule, on its own robot.

``mps run`` in process assesses every UGV centrally (sim.mission_reauction). In a distributed run
each UGV's brain (sim.distributed.mission_brain) assesses its own route with the same functions
(mission.live: route_gap, deviation_gap, assessment_fires) and, when the rule fires, opens a
re-auction in its asynchronous IACA (mission.distributed.iaca_agent.IacaAgent.reauction)::

    sa = RouteAssessment(name, scenario, legs, policy=False)
    sa.observe(state)                               # every RobotState of its robot
    reason = sa.check(iaca, state, now)             # None, or why it re-opens the auction now

The rule, per RobotState (docs/distributed.md "Situation assessment"):

- **A* UGV**: ``gap = (executed + remaining - estimate) / estimate``; executed = 2-D metres its
  robot drove since it joined the current auction (epoch), remaining = the A* route from its cell
  through its locked tasks not done, estimate = the bid metres of its locked bundle from its bid
  position (IacaAgent.estimate_m). The gap at the moment its locked bundle last changed is the
  one its bid accepted (``gap_at_bid``); the rule fires when the gap exceeds
  ``allocation.sa_threshold`` and has grown past that.
- **Policy or GA UGV**: its distance from its approximate path (the A* route from its cell through
  its locked tasks when they last changed), over its estimate (at least 2 cells / zeta), past the
  threshold.
- As in process, at most ``allocation.max_reruns`` assessment re-auctions in the run (the epoch
  counts them: every agent knows it) and at least ``min_interval_s`` of sim time after the latest
  one was opened. UAVs are not assessed.

The world logs the re-auctions (:func:`merge_reauctions`) from what the agents report in their
acks: summary.json's ``reauctions``, with the in-process record's fields.
"""

from __future__ import annotations

import math
from typing import Any

from mission.grid import center_of
from mission.legs import polyline_m
from mission.live import assessment_fires, deviation_gap, route_gap


class RouteAssessment:
    """One UGV brain's assessment of its own route (module docstring).

    Args:
        name: the agent.
        scenario: the validated scenario (``allocation.sa_threshold``, ``max_reruns``).
        legs: the brain's mission.legs.LegPlanner on its grid (the remaining A* route).
        policy: the UGV is driven by a policy or the GA (the deviation rule).
        min_interval_s: least sim time between two assessment re-auctions (MissionConfig's).
    """

    def __init__(self, name: str, scenario: Any, legs: Any, *, policy: bool, min_interval_s: float) -> None:
        self.name = name
        self.threshold = float(scenario.allocation.sa_threshold)
        self.max_reruns = int(scenario.allocation.max_reruns)
        self.legs = legs
        self.policy = policy
        self.min_interval_s = float(min_interval_s)
        self.executed_m = 0.0
        self.gap_at_bid = 0.0
        self.route_xy: list[tuple[float, float]] = []  # a policy UGV's approximate path, cell centres
        self._route_for: tuple[str, ...] | None = None  # the tasks route_xy goes through
        self.opened: list[dict] = []  # the re-auctions this agent opened
        self._xy: tuple[float, float] | None = None
        self._epoch = 0
        self._locked: tuple[int, ...] | None = None
        self._remaining: tuple[Any, list] | None = None  # ((cell, tasks), route cell centres m)

    def observe(self, state: Any) -> None:
        """Add the 2-D metres its robot drove since the previous state."""
        xy = (float(state.position[0]), float(state.position[1]))
        if self._xy is not None:
            self.executed_m += math.hypot(xy[0] - self._xy[0], xy[1] - self._xy[1])
        self._xy = xy

    def gap(self, iaca: Any, state: Any) -> float:
        """Its gap now (A*: against its estimate; policy: its deviation); 0 without locked work."""
        todo = iaca.route()
        if not todo:
            return 0.0
        estimate = iaca.estimate_m()
        if self.policy:
            names = tuple(t.name for t in todo)
            if names != self._route_for:  # its tasks changed: a new approximate path from here
                self._route_for, self.route_xy = names, self._cells_m(state, todo)[1]
            x, y = float(state.position[0]), float(state.position[1])
            dev = min((math.hypot(px - x, py - y) for px, py in self.route_xy), default=0.0)
            return deviation_gap(dev, estimate, self.legs.grid.cell_size, self.threshold)
        return route_gap(self.executed_m, self._remaining_m(state, todo), estimate)

    def check(self, iaca: Any, state: Any, now: float) -> str | None:
        """The reason to open a re-auction now (the rule fires and one may be opened), else None."""
        if iaca.epoch != self._epoch:  # a new auction: its bid starts the count again
            self._epoch, self.executed_m, self._locked = iaca.epoch, 0.0, None
        if not iaca.route() or not self.threshold > 0:
            return None
        gap = self.gap(iaca, state)
        locked = tuple(iaca.bundle[: iaca.locked])
        if not self.policy and locked != self._locked:  # a new bid: the gap it accepted
            self._locked, self.gap_at_bid = locked, gap
            return None
        fires = assessment_fires(gap, self.threshold, None if self.policy else self.gap_at_bid)
        spaced = iaca.epoch == 0 or now - iaca.epoch_t >= self.min_interval_s - 1e-9
        if not (fires and spaced and iaca.epoch < self.max_reruns):
            return None
        reason = f"assessment: {self.name} gap {gap:.2f} > {self.threshold:g}"
        self.opened.append({"index": iaca.epoch + 1, "time_s": round(now, 3), "reason": reason})
        return reason

    def _cells_m(self, state: Any, todo: list) -> tuple[Any, list[tuple[float, float]]]:
        """The A* route from the robot's cell through ``todo``: (its key, its cell centres in metres).

        The route mission.legs.LegPlanner.route gives (what the brain commands, and in process
        MissionTask's approximate path), cached per cell and tasks.
        """
        cell = (int(state.cell[0]), int(state.cell[1]))
        key = (cell, tuple(t.name for t in todo))
        if self._remaining is None or self._remaining[0] != key:
            grid = self.legs.grid
            goals = [(t.name, grid.cell_of(*t.position)) for t in todo]
            cells, *_ = self.legs.route(cell, goals)
            self._remaining = (key, [center_of(r, c, grid.cell_size) for r, c in cells])
        return self._remaining

    def _remaining_m(self, state: Any, todo: list) -> float:
        """Metres of the A* route from the robot's cell through ``todo``."""
        return polyline_m(self._cells_m(state, todo)[1])


def merge_reauctions(
    reports: dict[str, dict], done_at: dict[str, float], tasks: list[str], budget_s: float
) -> list[dict]:
    """summary.json's ``reauctions`` of a distributed run from the agents' consensus reports.

    ``reports``: agent -> its brain's consensus report (``epochs``: the re-auctions it joined,
    with its bundle and estimate once it agreed; ``opened``: those it opened, with the reason).
    One record per re-auction k, with the in-process fields (``index``, ``time_s``, ``reason``,
    ``bundles``, ``unassigned``, ``estimates_m``, ``budget_s`` = ``budget_s * 2^k``, and
    ``iterations``, ``messages``, ``relinked_comm``, ``wall_s``, which have no meaning without
    rounds: null, null, false, null) plus ``by`` (who opened it) and ``agreed_s`` (when the last
    agent saw agreement in it; null while some have not). ``unassigned``: tasks not done by then
    (by ``time_s`` while not agreed) that no agent's bundle of that re-auction holds.
    """
    out: dict[int, dict] = {}
    for agent in sorted(reports):
        rep = reports[agent]
        for e in rep.get("epochs") or ():
            k = int(e["index"])
            rec = out.setdefault(
                k,
                {
                    "index": k,
                    "time_s": round(float(e["time_s"]), 3),
                    "reason": None,
                    "by": e.get("by"),
                    "bundles": {},
                    "unassigned": [],
                    "estimates_m": {},
                    "budget_s": budget_s * (2.0**k),
                    "iterations": None,
                    "messages": None,
                    "relinked_comm": False,
                    "wall_s": None,
                    "agreed_s": 0.0,
                },
            )
            if e.get("agreed_s") is None or rec["agreed_s"] is None:
                rec["agreed_s"] = None
            else:
                rec["agreed_s"] = round(max(rec["agreed_s"], float(e["agreed_s"])), 3)
            if e.get("bundle") is not None:
                rec["bundles"][agent] = list(e["bundle"])
                rec["estimates_m"][agent] = e.get("estimate_m")
        for o in rep.get("opened") or ():
            opened = out.get(int(o["index"]))
            if opened is not None and (opened["reason"] is None or opened["by"] == agent):
                opened["reason"] = o["reason"]
    records = []
    for k in sorted(out):
        rec = out[k]
        held = {t for b in rec["bundles"].values() for t in b}
        settled = rec["agreed_s"] if rec["agreed_s"] is not None else rec["time_s"]
        open_then = [t for t in tasks if done_at.get(t, float("inf")) > settled]
        rec["unassigned"] = [t for t in open_then if t not in held]
        if rec["reason"] is None:
            rec["reason"] = f"assessment: opened by {rec['by']}"
        records.append(rec)
    return records
