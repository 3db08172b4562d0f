"""The scenario v1 loader (mission/scenario.py): files load; every error names file and field."""

from __future__ import annotations

from pathlib import Path

import pytest
from run_scenarios import scenario_text
from run_scenarios import write_scenario as write

from mission.scenario import load_scenario, parse_scenario
from models.errors import InputError, ScenarioError

BASE = scenario_text("scenario_base")


def fail(tmp_path: Path, text: str) -> ScenarioError:
    p = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    msg = str(info.value)
    assert str(p) in msg, msg  # every error names the file
    assert isinstance(info.value, InputError)  # the CLI maps it to exit 2
    return info.value


def test_valid_file_loads(tmp_path):
    sc = load_scenario(write(tmp_path, BASE))
    assert sc.name == "demo" and sc.seed == 3
    assert sc.terrain.size == (20, 30) and sc.terrain.extent_m == (30.0, 20.0)
    assert [a.name for a in sc.agents] == ["ugv1", "uav1"]
    assert [a.id for a in sc.agents] == [0, 1]
    ugv = sc.agent("ugv1")
    assert ugv.kind == "ugv" and ugv.start == (2.5, 3.5) and ugv.bundle_limit == 2
    assert ugv.waypoints == ((10.0, 3.5), (10.0, 12.0))
    assert sc.agent("uav1").altitude == 8.0
    assert sc.task("t1").kind == "uav" and sc.task("t1").profit == 50.0
    assert sc.path is not None and sc.path.name == "s.toml"


def test_defaults_are_documented_values(tmp_path):
    sc = load_scenario(write(tmp_path, BASE))
    assert sc.allocation.discount == 0.95
    assert sc.avoidance.danger_radius == 3 and sc.avoidance.window == 5
    assert sc.run.time_limit_s == 300.0
    assert sc.task("t1").radius == 1.0


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.toml")


def test_broken_toml_names_line(tmp_path):
    err = fail(tmp_path, BASE + "\n[[agents]\n")
    assert "TOML" in str(err) and err.line is not None


def test_unknown_key_names_key_and_line(tmp_path):
    text = BASE.replace("speed = 1.5", "sped = 1.5")
    err = fail(tmp_path, text)
    assert "sped" in str(err) and err.field == "agents[0].sped"
    want = text.splitlines().index("sped = 1.5") + 1
    assert err.line == want and f":{want}:" in str(err)


def test_unknown_top_level_table(tmp_path):
    err = fail(tmp_path, BASE + "\n[planer]\nx = 1\n")
    assert "planer" in str(err)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("cell_size = 1.0", 'cell_size = "one"', "terrain.cell_size"),
        ("seed = 3", "seed = 3.5", "seed"),
        ("size = [20, 30]", "size = [20]", "terrain.size"),
        ("start = [2.5, 3.5]", 'start = "here"', "agents[0].start"),
        ("bundle_limit = 2", "bundle_limit = true", "agents[0].bundle_limit"),
    ],
)
def test_wrong_type_names_field(tmp_path, old, new, field):
    err = fail(tmp_path, BASE.replace(old, new))
    assert err.field == field and field in str(err)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("cell_size = 1.0", "cell_size = 0.0", "terrain.cell_size"),
        ("speed = 1.5", "speed = -1.0", "agents[0].speed"),
        ("seed = 3", "seed = -1", "seed"),
        ("profit = 50.0", "profit = 0.0", "tasks[0].profit"),
        ('topology = "complete"', 'topology = "complete"\nloss = 1.0', "comm.loss"),
        ("size = [20, 30]", "size = [1, 30]", "terrain.size"),
    ],
)
def test_out_of_range_names_field_and_value(tmp_path, old, new, field):
    err = fail(tmp_path, BASE.replace(old, new))
    assert err.field == field
    value = new.split("=")[-1].strip().strip("[]").split(",")[0]
    assert value in str(err)


def test_bundle_limit_below_one(tmp_path):
    err = fail(tmp_path, BASE.replace("bundle_limit = 2", "bundle_limit = 0"))
    assert err.field == "agents[0].bundle_limit" and ">= 1" in str(err) and "0" in str(err)


