"""Property-based bad input (hypothesis): malformed scenarios, sweep files and DEM arrays.

Every generated case is bad input by construction. Each goes through the real CLI in this process
(``scripts.mps.main``; ``mps plan``, ``mps sweep``, ``mps terrain``) in a fresh folder that holds only
the input file, and must exit 2 with exactly one line on stderr, nothing on stdout and no file
written. Classes: wrong types, NaN/inf, out of range, missing keys, extra (unknown) keys, binary
bytes, truncated bytes (every cut of a valid file; a cut that is still a valid file is counted
apart and not run). ``pytest tests/test_fuzz_inputs.py -s`` prints the number of cases per class
(docs/reliability.md quotes them). Examples are derandomized: the same cases on every run.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import io
import math
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scripts.mps
from mission.scenario import load_scenario
from models.errors import InputError
from sim.sweep import load_sweep, to_toml

CASES: Counter = Counter()  # (input kind, class) -> cases run through the CLI
STILL_VALID: Counter = Counter()  # truncations that are still a valid file (not bad input)

FUZZ = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


SWEEP_BASE: list[Path] = []  # the valid base scenario of the sweep cases (set by fuzz_env)


@pytest.fixture(autouse=True, scope="module")
def fuzz_env(tmp_path_factory):
    """Build the `mps` parser once (it is the same for every call): ~1 ms per CLI call, not ~25.

    Also writes the base scenario that every sweep case names, and prints the counts at the end.
    """
    real = scripts.mps.build_parser
    scripts.mps.build_parser = functools.cache(real)
    base = tmp_path_factory.mktemp("fuzz") / "base.toml"
    base.write_bytes(scenario_toml(BASE))
    SWEEP_BASE[:] = [base]
    yield
    scripts.mps.build_parser = real
    lines = [f"  {kind:<9} {cls:<12} {n:>5}" for (kind, cls), n in sorted(CASES.items())]
    total = sum(CASES.values())
    print(f"\nfuzz cases by class (all exit 2, one line, nothing written): {total}")
    print("\n".join(lines))
    print(f"  truncations still valid (not run): {dict(STILL_VALID)}")


def run_bad(kind: str, cls: str, name: str, data: bytes, argv: list[str]) -> str:
    """Write ``data`` as ``name`` in a fresh folder, run ``mps argv`` there; assert the contract.

    ``argv`` may hold ``{in}`` and ``{out}`` (the input file, an output folder in the same place).
    Returns the error line.
    """
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / name
        src.write_bytes(data)
        args = [a.replace("{in}", str(src)).replace("{out}", str(Path(tmp) / "out")) for a in argv]
        err, out = io.StringIO(), io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                status = scripts.mps.main(args)
            except SystemExit as exc:
                status = exc.code
        text = err.getvalue()
        left = sorted(str(p.relative_to(tmp)) for p in Path(tmp).rglob("*"))
    case = f"{kind}/{cls}: {data[:300]!r}"
    assert status == 2, f"{case}\nexit {status}: {text}"
    assert text.count("\n") == 1 and text.endswith("\n") and "Traceback" not in text, f"{case}\n{text!r}"
    assert out.getvalue() == "", case
    assert left == [name], f"{case}\nwrote {left}"
    CASES[kind, cls] += 1
    return text


# ------------------------------------------------------------------------------------------ scenarios

BASE: dict[str, Any] = {
    "name": "fuzz",
    "seed": 3,
    "terrain": {
        "source": "flat",
        "cell_size": 1.0,
        "size": [8, 10],
        "offset": [0.0, 0.0],
        "max_slope_deg": 30.0,
        "relief_m": 2.0,
        "max_hole_fraction": 0.01,
        "max_hole_cells": 400,
    },
    "obstacles": {"cells": [[7, 9]], "rects": [[6, 0, 6, 1]], "random_fraction": 0.0},
    "comm": {"topology": "ring", "loss": 0.0},
    "allocation": {
        "discount": 0.95,
        "ugv_estimator": "dijkstra",
        "estimator_budget_s": 0.01,
        "sa_threshold": 0.25,
        "max_reruns": 1,
    },
    "avoidance": {"danger_radius": 2, "window": 3},
    "run": {"time_limit_s": 30.0, "stuck_timeout_s": 5.0},
    "agents": [
        {
            "name": "ugv1",
            "kind": "ugv",
            "start": [1.5, 1.5],
            "speed": 1.0,
            "bundle_limit": 2,
            "controller": "astar",
        },
        {"name": "uav1", "kind": "uav", "start": [8.5, 6.5], "speed": 2.0, "altitude": 5.0},
    ],
    "tasks": [{"name": "t1", "kind": "any", "position": [4.5, 4.5], "profit": 10.0, "radius": 1.0}],
}
PLAN = ["plan", "{in}", "--out", "{out}", "--quiet", "--no-png"]

# (path, kind, bounds): kind num (lo, hi, lo_open, hi_open), int (lo), str (choices), point (x, y max),
# pos (>= 0), size, cells (rows, cols).
FIELDS: list[tuple[tuple, str, Any]] = [
    (("seed",), "int", 0),
    (("name",), "str", None),
    (("terrain", "source"), "str", ("builtin", "flat", "procedural")),
    (("terrain", "cell_size"), "num", (0.0, None, True, False)),
    (("terrain", "size"), "size", None),
    (("terrain", "offset"), "pos", None),
    (("terrain", "max_slope_deg"), "num", (0.0, 90.0, True, False)),
    (("terrain", "relief_m"), "num", (0.0, None, False, False)),
    (("terrain", "max_hole_fraction"), "num", (0.0, 1.0, False, False)),
    (("terrain", "max_hole_cells"), "int", 0),
    (("obstacles", "cells"), "cells", (8, 10)),
    (("obstacles", "random_fraction"), "num", (0.0, 0.9, False, False)),
    (("comm", "topology"), "str", ("complete", "star", "ring", "line", "random", "explicit")),
    (("comm", "loss"), "num", (0.0, 1.0, False, True)),
    (("allocation", "discount"), "num", (0.0, 1.0, True, False)),
    (("allocation", "ugv_estimator"), "str", ("rrtstar", "prm", "dijkstra")),
    (("allocation", "estimator_budget_s"), "num", (0.0, None, True, False)),
    (("allocation", "sa_threshold"), "num", (0.0, None, False, False)),
    (("allocation", "max_reruns"), "int", 0),
    (("avoidance", "danger_radius"), "int", 0),
    (("avoidance", "window"), "int", 1),
    (("run", "time_limit_s"), "num", (0.0, None, True, False)),
    (("agents", 0, "kind"), "str", ("ugv", "uav")),
    (("agents", 0, "start"), "point", (10.0, 8.0)),
    (("agents", 0, "speed"), "num", (0.0, None, True, False)),
    (("agents", 0, "bundle_limit"), "int", 1),
    (("agents", 0, "controller"), "str", ("astar", "a2c", "dqn", "q", "ga")),
    (("agents", 1, "altitude"), "num", (0.0, None, True, False)),
    (("tasks", 0, "position"), "point", (10.0, 8.0)),
    (("tasks", 0, "profit"), "num", (0.0, None, True, False)),
    (("tasks", 0, "radius"), "num", (0.0, None, True, False)),
    (("tasks", 0, "kind"), "str", ("ugv", "uav", "any")),
]
REQUIRED = [
    ("agents",),
    ("agents", 0, "kind"),
    ("agents", 0, "start"),
    ("agents", 1, "start"),
    ("tasks", 0, "position"),
]
TABLES = [
    (),
    ("terrain",),
    ("obstacles",),
    ("comm",),
    ("allocation",),
    ("avoidance",),
    ("run",),
    ("agents", 0),
    ("tasks", 0),
]
#: Every key the scenario schema knows (an "extra" key is none of these).
KNOWN_KEYS = {
    *(k for t in ("terrain", "obstacles", "comm", "allocation", "avoidance", "run") for k in BASE[t]),
    *BASE,
    *(k for a in BASE["agents"] for k in a),
    *BASE["tasks"][0],
    "version",
    "map",
    "rects",
    "edges",
    "waypoints",
    "fail_at_s",
    "stuck_timeout_s",
}

finite = st.floats(allow_nan=False, allow_infinity=False, width=32)
nonfinite = st.sampled_from([math.nan, math.inf, -math.inf])
short_text = st.text(max_size=6)


def wrong_type(kind: str) -> st.SearchStrategy:
    """Values of another TOML type than ``kind`` takes."""
    if kind == "num":
        return st.one_of(short_text, st.booleans(), st.lists(st.integers(), max_size=2), st.just({"a": 1}))
    if kind == "int":
        return st.one_of(finite, short_text, st.booleans(), st.lists(st.integers(), max_size=2))
    if kind == "str":
        return st.one_of(st.integers(), finite, st.booleans(), st.lists(short_text, max_size=2))
    if kind == "cells":
        return st.one_of(
            st.integers(),
            short_text,
            st.lists(st.lists(finite, min_size=2, max_size=2), min_size=1, max_size=2).filter(
                lambda v: any(not float(x).is_integer() for row in v for x in row)
            ),
        )
    # vectors: a scalar, a string, the wrong length, wrong element types
    elem = finite if kind in ("point", "pos") else st.integers(2, 20)
    return st.one_of(
        finite,
        short_text,
        st.booleans(),
        st.lists(elem, max_size=1),
        st.lists(elem, min_size=3, max_size=4),
        st.lists(short_text, min_size=2, max_size=2),
    )


def not_finite(kind: str) -> st.SearchStrategy:
    """NaN or an infinity where ``kind`` is read (a number, or inside a vector)."""
    if kind in ("num", "int"):
        return nonfinite
    if kind == "cells":
        return st.tuples(nonfinite, st.integers(0, 5)).map(lambda t: [list(t)])
    return st.tuples(nonfinite, st.floats(0.0, 5.0)).flatmap(lambda t: st.permutations(list(t)))


def out_of_range(kind: str, bounds: Any) -> st.SearchStrategy:
    """A value of the right type outside what ``kind`` with ``bounds`` accepts."""
    if kind == "num":
        lo, hi, lo_open, hi_open = bounds
        below = st.floats(max_value=lo, exclude_max=not lo_open, allow_nan=False, allow_infinity=False)
        if hi is None:
            return below
        above = st.floats(min_value=hi, exclude_min=not hi_open, allow_nan=False, allow_infinity=False)
        return st.one_of(below, above)
    if kind == "int":
        return st.integers(max_value=bounds - 1)
    if kind == "str":
        if bounds is None:
            return st.just("")
        return st.text(max_size=12).filter(lambda s: s not in bounds)
    if kind == "size":
        return st.one_of(
            st.lists(st.integers(max_value=1), min_size=2, max_size=2),
            st.tuples(st.integers(4097, 10**9), st.integers(4097, 10**9)).map(list),
        )
    if kind == "pos":
        return st.tuples(st.floats(max_value=-1e-6, allow_infinity=False), st.floats(0.0, 5.0)).flatmap(
            lambda t: st.permutations(list(t))
        )
    if kind == "cells":
        return (
            st.tuples(st.integers(8, 10**6), st.integers(-(10**6), -1))
            .flatmap(lambda t: st.permutations(list(t)))
            .map(lambda rc: [rc])
        )
    xmax, ymax = bounds  # a point off the tile
    off = st.one_of(
        st.floats(max_value=-1e-3, allow_infinity=False),
        st.floats(min_value=xmax + 1e-3, allow_infinity=False),
    )
    return st.tuples(off, st.floats(0.0, ymax)).flatmap(lambda t: st.permutations(list(t)))


def changed(base: dict[str, Any], path: tuple, value: Any = None, *, delete: bool = False) -> dict[str, Any]:
    """A deep copy of ``base`` with the key at ``path`` (keys, list indices) set to ``value`` or deleted."""
    data = copy.deepcopy(base)
    node = data
    for part in path[:-1]:
        node = node[part]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


def with_value(path: tuple, value: Any) -> dict[str, Any]:
    return changed(BASE, path, value)


def without(path: tuple) -> dict[str, Any]:
    return changed(BASE, path, delete=True)


def scenario_toml(data: dict[str, Any]) -> bytes:
    return to_toml(data).encode("utf-8")


def dotted(path: tuple) -> str:
    """``("agents", 0, "start")`` -> ``agents[0].start``: how the loader names the key."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def fields(kinds: set[str] | None = None) -> st.SearchStrategy:
    return st.sampled_from([f for f in FIELDS if kinds is None or f[1] in kinds])


