"""Terrain tiles for the RL environments: the train/evaluation split BY FILE and the per-tile tau cache.

Split (documented in docs/rl.md): with the shared data folder named by ``$MPS_SHARED_DATA``
(:mod:`models.data_paths`; its ``dem`` folder present) the *train* tiles are the 1 m LiDAR DEMs
``tahoe_lidar_bareearth.tif``, ``demsd2011.tif`` and ``gabilan.bil``; the *eval* tile is
``pypi_lidar/dem.tif``, which is byte for byte the project's built-in DEM. Without the shared folder the
train set is seeded procedural terrain only and the eval set is the built-in DEM, so evaluation is always
on terrain never trained on. Procedural terrain (``models.terrain.procedural``, drawn per episode from
the env's generator) is mixed into training in both cases.

Every tile is loaded once per process on 1 m cells (``CELL_SIZE_M``) and its slope, roughness and tau
computed once on the whole tile (:func:`terrain_tau`, the ONE place the tau source is chosen); episodes
crop both arrays, so crops have no edge effects of their own.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.data_paths import shared_data_dir
from models.errors import InputError
from models.registry import Registry
from models.sources import DEM_SOURCES

#: Cell size of every RL grid, metres (the DEM tiles are 1 m LiDAR products).
CELL_SIZE_M = 1.0

#: Tiles per split, relative to the shared ``dem`` folder.
TRAIN_FILES: tuple[str, ...] = (
    "cran_spatial.tools/tahoe_lidar_bareearth.tif",
    "opentopography_RGR-pdal-topo/demsd2011.tif",
    "lsdtopotools_ExampleTopoDatasets/gabilan.bil",
)
EVAL_FILES: tuple[str, ...] = ("pypi_lidar/dem.tif",)

#: Named sources (the names of :data:`models.sources.DEM_SOURCES`); any other source is a DEM path.
NAMED_SOURCES = DEM_SOURCES.names()


@dataclass(frozen=True)
class Tile:
    """A whole terrain tile with its traversability, ready to crop.

    Attributes:
        name: file name or source name.
        height: (rows, cols) metres, row 0 south.
        tau: (rows, cols) traversability in [0, 1] (1 = easy ground).
        cell_size: metres per cell.
    """

    name: str
    height: np.ndarray
    tau: np.ndarray
    cell_size: float

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return self.height.shape  # type: ignore[return-value]


def terrain_tau(height: np.ndarray, cell_size: float) -> np.ndarray:
    """Per-cell tau of a height grid: the perception floor's fuzzy model (mission.traversability).

    NaN cells (none on a hole-free Terrain) count as untraversable (0).
    """
    from mission.traversability import tau_maps

    tau = np.asarray(tau_maps(np.asarray(height, dtype=np.float64), float(cell_size)).tau, dtype=np.float64)
    return np.nan_to_num(tau, nan=0.0)


def tau_model_id() -> str:
    """A short fingerprint of the fuzzy model's default configuration (which tau the inputs carry).

    Weights record it at training time; a different id at load time means the perception floor's
    defaults changed since, and the policy sees differently scaled tau than it was trained on.
    """
    import hashlib
    import json
    from dataclasses import asdict

    from mission.fuzzy_config import FuzzyConfig

    text = json.dumps(asdict(FuzzyConfig()), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


@functools.lru_cache(maxsize=16)
def load_tile(source: str) -> Tile:
    """Load one DEM path (or ``builtin``) on 1 m cells and compute its tau, cached per process."""
    from models.dem import load_dem

    if source == "builtin":
        from models.builtin import load_builtin

        terrain = load_builtin()
        if abs(terrain.cell_size - CELL_SIZE_M) > 1e-9:
            from models.dem_resample import resample

            terrain = resample(terrain, CELL_SIZE_M)
    else:
        terrain = load_dem(source, cell_size=CELL_SIZE_M)
    h = np.array(terrain.height)
    tau = terrain_tau(h, terrain.cell_size)
    h.setflags(write=False)
    tau.setflags(write=False)
    return Tile(Path(source).name if source != "builtin" else "builtin", h, tau, terrain.cell_size)


def split_sources(split: str) -> tuple[str, ...]:
    """The DEM sources of a split (``train``/``eval``); the train split may be empty (procedural only)."""
    d = shared_data_dir("dem")
    if split == "train":
        return tuple(str(d / f) for f in TRAIN_FILES) if d is not None else ()
    if split == "eval":
        return tuple(str(d / f) for f in EVAL_FILES) if d is not None else ("builtin",)
    raise InputError(f"unknown split {split!r}; expected 'train' or 'eval'", field="split")


#: How each named source resolves: ``() -> (DEM sources, procedural terrain mixed in)``. Every name
#: of :data:`models.sources.DEM_SOURCES` has one (tests/test_registries.py checks it).
TILE_SOURCES: Registry[Callable[[], tuple[tuple[str, ...], bool]]] = Registry(
    "DEM source",
    {
        "train": lambda: (split_sources("train"), True),
        "eval": lambda: (split_sources("eval"), False),
        "builtin": lambda: (("builtin",), False),
        "procedural": lambda: ((), True),
        "flat": lambda: ((), False),
    },
    field="dem",
)


def resolve_sources(source: str) -> tuple[tuple[str, ...], bool]:
    """DEM sources and whether procedural terrain is mixed in, for a source name or a DEM path.

    ``train`` -> the train DEMs plus procedural; ``eval`` -> the eval DEM only; ``builtin`` -> the
    built-in DEM; ``procedural`` -> procedural only; ``flat`` -> neither (level ground); otherwise a DEM
    file path (InputError when it does not exist).
    """
    if source in TILE_SOURCES:
        return TILE_SOURCES[source]()
    if not Path(source).is_file():
        raise InputError(f"{source!r} is neither a DEM file nor one of {list(NAMED_SOURCES)}", field="dem")
    return (str(source),), False
