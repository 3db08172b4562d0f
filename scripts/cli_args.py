"""Command-line arguments that several ``mps`` subcommands share, with their names from the registries.

Only light modules are imported here (the name registries of :mod:`mission.names` and
:mod:`models.sources`), so building the parser stays fast.
"""

from __future__ import annotations

import argparse

from mission.names import PATH_ESTIMATORS
from models.sources import DEM_SOURCES


def add_planner(p: argparse.ArgumentParser, help_text: str) -> None:
    """``--planner NAME``: the approximate-path estimator (a name of :data:`PATH_ESTIMATORS`)."""
    p.add_argument("--planner", default="rrtstar", choices=list(PATH_ESTIMATORS), help=help_text)


def dem_names(first: str | None = None) -> str:
    """The named DEM sources for a help line, ``first`` (the default) first: ``"eval, builtin, ..."``."""
    names = [n for n in DEM_SOURCES if n != first]
    return ", ".join(([first] if first else []) + names)
