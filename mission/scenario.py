"""Scenario files, version 1 (SCENARIO.md): TOML in, a validated frozen `Scenario` out.

Every violation raises :class:`models.errors.ScenarioError` naming the file, the dotted key (with
the line where it can be found) and the value against what was expected. Unknown keys are errors.
Checks that need the terrain or the obstacle grid (a start inside a blocked cell) live in
:mod:`mission.grid`.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from mission.distributed.network import NETWORK_KEYS, NetworkSpec, parse_network
from models.dem import DEFAULT_MAX_HOLE_CELLS, DEFAULT_MAX_HOLE_FRACTION
from models.errors import InputError, ScenarioError

AGENT_KINDS = ("ugv", "uav")
TASK_KINDS = ("ugv", "uav", "any")
TOPOLOGIES = ("complete", "star", "ring", "line", "random", "explicit")
ESTIMATORS = ("rrtstar", "prm", "dijkstra")
CONTROLLERS = ("astar", "a2c", "dqn", "q", "ga")
NAMED_SOURCES = ("builtin", "flat", "procedural")
DEM_SUFFIXES = (".tif", ".tiff", ".npy", ".npz", ".bil", ".hdr")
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
        return None if self.source in NAMED_SOURCES else Path(self.source)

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
class CommSpec:
    """`[comm]`: the communication graph of the team, its message loss and the network model."""

    topology: str = "random"
    edges: tuple[tuple[int, int], ...] = ()
    loss: float = 0.0
    network: NetworkSpec = field(default_factory=NetworkSpec)  # transport, latency, partitions...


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
class AgentSpec:
    """One `[[agents]]` entry; ``id`` is its index in the file."""

    id: int
    name: str
    kind: str
    start: tuple[float, float]
    speed: float = 1.0
    bundle_limit: int = 3
    controller: str = "astar"
    altitude: float = 10.0
    waypoints: tuple[tuple[float, float], ...] = ()
    fail_at_s: float | None = None  # extension: inject a failure of this agent at this sim time (s)


@dataclass(frozen=True)
class TaskSpec:
    """One `[[tasks]]` entry; ``id`` is its index in the file."""

    id: int
    name: str
    kind: str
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


# ------------------------------------------------------------------------------------------------
# Loading


class _Reader:
    """Check TOML tables against their allowed keys; keep the file text for line numbers."""

    def __init__(self, path: str, text: str) -> None:
        self.path = path
        self.lines = text.splitlines()

    def line_of(self, key: str) -> int | None:
        """Line (1-based) of a dotted ``key`` such as ``agents[1].speed``; None if not found.

        The table part (``agents[1]``: the second ``[[agents]]`` header; ``terrain``: the
        ``[terrain]`` header) selects the section, then the leaf key is looked up inside it; a key
        missing from its section gives the section's header line. Keys written as dotted keys or
        inline tables fall back to the first line that assigns the leaf anywhere.
        """
        m = re.fullmatch(r"(?:(\w+)(?:\[(\d+)\])?)(?:\.(\w+))?(?:\[\d+\])?", key)
        if m is None:
            return None
        head, index, leaf = m.group(1), m.group(2), m.group(3)
        header = re.compile(r"^\s*\[(\[)?\s*([\w.\"-]+)\s*\]")
        known_tables = {
            "terrain",
            "obstacles",
            "comm",
            "allocation",
            "avoidance",
            "run",
            "agents",
            "tasks",
        }
        if leaf is None and head not in known_tables:
            table, leaf = None, head  # a top-level key such as ``seed``
        else:
            table = head
        assign = re.compile(rf'^\s*"?{re.escape(leaf)}"?\s*=') if leaf else None
        want = int(index) if index is not None else 0
        current: str | None = None
        seen: dict[str, int] = {}
        start = None
        for i, line in enumerate(self.lines, start=1):
            h = header.match(line)
            if h:
                current = h.group(2).strip('"')
                seen[current] = seen.get(current, -1) + 1
                if start is not None:
                    break  # left the wanted section without finding the leaf
                if table is not None and current == table and seen[current] == want:
                    start = i
                    if assign is None:
                        return i
                continue
            in_section = (table is None and current is None) or start is not None
            if in_section and assign is not None and assign.match(line):
                return i
        if start is not None:
            return start
        if assign is not None:
            for i, line in enumerate(self.lines, start=1):
                if assign.match(line):
                    return i
        return None

    def fail(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(message, path=self.path, field=key, line=self.line_of(key))

    def table(self, data: Any, key: str, allowed: set[str]) -> dict[str, Any]:
        if data is None:
            return {}
        if not isinstance(data, dict):
            raise self.fail(key, f"expected a table, got {type(data).__name__} {data!r}")
        for k in data:
            if k not in allowed:
                raise self.fail(
                    f"{key}.{k}" if key else k,
                    f"unknown key {k!r}; expected one of {sorted(allowed)}",
                )
        return data

    def number(self, d: dict, key: str, prefix: str, default: Any, *, lo=None, hi=None, lo_open=False):
        v = d.get(key, default)
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(name, f"expected a number, got {v!r}")
        v = float(v)
        if v != v or v in (float("inf"), float("-inf")):
            raise self.fail(name, f"expected a finite number, got {v!r}")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise self.fail(name, f"expected a value {'>' if lo_open else '>='} {lo}, got {v!r}")
        if hi is not None and v > hi:
            raise self.fail(name, f"expected a value <= {hi}, got {v!r}")
        return v

    def integer(self, d: dict, key: str, prefix: str, default: Any, *, lo=None):
        v = d.get(key, default)
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(name, f"expected an integer, got {v!r}")
        if lo is not None and v < lo:
            raise self.fail(name, f"expected an integer >= {lo}, got {v!r}")
        return v

    def string(self, d: dict, key: str, prefix: str, default: Any, choices=None):
        v = d.get(key, default)
        name = f"{prefix}.{key}" if prefix else key
        if not isinstance(v, str) or not v:
            raise self.fail(name, f"expected a non-empty string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.fail(name, f"expected one of {list(choices)}, got {v!r}")
        return v

    def vector(self, v: Any, name: str, n: int, *, integer: bool = False) -> tuple:
        kind = "integers" if integer else "numbers"
        ok = isinstance(v, list) and len(v) == n
        if ok:
            for x in v:
                if isinstance(x, bool) or not isinstance(x, int if integer else (int, float)):
                    ok = False
        if not ok:
            raise self.fail(name, f"expected a list of {n} {kind}, got {v!r}")
        if not integer and not all(math.isfinite(x) for x in v):
            raise self.fail(name, f"expected a list of {n} finite numbers, got {v!r}")
        return tuple(int(x) for x in v) if integer else tuple(float(x) for x in v)

    def vectors(self, v: Any, name: str, n: int, *, integer: bool = False) -> tuple:
        if not isinstance(v, list):
            raise self.fail(
                name, f"expected a list of [{n} {'integers' if integer else 'numbers'}], got {v!r}"
            )
        return tuple(self.vector(x, f"{name}[{i}]", n, integer=integer) for i, x in enumerate(v))


def read_text(path: str | Path, what: str, error: type[InputError] = ScenarioError) -> str:
    """The text of a UTF-8 file; one-line ``error`` when it is missing, unreadable or binary."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise error(f"{what} not found", path=str(p)) from None
    except OSError as exc:
        raise error(f"cannot read the {what} ({exc.strerror or exc})", path=str(p)) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"not a {what}: byte {exc.start} (0x{data[exc.start]:02x}) is not UTF-8 text; "
            "expected a TOML text file",
            path=str(p),
        ) from None


