"""``mps sweep SWEEP.toml --out DIR [--workers N] [--ray ADDRESS]``: many seeded runs over a grid.

Run every cell x seed of a sweep file as a `plan` or `run` run (docs/sweeps.md), on local worker processes
or as Ray tasks, streaming one row per run to DIR/results.parquet (CSV without pyarrow). Re-running the same
command resumes: recorded runs are skipped.

The sweep file (docs/sweeps.md) names a base scenario, the command of each run (plan, run,
validate: refused in this build), the seeds per cell and the axes (dotted scenario keys). Rows stream to
``DIR/results.parquet`` (``results.csv`` without pyarrow) and ``DIR/results.jsonl``; running the
same command again skips the runs already recorded. Exit 0 when every run is recorded (failed
runs included: they are data), 2 on a bad sweep file or override, 130 on an interrupt.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "run a grid of seeded plans/runs (locally or on Ray); results.parquet, resumable"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``mps sweep``."""
    p.add_argument("sweep", type=Path, help="sweep file (TOML, docs/sweeps.md)")
    p.add_argument("--out", required=True, help="results folder (created if missing)")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: the cores of this machine; 0: run in this process)",
    )
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        default=None,
        help="run as Ray tasks on the cluster at ADDRESS ('auto': the running local Ray, else a new "
        "local one; 'local': always a new local one). Needs the cluster extra: pip install '.[cluster]'",
    )
    p.add_argument("--retry-failed", action="store_true", help="run again the runs recorded as failed")
    p.add_argument("--max-runs", type=int, default=None, help="stop after this many new runs (resume later)")
    p.add_argument("--csv", action="store_true", help="write results.csv even when pyarrow is present")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no closing line")


def run(args: argparse.Namespace) -> int:
    """Run the sweep; print a closing line; return the exit status."""
    from models.errors import InputError
    from models.outputs import check_out_dir
    from sim.sweep import load_sweep, run_sweep

    out_dir = check_out_dir(args.out)
    if args.workers is not None and args.workers < 0:
        raise InputError(f"expected a number >= 0, got {args.workers}", field="--workers")
    if args.ray is not None and args.workers is not None:
        raise InputError("give --workers or --ray, not both", field="--ray")
    spec = load_sweep(args.sweep)
    out = run_sweep(  # SIGINT/SIGTERM: scripts/mps.py (models.signals), exit 130
        spec,
        out_dir,
        workers=args.workers,
        ray_address=args.ray,
        quiet=args.quiet,
        retry_failed=args.retry_failed,
        max_runs=args.max_runs,
        use_parquet=False if args.csv else None,
    )
    if not args.quiet:
        print(
            f"mps sweep: {spec.name}: {out.ran} runs in {out.wall_s:.1f} s ({out.runs_per_minute:.1f}/min), "
            f"{out.failed} failed, {out.skipped} already recorded, "
            f"{out.total - out.skipped - out.ran} left; wrote {out.table}",
            file=sys.stderr,
        )
    return 0
