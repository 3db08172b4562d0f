"""`mps plan` works on every example scenario that has tasks; plan.json keeps its contract."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from mission.conflicts import executed_conflicts
from mission.scenario import load_scenario
from scripts.mps import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
PLANNING = sorted(
    p for p in EXAMPLES.glob("*.toml") if tomllib.loads(p.read_text(encoding="utf-8")).get("tasks")
)
REQUIRED = {
    "thesis_empty.toml",
    "thesis_simple.toml",
    "thesis_complex.toml",
    "fig_3_20.toml",
    "movingai_rooms.toml",
}


def test_the_issue_examples_are_shipped():
    assert REQUIRED <= {p.name for p in PLANNING}
    fig = load_scenario(EXAMPLES / "fig_3_20.toml")
    assert sorted(a.kind for a in fig.agents) == ["uav", "uav", "ugv", "ugv"]
    assert sorted(t.kind for t in fig.tasks) == ["any", "any", "uav", "uav", "ugv", "ugv"]
    assert fig.terrain.size == (50, 50) and fig.terrain.source == "builtin"
    assert fig.comm.topology == "random"
    assert all(a.controller == "astar" for a in fig.agents if a.kind == "ugv")  # the default, with A*
    for name in ("empty", "simple", "complex"):
        s = load_scenario(EXAMPLES / f"thesis_{name}.toml")
        assert s.terrain.size == (100, 100)
        assert all(a.controller == "astar" for a in s.agents if a.kind == "ugv")
    counts = [
        len(load_scenario(EXAMPLES / f"thesis_{n}.toml").obstacles.rects)
        for n in ("empty", "simple", "complex")
    ]
    assert counts[0] == 0 < counts[1] < counts[2]
    rooms = load_scenario(EXAMPLES / "movingai_rooms.toml")
    assert rooms.obstacles.map is not None and rooms.obstacles.map.is_file()
    assert EXAMPLES in rooms.obstacles.map.resolve().parents  # ships with the repo


@pytest.mark.parametrize("path", PLANNING, ids=lambda p: p.name)
def test_mps_plan_on_example(path: Path, tmp_path: Path, capsys):
    assert main(["plan", str(path), "--out", str(tmp_path), "--quiet"]) == 0
    assert (tmp_path / "plan.png").stat().st_size > 10_000
    doc = json.loads((tmp_path / "plan.json").read_text())
    sc = load_scenario(path)
    assert doc["scenario"] == sc.name and doc["seed"] == sc.seed
    assert {"allocation", "unassigned", "score", "iaca", "agents", "avoidance", "wall_time_s"} <= set(doc)
    names = sorted(t.name for t in sc.tasks)
    given = [t for b in doc["allocation"].values() for t in b]
    assert sorted(given + doc["unassigned"]) == names and len(given) == len(set(given))
    ugv = []
    for a in sc.agents:
        d = doc["agents"][a.name]
        assert len(d["bundle"]) <= a.bundle_limit
        assert d["length_m"] >= 0 and d["estimate_m"] >= 0
        ticks = [c[2] for c in d["cells"]]
        assert ticks == list(range(len(ticks)))
        if a.kind == "ugv":
            ugv.append([tuple(c) for c in d["cells"]])
    assert executed_conflicts(ugv) == []
    assert doc["avoidance"]["success"]
    assert doc["score"] > 0