def parse_toml(text: str, src: str, error: type[InputError] = ScenarioError) -> dict[str, Any]:
    """``tomllib.loads(text)``; a syntax error becomes one-line ``error`` with the line of ``src``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise error(f"not valid TOML ({exc})", path=src, line=int(m.group(1)) if m else None) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; relative paths inside it resolve against its folder."""
    return parse_scenario(read_text(path, "scenario file"), path=Path(path))


def parse_scenario(text: str, path: str | Path | None = None) -> Scenario:
    """Validate scenario TOML ``text``; ``path`` names it in errors and anchors relative paths."""
    src = str(path) if path is not None else "<scenario>"
    base = Path(path).resolve().parent if path is not None else Path.cwd()
    data = parse_toml(text, src)
    return _build(_Reader(src, text), data, base, Path(path) if path is not None else None)


def scenario_error(
    scenario: Scenario, key: str, message: str, error: type[InputError] = ScenarioError
) -> InputError:
    """An error about ``scenario``'s dotted ``key`` that names its file and line (checks after loading).

    The line is looked up in the file the scenario was loaded from; a scenario built in code, or a
    file that cannot be read any more, gives the key without a line.
    """
    src = str(scenario.path) if scenario.path is not None else "<scenario>"
    line = None
    if scenario.path is not None:
        try:
            line = _Reader(src, Path(scenario.path).read_text(encoding="utf-8")).line_of(key)
        except (OSError, UnicodeDecodeError):
            line = None
    return error(message, path=src, field=key, line=line)


