"""The optimum of IACA's bid model (eqs. 2.4-2.9) on tiny instances: exhaustive search and a MILP.

The model: choose for every agent an ordered bundle (at most ``bundle_limit`` tasks of kinds it may
take, each task in at most one bundle) maximising the sum over agents of eq. 2.9 along each bundle
(:func:`mission.bids.bundle_score`). Unlike the auction, the optimum may reorder a bundle, so every
feasible allocation IACA returns scores at most the optimum.

* :func:`optimum_exhaustive` enumerates every assignment of tasks to agents (or to nobody) and, per
  agent, every order of its tasks.
* :func:`optimum_milp` is the set-packing formulation solved by ``scipy.optimize.milp`` (HiGHS):
  one binary per (agent, feasible task set) whose value is the best order of that set; each agent
  takes at most one set, each task lies in at most one chosen set.

Both are exponential in the number of tasks and meant for <= 4 agents x <= 6 tasks (checked, with
generous limits).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import LinearConstraint, milp

from mission.bids import (
    BidAgent,
    BidTask,
    DistanceFn,
    bundle_score,
    can_take,
    check_discount,
    check_team,
    speeds_differ,
)
from models.errors import InputError, PlanningError

MAX_AGENTS = 6
MAX_TASKS = 8


@dataclass(frozen=True)
class Optimum:
    """The best allocation found: bundles in execution order, its eq. 2.4 score and the method."""

    bundles: dict[str, tuple[str, ...]]
    score: float
    method: str


def _check_size(agents: Sequence[BidAgent], tasks: Sequence[BidTask]) -> None:
    if len(agents) > MAX_AGENTS or len(tasks) > MAX_TASKS:
        raise InputError(
            f"{len(agents)} agents x {len(tasks)} tasks is too large for the exact optimum; "
            f"expected <= {MAX_AGENTS} agents and <= {MAX_TASKS} tasks",
            field="optimum",
        )


class _SetValues:
    """Best order and score of every task set per agent, memoised (permutations of the set)."""

    def __init__(self, agents, tasks, distance, discount, per_second) -> None:
        self.agents, self.tasks = agents, tasks
        self.distance, self.discount, self.per_second = distance, discount, per_second
        self._memo: dict[tuple[int, tuple[int, ...]], tuple[float, tuple[int, ...]]] = {}

    def best(self, p: int, subset: tuple[int, ...]) -> tuple[float, tuple[int, ...]]:
        key = (p, subset)
        if key not in self._memo:
            agent = self.agents[p]
            best = (-math.inf, subset)
            for order in itertools.permutations(subset):
                s = bundle_score(
                    agent,
                    [self.tasks[j] for j in order],
                    self.distance,
                    self.discount,
                    per_second=self.per_second,
                )
                if s > best[0]:
                    best = (s, order)
            self._memo[key] = best
        return self._memo[key]


def _prepare(agents, tasks, discount, per_second):
    agents, tasks = list(agents), sorted(tasks, key=lambda t: t.id)
    check_team(agents, tasks)
    check_discount(discount)
    _check_size(agents, tasks)
    return agents, tasks, (speeds_differ(agents) if per_second is None else per_second)


def _named(agents, tasks, orders: dict[int, tuple[int, ...]]) -> dict[str, tuple[str, ...]]:
    return {a.name: tuple(tasks[j].name for j in orders.get(p, ())) for p, a in enumerate(agents)}


def optimum(
    agents: Sequence[BidAgent],
    tasks: Sequence[BidTask],
    distance: DistanceFn,
    *,
    discount: float,
    per_second: bool | None = None,
    method: str = "milp",
) -> Optimum:
    """The exact optimum of an allocation instance by ``method``: ``milp`` or ``exhaustive``.

    ``exhaustive`` enumerates every task -> agent-or-nobody map and every bundle order; ``milp`` solves
    the set-packing MILP over (agent, task set) columns with HiGHS. Both score bundles with the best
    order (:class:`_SetValues`), so they agree wherever both finish.
    """
    solvers = {"exhaustive": _exhaustive, "milp": _milp}
    if method not in solvers:
        raise InputError(
            f"unknown optimum method {method!r}; expected one of {sorted(solvers)}", field="method"
        )
    agents, tasks, per_second = _prepare(agents, tasks, discount, per_second)
    return solvers[method](agents, tasks, _SetValues(agents, tasks, distance, discount, per_second))


def optimum_exhaustive(
    agents, tasks, distance, *, discount: float, per_second: bool | None = None
) -> Optimum:
    """Exact optimum by enumerating every task -> agent-or-nobody map and every bundle order."""
    return optimum(agents, tasks, distance, discount=discount, per_second=per_second, method="exhaustive")


def optimum_milp(agents, tasks, distance, *, discount: float, per_second: bool | None = None) -> Optimum:
    """Exact optimum as a set-packing MILP over (agent, task set) columns, solved by HiGHS."""
    return optimum(agents, tasks, distance, discount=discount, per_second=per_second, method="milp")


def _exhaustive(agents: Sequence[BidAgent], tasks: Sequence[BidTask], values: _SetValues) -> Optimum:
    choices = [[-1] + [p for p, a in enumerate(agents) if can_take(a, t)] for t in tasks]
    best_score, best_orders = 0.0, {}
    for assign in itertools.product(*choices):
        sets: dict[int, list[int]] = {}
        for j, p in enumerate(assign):
            if p >= 0:
                sets.setdefault(p, []).append(j)
        if any(len(s) > agents[p].bundle_limit for p, s in sets.items()):
            continue
        total, orders = 0.0, {}
        for p, s in sets.items():
            v, order = values.best(p, tuple(s))
            total += v
            orders[p] = order
        if total > best_score:
            best_score, best_orders = total, orders
    return Optimum(_named(agents, tasks, best_orders), float(best_score), "exhaustive")


def _milp(agents: Sequence[BidAgent], tasks: Sequence[BidTask], values: _SetValues) -> Optimum:
    columns: list[tuple[int, tuple[int, ...], float, tuple[int, ...]]] = []
    for p, a in enumerate(agents):
        takeable = [j for j, t in enumerate(tasks) if can_take(a, t)]
        for size in range(1, min(a.bundle_limit, len(takeable)) + 1):
            for subset in itertools.combinations(takeable, size):
                v, order = values.best(p, subset)
                if v > -math.inf:
                    columns.append((p, subset, v, order))
    if not columns:
        return Optimum(_named(agents, tasks, {}), 0.0, "milp")
    a_mat = np.zeros((len(agents) + len(tasks), len(columns)))
    for c, (p, subset, _, _) in enumerate(columns):
        a_mat[p, c] = 1.0
        for j in subset:
            a_mat[len(agents) + j, c] = 1.0
    cost = -np.array([col[2] for col in columns])
    res = milp(
        cost,
        constraints=LinearConstraint(a_mat, -np.inf, 1.0),
        integrality=np.ones(len(columns)),
        bounds=(0, 1),
        options={"mip_rel_gap": 1e-12},
    )
    if res.status != 0 or res.x is None:
        raise PlanningError(f"scipy.optimize.milp failed on the allocation MILP: {res.message}")
    chosen = [columns[c] for c in np.flatnonzero(res.x > 0.5)]
    orders = {p: order for p, _, _, order in chosen}
    score = float(sum(v for _, _, v, _ in chosen))
    return Optimum(_named(agents, tasks, orders), score, "milp")
