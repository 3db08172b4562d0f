"""Hardware-realistic policy validation (issue 6): every controller on the physics UGV and on the grid.

For each terrain source (a real DEM tile) :func:`validate` draws seeded episodes
(:func:`policies.validation_grid.draw_episodes`: a ``size x size`` crop, start, goal, optional virtual
obstacles) and runs every controller twice on each: on the grid abstraction (exactly what ``mps eval``
measures) and on the physics UGV (MuJoCo, sim.world + sim.follower, LiDAR sensing). A policy that wins
on the grid and fails in physics shows up as a ``grid_only`` failure in the table.

The physics episode (the padded tile, the drive on the one stepping loop, the end conditions and the
physics record) is sim.validation_drive's.

The grid twin
-------------
Every grid record also carries the twin's prediction of the physics verdict
(:func:`policies.validation_grid.twin_verdict` with :attr:`ValidationConfig.robot`, the UGV's measured
limits of mission.robot_limits), and the table puts predicted and physics success side by side. The
``astar`` oracle and the ``ga`` walk plan with the same limits (they keep off cells under the tau
threshold when they can).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from mission.grid import center_of
from mission.robot_limits import RobotLimits
from mission.route_shaping import drivable_route, polyline_cells
from models.errors import InputError
from policies.env import TerrainNavEnv
from policies.policy import AstarPolicy, Policy, load_policy
from policies.validation_grid import (
    CONTROLLERS,
    ROUTE_CONTROLLERS,
    Episode,
    aggregate,
    check_controller,
    crop_slope_p90,
    failure_kind,
    ga_grid_run,
    nav_config,
    policy_grid_run,
    select_episodes,
    twin_verdict,
)
from sim.trials import TrialLimits
from sim.validation_drive import (  # the drive's private names re-exported: the physics env imports them
    _Drive,  # noqa: F401
    _observation,  # noqa: F401
    _sensed_tau8,  # noqa: F401
    drive_policy,
    drive_route,
    physics_terrain,
)
from sim.validation_report import write_validation  # re-exported: mps validate's import


@dataclass(frozen=True)
class ValidationConfig:
    """Settings of one validation run (cells are 1 m; metres, seconds, m/s).

    Attributes:
        size: crop side in cells.
        episodes: episodes per terrain source.
        seed: fixes every episode's layout (start/goal pairs) and the physics noise.
        obstacle_fraction: share of cells under virtual obstacles (known no-go cells, not physical).
        path_planner: approximate-path estimator of the env (``rrtstar`` as training, ``astar``, ``prm``).
        speed_mps: cruise speed of the follower; also the grid's time per metre.
        reach_m: a policy-driven UGV picks its next cell this close to the target cell centre.
        goal_radius_m: the episode succeeds once the robot's centre is this close to the goal cell's
            centre (half a cell: the robot stands in the goal cell), checked every control tick.
        unknown_tau: the tau a policy reads for a neighbour its LiDAR has not sensed (as sim.mission_policy).
        lidar: LiDAR preset (sim.lidar.PRESETS).
        map_cells: side of the UGV's local elevation map, cells.
        pad_cells: physics margin around the crop, cells.
        s_per_cell: sim-time bound per grid step of a policy (its step limit times this), seconds.
        limits: tip-over, stuck and time limits (sim.trials.TrialLimits; ``max_time_s`` bounds route
            controllers, ``speed_mps`` there is ignored in favour of ``speed_mps`` here).
        weights: controller name -> weights file for the learned ones (default: the shipped weights).
        robot: the physics UGV's measured limits the grid twin predicts with (mission.robot_limits).
        route_cells: a policy's look-ahead, cells: it stays this many chosen cells ahead of the robot
            and the follower drives them as one route (1 = the thesis's one cell at a time; 4, the
            default, is what the validation tables of docs/validation.md chose).
        raw_routes: hand the route controllers' grid routes to the follower as they are, instead of
            made drivable (mission.route_shaping.drivable_route: no loops, no staircases).
        max_slope_p90: keep only crops with nine cells in ten under this slope (degrees; gentle ground,
            policies.validation_grid.select_episodes); None keeps every draw.
    """

    size: int = 30
    episodes: int = 10
    seed: int = 0
    obstacle_fraction: float = 0.0
    path_planner: str = "rrtstar"
    speed_mps: float = 1.0
    reach_m: float = 0.45
    goal_radius_m: float = 0.5
    unknown_tau: float = 0.5
    lidar: str = "light"
    map_cells: int = 33
    pad_cells: int = 3
    s_per_cell: float = 4.0
    limits: TrialLimits = field(default_factory=lambda: TrialLimits(stuck_s=10.0, max_time_s=300.0))
    weights: tuple[tuple[str, str], ...] = ()
    robot: RobotLimits = field(default_factory=RobotLimits)
    route_cells: int = 4
    raw_routes: bool = False
    max_slope_p90: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.size, bool) or not isinstance(self.size, int) or self.size < 5:
            raise InputError(f"expected an integer >= 5 cells, got {self.size!r}", field="size")
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int) or self.episodes < 1:
            raise InputError(f"expected an integer >= 1, got {self.episodes!r}", field="episodes")
        for name in ("speed_mps", "reach_m", "goal_radius_m", "s_per_cell"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"expected a positive number, got {v!r}", field=name)
        if not 0.0 <= self.unknown_tau <= 1.0:
            raise InputError(f"expected a tau in [0, 1], got {self.unknown_tau!r}", field="unknown_tau")
        if not 0.0 <= self.obstacle_fraction < 0.6:
            raise InputError(
                f"expected a fraction in [0, 0.6), got {self.obstacle_fraction!r}", field="obstacle_fraction"
            )
        k = self.route_cells
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise InputError(f"expected an integer >= 1 cells, got {self.route_cells!r}", field="route_cells")
        if not isinstance(self.pad_cells, int) or self.pad_cells < 2:
            raise InputError(f"expected an integer >= 2 cells, got {self.pad_cells!r}", field="pad_cells")
        p90 = self.max_slope_p90
        if p90 is not None and not (isinstance(p90, int | float) and 0.0 < p90 <= 90.0):
            raise InputError(f"expected degrees in (0, 90], got {p90!r}", field="max_slope_p90")
        for name, _ in self.weights:
            if name not in ("a2c", "dqn", "q"):
                raise InputError(f"weights are for a2c, dqn or q, not {name!r}", field="weights")


# ------------------------------------------------------------------------------------------------------
# The whole run


def load_controllers(names: list[str], cfg: ValidationConfig) -> dict[str, Policy | None]:
    """Check every controller name and load the policies' weights up front (InputError on a missing one)."""
    weights = dict(cfg.weights)
    out: dict[str, Policy | None] = {}
    for name in names:
        check_controller(name)
        if name in out:
            raise InputError(f"controller {name!r} given twice", field="controller")
        if name == "astar":  # the oracle plans with the robot's limits, the grid twin's
            out[name] = AstarPolicy(limits=cfg.robot)
        else:
            out[name] = None if name == "ga" else load_policy(name, weights.get(name))
    return out


