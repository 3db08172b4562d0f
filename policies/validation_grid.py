"""The grid side of ``mps validate``: seeded episodes, each controller's run on the grid, the table.

Pure (no mujoco): the physics side (sim/validation.py) drives the same episodes on the physics UGV and
puts both records side by side. An *episode* is one layout of :class:`policies.env.TerrainNavEnv`
drawn with ``reset(seed=episode_seed)`` on a terrain source; the env's draws depend on that seed only,
so every controller (and the physics run) meets exactly the same crop, obstacles, start and goal, and
the same approximate path (its planner seeds come from the same reset).

Controllers (:data:`CONTROLLERS`): every policy of :data:`policies.policy.POLICIES` (``astar`` is the
oracle on the true tau-weighted 4-connected grid, ``a2c``/``dqn``/``q`` the learned ones, ``greedy``
and ``random`` the baselines) plus ``ga``, the GA local planner's multi-step :func:`mission.ga_walk.walk`
(thesis 3.3) over the crop's heights with an exact A* path estimator.

A grid record (:func:`policy_grid_run`, :func:`ga_grid_run`, JSON-ready): ``success`` (perfect
motion: the goal reached on the grid), ``steps`` (decisions; bumps count), ``moves`` (steps that
changed cell), ``path_m``, ``time_s`` (path length at the nominal speed: the grid's mission tick is
one cell at that speed), ``mean_tau`` (true tau of the entered cells), ``cells`` (visited cells,
start first), for ``ga`` ``points_xy`` (its steps, metres), and the **twin's prediction** of the
physics verdict (:func:`twin_verdict`): ``predicted_success`` and ``predicted_failure`` (None, or the
first move the robot cannot make under :class:`mission.robot_limits.RobotLimits`: ``rule``, ``cell``,
``index``, ``value``, ``limit``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from mission.features import slope_map_deg
from mission.ga_walk import WalkConfig, astar_planner, walk
from mission.grid import cell_of, center_of
from mission.names import CONTROLLERS as CONTROLLER_REGISTRY
from mission.names import route_controllers
from mission.robot_limits import RobotLimits, first_violation
from models.errors import InputError
from policies.env import Layout, NavConfig, TerrainNavEnv
from policies.evaluate import run_episode
from policies.policy import POLICIES, Policy

#: Every controller name ``mps validate`` accepts, in the order that seeds their episodes.
CONTROLLERS: tuple[str, ...] = CONTROLLER_REGISTRY.names()

#: Controllers whose physics run follows a route planned on the grid (the others decide per cell).
ROUTE_CONTROLLERS: frozenset[str] = route_controllers()


def check_controller(name: str) -> str:
    """``name`` if it is a controller (InputError listing the valid ones otherwise)."""
    if CONTROLLER_REGISTRY.get(name).policy:
        POLICIES.check(name)
    return name


@dataclass(frozen=True)
class Episode:
    """One seeded episode of a terrain source.

    Attributes:
        source: the terrain source (a DEM path or a named source of :mod:`policies.tiles`).
        index: position in the source's episode list.
        seed: the env's reset seed that draws this layout.
        layout: crop, obstacles, start and goal (cells ``(row, col)``, 1 m cells, row 0 south).
    """

    source: str
    index: int
    seed: int
    layout: Layout


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """The per-episode reset seeds of a run: drawn from ``default_rng(seed)``, so a seed fixes them all."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise InputError(f"expected an integer >= 1, got {episodes!r}", field="episodes")
    return [int(s) for s in np.random.default_rng(seed).integers(0, 2**31 - 1, size=episodes)]


def nav_config(
    source: str, size: int, *, obstacle_fraction: float, path_planner: str, variant: str = "thesis"
) -> NavConfig:
    """The env settings every validation run uses for ``source`` (one place, so grid and physics agree)."""
    return NavConfig(
        size=size,
        source=source,
        variant=variant,
        obstacle_fraction=obstacle_fraction,
        path_planner=path_planner,
        procedural_fraction=0.0,
    )


