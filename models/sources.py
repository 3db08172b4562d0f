"""The named DEM sources, one registry for every floor, and how a DEM file path is told apart.

A terrain ``source`` (a scenario's ``terrain.source``, ``mps validate --dem``, a sweep's ``dem``) is a
name of :data:`DEM_SOURCES` or a path to a DEM file ending in one of :data:`DEM_SUFFIXES`. The names:

* ``builtin`` - the packaged DEM tile (:mod:`models.builtin`).
* ``flat`` - level ground of the asked size.
* ``procedural`` - seeded fractal relief (:func:`models.terrain.procedural`).
* ``eval`` / ``train`` - the policy floor's tile splits of the shared DEMs (:mod:`policies.tiles`); a
  set of tiles to crop episodes from, not one planning tile, so a scenario cannot name them.

:func:`models.dem.terrain_from_source` builds a scenario's tile; :data:`policies.tiles.TILE_SOURCES`
resolves every name to the tiles an episode is cropped from.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from models.registry import Registry

#: File name endings of the DEM formats :func:`models.dem.read_native` reads.
DEM_SUFFIXES = (".tif", ".tiff", ".bil", ".hdr", ".npy", ".npz")


@dataclass(frozen=True)
class DemSource:
    """Facts about one named DEM source.

    Attributes:
        summary: what the source gives, one line.
        tile_set: True for a set of tiles (the policy floor's splits), False for one planning tile.
    """

    summary: str
    tile_set: bool = False


#: Every named DEM source (a DEM path is the other kind of source).
DEM_SOURCES: Registry[DemSource] = Registry(
    "DEM source",
    {
        "builtin": DemSource("the packaged DEM tile"),
        "flat": DemSource("level ground of the asked size"),
        "procedural": DemSource("seeded fractal relief of the asked size and relief_m"),
        "eval": DemSource("the held-out tile split of the shared DEMs", tile_set=True),
        "train": DemSource("the training tile split of the shared DEMs plus procedural", tile_set=True),
    },
    field="source",
)


def tile_sources() -> tuple[str, ...]:
    """The names that give one planning tile (what a scenario's ``terrain.source`` may name)."""
    return DEM_SOURCES.names(lambda s: not s.tile_set)


def is_named_source(source: str) -> bool:
    """True when ``source`` is a name of :data:`DEM_SOURCES` (not a file path)."""
    return source in DEM_SOURCES


def looks_like_dem(source: str | Path) -> bool:
    """True when ``source`` ends in one of :data:`DEM_SUFFIXES` (any case); the file may not exist."""
    return Path(source).suffix.lower() in DEM_SUFFIXES