def test_base_scenario_is_valid(tmp_path):
    p = tmp_path / "s.toml"
    p.write_bytes(scenario_toml(BASE))
    assert load_scenario(p).name == "fuzz"
    assert scripts.mps.main(["plan", str(p), "--out", str(tmp_path / "out"), "--quiet", "--no-png"]) == 0


#: Bad-value classes: (the field kinds they apply to, None: all; the strategy of a bad value).
BAD_VALUES = {
    "wrong type": (None, lambda kind, bounds: wrong_type(kind)),
    "NaN/inf": ({"num", "int", "point", "pos", "cells"}, lambda kind, bounds: not_finite(kind)),
    "out of range": (None, out_of_range),
}


@pytest.mark.parametrize("cls", list(BAD_VALUES))
@FUZZ
@given(data=st.data())
def test_scenario_bad_values(cls, data):
    kinds, strategy = BAD_VALUES[cls]
    path, kind, bounds = data.draw(fields(kinds))
    value = data.draw(strategy(kind, bounds))
    line = run_bad("scenario", cls, "s.toml", scenario_toml(with_value(path, value)), PLAN)
    assert dotted(path) in line, line


@settings(FUZZ, max_examples=len(REQUIRED) * 2)
@given(st.sampled_from(REQUIRED), st.booleans())
def test_scenario_missing_keys(path, empty):
    data = with_value(path, []) if empty and path == ("agents",) else without(path)
    line = run_bad("scenario", "missing key", "s.toml", scenario_toml(data), PLAN)
    assert f"{dotted(path)}" in line and ("missing" in line or "at least one" in line), line