def draw_episodes(
    source: str, *, size: int, seeds: list[int], obstacle_fraction: float = 0.0, path_planner: str = "rrtstar"
) -> list[Episode]:
    """The layouts of ``seeds`` on ``source`` (same arguments -> the same start/goal pairs)."""
    env = TerrainNavEnv(
        nav_config(source, size, obstacle_fraction=obstacle_fraction, path_planner=path_planner)
    )
    out = []
    for i, s in enumerate(seeds):
        env.reset(seed=s)
        out.append(Episode(source, i, int(s), env.active_layout))
    return out


#: Seeds tried per wanted episode when a crop filter is on (fewer qualifying crops: InputError).
FILTER_DRAWS_PER_EPISODE = 50


def crop_slope_p90(layout: Layout, cell_size: float = 1.0) -> float:
    """90th percentile (degrees) of the crop's per-cell slope feature: nine cells in ten are below it."""
    return float(np.percentile(slope_map_deg(layout.height, cell_size), 90))


def select_episodes(
    source: str,
    *,
    size: int,
    seed: int,
    episodes: int,
    obstacle_fraction: float = 0.0,
    path_planner: str = "rrtstar",
    max_slope_p90: float | None = None,
) -> list[Episode]:
    """The run's ``episodes`` episodes of ``source``: the first draws of :func:`episode_seeds`.

    With ``max_slope_p90`` (degrees) only crops whose :func:`crop_slope_p90` is below it are kept
    (gentle ground: nine cells in ten under that slope), taken in draw order from the same seed
    sequence, so an episode kept has the index, seed and layout it has without the filter. InputError
    when fewer than ``episodes`` of ``episodes * FILTER_DRAWS_PER_EPISODE`` draws qualify.
    """
    if max_slope_p90 is None:
        seeds = episode_seeds(seed, episodes)
        return draw_episodes(
            source, size=size, seeds=seeds, obstacle_fraction=obstacle_fraction, path_planner=path_planner
        )
    if not (isinstance(max_slope_p90, int | float) and 0.0 < max_slope_p90 <= 90.0):
        raise InputError(f"expected degrees in (0, 90], got {max_slope_p90!r}", field="max_slope_p90")
    env = TerrainNavEnv(
        nav_config(source, size, obstacle_fraction=obstacle_fraction, path_planner=path_planner)
    )
    tries = episode_seeds(seed, episodes * FILTER_DRAWS_PER_EPISODE)
    out: list[Episode] = []
    for i, s in enumerate(tries):
        env.reset(seed=s)
        if crop_slope_p90(env.active_layout) < max_slope_p90:
            out.append(Episode(source, i, int(s), env.active_layout))
            if len(out) == episodes:
                return out
    raise InputError(
        f"{source}: only {len(out)} of {len(tries)} {size} x {size} crops have nine cells in ten under "
        f"{max_slope_p90:g} deg; expected {episodes}",
        field="max_slope_p90",
    )


def _mean_tau(tau: np.ndarray, cells: list[tuple[int, int]]) -> float | None:
    if len(cells) < 2:
        return None
    return float(np.mean([tau[r, c] for r, c in cells[1:]]))


def _dedupe(cells) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for c in cells:
        c = (int(c[0]), int(c[1]))
        if not out or out[-1] != c:
            out.append(c)
    return out


