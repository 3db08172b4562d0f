"""The controller and UGV-estimator names, as data the mission floor can check without the floors above.

The scenario loader validates ``[[agents]].controller`` and ``allocation.ugv_estimator`` here, and so
does every command that takes such a name. The mission floor never imports ``policies`` or ``sim``:
the implementations live where they belong and are registered there by name, and
``tests/test_registries.py`` checks that the two agree.

* :data:`CONTROLLERS` - what drives a UGV. The learned and baseline policies are
  :data:`policies.policy.POLICIES` (every controller with ``policy=True``); ``ga`` is the GA local
  planner (:mod:`mission.ga`, driven by :class:`sim.ga_driver.GaDriver` in physics and by
  :func:`policies.validation_grid.ga_grid_run` on the grid). The order is part of the contract:
  ``mps validate`` seeds each controller's episode with its index.
* :data:`UGV_ESTIMATORS` - how a UGV bids on a leg in the auction (:class:`mission.plan.UgvEstimator`).
* :data:`PATH_ESTIMATORS` - the approximate-path estimators of one start-goal query
  (:data:`mission.sampling.ESTIMATORS` holds them; named here so a command line can offer them
  without importing the planners).
"""

from __future__ import annotations

from dataclasses import dataclass

from models.errors import PlanningError
from models.registry import Registry


@dataclass(frozen=True)
class ControllerSpec:
    """Facts about one controller.

    Attributes:
        summary: what it does, one line.
        policy: True when it is a :class:`policies.policy.Policy` (picks the next cell).
        route: True when its physics run follows a route planned on the grid (the others decide per
            cell and turn on the spot).
        scenario: True when a scenario's UGV may name it (a physics mission run).
        sensing: True when a mission run needs LiDAR sensing for it (it reads the sensed tau).
        learned: True when it loads trained weights (``mps train`` learns it).
    """

    summary: str
    policy: bool
    route: bool
    scenario: bool
    sensing: bool
    learned: bool


#: The words :func:`_controller` reads, one per boolean field of :class:`ControllerSpec`.
TRAITS = ("policy", "route", "scenario", "sensing", "learned")


def _controller(summary: str, traits: str) -> ControllerSpec:
    """A spec whose flags are the words of ``traits`` (names of :data:`TRAITS`), the others False."""
    words = set(traits.split())
    if not words <= set(TRAITS):
        raise ValueError(f"unknown controller traits {sorted(words - set(TRAITS))}; expected {TRAITS}")
    return ControllerSpec(summary, **{t: t in words for t in TRAITS})


#: Every controller, in the order ``mps validate`` seeds them.
CONTROLLERS: Registry[ControllerSpec] = Registry(
    "controller",
    {
        "astar": _controller("A* on the cost grid (validate: the true-tau oracle)", "policy route scenario"),
        "a2c": _controller("the shipped A2C policy", "policy scenario sensing learned"),
        "dqn": _controller("the shipped DQN policy", "policy scenario sensing learned"),
        "q": _controller("the shipped tabular Q policy", "policy scenario sensing learned"),
        "ga": _controller("the GA local planner's walk (thesis 3.3)", "route scenario sensing"),
        "greedy": _controller("the greedy baseline (best tau toward the subgoal)", "policy"),
        "random": _controller("the uniform random baseline", "policy"),
    },
    field="controller",
)


def scenario_controllers() -> tuple[str, ...]:
    """The controllers a scenario's UGV may name."""
    return CONTROLLERS.names(lambda c: c.scenario)


def route_controllers() -> frozenset[str]:
    """The controllers whose physics run follows a route planned on the grid."""
    return frozenset(CONTROLLERS.names(lambda c: c.route))


def learned_controllers() -> tuple[str, ...]:
    """The controllers ``mps train`` learns (they load trained weights)."""
    return CONTROLLERS.names(lambda c: c.learned)


def sensing_controllers() -> tuple[str, ...]:
    """The scenario controllers that need LiDAR sensing in a mission run."""
    return CONTROLLERS.names(lambda c: c.scenario and c.sensing)


#: What each estimator name means (one line each).
_ESTIMATOR_SUMMARIES = {
    "rrtstar": "OMPL RRT* path length under the time budget (the thesis's approximate path)",
    "prm": "OMPL PRM path length under the time budget",
    "dijkstra": "exact 8-connected grid length (one Dijkstra field per origin)",
    "astar": "exact 8-connected grid A*, centre to centre",
}


def _estimators(kind: str, names: tuple[str, ...]) -> Registry[str]:
    return Registry(kind, {n: _ESTIMATOR_SUMMARIES[n] for n in names}, error=PlanningError)


#: The UGV leg estimators of the auction: name -> one-line summary.
UGV_ESTIMATORS: Registry[str] = _estimators("UGV estimator", ("rrtstar", "prm", "dijkstra"))

#: The path estimators of one start-goal query: name -> one-line summary.
PATH_ESTIMATORS: Registry[str] = _estimators("estimator", ("rrtstar", "prm", "astar"))
