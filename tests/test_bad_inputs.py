"""Bad input of every kind exits 2 with one line naming file, line and key (issue 12, "other inputs")."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from run_scenarios import scenario_text
from run_scenarios import write_scenario as write

from mission.scenario import MAX_GRID_CELLS, load_scenario
from models.errors import ScenarioError, TerrainError
from scripts.mps import main

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = scenario_text("bad_inputs")


def cli(argv: list[str], capsys) -> tuple[int, str]:
    """Run ``mps argv`` in this process: (exit status, stderr). Usage errors raise SystemExit."""
    try:
        status = main(argv)
    except SystemExit as exc:
        status = exc.code
    return status, capsys.readouterr().err


def one_line(err: str) -> str:
    assert err.count("\n") == 1 and err.endswith("\n"), repr(err)
    assert "Traceback" not in err
    return err.strip()


# ------------------------------------------------------------------------------------------ version


@pytest.mark.parametrize("value", ["2", "0", '"1"', "true", "1.0"])
def test_other_versions_are_refused_naming_the_supported_one(tmp_path, value):
    p = write(tmp_path, f"version = {value}\n" + SCENARIO)
    with pytest.raises(ScenarioError) as err:
        load_scenario(p)
    msg = str(err.value)
    assert f"{p}:1: version:" in msg and "version 1" in msg, msg


def test_version_key_round_trip(tmp_path):
    a = load_scenario(write(tmp_path, "version = 1\n" + SCENARIO, "a.toml"))
    b = load_scenario(write(tmp_path, SCENARIO, "b.toml"))
    assert a == b


# ------------------------------------------------------------------------------------ terrain.size


def test_huge_terrain_size_is_refused_with_the_limit(tmp_path, capsys):
    p = write(tmp_path, SCENARIO.replace("size = [10, 12]", "size = [2000000, 3000000]"))
    status, err = cli(["plan", str(p), "--out", str(tmp_path / "o")], capsys)
    line = one_line(err)
    assert status == 2 and f"{p}:5: terrain.size:" in line and str(MAX_GRID_CELLS) in line, line
    assert not (tmp_path / "o").exists()
    at_limit = SCENARIO.replace("size = [10, 12]", "size = [4096, 4096]")
    assert load_scenario(write(tmp_path, at_limit, "ok.toml")).terrain.size == (4096, 4096)


# -------------------------------------------------------------------------------------------- DEMs


@pytest.mark.parametrize("suffix", [".npy", ".npz"])
def test_garbage_numpy_dem_is_not_a_dem(tmp_path, capsys, suffix):
    dem = tmp_path / f"g{suffix}"
    dem.write_bytes(bytes(range(256)) * 2)
    p = write(tmp_path, SCENARIO.replace('source = "flat"', f'source = "g{suffix}"'))
    status, err = cli(["plan", str(p), "--out", str(tmp_path / "o")], capsys)
    line = one_line(err)
    assert status == 2 and "not a DEM" in line and "allow_pickle" not in line, line
    status, err = cli(["terrain", str(dem)], capsys)
    assert status == 2 and "not a DEM" in one_line(err)


def holey_npy(path: Path, fraction: float) -> Path:
    h = np.add.outer(np.arange(40.0), np.arange(40.0)) * 0.05
    k = round(fraction * 40)
    h[10 : 10 + k, 10:20] = np.nan  # one hole of k x 10 cells
    np.save(path, h)
    return path


def test_dem_holes_name_the_keys_that_raise_the_limit(tmp_path, capsys):
    holey_npy(tmp_path / "h.npy", 0.1)  # 40 cells = 2.5 % > the 1 % default
    text = SCENARIO.replace('source = "flat"', 'source = "h.npy"').replace("[10, 12]", "[40, 40]")
    p = write(tmp_path, text)
    status, err = cli(["plan", str(p), "--out", str(tmp_path / "o")], capsys)
    line = one_line(err)
    assert status == 2 and "terrain.max_hole_fraction" in line and "max_hole_fraction=0.01" in line, line
    # the advice works: the key exists and raising it fills the hole
    raised = text.replace('source = "h.npy"', 'source = "h.npy"\nmax_hole_fraction = 0.05')
    assert (
        cli(["plan", str(write(tmp_path, raised)), "--out", str(tmp_path / "o"), "--quiet"], capsys)[0] == 0
    )
    # and so does the flag of mps terrain
    assert cli(["terrain", str(tmp_path / "h.npy")], capsys)[0] == 2
    assert cli(["terrain", str(tmp_path / "h.npy"), "--max-hole-fraction", "0.05", "--json"], capsys)[0] == 0


@pytest.mark.parametrize(
    ("line", "needle"),
    [
        ("max_hole_fraction = 1.5", "<= 1.0"),
        ("max_hole_cells = -1", ">= 0"),
        ("max_hole_cells = 2.5", "integer"),
    ],
)
def test_hole_limits_are_checked(tmp_path, line, needle):
    p = write(tmp_path, SCENARIO.replace('source = "flat"', f'source = "flat"\n{line}'))
    with pytest.raises(ScenarioError, match=needle):
        load_scenario(p)


def test_terrain_error_from_the_scenario_names_the_source_line(tmp_path, capsys):
    holey_npy(tmp_path / "h.npy", 0.5)
    p = write(
        tmp_path, SCENARIO.replace('source = "flat"', 'source = "h.npy"').replace("[10, 12]", "[40, 40]")
    )
    status, err = cli(["plan", str(p), "--out", str(tmp_path / "o")], capsys)
    assert status == 2 and f"{p}:4: terrain.source:" in one_line(err)
    with pytest.raises(TerrainError):
        from mission.plan import load_terrain

        load_terrain(load_scenario(p), np.random.default_rng(0))


# ------------------------------------------------------------------------ checks beyond the schema


def test_start_in_a_blocked_cell_names_the_line(tmp_path, capsys):
    p = write(tmp_path, SCENARIO.replace("cells = [[8, 8]]", "cells = [[8, 8], [2, 2]]"))
    status, err = cli(["plan", str(p), "--out", str(tmp_path / "o")], capsys)
    line = one_line(err)
    assert status == 2 and f"{p}:11: agents[0].start:" in line and "blocked cell [2, 2]" in line, line


def test_task_in_a_blocked_cell_names_the_line(tmp_path, capsys):
    p = write(tmp_path, SCENARIO.replace("cells = [[8, 8]]", "cells = [[6, 6]]"))
    status, err = cli(["plan", str(p), "--out", str(tmp_path / "o")], capsys)
    assert status == 2 and f"{p}:13: tasks[0].position:" in one_line(err)


# -------------------------------------------------------------------------------------- argparse


@pytest.mark.parametrize(
    ("argv", "prog"),
    [
        (["plan"], "mps plan"),
        (["plan", "x.toml", "--out", "o", "--bogus"], "mps plan"),
        (["sweep", "x.toml"], "mps sweep"),
        (["terrain", "x.npy", "--cell-size", "abc"], "mps terrain"),
        (["nosuchcommand"], "mps"),
        ([], "mps"),
    ],
)
def test_usage_errors_are_one_line_naming_the_subcommand(argv, prog, capsys):
    status, err = cli(argv, capsys)
    line = one_line(err)
    assert status == 2 and line.startswith(f"{prog}: error: ") and "usage:" not in line, line


# ------------------------------------------------------------------------------------------- docs


def test_commands_doc_links_stay_inside_the_repository():
    text = (ROOT / "docs" / "commands.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    assert links
    for link in links:
        target = (ROOT / "docs" / link.split("#")[0]).resolve()
        assert target.is_file() and ROOT in target.parents, link
    assert "../" not in text  # no path out of the repository, linked or not
