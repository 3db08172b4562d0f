"""Sweep files: schema, validation and the grid of runs (docs/sweeps.md).

A sweep file (TOML)::

    base = "builtin"            # the built-in default scenario, or a scenario path (relative to this file)
    command = "plan"            # plan | run | validate
    seeds = 10                  # runs per cell of the grid: seeds 0..9 (or a list of seeds)
    [set]                       # optional: overrides applied to every run
    "allocation.ugv_estimator" = "dijkstra"
    [axes]                      # dotted scenario keys -> the values to try (the grid is their product)
    "comm.loss" = [0.0, 0.2, 0.4]
    "comm.topology" = ["ring", "random"]
    [options]                   # optional: settings of the command (see COMMAND_OPTIONS)

Every cell of the grid is built and validated through the scenario loader before any run starts,
so a bad key or value stops the sweep at once with an error that names it. A run's id is a hash of
its overrides and seed, so a sweep that gains seeds or axis values resumes into the same folder.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from mission.names import CONTROLLERS
from mission.scenario import parse_toml, read_text
from models.errors import InputError, ScenarioError
from models.sources import DEM_SOURCES
from sim.sweep.overrides import build_scenario, read_base

COMMANDS = ("plan", "run", "validate")
TOP_KEYS = {"base", "command", "seeds", "axes", "set", "options", "name"}
COMMAND_OPTIONS: dict[str, dict[str, type | tuple[type, ...]]] = {
    "plan": {"optimum": bool, "estimator": str},
    "run": {"duration_s": (int, float), "sensing": bool, "keep_outputs": bool},
    "validate": {},
}
MAX_RUNS = 1_000_000
#: ``validate`` runs take no scenario: their keys (in ``[set]`` or ``[axes]``) are these settings of
#: one ``mps validate`` episode (sim.validation.ValidationConfig); controller and dem are required.
VALIDATE_KEYS: dict[str, type | tuple[type, ...]] = {
    "validate.controller": str,
    "validate.dem": str,
    "validate.size": int,
    "validate.obstacle_fraction": (int, float),
    "validate.path_planner": str,
    "validate.speed_mps": (int, float),
}
NAMED_DEMS = DEM_SOURCES.names()


@dataclass(frozen=True)
class RunTask:
    """One run of a sweep: everything a worker process (or a Ray task) needs, picklable.

    ``params`` are the axis values of its cell (dotted key -> value); ``scenario_toml`` is the
    validated scenario with every override and the seed applied; ``base_path`` anchors its
    relative paths; ``out_dir`` is the run's own folder (used by commands that write files).
    """

    run_id: str
    cell: int
    seed: int
    params: dict[str, Any]
    command: str
    scenario_toml: str
    base_path: str | None
    options: dict[str, Any]
    out_dir: str


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file."""

    path: Path
    name: str
    base: str
    base_path: Path
    command: str
    seeds: tuple[int, ...]
    axes: dict[str, tuple[Any, ...]]
    fixed: dict[str, Any]
    options: dict[str, Any]
    base_data: dict[str, Any] = field(repr=False, compare=False, default_factory=dict)
    base_sha256: str = ""

    def cells(self) -> list[dict[str, Any]]:
        """The grid: one dict of axis values per cell, the first axis varying slowest."""
        keys = list(self.axes)
        return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*self.axes.values())]

    def identity(self) -> dict[str, Any]:
        """What a results folder must share with a sweep to resume into it (not seeds or axes).

        The sweep file's part is its base, command, ``[set]`` and ``[options]``; the base scenario
        enters by path and by the SHA-256 of its content, so an edited base is a different sweep.
        """
        return {
            "base": str(self.base_path),
            "base_sha256": self.base_sha256,
            "command": self.command,
            "set": self.fixed,
            "options": self.options,
        }

    def runs(self, out_dir: Path) -> list[RunTask]:
        """Every run of the sweep (cells x seeds), each scenario built and validated."""
        tasks = []
        for ci, params in enumerate(self.cells()):
            overrides = {**self.fixed, **params}
            for seed in self.seeds:
                if self.command == "validate":
                    tasks.append(self._validate_task(ci, params, overrides, seed, out_dir))
                    continue
                try:
                    _, text = build_scenario(self.base_data, overrides, base_path=self.base_path, seed=seed)
                except ScenarioError as exc:
                    raise ScenarioError(str(exc), path=str(self.path)) from None
                rid = run_id(overrides, seed)
                tasks.append(
                    RunTask(
                        run_id=rid,
                        cell=ci,
                        seed=seed,
                        params=params,
                        command=self.command,
                        scenario_toml=text,
                        base_path=str(self.base_path),
                        options=self.options,
                        out_dir=str(out_dir / "runs" / rid),
                    )
                )
        return tasks

    def _validate_task(
        self, ci: int, params: dict[str, Any], overrides: dict[str, Any], seed: int, out_dir: Path
    ) -> RunTask:
        settings = {k.removeprefix("validate."): v for k, v in overrides.items()}
        dem = settings["dem"]
        if dem not in NAMED_DEMS and not Path(dem).is_absolute():
            settings["dem"] = str((self.path.resolve().parent / dem).resolve())
        rid = run_id(overrides, seed)
        return RunTask(
            run_id=rid,
            cell=ci,
            seed=seed,
            params=params,
            command="validate",
            scenario_toml="",
            base_path=None,
            options={**self.options, "validate": settings},
            out_dir=str(out_dir / "runs" / rid),
        )