@FUZZ
@given(st.sampled_from(TABLES), st.from_regex(r"\A[a-z][a-z_]{0,11}\Z"), st.integers())
def test_scenario_extra_keys(table, key, value):
    key = key if key not in KNOWN_KEYS else key + "x"
    if key in KNOWN_KEYS:
        key = "x_" + key
    line = run_bad("scenario", "extra key", "s.toml", scenario_toml(with_value((*table, key), value)), PLAN)
    assert "unknown key" in line and key in line


def binary_bytes() -> st.SearchStrategy:
    """Bytes that are not UTF-8 (a 0xff byte) or UTF-8 that TOML refuses (a NUL)."""
    return st.tuples(st.binary(max_size=120), st.sampled_from([b"\xff", b"\x00", b"\x89PNG\r\n\x1a\n"])).map(
        lambda t: t[1] + t[0]
    )


@FUZZ
@given(binary_bytes())
def test_scenario_binary(blob):
    run_bad("scenario", "binary", "s.toml", blob, PLAN)


def test_scenario_truncated_at_every_byte():
    """Every prefix of a valid scenario file: refused (exit 2, one line) or still a valid scenario."""
    raw = scenario_toml(BASE)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "s.toml"
        for n in range(len(raw)):
            p.write_bytes(raw[:n])
            try:
                load_scenario(p)
            except InputError:
                run_bad("scenario", "truncated", "s.toml", raw[:n], PLAN)
            else:
                STILL_VALID["scenario"] += 1
    assert CASES["scenario", "truncated"] > len(raw) // 2


