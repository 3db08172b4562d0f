"""`mps run [SCENARIO] --out DIR`: the whole mission in physics (IACA, A*, live CBCA, re-auction)."""

from __future__ import annotations

import argparse
import sys

from scripts.cli_run import add_run_arguments, loop_options


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``run`` subcommand."""
    p = subparsers.add_parser(
        "run",
        help="plan and execute the whole mission in physics (default: the built-in scenario)",
        description="Load SCENARIO (or the built-in default: the thesis's Fig. 3.20 team on the "
        "built-in terrain, also reachable as the name 'builtin'), allocate the tasks with IACA, "
        "plan the UGV routes with A*, then execute in MuJoCo: UAVs fly their legs at cruise "
        "altitude, UGVs follow their cells; live CBCA between UGVs inside the danger radius, "
        "re-auction when a route's gap exceeds zeta or an agent fails. Writes DIR/run.mcap, "
        "DIR/run.mp4 (unless --no-render), DIR/summary.json and DIR/map.png, then DIR/manifest.json "
        "(the folder belongs to this run: its earlier outputs are removed first). Exit 0 when every "
        "task was completed, 1 when the mission ended otherwise (reason in summary.json), 2 on "
        "bad input; Ctrl-C/SIGTERM finalise the files (exit 130).",
    )
    p.add_argument(
        "scenario",
        metavar="SCENARIO",
        nargs="?",
        default=None,
        help="scenario TOML file (SCENARIO.md, version 1); omitted or 'builtin': the built-in default",
    )
    add_run_arguments(p)
    p.add_argument(
        "--no-lidar",
        action="store_true",
        help="no UGV LiDAR: skip the scans, the local elevation maps and the /lidar and /tau channels "
        "(refused for UGVs driven by a2c, dqn, q or ga, which read the sensed tau)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the mission; print one line with the outcome unless --quiet; 1 unless every task was done."""
    from mission.scenario import load_scenario
    from models.outputs import check_out_dir
    from sim.episode import RunOptions, builtin_scenario, run_mission

    out = check_out_dir(args.out)
    if args.scenario in (None, "builtin"):
        scenario = builtin_scenario()
    else:
        scenario = load_scenario(args.scenario)
    opts = RunOptions(**loop_options(args, "mps run"), sensing=not args.no_lidar)
    s = run_mission(scenario, out, opts)
    if not args.quiet:
        fails = ", ".join(f"{f['agent']} ({f['reason']})" for f in s["failures"])
        print(
            f"mps run: {s['scenario']}: {s['tasks_completed']}/{s['tasks_total']} tasks, {s['stop_reason']}, "
            f"mission {s['mission_time_s']:.1f} s sim, wall {s['wall_time_s']:.1f} s "
            f"({s['real_time_factor']}x real time), re-runs {s['reruns']}"
            f"{'; failed: ' + fails if fails else ''}; wrote {out}",
            file=sys.stderr,
        )
    return 0 if s["success"] else 1
