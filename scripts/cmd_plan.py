"""``mps plan SCENARIO --out DIR``: allocation and paths on the grid, no physics.

Allocate the scenario's tasks with IACA, plan A* paths, run situation assessment and CBCA, and write
DIR/plan.json and DIR/plan.png.

Writes ``DIR/plan.json`` (SCENARIO.md "plan.json", extras in docs/planning.md) and ``DIR/plan.png``.
Bad input exits 2 with one line; a planning failure exits 1 (scripts/mps.py), a plan CBCA could not
finish included (mission.plan.truncation): then nothing is written, and a ``plan.json`` or
``plan.png`` an earlier run left in DIR is removed, so DIR never shows a plan that was not made.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "allocate tasks (IACA) and plan conflict-free paths; writes plan.json and plan.png"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``mps plan``."""
    p.add_argument("scenario", type=Path, help="scenario file (TOML, SCENARIO.md)")
    p.add_argument("--out", required=True, help="output folder (created if missing)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.add_argument("--no-png", action="store_true", help="write plan.json only")


def run(args: argparse.Namespace) -> int:
    """Plan the scenario and write the outputs; return the exit status."""
    from mission.plan import plan_mission
    from mission.plan_json import plan_to_json
    from mission.scenario import load_scenario
    from models.errors import PlanningError
    from models.outputs import atomic_path, check_out_dir, prepare_out_dir, write_json

    out = check_out_dir(args.out)
    scenario = load_scenario(args.scenario)
    try:
        plan = plan_mission(scenario)
    except PlanningError:
        for name in ("plan.json", "plan.png"):
            (out / name).unlink(missing_ok=True)
        raise
    out = prepare_out_dir(out)
    doc = plan_to_json(plan)
    write_json(out / "plan.json", doc, indent=1)
    if not args.no_png:
        from mission.plot import plot_plan

        with atomic_path(out / "plan.png") as tmp:
            plot_plan(plan, tmp)
    for w in plan.warnings:
        print(f"mps plan: warning: {w}", file=sys.stderr)
    if not args.quiet:
        assigned = sum(len(b) for b in doc["allocation"].values())
        print(
            f"{scenario.name}: {assigned}/{len(scenario.tasks)} tasks assigned, score "
            f"{doc['score']}, re-runs {doc['iaca']['reruns']}, conflicts "
            f"{doc['avoidance']['conflicts']}, {doc['wall_time_s']} s -> {out}"
        )
    return 0