# -------------------------------------------------------------------------------------------- sweeps

SWEEP: dict[str, Any] = {
    "name": "fz",
    "base": "base.toml",
    "command": "plan",
    "seeds": 2,
    "set": {"allocation.ugv_estimator": "dijkstra"},
    "axes": {"comm.loss": [0.0, 0.1]},
    "options": {"optimum": False},
}
SWEEP_CLI = ["sweep", "{in}", "--out", "{out}", "--workers", "0", "--quiet"]


def run_bad_sweep(cls: str, data: bytes | dict[str, Any]) -> str:
    """Run a sweep case (bytes, or sweep data whose ``base.toml`` is the shared valid base)."""
    blob = data if isinstance(data, bytes) else sweep_toml(data)
    return run_bad("sweep", cls, "sw.toml", blob, SWEEP_CLI)


def sweep_toml(data: dict[str, Any]) -> bytes:
    """The sweep as TOML, its ``base = "base.toml"`` pointing at the shared valid base scenario."""
    return to_toml(data).encode("utf-8").replace(b'"base.toml"', b'"' + str(SWEEP_BASE[0]).encode() + b'"')


def sweep_with(key: tuple, value: Any) -> dict[str, Any]:
    return changed(SWEEP, key, value)


def test_base_sweep_is_valid(tmp_path):
    p = tmp_path / "sw.toml"
    p.write_bytes(sweep_toml(SWEEP))
    assert len(load_sweep(p).runs(tmp_path / "out")) == 4


