"""`mps report DIR`: a one-page Markdown report (DIR/report.md) of a `mps run` output folder.

Check that DIR holds the outputs of one finished run (DIR/manifest.json complete, every listed file
unchanged, no output it does not list), read DIR/summary.json (required), DIR/map.png, DIR/run.mp4 and
DIR/run.mcap (each optional) and write DIR/report.md: the outcome, a per-agent table, re-auctions and
failures, map.png, a few video frames saved as DIR/report_frames/frame_<k>.png, and the MCAP's channel list.
Exit 2 when the folder's files are not those of one run or it has no summary.json.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "turn a `mps run` output folder into a one-page Markdown report with pictures"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``mps report``."""
    p.add_argument("dir", metavar="DIR", help="output folder of `mps run`")
    p.add_argument("--frames", type=int, default=3, metavar="N", help="video frames to include (default 3)")


def run(args: argparse.Namespace) -> int:
    """Write the report; print its path."""
    from sim.report import write_report

    path = write_report(Path(args.dir), frames=args.frames)
    print(f"mps report: wrote {path}", file=sys.stderr)
    return 0
