"""``mps validate --controller NAME [--controller ...] --dem SOURCE [--dem ...] --episodes N --out DIR``.

Hardware-realistic policy validation: each controller drives the physics UGV (LiDAR sensing, tip-over and
stuck detection, wheel energy) and the grid abstraction over the same seeded episodes of real DEM tiles;
writes validation.json, validation.md and plots into --out.

Runs each controller on the physics UGV and on the grid over the same seeded start/goal pairs of each
terrain source and writes validation.json, validation.md and plots (sim.validation, docs/validation.md).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from mission.names import CONTROLLERS
from scripts.cli_args import add_planner, dem_names

HELP = "run controllers on the physics UGV and on the grid over the same episodes; compare"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``mps validate``."""
    p.add_argument(
        "--controller",
        action="append",
        required=True,
        metavar="NAME",
        help=f"one of {', '.join(CONTROLLERS)}; repeat for several",
    )
    p.add_argument(
        "--dem",
        action="append",
        required=True,
        metavar="SOURCE",
        help=f"a DEM file, or {dem_names()}; repeat for several",
    )
    p.add_argument("--episodes", type=int, default=10, metavar="N", help="episodes per tile (default 10)")
    p.add_argument("--size", type=int, default=30, metavar="N", help="crop side in 1 m cells (default 30)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the episode draws (default 0)")
    p.add_argument(
        "--weights",
        action="append",
        default=[],
        metavar="NAME=FILE",
        help="weights of a learned controller (default: the shipped ones)",
    )
    p.add_argument(
        "--obstacles",
        type=float,
        default=0.0,
        metavar="F",
        help="share of cells under virtual (known, non-physical) obstacles (default 0)",
    )
    p.add_argument("--speed", type=float, default=1.0, metavar="M/S", help="UGV cruise speed (default 1)")
    add_planner(p, "approximate-path planner of the policies (default rrtstar, as in training)")
    p.add_argument(
        "--robot-limits",
        type=Path,
        default=None,
        metavar="FILE",
        help="JSON of the UGV's measured limits for the grid twin (default: mission.robot_limits)",
    )
    p.add_argument(
        "--route-cells",
        type=int,
        default=4,
        metavar="K",
        help="a policy's look-ahead: it stays K chosen cells ahead and the follower drives them as one "
        "route (default 4; 1 = one cell at a time, the thesis's execution)",
    )
    p.add_argument(
        "--max-slope-p90",
        type=float,
        default=None,
        metavar="DEG",
        help="gentle ground: keep only crops with nine cells in ten under DEG of slope (drawn in order "
        "from the same seeds; default: every crop)",
    )
    p.add_argument(
        "--raw-routes",
        action="store_true",
        help="drive the A* and GA routes as planned (cell by cell) instead of made drivable "
        "(mission.route_shaping: no loops, no staircases)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="drive the episodes on N worker processes (default 1: in this process); the same results",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (checked before any drive)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _weights(items: list[str]) -> tuple[tuple[str, str], ...]:
    from models.errors import InputError

    out = []
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise InputError(f"expected NAME=FILE, got {item!r}", field="--weights")
        out.append((name, path))
    return tuple(out)


def run(args: argparse.Namespace) -> int:
    """Validate and print the table."""
    from tqdm import tqdm

    from mission.robot_limits import RobotLimits
    from models.outputs import check_out_dir
    from sim.sweep.executors import check_workers
    from sim.validation import ValidationConfig, load_controllers, validate, write_validation

    check_workers(args.workers)  # before the folder is made
    check_out_dir(args.out)
    robot = RobotLimits.load(args.robot_limits) if args.robot_limits is not None else RobotLimits()
    cfg = ValidationConfig(
        size=args.size,
        episodes=args.episodes,
        seed=args.seed,
        obstacle_fraction=args.obstacles,
        path_planner=args.planner,
        speed_mps=args.speed,
        weights=_weights(args.weights),
        robot=robot,
        route_cells=args.route_cells,
        raw_routes=args.raw_routes,
        max_slope_p90=args.max_slope_p90,
    )
    load_controllers(args.controller, cfg)  # a missing weights file fails before any drive
    if args.workers > 1:  # the workers' fork server warms up while this process draws the episodes
        from sim.validation_pool import start_server

        start_server()
    total = len(args.dem) * args.episodes * len(args.controller)
    bar = tqdm(total=total, disable=args.quiet, desc="validate", unit="drive")

    def progress(done: int, n: int, label: str) -> None:
        bar.set_postfix_str(label, refresh=False)
        bar.update(1)

    try:
        res = validate(args.controller, args.dem, cfg, progress=progress, workers=args.workers)
    finally:
        bar.close()
    command = (
        "mps " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["validate"] else None
    )
    paths = write_validation(res, args.out, command=command)
    for r in res["rows"]:
        print(
            f"{r['controller']:>7} {r['tile']:<28} success grid {r['success_grid']:.2f} "
            f"predicted {r['success_predicted']:.2f} physics {r['success_physics']:.2f} "
            f"(grid-only failures {r['grid_only']}, tip-overs "
            f"{r['tipovers']}, stuck {r['stuck']})"
        )
    print(f"wrote {paths['json']} and {paths['md']}")
    return 0
