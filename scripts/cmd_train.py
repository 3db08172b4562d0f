"""``mps train {q,dqn,a2c} --size N --out DIR [--steps K] [--seed S] [--q-mode M] [--quiet]``: train.

Train tabular Q, DQN or A2C on the terrain-navigation MDP of thesis 3.4 (train tiles + procedural terrain)
and write the model, logs and curves.png into --out.

Writes the model, its sidecar JSON, monitor.csv, progress.csv, evaluations.npz, checkpoints/, curves.png
and train.json into DIR (:mod:`policies.train`); prints a one-line summary. ``--env physics`` trains
A2C/DQN on ``mps/TerrainNavPhysics-v0`` (sim.nav_physics: each decision driven by the MuJoCo UGV), and
``--init WEIGHTS`` starts from saved weights (fine-tuning): ``mps train a2c --env physics --init
policies/weights/a2c.zip --size 30 --steps 5000 --n-envs 2 --vec subproc --out DIR``.
"""

from __future__ import annotations

import argparse
import json

from mission.names import learned_controllers
from scripts.cli_args import add_planner

HELP = "train a learned local planner (tabular Q, DQN or A2C) on terrain grids"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``mps train``."""
    p.add_argument("algo", choices=learned_controllers(), help="learner")
    p.add_argument("--size", type=int, default=20, metavar="N", help="map side in cells (default 20)")
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output folder (made once the settings are accepted)"
    )
    p.add_argument("--steps", type=int, default=100_000, metavar="K", help="environment steps (default 1e5)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed (default 0)")
    p.add_argument(
        "--variant",
        default="thesis",
        metavar="NAME",
        help="observation variant: thesis (default), patch, scalar (the angle-as-one-number ablation)",
    )
    p.add_argument(
        "--source",
        default="train",
        metavar="SRC",
        help="training terrain: train (default), procedural, builtin, flat or a DEM path",
    )
    add_planner(p, "approximate-path planner (default rrtstar, as the thesis)")
    p.add_argument("--n-envs", type=int, default=16, metavar="E", help="parallel envs (default 16)")
    p.add_argument(
        "--vec",
        default="dummy",
        choices=["dummy", "subproc"],
        help="vectorisation: dummy (in-process, default) or subproc (one process per env)",
    )
    p.add_argument(
        "--eval-freq", type=int, default=20_000, metavar="K", help="validation every K steps (0 = never)"
    )
    p.add_argument(
        "--eval-episodes", type=int, default=20, metavar="E", help="episodes per validation (default 20)"
    )
    p.add_argument(
        "--checkpoint-freq",
        type=int,
        default=100_000,
        metavar="K",
        help="checkpoint every K steps (0 = never)",
    )
    p.add_argument(
        "--q-mode",
        default="varied",
        choices=["varied", "fixed"],
        help="tabular Q: varied episodes (default) or the thesis's one fixed environment, trained until "
        "its greedy policy reaches the goal",
    )
    p.add_argument(
        "--env",
        default="grid",
        choices=["grid", "physics"],
        help="grid (default: mps/TerrainNav-v0) or physics (mps/TerrainNavPhysics-v0, the MuJoCo UGV "
        "drives every decision; a2c and dqn)",
    )
    p.add_argument(
        "--init",
        default=None,
        metavar="WEIGHTS",
        help="a2c/dqn: start from these weights (a model.zip, e.g. policies/weights/a2c.zip): fine-tuning",
    )
    p.add_argument(
        "--obstacles",
        type=float,
        default=None,
        metavar="F",
        help="share of cells under random obstacles (default 0.2, the thesis's training setting)",
    )
    p.add_argument(
        "--max-wall-s",
        type=float,
        default=None,
        metavar="S",
        help="a2c/dqn: stop after S seconds of wall time and save the model (default: run all --steps)",
    )
    p.add_argument("--hyper", default="{}", metavar="JSON", help="hyper-parameter overrides as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Train and print the summary."""
    from models.errors import InputError
    from models.outputs import check_out_dir
    from policies.train import TrainConfig, train

    check_out_dir(args.out)
    try:
        hyper = json.loads(args.hyper)
    except json.JSONDecodeError as exc:
        raise InputError(f"not JSON: {exc}", field="--hyper") from None
    if not isinstance(hyper, dict):
        raise InputError(f"expected a JSON object, got {args.hyper!r}", field="--hyper")
    same = "algo size steps seed variant source n_envs vec eval_freq eval_episodes checkpoint_freq q_mode"
    flags = {k: getattr(args, k) for k in same.split()}  # the TrainConfig fields named as their flags
    env = {"path_planner": args.planner}
    if args.obstacles is not None:
        env["obstacle_fraction"] = args.obstacles
    cfg = TrainConfig(**flags, env=env, hyper=hyper, init=args.init, max_wall_s=args.max_wall_s)
    make_env = None
    if args.env == "physics":
        from sim.nav_physics import physics_env_factory

        make_env = physics_env_factory()
    res = train(cfg, args.out, quiet=args.quiet, make_env=make_env, env_label=args.env)
    s = res.summary
    conv = s["convergence_episode"]
    print(
        f"{args.algo} {args.size}x{args.size}: {s['episodes']} episodes in {res.wall_s:.1f} s; "
        f"converged: {'episode ' + str(conv) if conv else 'no'}; last success "
        f"{s['last_success_rate'] if s['last_success_rate'] is not None else float('nan'):.2f}; "
        f"model {res.model_path}"
    )
    return 0
