"""CBCA over whole plans: execute every UGV's path tick by tick until done, deadlocked or out of time.

:func:`run_cbca` drives :class:`mission.cbca.CbcaState` from the planned paths and returns the
executed timed paths with what it took (:class:`CbcaResult`); the live runner calls the per-tick
API instead, with the agents' actual cells.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mission.cbca import CbcaEvent, CbcaState
from mission.conflicts import Cell, TimedCell


@dataclass(frozen=True)
class CbcaResult:
    """Executed, conflict-free timed paths and what it took to get them.

    Attributes:
        timed_paths: per agent, ``(row, col, tick)`` from tick 0 to its last move; waits repeat a
            cell
            and the agent stays on its last cell afterwards.
        conflicts: distinct predicted conflicts found in shared windows (pair, kind, tick, cell).
        replans: windowed-A* repairs spliced into a path.
        holds: safety-net waits (no windowed repair existed for an imminent conflict).
        promotions: agents raised to the top priority after ``PATIENCE`` held ticks (aging).
        ticks: ticks executed.
        success: every agent visited its tasks in order and reached its last cell.
        status: ``"ok"``, ``"deadlock"`` or ``"max_ticks"``.
        done: per agent, whether it finished.
        events: every conflict, replan and hold, in order.
        tasks_left: per agent, how many of its milestones (task cells) it had not visited yet.

    """

    timed_paths: tuple[tuple[TimedCell, ...], ...]
    conflicts: int
    replans: int
    holds: int
    promotions: int
    ticks: int
    success: bool
    status: str
    done: tuple[bool, ...]
    events: tuple[CbcaEvent, ...]
    tasks_left: tuple[int, ...]

    @property
    def sum_of_costs(self) -> int:
        """Sum over agents of the tick of their last move (ticks)."""
        return sum(p[-1][2] for p in self.timed_paths)

    @property
    def makespan(self) -> int:
        """The latest last-move tick over the agents (ticks)."""
        return max((p[-1][2] for p in self.timed_paths), default=0)


def run_cbca(
    blocked: np.ndarray,
    paths: Sequence[Sequence[Cell]],
    *,
    danger_radius: int,
    window: int,
    milestones: Sequence[Sequence[Cell]] | None = None,
    max_ticks: int | None = None,
    stall_ticks: int | None = None,
) -> CbcaResult:
    """Execute ``paths`` (per agent, cells from start to last task) under CBCA; return timed paths.

    ``max_ticks`` defaults to ``4 * longest path + 10 * agents * (window + share) + 50``. A run is
    a deadlock (or a livelock of agents stepping back and forth) when for ``stall_ticks`` ticks
    (default ``4 * (window + share) + 10``) no agent got further along its own route than it had
    ever been (:meth:`CbcaState.progress`: planned ticks left). Only ticks in which some unfinished
    agent has another within its danger region count (:attr:`CbcaState.engaged`): any other agent
    just takes the next step of its plan, so a lone agent is never declared deadlocked. Either limit
    ends the run with ``success=False`` and the paths executed so far.
    """
    state = CbcaState(blocked, paths, danger_radius=danger_radius, window=window, milestones=milestones)
    longest = max((len(p) for p in state.plans), default=1)
    if max_ticks is None:
        max_ticks = 4 * longest + 10 * state.n * (state.window + state.share) + 50
    if stall_ticks is None:
        stall_ticks = 4 * (state.window + state.share) + 10
    hist: list[list[TimedCell]] = [[(r, c, 0)] for r, c in state.cells()]
    best = [state.progress(i) for i in range(state.n)]
    stall = 0
    status = "ok"
    while not state.all_done:
        if state.tick >= max_ticks:
            status = "max_ticks"
            break
        if stall >= stall_ticks:
            status = "deadlock"
            break
        nxt = state.step()
        stall += state.engaged
        for i in range(state.n):
            now = state.progress(i)
            if now > best[i]:
                best[i] = now
                stall = 0
        for i, (r, c) in enumerate(nxt):
            hist[i].append((r, c, state.tick))
    if status != "ok":
        state.events.append(
            CbcaEvent(state.tick, status, tuple(i for i in range(state.n) if not state.done(i)))
        )
    timed = []
    for h in hist:
        k = len(h) - 1
        while k > 0 and h[k][:2] == h[k - 1][:2]:
            k -= 1
        timed.append(tuple(h[: k + 1]))
    return CbcaResult(
        timed_paths=tuple(timed),
        conflicts=state.conflicts,
        replans=state.replans,
        holds=state.holds,
        promotions=state.promotions,
        ticks=state.tick,
        success=status == "ok",
        status=status,
        done=tuple(state.done(i) for i in range(state.n)),
        events=tuple(state.events),
        tasks_left=tuple(len(t) for t in state.todo),
    )
