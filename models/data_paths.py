"""The one resolver of the shared data folder (real DEM tiles, MovingAI maps) outside the package.

Library code never guesses a path outside the package: the folder is ``$MPS_SHARED_DATA`` when that
environment variable is set, and nothing otherwise. Scripts and the test suite, which know they run
from a checkout, pass the checkout's ``../shared/data`` as ``default``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import overload

ENV_VAR = "MPS_SHARED_DATA"


@overload
def shared_data_root(default: Path) -> Path: ...
@overload
def shared_data_root(default: None = None) -> Path | None: ...
def shared_data_root(default: Path | None = None) -> Path | None:
    """``$MPS_SHARED_DATA`` when set, else ``default`` (None in library code); not checked to exist."""
    env = os.environ.get(ENV_VAR)
    return Path(env) if env else default


def shared_data_dir(sub: str = "", default: Path | None = None) -> Path | None:
    """The existing folder ``sub`` (e.g. ``"dem"``) of the shared data root, or None when absent."""
    root = shared_data_root(default)
    if root is None:
        return None
    d = root / sub if sub else root
    return d if d.is_dir() else None
