"""The scenario schema, version 1 (SCENARIO.md): the frozen dataclasses a loaded scenario is made of.

:mod:`mission.scenario` reads a TOML file into these; the defaults here are the documented defaults
of SCENARIO.md. The ``[comm]`` table's :class:`CommSpec` lives with its parsing in
:mod:`mission.scenario_comm`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mission.scenario_comm import CommSpec
from models.dem import DEFAULT_MAX_HOLE_CELLS, DEFAULT_MAX_HOLE_FRACTION
from models.sources import is_named_source

AGENT_KINDS = ("ugv", "uav")
TASK_KINDS = ("ugv", "uav", "any")
#: The scenario format this loader reads; ``version`` in a file must be this (or absent).
SUPPORTED_VERSION = 1
#: Largest planning grid (rows x cols) accepted: 4096 x 4096 cells. The planners hold several
#: float64 layers of this size (128 MiB each at the limit); a larger ``terrain.size`` is refused.
MAX_GRID_CELLS = 4096 * 4096


@dataclass(frozen=True)
class TerrainSpec:
    """`[terrain]`: where the DEM comes from and how it is cut to the planning grid."""

    source: str = "builtin"
    cell_size: float = 1.0
    size: tuple[int, int] = (50, 50)
    offset: tuple[float, float] = (0.0, 0.0)
    max_slope_deg: float | None = None
    relief_m: float = 4.0  # procedural only: max - min height, metres (extension)
    max_hole_fraction: float = DEFAULT_MAX_HOLE_FRACTION  # DEM nodata cells filled at most (extension)
    max_hole_cells: int = DEFAULT_MAX_HOLE_CELLS  # cells of the largest hole filled at most (extension)

    def source_path(self) -> Path | None:
        """Return the resolved DEM path, or None for a named source."""
        return None if is_named_source(self.source) else Path(self.source)

    @property
    def extent_m(self) -> tuple[float, float]:
        """Planning tile size (x width, y depth) in metres."""
        return self.size[1] * self.cell_size, self.size[0] * self.cell_size


@dataclass(frozen=True)
class ObstacleSpec:
    """`[obstacles]`: blocked cells, rectangles, a MovingAI map and seeded random cells."""

    cells: tuple[tuple[int, int], ...] = ()
    rects: tuple[tuple[int, int, int, int], ...] = ()
    map: Path | None = None
    random_fraction: float = 0.0


@dataclass(frozen=True)
class AllocationSpec:
    """`[allocation]`: IACA and situation-assessment settings."""

    discount: float = 0.95
    ugv_estimator: str = "rrtstar"
    estimator_budget_s: float = 0.01
    sa_threshold: float = 0.25
    max_reruns: int = 3


@dataclass(frozen=True)
class AvoidanceSpec:
    """`[avoidance]`: CBCA danger radius epsilon and windowed-A* window Delta, both in cells."""

    danger_radius: int = 3
    window: int = 5


@dataclass(frozen=True)
class RunSpec:
    """`[run]` (extension): limits of a physics run, seconds of sim time."""

    time_limit_s: float = 300.0
    stuck_timeout_s: float = 10.0


@dataclass(frozen=True)
class EntrySpec:
    """What an `[[agents]]` and a `[[tasks]]` entry share: ``id`` (its index in the file), name, kind."""

    id: int
    name: str
    kind: str


@dataclass(frozen=True)
class AgentSpec(EntrySpec):
    """One `[[agents]]` entry (``kind``: ``ugv`` or ``uav``)."""

    start: tuple[float, float]
    speed: float = 1.0
    bundle_limit: int = 3
    controller: str = "astar"
    altitude: float = 10.0
    waypoints: tuple[tuple[float, float], ...] = ()
    fail_at_s: float | None = None  # extension: inject a failure of this agent at this sim time (s)


@dataclass(frozen=True)
class TaskSpec(EntrySpec):
    """One `[[tasks]]` entry (``kind``: ``ugv``, ``uav`` or ``any``)."""

    position: tuple[float, float]
    profit: float = 100.0
    radius: float = 1.0


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. ``path`` is the file it came from (None when built in code)."""

    name: str
    seed: int
    terrain: TerrainSpec
    obstacles: ObstacleSpec
    comm: CommSpec
    allocation: AllocationSpec
    avoidance: AvoidanceSpec
    run: RunSpec
    agents: tuple[AgentSpec, ...]
    tasks: tuple[TaskSpec, ...]
    path: Path | None = field(default=None, compare=False)

    def agent(self, name: str) -> AgentSpec:
        """Return the agent called ``name``."""
        for a in self.agents:
            if a.name == name:
                return a
        raise KeyError(f"no agent named {name!r}; agents: {[a.name for a in self.agents]}")

    def task(self, name: str) -> TaskSpec:
        """Return the task called ``name``."""
        for t in self.tasks:
            if t.name == name:
                return t
        raise KeyError(f"no task named {name!r}; tasks: {[t.name for t in self.tasks]}")
