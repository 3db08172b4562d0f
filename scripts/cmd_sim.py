"""`mps sim SCENARIO --out DIR`: physics only; every agent follows its scripted `waypoints`."""

from __future__ import annotations

import argparse
import sys

from scripts.cli_run import add_run_arguments, loop_options


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sim`` subcommand."""
    p = subparsers.add_parser(
        "sim",
        help="drive the robots along their scripted waypoints in physics (no planning)",
        description="Load SCENARIO, build the terrain and the MuJoCo world, drive every agent "
        "along its `waypoints` (UAVs at their `altitude` above ground) and write DIR/run.mcap, "
        "DIR/run.mp4 (unless --no-render), DIR/summary.json and last DIR/manifest.json (the folder "
        "belongs to this run: its earlier outputs are removed first). Stops when every route is done or "
        "after --duration seconds of sim time. Exit 0 on success, 2 on bad input, 1 when the "
        "physics fails; Ctrl-C/SIGTERM finalise the files (exit 130).",
    )
    p.add_argument("scenario", metavar="SCENARIO", help="scenario TOML file (SCENARIO.md, version 1)")
    add_run_arguments(p)
    p.add_argument(
        "--fps",
        type=float,
        default=None,
        metavar="HZ",
        help="video frames per sim second (default 15)",
    )
    p.add_argument(
        "--size",
        default=None,
        metavar="WxH",
        help="pixels of each of the two views (default 640x480; multiples of 16)",
    )
    p.set_defaults(func=run)


def _size(text: str) -> tuple[int, int]:
    from models.errors import InputError

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(
            f"expected WIDTHxHEIGHT pixels such as 640x480, got {text!r}", field="--size"
        ) from None
    return w, h


def run(args: argparse.Namespace) -> int:
    """Run the scripted episode; print one line with the outputs unless --quiet."""
    from dataclasses import replace

    from mission.scenario import load_scenario
    from models.outputs import check_out_dir
    from sim.render import RenderConfig
    from sim.scripted import SimOptions, run_scripted

    out = check_out_dir(args.out)
    scenario = load_scenario(args.scenario)
    rc = RenderConfig()
    if args.fps is not None:
        rc = replace(rc, fps=args.fps)
    if args.size is not None:
        w, h = _size(args.size)
        rc = replace(rc, width=w, height=h)
    opts = SimOptions(**loop_options(args, "mps sim"), render_config=rc)
    summary = run_scripted(scenario, out, opts)
    if not args.quiet:
        done = sum(1 for a in summary["agents"].values() if a["reached"])
        tipped = [n for n, a in summary["agents"].items() if a["tipped"]]
        print(
            f"mps sim: {summary['scenario']}: {done}/{len(summary['agents'])} routes done in "
            f"{summary['sim_time_s']:.1f} s sim ({summary['real_time_factor']}x real time)"
            f"{'; tipped: ' + ', '.join(tipped) if tipped else ''}; wrote {out / 'run.mcap'}"
            f"{', ' + str(out / 'run.mp4') if summary['outputs']['mp4'] else ''}, {out / 'summary.json'}",
            file=sys.stderr,
        )
    return 0
