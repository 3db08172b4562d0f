"""``mps sweep-report DIR``: tables and plots of a sweep's results by axis, with 95 % intervals.

Summarise DIR/results.* of `mps sweep`: success rate, mission time, score vs the optimum, collisions,
re-auctions and messages by axis with 95 % confidence intervals.

Writes ``DIR/report.md``, ``DIR/report.json`` and ``DIR/sweep_<axis>.png`` (sim/sweep_report.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "tables and plots of a sweep's results by axis (report.md, sweep_<axis>.png)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``mps sweep-report``."""
    p.add_argument("dir", type=Path, help="the --out folder of `mps sweep`")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")


def run(args: argparse.Namespace) -> int:
    """Write the report; return the exit status."""
    from sim.sweep_report import make_report

    doc = make_report(args.dir)
    if not args.quiet:
        s = doc["overall"]["success"]
        rate = "–" if s["mean"] is None else f"{100 * s['mean']:.1f} %"
        print(
            f"mps sweep-report: {doc['runs']} runs, {doc['failed']} failed, success {rate}; "
            f"wrote {args.dir / 'report.md'}",
            file=sys.stderr,
        )
    return 0