def route_to_drive(
    episode: Episode, grid: dict, controller: str, cfg: ValidationConfig
) -> list[tuple[float, float]]:
    """The route (grid-frame metres, start first) a route controller's grid run hands the follower.

    The grid run's points (A*: its cell centres; GA: its walk, finished on the goal centre), made
    drivable (mission.route_shaping: loops and staircases out, no weaker cell crossed) unless
    ``cfg.raw_routes``.
    """
    pts = grid.get("points_xy") or [center_of(r, c, 1.0) for r, c in grid["cells"]]
    pts = [(float(x), float(y)) for x, y in pts]
    if controller == "ga" and grid["success"]:  # the walk stops within 1 m: finish on the goal
        pts = [*pts, center_of(*episode.layout.goal, 1.0)]
    if cfg.raw_routes:
        return pts
    lay = episode.layout
    return drivable_route(pts, lay.tau, 1.0, blocked=lay.blocked, tau_min=cfg.robot.tau_threshold)


def _source_label(source: str) -> str:
    return Path(source).name if source not in ("procedural", "flat", "builtin", "eval", "train") else source


def validate(
    controllers: list[str],
    sources: list[str],
    config: ValidationConfig | None = None,
    *,
    progress=None,
    workers: int = 1,
    only: frozenset[tuple[str, int, str]] | None = None,
) -> dict:
    """Run every controller on every source's seeded episodes, on the grid and in physics.

    Returns ``{"config", "controllers", "tiles", "rows", "episodes", "wall_s"}``: ``rows`` is
    :func:`policies.validation_grid.aggregate`'s table, ``episodes`` the paired records
    ``{"controller", "tile", "source", "index", "seed", "start", "goal", "grid", "physics"}``.
    ``progress`` is an optional callable ``(done, total, label)``. ``workers`` > 1 runs the drives on
    that many processes (sim.validation_pool; the same records, in the same order); ``only`` (a set of
    ``(source, episode index, controller)``) runs just those drives (a worker's share).
    """
    cfg = config if config is not None else ValidationConfig()
    if not controllers:
        raise InputError("expected at least one controller", field="controller")
    if not sources:
        raise InputError("expected at least one terrain source", field="dem")
    policies = load_controllers(list(controllers), cfg)
    t0 = time.perf_counter()
    draws = {
        s: select_episodes(
            s,
            size=cfg.size,
            seed=cfg.seed,
            episodes=cfg.episodes,
            obstacle_fraction=cfg.obstacle_fraction,
            path_planner=cfg.path_planner,
            max_slope_p90=cfg.max_slope_p90,
        )
        for s in sources
    }
    total = len(sources) * cfg.episodes * len(policies)
    done = 0
    records = []
    if workers != 1 and only is None:  # the same drives on worker processes, records in this loop's order
        from sim.validation_pool import pooled_records

        keys = [(s, ep.index, name) for s, eps in draws.items() for ep in eps for name in policies]
        records = pooled_records(keys, cfg, workers=workers, progress=progress)
        only = frozenset()  # every drive is done: the loop below skips them all
    for source, episodes in draws.items():
        envs: dict[str, TerrainNavEnv] = {}
        for ep in episodes:
            for name, policy in policies.items():
                if only is not None and (source, ep.index, name) not in only:
                    continue
                rng = np.random.default_rng([cfg.seed, ep.index, CONTROLLERS.index(name)])
                if policy is None:
                    grid = ga_grid_run(ep, speed_mps=cfg.speed_mps, limits=cfg.robot)
                else:
                    env = envs.get(policy.variant)
                    if env is None:
                        env = envs[policy.variant] = TerrainNavEnv(
                            nav_config(
                                source,
                                cfg.size,
                                obstacle_fraction=cfg.obstacle_fraction,
                                path_planner=cfg.path_planner,
                                variant=policy.variant,
                            )
                        )
                    grid = policy_grid_run(
                        env,
                        policy,
                        ep,
                        speed_mps=cfg.speed_mps,
                        rng=np.random.default_rng([cfg.seed, ep.index, 99]),
                    )
                if name in ROUTE_CONTROLLERS:
                    pts = route_to_drive(ep, grid, name, cfg)
                    grid["route_xy"] = [[round(x, 3), round(y, 3)] for x, y in pts]
                    # the twin walks the route the robot is given (the same cells, fewer turns)
                    under = polyline_cells(pts, 1.0, ep.layout.tau.shape)
                    walked = {**grid, "cells": [list(c) for c in under]}
                    grid.update(twin_verdict(ep, walked, controller=name, limits=cfg.robot))
                    phys = drive_route(ep, pts, cfg, rng)
                else:
                    assert policy is not None  # only "ga" has no policy, and it drives a route
                    grid.update(twin_verdict(ep, grid, controller=name, limits=cfg.robot))
                    phys = drive_policy(ep, policy, cfg, rng)
                if phys["end"] is not None:
                    phys.update(failure_kind(phys["outcome"], phys["end"], cfg.robot))
                records.append(
                    {
                        "controller": name,
                        "tile": _source_label(source),
                        "source": source,
                        "index": ep.index,
                        "seed": ep.seed,
                        "start": list(ep.layout.start),
                        "goal": list(ep.layout.goal),
                        "shortest_steps": ep.layout.shortest_steps,
                        "slope_p90_deg": round(crop_slope_p90(ep.layout), 2),
                        "grid": grid,
                        "physics": phys,
                    }
                )
                done += 1
                if progress is not None:
                    progress(done, total, f"{name} {_source_label(source)} #{ep.index}")
    cfg_d = asdict(cfg)
    return {
        "config": cfg_d,
        "controllers": list(policies),
        "tiles": [{"tile": _source_label(s), "source": s} for s in sources],
        "rows": aggregate(records),
        "episodes": records,
        "wall_s": time.perf_counter() - t0,
    }


__all__ = [
    "ValidationConfig",
    "drive_policy",
    "drive_route",
    "load_controllers",
    "physics_terrain",
    "validate",
    "write_validation",
]
