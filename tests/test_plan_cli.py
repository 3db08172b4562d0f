"""`mps plan`: writes plan.json and a readable plan.png; broken scenarios exit 2 with one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from run_scenarios import DEAD_CORRIDOR, HAIRPIN, scenario_text
from run_scenarios import write_scenario as _write

from scripts.mps import main

REPO = Path(__file__).resolve().parents[1]

GOOD = scenario_text("plan_cli")


def test_plan_writes_json_and_png(tmp_path: Path, capsys):
    scen = _write(tmp_path, GOOD)
    out = tmp_path / "out"
    assert main(["plan", str(scen), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "cli-tiny" in printed and "3/3 tasks assigned" in printed
    doc = json.loads((out / "plan.json").read_text())
    assert doc["scenario"] == "cli-tiny" and doc["seed"] == 2
    assert sorted(t for b in doc["allocation"].values() for t in b) == ["east", "mid", "north"]
    png = out / "plan.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import imageio.v3 as iio

    img = iio.imread(png)
    assert img.shape[0] > 600 and img.shape[1] > 800
    assert np.std(img[..., :3]) > 20  # something is drawn, not a blank canvas


def test_quiet_prints_nothing(tmp_path: Path, capsys):
    scen = _write(tmp_path, GOOD)
    assert main(["plan", str(scen), "--out", str(tmp_path / "q"), "--quiet", "--no-png"]) == 0
    assert capsys.readouterr().out == ""
    assert (tmp_path / "q" / "plan.json").exists() and not (tmp_path / "q" / "plan.png").exists()


BROKEN = {
    "unknown-key": (GOOD.replace("seed = 2", "seed = 2\nsede = 3"), "sede"),
    "bad-toml": (GOOD.replace('name = "cli-tiny"', 'name = "cli-tiny'), "TOML"),
    "start-blocked": (GOOD.replace("start = [2.5, 2.5]", "start = [5.5, 11.5]"), "agents[0].start"),
    "task-off-tile": (GOOD.replace("position = [5.5, 20.5]", "position = [5.5, 90.0]"), "tasks[0].position"),
    "duplicate-name": (GOOD.replace('name = "uav1"', 'name = "ugv1"'), "duplicate"),
    "bad-estimator": (GOOD.replace('"dijkstra"', '"astar"'), "ugv_estimator"),
    "disconnected": (
        GOOD.replace('topology = "line"', 'topology = "explicit"\nedges = []'),
        "not connected",
    ),
    "uav-task-no-uav": (GOOD.replace('kind = "uav"\nstart', 'kind = "ugv"\nstart'), "UAV"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_broken_scenarios_exit_2_with_one_line(tmp_path: Path, capsys, case):
    text, needle = BROKEN[case]
    scen = _write(tmp_path, text)
    assert main(["plan", str(scen), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("mps plan: error:") and needle in err, err
    assert not (tmp_path / "o" / "plan.json").exists()


def test_missing_file_exits_2_in_a_real_process(tmp_path: Path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "scripts.mps",
            "plan",
            str(tmp_path / "nope.toml"),
            "--out",
            str(tmp_path / "o"),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "not found" in lines[0] and "nope.toml" in lines[0]


def test_plan_figure_is_north_up_with_the_fig_2_2_legend(tmp_path: Path):
    from mission.plan import plan_mission
    from mission.plot import plan_figure
    from mission.scenario import load_scenario

    plan = plan_mission(load_scenario(_write(tmp_path, GOOD)))
    ax = plan_figure(plan).axes[0]
    y0, y1 = ax.get_ylim()
    assert y0 == 0 and y1 == 24  # y (north) grows upward
    assert all(im.origin == "lower" for im in ax.get_images())  # row 0 at the bottom
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    for want in ("UAV agent", "UGV agent", "UAV task", "UGV task", "heterogeneous task", "comm link"):
        assert want in labels
    # the UGV's drawn path is its plan's path, in metres
    ugv = plan.agents["ugv1"]
    drawn = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == len(ugv.path)]
    assert any(np.allclose(ln.get_xydata(), np.array(ugv.path)) for ln in drawn)


def test_a_truncated_plan_exits_1_with_one_line_and_no_plan(tmp_path: Path, capsys):
    """ugv2 parks on its task inside a dead 1-cell corridor that ugv1 must cross: a real deadlock."""
    scen = _write(tmp_path, DEAD_CORRIDOR)
    out = tmp_path / "o"
    out.mkdir()
    (out / "plan.json").write_text("{}")  # left by an earlier run: it must not survive the failure
    assert main(["plan", str(scen), "--out", str(out)]) == 1
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("mps plan: failed:") and "deadlock" in err, err
    assert "ugv1" in err and "'east'" in err, err
    assert "warning" not in err and cap.out == ""
    assert not (out / "plan.json").exists() and not (out / "plan.png").exists()


def test_run_refuses_to_drive_a_truncated_plan(tmp_path: Path, capsys):
    scen = _write(tmp_path, DEAD_CORRIDOR)
    out = tmp_path / "r"
    assert main(["run", str(scen), "--out", str(out), "--no-render", "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("mps run: failed:") and "deadlock" in err and "'east'" in err, err
    assert not (out / "run.mcap").exists() and not (out / "summary.json").exists()


def test_a_lone_ugv_on_a_route_that_leads_away_plans_with_exit_0(tmp_path: Path, capsys):
    scen = _write(tmp_path, HAIRPIN)
    assert main(["plan", str(scen), "--out", str(tmp_path / "h"), "--no-png"]) == 0
    assert capsys.readouterr().err == ""
    doc = json.loads((tmp_path / "h" / "plan.json").read_text())
    assert doc["avoidance"]["status"] == "ok"
    assert doc["agents"]["ugv1"]["cells"][-1][:2] == [2, 0]