def twin_verdict(
    episode: Episode, record: dict, *, controller: str, limits: RobotLimits, cell_size: float = 1.0
) -> dict:
    """The grid twin's prediction of the physics verdict for a grid ``record`` of ``controller``.

    The grid path is walked with the robot's limits (mission.robot_limits.first_violation): the
    episode is predicted to succeed when the grid run reached the goal and no move along it breaks a
    limit. Per-cell drivers (every controller but :data:`ROUTE_CONTROLLERS`) turn on the spot at
    their turns, so the pivot rule applies to them. Returns ``{"predicted_success",
    "predicted_failure"}``.
    """
    lay = episode.layout
    cells = [tuple(c) for c in record["cells"]]
    v = first_violation(
        cells,
        lay.height,
        lay.tau,
        slope_map_deg(lay.height, cell_size),
        cell_size,
        limits,
        pivots=controller not in ROUTE_CONTROLLERS,
    )
    if v is not None:
        failure = {
            "rule": v.rule,
            "cell": list(v.cell),
            "index": int(v.index),
            "value": round(float(v.value), 4),
            "limit": float(v.limit),
        }
    elif not record["success"]:
        failure = {
            "rule": "grid",
            "cell": list(cells[-1]),
            "index": len(cells) - 1,
            "value": None,
            "limit": None,
        }  # the controller did not reach the goal on the grid at all
    else:
        failure = None
    return {"predicted_success": failure is None, "predicted_failure": failure}


def failure_kind(outcome: str, end: dict, limits: RobotLimits) -> dict:
    """Name a physics failure from its end context (sim.validation's ``end``) and judge it by ``limits``.

    The kind is ``<outcome>:<manoeuvre>``: ``pivot`` when the robot's heading was ``pivot_turn_deg`` or
    more off its target (it was turning on the spot), else ``climb`` / ``descent`` by the grade towards
    the target, else ``drive``. ``within_limits`` is True when the limits say the robot can do that
    manoeuvre there (tau of its cell at or above the threshold, and the cell's slope, or the grade,
    within the pivot, climb or descent limit): a failure the robot's measured matrix says a Jackal
    would not have.
    """
    err, grade = end.get("heading_error_deg"), end.get("grade_deg")
    ok = end["tau"] >= limits.tau_threshold
    if err is not None and err >= limits.pivot_turn_deg:
        move, ok = "pivot", ok and end["slope_deg"] <= limits.max_pivot_slope_deg
    elif grade is not None and grade > 0:
        move, ok = "climb", ok and grade <= limits.max_climb_deg
    elif grade is not None and grade < 0:
        move, ok = "descent", ok and -grade <= limits.max_descent_deg
    else:
        move = "drive"
    return {"failure_kind": f"{outcome}:{move}", "within_limits": bool(ok)}


def policy_grid_run(
    env: TerrainNavEnv,
    policy: Policy,
    episode: Episode,
    *,
    speed_mps: float,
    rng: np.random.Generator | None = None,
) -> dict:
    """Run ``policy`` on the grid for ``episode`` (``env`` built with :func:`nav_config`).

    Policies act deterministically; ``rng`` feeds the ones that are random by nature (``random``).
    """
    rec = run_episode(env, policy, deterministic=True, rng=rng, seed=episode.seed)
    if tuple(rec["start"]) != episode.layout.start or tuple(rec["goal"]) != episode.layout.goal:
        raise InputError(
            f"env drew {rec['start']}->{rec['goal']} for seed {episode.seed}, expected "
            f"{episode.layout.start}->{episode.layout.goal}",
            field="episode",
        )
    cells = [tuple(c) for c in rec["path"]]
    moves = sum(1 for a, b in itertools.pairwise(cells) if a != b)
    cell = env.cell_size
    return {
        "success": bool(rec["success"]),
        "steps": int(rec["steps"]),
        "moves": int(moves),
        "bumps": int(rec["hits"]),
        "path_m": moves * cell,
        "time_s": moves * cell / speed_mps,
        "mean_tau": rec["mean_tau_path"],
        "cells": [list(c) for c in _dedupe(cells)],
    }


