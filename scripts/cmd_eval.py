"""``mps eval --policy NAME [--weights FILE] [--stochastic] --dem SOURCE --size N --episodes E --out DIR``.

Evaluate a policy on seeded terrain-navigation episodes against the 4-connected optimum; writes eval.json
(episodes and aggregates) into --out.

Runs seeded episodes of a policy (q, dqn, a2c, astar, greedy, random) and writes eval.json
(:mod:`policies.evaluate`); prints the aggregate.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scripts.cli_args import add_planner, dem_names

HELP = "evaluate a local planner on seeded episodes and write eval.json"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``mps eval``."""
    p.add_argument(
        "--policy",
        required=True,
        metavar="NAME",
        help="q, dqn, a2c (learned), astar (oracle), greedy (rule), random",
    )
    p.add_argument("--weights", type=Path, metavar="FILE", help="model file (default: the shipped weights)")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the argmax")
    p.add_argument(
        "--dem",
        default="eval",
        metavar="SOURCE",
        help=f"{dem_names('eval')} or a DEM path (default eval, the held-out tile)",
    )
    p.add_argument("--size", type=int, default=20, metavar="N", help="map side in cells (default 20)")
    p.add_argument("--episodes", type=int, default=100, metavar="E", help="episodes (default 100)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the episode draws (default 0)")
    add_planner(p, "approximate-path planner (default rrtstar)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (checked before any episode)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Evaluate and print the aggregate."""
    from tqdm import tqdm

    from models.errors import InputError
    from models.outputs import check_out_dir
    from policies.env import NavConfig
    from policies.evaluate import evaluate, write_eval
    from policies.policy import load_policy

    check_out_dir(args.out)
    if args.episodes < 1:
        raise InputError(f"expected at least 1 episode, got {args.episodes}", field="--episodes")
    policy = load_policy(args.policy, args.weights)
    bar = tqdm(total=args.episodes, disable=args.quiet, desc=f"eval {args.policy}", unit="ep")
    try:
        res = evaluate(
            policy,
            source=args.dem,
            size=args.size,
            episodes=args.episodes,
            seed=args.seed,
            deterministic=not args.stochastic,
            config=NavConfig(path_planner=args.planner),
            progress=lambda i, n: bar.update(1),
        )
    finally:
        bar.close()
    path = write_eval(res, args.out)
    a = res["aggregate"]
    ratio = a["mean_steps_over_shortest"]
    print(
        f"{args.policy} ({res['mode']}) on {args.dem} {args.size}x{args.size}: success "
        f"{a['success_rate']:.3f}, steps/shortest {ratio if ratio is not None else float('nan'):.3f}, "
        f"SPL {a['spl']:.3f}; wrote {path}"
    )
    return 0