SWEEP_WRONG = st.one_of(
    st.tuples(
        st.just(("base",)), st.one_of(st.integers(), st.lists(st.integers(), max_size=2), st.booleans())
    ),
    st.tuples(st.just(("command",)), st.one_of(st.integers(), finite, st.lists(short_text, max_size=1))),
    st.tuples(
        st.just(("seeds",)),
        st.one_of(short_text, finite, st.booleans(), st.lists(short_text, min_size=1, max_size=3)),
    ),
    st.tuples(st.just(("axes",)), st.one_of(st.integers(), short_text, st.lists(st.integers(), max_size=2))),
    st.tuples(st.just(("axes", "comm.loss")), st.one_of(finite, short_text, st.just([]))),
    st.tuples(
        st.just(("axes", "comm.loss")), st.lists(st.one_of(short_text, st.booleans()), min_size=1, max_size=2)
    ),
    st.tuples(st.just(("set",)), st.one_of(st.integers(), st.lists(st.integers(), max_size=2))),
    st.tuples(st.just(("options", "optimum")), st.one_of(short_text, st.integers(), finite)),
    st.tuples(st.just(("name",)), st.one_of(st.integers(), st.booleans())),
)


@FUZZ
@given(SWEEP_WRONG)
def test_sweep_wrong_types(case):
    key, value = case
    line = run_bad_sweep("wrong type", sweep_with(key, value))
    assert key[-1] in line, line


@FUZZ
@given(st.sampled_from([("seeds",), ("axes", "comm.loss"), ("set", "comm.loss")]), nonfinite)
def test_sweep_nan_inf(key, value):
    line = run_bad_sweep("NaN/inf", sweep_with(key, [value] if key[0] == "axes" else value))
    assert key[-1] in line, line


