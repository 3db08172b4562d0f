"""Scenario files, version 1 (SCENARIO.md): TOML in, a validated frozen `Scenario` out.

Every violation raises :class:`models.errors.ScenarioError` naming the file, the dotted key (with
the line where it can be found) and the value against what was expected. Unknown keys are errors.
Checks that need the terrain or the obstacle grid (a start inside a blocked cell) live in
:mod:`mission.grid`.

The pieces: the schema (:mod:`mission.scenario_schema`), the typed TOML reader
(:mod:`mission.toml_reader`), the ``[comm]`` table (:mod:`mission.scenario_comm`), and here the
loader, one reader function per table. Names (controllers, UGV estimators, DEM sources, topologies)
are checked against their registries (:mod:`mission.names`, :mod:`models.sources`,
:data:`mission.comm.TOPOLOGIES`). Every name of those modules is importable from here too.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mission.names import CONTROLLERS, UGV_ESTIMATORS, scenario_controllers
from mission.scenario_comm import CommSpec, check_comm_agents, read_comm
from mission.scenario_schema import (
    AGENT_KINDS,
    MAX_GRID_CELLS,
    SUPPORTED_VERSION,
    TASK_KINDS,
    AgentSpec,
    AllocationSpec,
    AvoidanceSpec,
    ObstacleSpec,
    RunSpec,
    Scenario,
    TaskSpec,
    TerrainSpec,
)
from mission.toml_reader import TomlReader, parse_toml, read_text
from models.dem import DEFAULT_MAX_HOLE_CELLS, DEFAULT_MAX_HOLE_FRACTION
from models.errors import InputError, ScenarioError
from models.sources import DEM_SUFFIXES, looks_like_dem, tile_sources

#: The top-level tables and keys of a scenario file.
TOP_KEYS = {"version", "name", "seed", "terrain", "obstacles", "comm", "allocation", "avoidance", "run"}
TABLES = frozenset({"terrain", "obstacles", "comm", "allocation", "avoidance", "run", "agents", "tasks"})
AGENT_KEYS = {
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
TASK_KEYS = {"name", "kind", "position", "profit", "radius"}
TERRAIN_KEYS = {
    "source",
    "cell_size",
    "size",
    "offset",
    "max_slope_deg",
    "relief_m",
    "max_hole_fraction",
    "max_hole_cells",
}


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; relative paths inside it resolve against its folder."""
    return parse_scenario(read_text(path, "scenario file"), path=Path(path))


def parse_scenario(text: str, path: str | Path | None = None) -> Scenario:
    """Validate scenario TOML ``text``; ``path`` names it in errors and anchors relative paths."""
    src = str(path) if path is not None else "<scenario>"
    base = Path(path).resolve().parent if path is not None else Path.cwd()
    data = parse_toml(text, src)
    return _build(_reader(src, text), data, base, Path(path) if path is not None else None)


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
            line = _reader(src, Path(scenario.path).read_text(encoding="utf-8")).line_of(key)
        except (OSError, UnicodeDecodeError):
            line = None
    return error(message, path=src, field=key, line=line)


def _reader(src: str, text: str) -> TomlReader:
    return TomlReader(src, text, TABLES, ScenarioError)


def _build(r: TomlReader, data: dict, base: Path, path: Path | None) -> Scenario:
    top = r.table(data, "", TOP_KEYS | {"agents", "tasks"})
    if "version" in top:
        version = top["version"]
        if type(version) is not int or version != SUPPORTED_VERSION:
            raise r.fail(
                "version",
                f"unsupported scenario version {version!r}; this mps reads version {SUPPORTED_VERSION}",
            )
    name = r.string(top, "name", "", path.stem if path else "scenario")
    seed = r.integer(top, "seed", "", 0, lo=0)
    terrain = _terrain(r, top.get("terrain"), base)
    obstacles = _obstacles(r, top.get("obstacles"), terrain, base)
    comm = read_comm(r, top.get("comm"))
    allocation = _allocation(r, top.get("allocation"))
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
    agents = _agents(r, top.get("agents", []), terrain)
    tasks = _tasks(r, top.get("tasks", []), terrain)
    _check_team(r, agents, tasks)
    comm = check_comm_agents(r, comm, top.get("comm"), [ag.name for ag in agents])
    return Scenario(name, seed, terrain, obstacles, comm, allocation, avoidance, run, agents, tasks, path)