def ga_grid_run(
    episode: Episode,
    *,
    speed_mps: float,
    cell_size: float = 1.0,
    max_steps: int | None = None,
    limits: RobotLimits | None = None,
) -> dict:
    """Walk the GA local planner (mission.ga_walk.walk) from start to goal on the episode's crop.

    With ``limits`` the walk marks the neighbours under the robot's tau threshold as obstacles
    (``WalkConfig.tau_block``), as the oracle keeps off them.
    """
    lay = episode.layout
    steps = max_steps if max_steps is not None else 8 * lay.blocked.shape[0]
    cfg = (
        WalkConfig(max_steps=steps)
        if limits is None
        else WalkConfig(max_steps=steps, tau_block=limits.tau_threshold)
    )
    res = walk(
        lay.height,
        cell_size,
        center_of(*lay.start, cell_size),
        center_of(*lay.goal, cell_size),
        planner=astar_planner(cell_size),
        rng=np.random.default_rng(episode.seed),
        blocked=lay.blocked,
        config=cfg,
        tau=lay.tau,
    )
    pts = np.asarray(res.trajectory, dtype=np.float64).reshape(-1, 2)
    length = float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0
    cells = _dedupe(cell_of(x, y, cell_size) for x, y in pts)
    return {
        "success": bool(res.reached),
        "steps": int(res.steps),
        "moves": max(0, len(pts) - 1),
        "bumps": 0,
        "path_m": length,
        "time_s": length / speed_mps,
        "mean_tau": _mean_tau(lay.tau, cells),
        "cells": [list(c) for c in cells],
        "points_xy": pts.round(3).tolist(),
        "reason": res.reason,
    }


# ------------------------------------------------------------------------------------------------------
# The table

#: Tile name of the rows that pool every tile of a controller.
ALL_TILES = "all tiles"


def _mean(values) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return float(np.mean(v)) if v else None


def _max(values) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return float(np.max(v)) if v else None


def aggregate(records: list[dict]) -> list[dict]:
    """One row per (controller, tile) from the paired records ``{"controller", "tile", "grid", "physics"}``.

    Rates are shares of the row's episodes; times, lengths and energy are means over the episodes that
    reached the goal (in physics, resp. on the grid); cross-track error, roll and pitch are means of the
    per-episode figures with their maxima beside; ``grid_only`` counts the episodes that succeed on the
    grid and fail in physics (the case this command exists to find); ``success_predicted`` is the grid
    twin's predicted success (:func:`twin_verdict`), ``predicted_minus_physics`` its error and
    ``twin_agreement`` the share of episodes whose verdict it called right; ``predicted_failures``
    counts the twin's failure rules, ``failure_kinds`` the physics failures by :func:`failure_kind` and
    ``failures_within_limits`` those the robot's limits say it should not have had. With more than one
    tile, each
    controller also gets a row over all its episodes, tile :data:`ALL_TILES`, after the per-tile rows.
    """
    keys: list[tuple[str, str]] = []
    for r in records:
        k = (r["controller"], r["tile"])
        if k not in keys:
            keys.append(k)
    if len({t for _, t in keys}) > 1:
        keys += [(c, ALL_TILES) for c in dict.fromkeys(c for c, _ in keys)]
    rows = []
    for ctrl, tile in keys:
        rs = [r for r in records if r["controller"] == ctrl and tile in (r["tile"], ALL_TILES)]
        g = [r["grid"] for r in rs]
        p = [r["physics"] for r in rs]
        gs = [x for x in g if x["success"]]
        ps = [x for x in p if x["success"]]
        n = len(rs)
        outcomes: dict[str, int] = {}
        for x in p:
            outcomes[x["outcome"]] = outcomes.get(x["outcome"], 0) + 1
        rules: dict[str, int] = {}
        for x in g:
            if x.get("predicted_failure"):
                rule = x["predicted_failure"]["rule"]
                rules[rule] = rules.get(rule, 0) + 1
        pred = [bool(x.get("predicted_success", x["success"])) for x in g]
        kinds: dict[str, int] = {}
        for x in p:
            if not x["success"] and x.get("failure_kind"):
                kinds[x["failure_kind"]] = kinds.get(x["failure_kind"], 0) + 1
        rows.append(
            {
                "controller": ctrl,
                "tile": tile,
                "episodes": n,
                "success_grid": len(gs) / n,
                "success_physics": len(ps) / n,
                "success_predicted": sum(pred) / n,
                "predicted_minus_physics": sum(pred) / n - len(ps) / n,
                "twin_agreement": sum(1 for a, b in zip(pred, p, strict=True) if a == b["success"]) / n,
                "grid_only": sum(1 for a, b in zip(g, p, strict=True) if a["success"] and not b["success"]),
                "physics_only": sum(
                    1 for a, b in zip(g, p, strict=True) if b["success"] and not a["success"]
                ),
                "time_grid_s": _mean(x["time_s"] for x in gs),
                "time_physics_s": _mean(x["time_s"] for x in ps),
                "path_grid_m": _mean(x["path_m"] for x in gs),
                "path_physics_m": _mean(x["path_m"] for x in ps),
                "xte_mean_m": _mean(x["xte_mean_m"] for x in p),
                "xte_max_m": _max(x["xte_max_m"] for x in p),
                "max_roll_deg": _mean(x["max_roll_deg"] for x in p),
                "max_roll_deg_worst": _max(x["max_roll_deg"] for x in p),
                "max_pitch_deg": _mean(x["max_pitch_deg"] for x in p),
                "max_pitch_deg_worst": _max(x["max_pitch_deg"] for x in p),
                "tipovers": sum(1 for x in p if x["outcome"] == "tipover"),
                "stuck": sum(1 for x in p if x["outcome"] == "stuck"),
                "energy_j": _mean(x["energy_j"] for x in ps),
                "energy_j_per_m": _mean(x["energy_j"] / x["path_m"] for x in ps if x["path_m"] > 0),
                "mean_tau_grid": _mean(x["mean_tau"] for x in g),
                "mean_tau_physics": _mean(x["mean_tau"] for x in p),
                "outcomes": outcomes,
                "predicted_failures": rules,
                "failure_kinds": kinds,
                "failures_within_limits": sum(1 for x in p if not x["success"] and x.get("within_limits")),
            }
        )
    return rows