def test_unknown_robot_kind(tmp_path):
    err = fail(tmp_path, BASE.replace('kind = "ugv"', 'kind = "tank"'))
    assert err.field == "agents[0].kind" and "tank" in str(err) and "ugv" in str(err)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("start = [2.5, 3.5]", "start = [31.0, 3.5]", "agents[0].start"),
        ("[10.0, 12.0]", "[10.0, 20.5]", "agents[0].waypoints[1]"),
        ("position = [25.0, 15.0]", "position = [-1.0, 15.0]", "tasks[0].position"),
    ],
)
def test_point_off_the_tile(tmp_path, old, new, field):
    err = fail(tmp_path, BASE.replace(old, new))
    assert err.field == field and "outside the tile" in str(err)


def test_obstacle_cell_outside_grid(tmp_path):
    err = fail(tmp_path, BASE + "\n[obstacles]\ncells = [[20, 3]]\n")
    assert err.field == "obstacles.cells[0]" and "20x30" in str(err)


def test_duplicate_names(tmp_path):
    text = BASE.replace('name = "uav1"', 'name = "ugv1"')
    err = fail(tmp_path, text)
    assert err.field == "agents[1].name" and "duplicate" in str(err) and "ugv1" in str(err)
    lines = text.splitlines()
    second = [i for i, ln in enumerate(lines, start=1) if ln == 'name = "ugv1"'][1]
    assert err.line == second  # the line of the second agent's name, not the first


def test_uav_task_without_uav(tmp_path):
    text = BASE.split('[[agents]]\nname = "uav1"')[0] + BASE.split("altitude = 8.0\n")[1]
    err = fail(tmp_path, text)
    assert err.field == "tasks[0].kind" and "UAV" in str(err)


def test_uav_with_controller_refused(tmp_path):
    err = fail(tmp_path, BASE.replace("altitude = 8.0", 'altitude = 8.0\ncontroller = "a2c"'))
    assert err.field == "agents[1].controller"


def test_disconnected_explicit_comm_graph(tmp_path):
    text = BASE.replace('topology = "complete"', 'topology = "explicit"\nedges = []')
    text += '\n[[agents]]\nname = "ugv2"\nkind = "ugv"\nstart = [1.0, 1.0]\n'
    text = text.replace("edges = []", "edges = [[0, 1]]")
    err = fail(tmp_path, text)
    assert err.field == "comm.edges" and "not connected" in str(err) and "[2]" in str(err)


def test_connected_explicit_comm_graph_loads(tmp_path):
    text = BASE.replace('topology = "complete"', 'topology = "explicit"\nedges = [[0, 1]]')
    sc = load_scenario(write(tmp_path, text))
    assert sc.comm.edges == ((0, 1),)


def test_edges_need_explicit_topology(tmp_path):
    err = fail(tmp_path, BASE.replace('topology = "complete"', 'topology = "ring"\nedges = [[0, 1]]'))
    assert err.field == "comm.edges"


def test_missing_dem_file(tmp_path):
    err = fail(tmp_path, BASE.replace('source = "flat"', 'source = "dems/missing.tif"'))
    assert err.field == "terrain.source" and "missing.tif" in str(err)


def test_dem_path_resolves_relative_to_the_file(tmp_path):
    (tmp_path / "dems").mkdir()
    (tmp_path / "dems" / "tile.npy").write_bytes(b"")
    sc = load_scenario(write(tmp_path, BASE.replace('source = "flat"', 'source = "dems/tile.npy"')))
    assert Path(sc.terrain.source) == (tmp_path / "dems" / "tile.npy").resolve()


def test_bad_source_suffix(tmp_path):
    err = fail(tmp_path, BASE.replace('source = "flat"', 'source = "tile.png"'))
    assert err.field == "terrain.source" and "tile.png" in str(err)


def test_no_agents(tmp_path):
    text = BASE.split("[[agents]]")[0]
    err = fail(tmp_path, text)
    assert err.field == "agents"


def test_parse_without_file_names_placeholder():
    with pytest.raises(ScenarioError, match="<scenario>"):
        parse_scenario(BASE.replace("seed = 3", "seed = -3"))
