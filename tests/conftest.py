"""Shared fixtures: a seeded generator and the optional real data in ../shared/data (skips when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from models.data_paths import ENV_VAR, shared_data_root

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = shared_data_root(REPO.parent / "shared" / "data")
if SHARED_DATA.is_dir():  # the library reads the shared data only where the environment names it
    os.environ.setdefault(ENV_VAR, str(SHARED_DATA))


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh generator with a fixed seed."""
    return np.random.default_rng(12345)


@pytest.fixture
def shared_data() -> Path:
    """Path of ../shared/data; the test is skipped when the folder is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data folder {SHARED_DATA} is absent")
    return SHARED_DATA


@pytest.fixture
def dem_dir(shared_data: Path) -> Path:
    """Folder of the real DEM tiles."""
    return shared_data / "dem"


@pytest.fixture
def movingai_dir(shared_data: Path) -> Path:
    """Folder of the MovingAI benchmark maps and scenarios."""
    return shared_data / "movingai"