def _fmt(v, spec: str = ".2f") -> str:
    return "-" if v is None else format(v, spec)


def markdown_table(rows: list[dict]) -> str:
    """The rows of :func:`aggregate` as a Markdown table (one line per controller and tile)."""
    head = (
        "| controller | tile | n | success grid | predicted | physics | pred - phys | twin right "
        "| grid-only fails "
        "| time grid / phys (s) | path grid / phys (m) | XTE mean / max (m) | max roll / pitch (deg) "
        "| tip-overs | stuck "
        "| energy (J, J/m) | mean tau grid / phys |"
    )
    sep = "|" + " --- |" * 17
    lines = [head, sep]
    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['tile']} | {r['episodes']} | {r['success_grid']:.2f} "
            f"| {r['success_predicted']:.2f} | {r['success_physics']:.2f} "
            f"| {r['predicted_minus_physics']:+.2f} | {r['twin_agreement']:.2f} | {r['grid_only']} "
            f"| {_fmt(r['time_grid_s'], '.1f')} / {_fmt(r['time_physics_s'], '.1f')} "
            f"| {_fmt(r['path_grid_m'], '.1f')} / {_fmt(r['path_physics_m'], '.1f')} "
            f"| {_fmt(r['xte_mean_m'])} / {_fmt(r['xte_max_m'])} "
            f"| {_fmt(r['max_roll_deg'], '.1f')} / {_fmt(r['max_pitch_deg'], '.1f')} "
            f"| {r['tipovers']} | {r['stuck']} "
            f"| {_fmt(r['energy_j'], '.0f')}, {_fmt(r['energy_j_per_m'], '.1f')} "
            f"| {_fmt(r['mean_tau_grid'])} / {_fmt(r['mean_tau_physics'])} |"
        )
    return "\n".join(lines) + "\n"