SWEEP_RANGE = st.one_of(
    st.tuples(st.just(("seeds",)), st.integers(max_value=0)),
    st.tuples(st.just(("seeds",)), st.lists(st.integers(max_value=-1), min_size=1, max_size=3)),
    st.tuples(st.just(("seeds",)), st.integers(0, 9).map(lambda s: [s, s])),
    st.tuples(
        st.just(("command",)), st.text(max_size=8).filter(lambda s: s not in ("plan", "run", "validate"))
    ),
    st.tuples(st.just(("base",)), st.from_regex(r"\A[a-z]{1,8}\.toml\Z")),
    st.tuples(
        st.just(("axes", "comm.loss")),
        st.lists(st.floats(min_value=1.0, allow_infinity=False), min_size=1, max_size=2),
    ),
    st.tuples(
        st.just(("axes", "agents[0].speed")),
        st.lists(st.floats(max_value=0.0, allow_infinity=False), min_size=1, max_size=2),
    ),
    st.tuples(st.just(("axes", "agents[5].speed")), st.just([1.0])),
    st.tuples(
        st.just(("set", "allocation.ugv_estimator")),
        st.text(max_size=8).filter(lambda s: s not in ("rrtstar", "prm", "dijkstra")),
    ),
    st.tuples(st.just(("set", "team.ugvs")), st.integers(max_value=-1)),
)


@FUZZ
@given(SWEEP_RANGE)
def test_sweep_out_of_range(case):
    key, value = case
    line = run_bad_sweep("out of range", sweep_with(key, value))
    assert key[-1].split("[")[0] in line, line


@settings(FUZZ, max_examples=4)
@given(st.sampled_from(["base file", "validate controller", "validate dem", "agents"]))
def test_sweep_missing(what):
    if what == "base file":
        data = sweep_with(("base",), "no_such_base.toml")
    elif what == "agents":  # the overrides leave the scenario without its required agents
        data = sweep_with(("set", "team.ugvs"), 0)
        data["set"]["team.uavs"] = 0
    else:
        data = sweep_with(("command",), "validate")
        data["set"] = (
            {"validate.dem": "flat"} if what == "validate controller" else {"validate.controller": "astar"}
        )
        data["axes"] = {}
        data["options"] = {}
    run_bad_sweep("missing key", data)


@FUZZ
@given(
    st.sampled_from([(), ("options",), ("axes",), ("set",)]),
    st.from_regex(r"\A[a-z][a-z_]{0,10}\Z"),
)
def test_sweep_extra_keys(table, key):
    if table in ((), ("options",)):
        key = "x_" + key  # no sweep key or option starts with x_
        data = sweep_with((*table, key), 1)
    else:
        data = sweep_with((*table, f"terrain.x_{key}"), [1] if table == ("axes",) else 1)
        key = f"x_{key}"
    line = run_bad_sweep("extra key", data)
    assert key in line and "unknown" in line, line


@FUZZ
@given(binary_bytes())
def test_sweep_binary(blob):
    run_bad_sweep("binary", blob)


def test_sweep_truncated_at_every_byte(tmp_path):
    """Every prefix of a valid sweep file: refused with one line, or still a valid sweep (not run)."""
    raw = sweep_toml(SWEEP)
    p = tmp_path / "sw.toml"
    for n in range(len(raw)):
        p.write_bytes(raw[:n])
        try:
            load_sweep(p).runs(tmp_path / "out")
        except InputError:
            run_bad_sweep("truncated", raw[:n])
        else:
            STILL_VALID["sweep"] += 1
    assert CASES["sweep", "truncated"] > len(raw) // 4


# ---------------------------------------------------------------------------------------------- DEMs

TERRAIN_CLI = ["terrain", "{in}", "--out", "{out}", "--json", "--quiet"]


def npy_bytes(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=True)
    return buf.getvalue()