def _terrain(r: TomlReader, data: Any, base: Path) -> TerrainSpec:
    t = r.table(data, "terrain", TERRAIN_KEYS)
    source = r.string(t, "source", "terrain", "builtin")
    if source not in tile_sources():  # a DEM path (the tile-set sources are the policy floor's)
        sp = Path(source)
        if not looks_like_dem(sp):
            raise r.fail(
                "terrain.source",
                f"expected one of {list(tile_sources())} or a DEM path "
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
    return terrain


def _obstacles(r: TomlReader, data: Any, terrain: TerrainSpec, base: Path) -> ObstacleSpec:
    rows, cols = terrain.size
    o = r.table(data, "obstacles", {"cells", "rects", "map", "random_fraction"})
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
    return ObstacleSpec(
        cells=cells,
        rects=rects,
        map=map_path,
        random_fraction=r.number(o, "random_fraction", "obstacles", 0.0, lo=0.0, hi=0.9),
    )


def _allocation(r: TomlReader, data: Any) -> AllocationSpec:
    a = r.table(
        data,
        "allocation",
        {"discount", "ugv_estimator", "estimator_budget_s", "sa_threshold", "max_reruns"},
    )
    return AllocationSpec(
        discount=r.number(a, "discount", "allocation", 0.95, lo=0.0, hi=1.0, lo_open=True),
        ugv_estimator=r.name(a, "ugv_estimator", "allocation", "rrtstar", UGV_ESTIMATORS),
        estimator_budget_s=r.number(a, "estimator_budget_s", "allocation", 0.01, lo=0.0, lo_open=True),
        sa_threshold=r.number(a, "sa_threshold", "allocation", 0.25, lo=0.0),
        max_reruns=r.integer(a, "max_reruns", "allocation", 3, lo=0),
    )


def _inside(r: TomlReader, terrain: TerrainSpec, pt: tuple[float, float], key: str) -> None:
    width, depth = terrain.extent_m
    if not (0.0 <= pt[0] <= width and 0.0 <= pt[1] <= depth):
        raise r.fail(
            key,
            f"point [{pt[0]}, {pt[1]}] m is outside the tile (x in [0, {width}], y in [0, {depth}] m)",
        )


def _agents(r: TomlReader, raw_agents: Any, terrain: TerrainSpec) -> tuple[AgentSpec, ...]:
    if not isinstance(raw_agents, list) or not raw_agents:
        raise r.fail("agents", "expected at least one [[agents]] table")
    agents: list[AgentSpec] = []
    for i, ad in enumerate(raw_agents):
        key = f"agents[{i}]"
        ad = r.table(ad, key, AGENT_KEYS)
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
            controller=r.name(ad, "controller", key, "astar", CONTROLLERS, scenario_controllers()),
            altitude=r.number(ad, "altitude", key, 10.0, lo=0.0, lo_open=True),
            waypoints=r.vectors(ad.get("waypoints", []), f"{key}.waypoints", 2),
            fail_at_s=None
            if "fail_at_s" not in ad
            else r.number(ad, "fail_at_s", key, None, lo=0.0, lo_open=True),
        )
        _inside(r, terrain, ag.start, f"{key}.start")
        for j, w in enumerate(ag.waypoints):
            _inside(r, terrain, w, f"{key}.waypoints[{j}]")
        agents.append(ag)
    return tuple(agents)


def _tasks(r: TomlReader, raw_tasks: Any, terrain: TerrainSpec) -> tuple[TaskSpec, ...]:
    if not isinstance(raw_tasks, list):
        raise r.fail("tasks", f"expected a list of [[tasks]] tables, got {raw_tasks!r}")
    tasks: list[TaskSpec] = []
    for i, td in enumerate(raw_tasks):
        key = f"tasks[{i}]"
        td = r.table(td, key, TASK_KEYS)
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
        _inside(r, terrain, tk.position, f"{key}.position")
        tasks.append(tk)
    return tuple(tasks)


def _check_team(r: TomlReader, agents: tuple[AgentSpec, ...], tasks: tuple[TaskSpec, ...]) -> None:
    """Unique names per group, and no task for a kind of robot the team lacks."""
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


__all__ = [
    "AGENT_KINDS",
    "MAX_GRID_CELLS",
    "SUPPORTED_VERSION",
    "TASK_KINDS",
    "AgentSpec",
    "AllocationSpec",
    "AvoidanceSpec",
    "CommSpec",
    "ObstacleSpec",
    "RunSpec",
    "Scenario",
    "TaskSpec",
    "TerrainSpec",
    "TomlReader",
    "load_scenario",
    "parse_scenario",
    "parse_toml",
    "read_text",
    "scenario_error",
]