def _check_validate_keys(fixed: dict[str, Any], axes: dict[str, tuple[Any, ...]], fail) -> list[str]:
    """``validate`` sweeps: only VALIDATE_KEYS, typed, with a controller and a DEM; returns the DEMs."""
    for where, items in (("set", {k: (v,) for k, v in fixed.items()}), ("axes", axes)):
        for key, values in items.items():
            if key not in VALIDATE_KEYS:
                raise fail(
                    f"{where}.{key}",
                    f"a validate sweep takes no scenario keys; expected one of {sorted(VALIDATE_KEYS)}",
                )
            want = VALIDATE_KEYS[key]
            for v in values:
                if isinstance(v, bool) or not isinstance(v, want):
                    raise fail(f"{where}.{key}", f"expected {want}, got {v!r}")
    for key in ("validate.controller", "validate.dem"):
        if key not in fixed and key not in axes:
            raise fail(key, "missing; a validate sweep needs it in [set] or [axes]")
    dems = list(axes.get("validate.dem", ())) + ([fixed["validate.dem"]] if "validate.dem" in fixed else [])
    ctrls = list(axes.get("validate.controller", ())) + (
        [fixed["validate.controller"]] if "validate.controller" in fixed else []
    )
    for c in ctrls:
        try:
            CONTROLLERS.check(c)
        except InputError as exc:
            raise fail("validate.controller", str(exc)) from None
    return dems


def run_id(overrides: dict[str, Any], seed: int) -> str:
    """A stable id of a run: 12 hex digits of the SHA-1 of its overrides and seed."""
    doc = json.dumps({"overrides": overrides, "seed": seed}, sort_keys=True, default=str)
    return hashlib.sha1(doc.encode()).hexdigest()[:12]


def builtin_base() -> Path:
    """The built-in default scenario file (package data ``mission/scenarios/default.toml``)."""
    ref = resources.files("mission").joinpath("scenarios", "default.toml")
    path = Path(str(ref))
    if not path.is_file():
        raise InputError("the built-in scenario is missing from the package", path=str(path))
    return path


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file; every cell's scenario is checked later by :meth:`SweepSpec.runs`."""
    p = Path(path)
    return parse_sweep(parse_toml(read_text(p, "sweep file", InputError), str(p), InputError), p)