def npz_bytes(**arrays: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


shapes_2d = st.tuples(st.integers(2, 9), st.integers(2, 9))
WRONG_DTYPE = st.one_of(
    shapes_2d.map(lambda s: np.ones(s, dtype=bool)),
    shapes_2d.map(lambda s: np.ones(s, dtype=complex)),
    shapes_2d.map(lambda s: np.full(s, "a", dtype="U3")),
    shapes_2d.map(lambda s: np.full(s, np.datetime64("2020-01-01"))),
    shapes_2d.map(lambda s: np.full(s, None, dtype=object)),
)


@FUZZ
@given(WRONG_DTYPE, st.booleans())
def test_dem_wrong_dtype(arr, as_npz):
    if as_npz and arr.dtype != object:
        run_bad("dem", "wrong type", "d.npz", npz_bytes(height=arr, cell_size=np.float64(1.0)), TERRAIN_CLI)
    else:
        run_bad("dem", "wrong type", "d.npy", npy_bytes(arr), TERRAIN_CLI)


WRONG_SHAPE = st.one_of(
    st.just(()),
    st.tuples(st.integers(0, 20)),
    st.tuples(st.integers(0, 1), st.integers(0, 20)),
    st.tuples(st.integers(0, 20), st.integers(0, 1)),
    st.tuples(st.integers(1, 4), st.integers(1, 4), st.integers(1, 4)),
)


@FUZZ
@given(WRONG_SHAPE)
def test_dem_wrong_shape(shape):
    line = run_bad("dem", "out of range", "d.npy", npy_bytes(np.ones(shape)), TERRAIN_CLI)
    assert "d.npy" in line and "expected a 2-D grid" in line, line


@FUZZ
@given(shapes_2d, st.data())
def test_dem_nan_inf(shape, data):
    """Every cell NaN or infinite, or a hole in the middle of more than 1 % of the cells."""
    if data.draw(st.booleans()):
        vals = data.draw(st.lists(nonfinite, min_size=shape[0] * shape[1], max_size=shape[0] * shape[1]))
        arr = np.array(vals).reshape(shape)
    else:
        rows, cols = max(shape[0], 6), max(shape[1], 6)
        arr = np.add.outer(np.arange(rows), np.arange(cols)).astype(float)
        r0, c0 = data.draw(st.integers(1, rows - 3)), data.draw(st.integers(1, cols - 3))
        arr[r0 : r0 + 2, c0 : c0 + 2] = data.draw(nonfinite)  # 4 cells of at most 81: > 1 %
    run_bad("dem", "NaN/inf", "d.npy", npy_bytes(arr), TERRAIN_CLI)


@FUZZ
@given(st.sampled_from(["d.npy", "d.npz"]), binary_bytes())
def test_dem_binary(name, blob):
    line = run_bad("dem", "binary", name, blob, TERRAIN_CLI)
    assert "not a DEM" in line and "allow_pickle" not in line


@pytest.mark.parametrize("name", ["d.npy", "d.npz"])
def test_dem_truncated_at_every_byte(name):
    arr = np.add.outer(np.arange(6.0), np.arange(7.0))
    raw = npy_bytes(arr) if name == "d.npy" else npz_bytes(height=arr, cell_size=np.float64(1.0))
    for n in range(0, len(raw), 1 if name == "d.npy" else 3):
        line = run_bad("dem", "truncated", name, raw[:n], TERRAIN_CLI)
        assert "allow_pickle" not in line


@settings(FUZZ, max_examples=30)
@given(
    shapes_2d.flatmap(
        lambda s: st.lists(st.one_of(finite, nonfinite), min_size=s[0] * s[1], max_size=s[0] * s[1]).map(
            lambda v: np.array(v, dtype=float).reshape(s)
        )
    )
)
def test_any_float_array_loads_or_is_refused_with_one_line(arr):
    """Not a bad-input class: random heights with holes either load or raise TerrainError, nothing else."""
    from models.dem import load_dem
    from models.errors import TerrainError

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "d.npy"
        np.save(p, arr)
        try:
            t = load_dem(p)
        except TerrainError as exc:
            assert "\n" not in str(exc)
        else:
            assert np.isfinite(t.height).all()
