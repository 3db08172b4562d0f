"""`mps inspect FILE.mcap [--json]`: channels, schemas, message counts, time span of a run log.

Print the channels of an MCAP file with their schemas, message counts and time span (sim time). A file cut
short at any byte (a killed run) is read up to its last complete chunk and reported as TRUNCATED; that is
not an error. A file that does not start with the MCAP magic bytes exits 2.
"""

from __future__ import annotations

import argparse
import json

HELP = "summarise an MCAP run log (channels, schemas, counts, time span)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``mps inspect``."""
    p.add_argument("file", metavar="FILE.mcap", help="the MCAP file (e.g. out/run.mcap)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def run(args: argparse.Namespace) -> int:
    """Print the summary; exit 0 (a truncated file too), 2 when it is missing or not MCAP."""
    from sim.mcap_inspect import format_info, inspect_mcap

    info = inspect_mcap(args.file)
    if args.json:
        print(json.dumps(info.to_dict(), indent=2))
    else:
        print(format_info(info))
    return 0
