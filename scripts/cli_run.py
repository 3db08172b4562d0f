"""The arguments `mps run` and `mps sim` share, and the run options they give (sim.run_loop.LoopOptions).

``add_run_arguments(p)`` adds ``--out``, ``--duration``, ``--no-render``, ``--follow``, ``--live``,
``--port`` (the live view, sim.live) and ``--quiet``; ``loop_options(args, default_command)`` is the
keyword arguments of LoopOptions they set (RunOptions and SimOptions take them).
"""

from __future__ import annotations

import argparse
from typing import Any

DEFAULT_PORT = 8765
"""Foxglove's usual WebSocket port."""


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """Add the shared arguments of a run command (module docstring)."""
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="sim-time limit in seconds (default: the scenario's run.time_limit_s)",
    )
    p.add_argument("--no-render", action="store_true", help="skip the MP4 and the camera images")
    p.add_argument(
        "--follow", default=None, metavar="NAME", help="robot for the follow camera (default: the first UGV)"
    )
    add_live_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar and no closing summary line")


def loop_options(args: argparse.Namespace, default_command: str) -> dict[str, Any]:
    """The LoopOptions keywords the shared arguments set (the command line recorded, else the default)."""
    return {
        "duration_s": args.duration,
        "render": not args.no_render,
        "quiet": args.quiet,
        "follow": args.follow,
        "live_port": live_port(args),
        "command": getattr(args, "command_line", default_command),
    }


def add_live_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``--live`` and ``--port`` to a run command."""
    p.add_argument(
        "--live",
        action="store_true",
        help="serve the run over the Foxglove WebSocket protocol on 127.0.0.1 while it runs (same "
        "channels as run.mcap; open ws://127.0.0.1:PORT in Foxglove); the run does not wait for a viewer",
    )
    p.add_argument(
        "--port",
        type=int,
        default=None,
        metavar="N",
        help=f"TCP port of the live view (default {DEFAULT_PORT}; 0 = any free port); implies --live",
    )


def live_port(args: argparse.Namespace) -> int | None:
    """The live view's port, or None without ``--live``/``--port``."""
    if args.port is not None:
        return args.port
    return DEFAULT_PORT if args.live else None