def parse_sweep(data: dict[str, Any], path: Path) -> SweepSpec:
    """Validate sweep ``data`` read from ``path`` (relative base paths resolve against its folder)."""
    src = str(path)

    def fail(key: str, msg: str) -> InputError:
        return InputError(msg, path=src, field=key)

    for k in data:
        if k not in TOP_KEYS:
            raise fail(k, f"unknown key {k!r}; expected one of {sorted(TOP_KEYS)}")
    base = data.get("base", "builtin")
    if not isinstance(base, str) or not base:
        raise fail("base", f'expected "builtin" or a scenario path, got {base!r}')
    if base == "builtin":
        base_path = builtin_base()
    else:
        bp = Path(base)
        base_path = (bp if bp.is_absolute() else path.resolve().parent / bp).resolve()
        if not base_path.is_file():
            raise fail("base", f"scenario file not found: {base_path}")
    command = data.get("command", "plan")
    if command not in COMMANDS:
        raise fail("command", f"expected one of {list(COMMANDS)}, got {command!r}")
    seeds_raw = data.get("seeds", 1)
    if isinstance(seeds_raw, bool):
        raise fail("seeds", f"expected a count >= 1 or a list of seeds >= 0, got {seeds_raw!r}")
    if isinstance(seeds_raw, int):
        if seeds_raw < 1:
            raise fail("seeds", f"expected a count >= 1, got {seeds_raw}")
        seeds = tuple(range(seeds_raw))
    elif isinstance(seeds_raw, list) and seeds_raw:
        if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds_raw):
            raise fail("seeds", f"expected a list of integers >= 0, got {seeds_raw!r}")
        if len(set(seeds_raw)) != len(seeds_raw):
            raise fail("seeds", f"expected distinct seeds, got {seeds_raw!r}")
        seeds = tuple(seeds_raw)
    else:
        raise fail("seeds", f"expected a count >= 1 or a list of seeds >= 0, got {seeds_raw!r}")
    axes_raw = data.get("axes", {})
    if not isinstance(axes_raw, dict):
        raise fail("axes", f"expected a table of dotted keys -> lists of values, got {axes_raw!r}")
    axes: dict[str, tuple[Any, ...]] = {}
    for key, values in axes_raw.items():
        if isinstance(values, dict):
            raise fail(f"axes.{key}", 'expected a list of values; quote dotted keys ("comm.loss" = [...])')
        if not isinstance(values, list) or not values:
            raise fail(f"axes.{key}", f"expected a non-empty list of values, got {values!r}")
        axes[key] = tuple(values)
    fixed = data.get("set", {})
    if not isinstance(fixed, dict) or any(isinstance(v, dict) for v in fixed.values()):
        raise fail("set", 'expected a table of quoted dotted keys -> values ("comm.loss" = 0.1)')
    for key in fixed:
        if key in axes:
            raise fail(f"set.{key}", "is also an axis; keep it in one place")
    options = data.get("options", {})
    if not isinstance(options, dict):
        raise fail("options", f"expected a table, got {options!r}")
    allowed = COMMAND_OPTIONS[command]
    for k, v in options.items():
        if k not in allowed:
            raise fail(f"options.{k}", f"unknown option for {command!r}; expected one of {sorted(allowed)}")
        if (isinstance(v, bool) and allowed[k] is not bool) or not isinstance(v, allowed[k]):
            raise fail(f"options.{k}", f"expected {allowed[k]}, got {v!r}")
    if command == "validate":
        for dem in _check_validate_keys(fixed, axes, fail):
            if dem not in NAMED_DEMS:
                dp = Path(dem) if Path(dem).is_absolute() else path.resolve().parent / dem
                if not dp.is_file():
                    raise fail("validate.dem", f"DEM file not found: {dp}")
    n = len(seeds)
    for values in axes.values():
        n *= len(values)
    if n > MAX_RUNS:
        raise fail("axes", f"{n} runs is more than the {MAX_RUNS} a sweep may hold")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise fail("name", f"expected a non-empty string, got {name!r}")
    return SweepSpec(
        path=path,
        name=name,
        base=base,
        base_path=base_path,
        command=command,
        seeds=seeds,
        axes=axes,
        fixed=dict(fixed),
        options=dict(options),
        base_data=read_base(base_path),
        base_sha256=file_sha256(base_path),
    )


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes (the content identity of a base scenario or a sweep file)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