def _build(r: _Reader, data: dict, base: Path, path: Path | None) -> Scenario:
    top = r.table(
        data,
        "",
        {
            "version",
            "name",
            "seed",
            "terrain",
            "obstacles",
            "comm",
            "allocation",
            "avoidance",
            "run",
            "agents",
            "tasks",
        },
    )
    if "version" in top:
        version = top["version"]
        if type(version) is not int or version != SUPPORTED_VERSION:
            raise r.fail(
                "version",
                f"unsupported scenario version {version!r}; this mps reads version {SUPPORTED_VERSION}",
            )
    name = r.string(top, "name", "", path.stem if path else "scenario")
    seed = r.integer(top, "seed", "", 0, lo=0)

    t = r.table(
        top.get("terrain"),
        "terrain",
        {
            "source",
            "cell_size",
            "size",
            "offset",
            "max_slope_deg",
            "relief_m",
            "max_hole_fraction",
            "max_hole_cells",
        },
    )
    source = r.string(t, "source", "terrain", "builtin")
    if source not in NAMED_SOURCES:
        sp = Path(source)
        if sp.suffix.lower() not in DEM_SUFFIXES:
            raise r.fail(
                "terrain.source",
                f"expected one of {list(NAMED_SOURCES)} or a DEM path "
                f"ending in {list(DEM_SUFFIXES)}, got {source!r}",
            )
        sp = sp if sp.is_absolute() else (base / sp)
        if not sp.exists():
            raise r.fail("terrain.source", f"DEM file not found: {sp}")
        source = str(sp)
    size = r.vector(t.get("size", [50, 50]), "terrain.size", 2, integer=True)
    if min(size) < 2:
        raise r.fail("terrain.size", f"expected at least [2, 2] cells, got {list(size)}")
    if size[0] * size[1] > MAX_GRID_CELLS:
        raise r.fail(
            "terrain.size",
            f"{list(size)} is {size[0] * size[1]} cells; the limit is {MAX_GRID_CELLS} cells "
            "(4096 x 4096): use a coarser cell_size or a smaller tile",
        )
    max_slope = t.get("max_slope_deg")
    terrain = TerrainSpec(
        source=source,
        cell_size=r.number(t, "cell_size", "terrain", 1.0, lo=0.0, lo_open=True),
        size=size,
        offset=r.vector(t.get("offset", [0.0, 0.0]), "terrain.offset", 2),
        max_slope_deg=None
        if max_slope is None
        else r.number(t, "max_slope_deg", "terrain", None, lo=0.0, hi=90.0, lo_open=True),
        relief_m=r.number(t, "relief_m", "terrain", 4.0, lo=0.0),
        max_hole_fraction=r.number(
            t, "max_hole_fraction", "terrain", DEFAULT_MAX_HOLE_FRACTION, lo=0.0, hi=1.0
        ),
        max_hole_cells=r.integer(t, "max_hole_cells", "terrain", DEFAULT_MAX_HOLE_CELLS, lo=0),
    )
    if min(terrain.offset) < 0:
        raise r.fail("terrain.offset", f"expected offsets >= 0 metres, got {list(terrain.offset)}")
    rows, cols = terrain.size

    o = r.table(top.get("obstacles"), "obstacles", {"cells", "rects", "map", "random_fraction"})
    cells = r.vectors(o.get("cells", []), "obstacles.cells", 2, integer=True)
    for i, (rr, cc) in enumerate(cells):
        if not (0 <= rr < rows and 0 <= cc < cols):
            raise r.fail(f"obstacles.cells[{i}]", f"cell [{rr}, {cc}] is outside the {rows}x{cols} grid")
    rects = r.vectors(o.get("rects", []), "obstacles.rects", 4, integer=True)
    for i, (r0, c0, r1, c1) in enumerate(rects):
        if not (0 <= r0 <= r1 < rows and 0 <= c0 <= c1 < cols):
            raise r.fail(
                f"obstacles.rects[{i}]",
                f"rect [{r0}, {c0}, {r1}, {c1}] is not an inclusive "
                f"[row0, col0, row1, col1] inside the {rows}x{cols} grid",
            )
    map_path = None
    if "map" in o:
        mp = Path(r.string(o, "map", "obstacles", None))
        map_path = mp if mp.is_absolute() else base / mp
        if not map_path.exists():
            raise r.fail("obstacles.map", f"MovingAI map not found: {map_path}")
    obstacles = ObstacleSpec(
        cells=cells,
        rects=rects,
        map=map_path,
        random_fraction=r.number(o, "random_fraction", "obstacles", 0.0, lo=0.0, hi=0.9),
    )

    c = r.table(top.get("comm"), "comm", {"topology", "edges", "loss", *NETWORK_KEYS})
    comm = CommSpec(
        topology=r.string(c, "topology", "comm", "random", TOPOLOGIES),
        edges=r.vectors(c.get("edges", []), "comm.edges", 2, integer=True),
        loss=r.number(c, "loss", "comm", 0.0, lo=0.0, hi=1.0),
    )
    if comm.loss >= 1.0:
        raise r.fail(
            "comm.loss",
            f"expected a probability < 1 (every message lost never converges), got {comm.loss}",
        )
    if comm.edges and comm.topology != "explicit":
        raise r.fail(
            "comm.edges",
            f'edges are only read with topology = "explicit", got topology {comm.topology!r}',
        )

    a = r.table(
        top.get("allocation"),
        "allocation",
        {"discount", "ugv_estimator", "estimator_budget_s", "sa_threshold", "max_reruns"},
    )
    allocation = AllocationSpec(
        discount=r.number(a, "discount", "allocation", 0.95, lo=0.0, hi=1.0, lo_open=True),
        ugv_estimator=r.string(a, "ugv_estimator", "allocation", "rrtstar", ESTIMATORS),
        estimator_budget_s=r.number(a, "estimator_budget_s", "allocation", 0.01, lo=0.0, lo_open=True),
        sa_threshold=r.number(a, "sa_threshold", "allocation", 0.25, lo=0.0),
        max_reruns=r.integer(a, "max_reruns", "allocation", 3, lo=0),
    )
    v = r.table(top.get("avoidance"), "avoidance", {"danger_radius", "window"})
    avoidance = AvoidanceSpec(
        danger_radius=r.integer(v, "danger_radius", "avoidance", 3, lo=0),
        window=r.integer(v, "window", "avoidance", 5, lo=1),
    )
    u = r.table(top.get("run"), "run", {"time_limit_s", "stuck_timeout_s"})
    run = RunSpec(
        time_limit_s=r.number(u, "time_limit_s", "run", 300.0, lo=0.0, lo_open=True),
        stuck_timeout_s=r.number(u, "stuck_timeout_s", "run", 10.0, lo=0.0, lo_open=True),
    )

    width, depth = terrain.extent_m

    def inside(pt: tuple[float, float], key: str) -> None:
        if not (0.0 <= pt[0] <= width and 0.0 <= pt[1] <= depth):
            raise r.fail(
                key,
                f"point [{pt[0]}, {pt[1]}] m is outside the tile (x in [0, {width}], y in [0, {depth}] m)",
            )

    raw_agents = top.get("agents", [])
    if not isinstance(raw_agents, list) or not raw_agents:
        raise r.fail("agents", "expected at least one [[agents]] table")
    agents: list[AgentSpec] = []
    allowed_agent = {
        "name",
        "kind",
        "start",
        "speed",
        "bundle_limit",
        "controller",
        "altitude",
        "waypoints",
        "fail_at_s",
    }
    for i, ad in enumerate(raw_agents):
        key = f"agents[{i}]"
        ad = r.table(ad, key, allowed_agent)
        kind = r.string(ad, "kind", key, None, AGENT_KINDS) if "kind" in ad else None
        if kind is None:
            raise r.fail(f"{key}.kind", f"missing; expected one of {list(AGENT_KINDS)}")
        if "start" not in ad:
            raise r.fail(f"{key}.start", "missing; expected [x, y] metres")
        if kind == "uav" and "controller" in ad:
            raise r.fail(f"{key}.controller", "controller is for UGVs only; a UAV flies straight legs")
        if kind == "ugv" and "altitude" in ad:
            raise r.fail(f"{key}.altitude", "altitude is for UAVs only")
        ag = AgentSpec(
            id=i,
            name=r.string(ad, "name", key, f"{kind}{i}"),
            kind=kind,
            start=r.vector(ad["start"], f"{key}.start", 2),
            speed=r.number(ad, "speed", key, 1.0, lo=0.0, lo_open=True),
            bundle_limit=r.integer(ad, "bundle_limit", key, 3, lo=1),
            controller=r.string(ad, "controller", key, "astar", CONTROLLERS),
            altitude=r.number(ad, "altitude", key, 10.0, lo=0.0, lo_open=True),
            waypoints=r.vectors(ad.get("waypoints", []), f"{key}.waypoints", 2),
            fail_at_s=None
            if "fail_at_s" not in ad
            else r.number(ad, "fail_at_s", key, None, lo=0.0, lo_open=True),
        )
        inside(ag.start, f"{key}.start")
        for j, w in enumerate(ag.waypoints):
            inside(w, f"{key}.waypoints[{j}]")
        agents.append(ag)

    raw_tasks = top.get("tasks", [])
    if not isinstance(raw_tasks, list):
        raise r.fail("tasks", f"expected a list of [[tasks]] tables, got {raw_tasks!r}")
    tasks: list[TaskSpec] = []
    for i, td in enumerate(raw_tasks):
        key = f"tasks[{i}]"
        td = r.table(td, key, {"name", "kind", "position", "profit", "radius"})
        if "position" not in td:
            raise r.fail(f"{key}.position", "missing; expected [x, y] metres")
        tk = TaskSpec(
            id=i,
            name=r.string(td, "name", key, f"t{i}"),
            kind=r.string(td, "kind", key, "any", TASK_KINDS),
            position=r.vector(td["position"], f"{key}.position", 2),
            profit=r.number(td, "profit", key, 100.0, lo=0.0, lo_open=True),
            radius=r.number(td, "radius", key, 1.0, lo=0.0, lo_open=True),
        )
        inside(tk.position, f"{key}.position")
        tasks.append(tk)

    for group, items in (("agents", agents), ("tasks", tasks)):
        seen: dict[str, int] = {}
        for it in items:
            if it.name in seen:
                raise r.fail(
                    f"{group}[{it.id}].name",
                    f"duplicate name {it.name!r} (also {group}[{seen[it.name]}])",
                )
            seen[it.name] = it.id
    kinds = {ag.kind for ag in agents}
    for tk in tasks:
        if tk.kind != "any" and tk.kind not in kinds:
            raise r.fail(
                f"tasks[{tk.id}].kind",
                f"task {tk.name!r} needs a {tk.kind.upper()} but the team has none",
            )
    n = len(agents)
    for i, (ea, eb) in enumerate(comm.edges):
        if not (0 <= ea < n and 0 <= eb < n) or ea == eb:
            raise r.fail(
                f"comm.edges[{i}]",
                f"edge [{ea}, {eb}] must join two different agent indices in [0, {n - 1}]",
            )
    if comm.topology == "explicit":
        _check_connected(r, n, comm.edges)
    network = parse_network(c, r.fail, loss=comm.loss, agent_names=[ag.name for ag in agents])
    comm = replace(comm, network=network)

    return Scenario(
        name,
        seed,
        terrain,
        obstacles,
        comm,
        allocation,
        avoidance,
        run,
        tuple(agents),
        tuple(tasks),
        path,
    )


def _check_connected(r: _Reader, n: int, edges: tuple[tuple[int, int], ...]) -> None:
    adj: dict[int, set[int]] = {i: set() for i in range(n)}
    for ea, eb in edges:
        adj[ea].add(eb)
        adj[eb].add(ea)
    seen, stack = {0}, [0]
    while stack:
        for j in adj[stack.pop()] - seen:
            seen.add(j)
            stack.append(j)
    if len(seen) != n:
        missing = sorted(set(range(n)) - seen)
        raise r.fail("comm.edges", f"the comm graph is not connected: agents {missing} cannot reach agent 0")
