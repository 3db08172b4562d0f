"""`mps sim` and `mps inspect` end to end on a tiny flat tile; bad input exits 2 with one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from run_scenarios import scenario_text

from scripts.mps import main

TINY = scenario_text("sim_cli_template")


def scenario(tmp_path: Path, **kw) -> Path:
    fields = {"source": "flat", "kind": "ugv", "start": "[3.0, 3.0]", "waypoints": "[[5.0, 3.0]]"}
    fields.update(kw)
    p = tmp_path / "tiny.toml"
    p.write_text(TINY.format(**fields), encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("sim")
    sc = scenario(tmp)
    out = tmp / "out"
    rc = main(["sim", str(sc), "--out", str(out), "--quiet", "--size", "160x128", "--fps", "5"])
    assert rc == 0
    return out


def test_sim_writes_three_files_and_summary(run_dir):
    for name in ("run.mcap", "run.mp4", "summary.json"):
        assert (run_dir / name).is_file() and (run_dir / name).stat().st_size > 0, name
    s = json.loads((run_dir / "summary.json").read_text())
    assert s["scenario"] == "tiny" and s["seed"] == 3
    assert set(s["agents"]) == {"ugv1", "uav1"}
    assert s["agents"]["ugv1"]["kind"] == "ugv" and s["agents"]["uav1"]["kind"] == "uav"
    assert 0.0 < s["sim_time_s"] <= 2.0 + 1e-6
    assert s["wall_time_s"] > 0 and s["real_time_factor"] > 0
    ugv = s["agents"]["ugv1"]
    assert ugv["distance_m"] > 0.5  # it drove towards its waypoint 2 m away
    assert not ugv["tipped"] and ugv["max_roll_deg"] < 10 and ugv["max_pitch_deg"] < 10
    for key in ("reached", "distance_m", "max_roll_deg", "max_pitch_deg", "tipped"):
        assert key in ugv
    assert s["stop_reason"] in ("routes done", "duration")


def test_mcap_has_every_channel_on_sim_time(run_dir):
    from sim.mcap_inspect import inspect_mcap

    info = inspect_mcap(run_dir / "run.mcap")
    assert info.complete
    topics = {c.topic: c for c in info.channels}
    for t in (
        "/tf",
        "/imu/ugv1",
        "/imu/uav1",
        "/terrain",
        "/tasks",
        "/robots",
        "/paths/ugv1",
        "/camera/overview",
        "/camera/follow",
        "/log",
    ):
        assert t in topics, t
    assert topics["/tf"].schema == "foxglove.FrameTransforms"
    assert topics["/camera/follow"].schema == "foxglove.CompressedImage"
    s = json.loads((run_dir / "summary.json").read_text())
    # /tf at the 50 Hz control rate over the run's sim time; last stamp = sim time at the end.
    assert topics["/tf"].count == pytest.approx(s["sim_time_s"] * 50 + 1, abs=2)
    assert info.end_ns == pytest.approx(s["sim_time_s"] * 1e9, abs=2e7)


def test_mp4_frames_follow_sim_time(run_dir):
    import imageio.v2 as imageio

    s = json.loads((run_dir / "summary.json").read_text())
    reader = imageio.get_reader(run_dir / "run.mp4")
    frames = [f for f in reader]  # list(reader) asks len() = inf of an mp4 reader
    reader.close()
    assert len(frames) == s["video_frames"]
    assert abs(len(frames) - (s["sim_time_s"] * 5 + 1)) <= 1
    assert frames[0].shape == (128, 320, 3)
    assert frames[-1].std() > 5


def test_inspect_prints_channels(run_dir, capsys):
    assert main(["inspect", str(run_dir / "run.mcap")]) == 0
    out = capsys.readouterr().out
    assert "/tf" in out and "foxglove.FrameTransforms" in out and "time span" in out
    assert main(["inspect", str(run_dir / "run.mcap"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["complete"] is True
    assert {c["topic"] for c in data["channels"]} >= {"/tf", "/log"}


def test_inspect_truncated_file_says_so(run_dir, tmp_path, capsys):
    raw = (run_dir / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: len(raw) // 2])
    assert main(["inspect", str(cut)]) == 0
    out = capsys.readouterr().out
    assert "TRUNCATED" in out


def test_no_render_skips_the_video(tmp_path):
    sc = scenario(tmp_path)
    out = tmp_path / "out"
    assert main(["sim", str(sc), "--out", str(out), "--quiet", "--no-render", "--duration", "0.5"]) == 0
    assert (out / "run.mcap").is_file() and (out / "summary.json").is_file()
    assert not (out / "run.mp4").exists()
    s = json.loads((out / "summary.json").read_text())
    assert s["sim_time_s"] == pytest.approx(0.5, abs=0.021) and s["stop_reason"] == "duration"


def _bad(tmp_path: Path, capsys, argv: list[str]) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err  # one readable line
    assert "Traceback" not in err
    return lines[0]


def _bad_sim(tmp_path: Path, capsys, scenario_path: Path, *extra: str) -> str:
    """The one line of ``mps sim SCENARIO --out tmp/o EXTRA`` refusing its input."""
    return _bad(tmp_path, capsys, ["sim", str(scenario_path), "--out", str(tmp_path / "o"), *extra])


def test_missing_scenario(tmp_path, capsys):
    line = _bad_sim(tmp_path, capsys, tmp_path / "nope.toml")
    assert "nope.toml" in line and "not found" in line


def test_missing_dem(tmp_path, capsys):
    sc = scenario(tmp_path, source="dems/none.tif")
    line = _bad_sim(tmp_path, capsys, sc)
    assert "tiny.toml" in line and "terrain.source" in line and "none.tif" in line


def test_broken_dem(tmp_path, capsys):
    (tmp_path / "broken.npy").write_bytes(b"this is not a numpy file")
    sc = scenario(tmp_path, source="broken.npy")
    line = _bad_sim(tmp_path, capsys, sc)
    assert "tiny.toml" in line and "terrain.source" in line and "broken.npy" in line


@pytest.mark.parametrize(
    ("fields", "needles"),
    [
        ({"waypoints": "[[5.0, 3.0], [30.0, 3.0]]"}, ("agents[0].waypoints[1]", "30.0", "outside the tile")),
        ({"start": "[-2.0, 3.0]"}, ("agents[0].start", "-2.0")),
        ({"kind": "tank"}, ("agents[0].kind", "tank")),
    ],
    ids=["waypoint_outside_tile", "start_off_the_map", "unknown_robot_kind"],
)
def test_bad_agent_field_names_it(tmp_path, capsys, fields, needles):
    line = _bad_sim(tmp_path, capsys, scenario(tmp_path, **fields))
    assert all(n in line for n in needles), line


def test_start_inside_terrain(tmp_path, capsys):
    h = np.zeros((12, 12))
    h[:, 4:] = 8.0  # an 8 m cliff between columns 3 and 4
    np.save(tmp_path / "cliff.npy", h)
    sc = scenario(tmp_path, source="cliff.npy", start="[3.5, 3.0]", waypoints="[[2.0, 3.0]]")
    line = _bad_sim(tmp_path, capsys, sc)
    assert "agents[0].start" in line and "slope" in line and "tiny.toml" in line


def test_bad_duration(tmp_path, capsys):
    sc = scenario(tmp_path)
    line = _bad_sim(tmp_path, capsys, sc, "--duration", "-1")
    assert "--duration" in line


def test_inspect_missing_file(tmp_path, capsys):
    line = _bad(tmp_path, capsys, ["inspect", str(tmp_path / "none.mcap")])
    assert "none.mcap" in line


def test_sigterm_finalises_run(tmp_path):
    """SIGTERM mid-run: exit 130, a complete MCAP and a summary marked interrupted."""
    import signal
    import time

    from sim.interrupt_probe import spawn_mps

    laps = ", ".join(["[10.0, 3.0], [10.0, 10.0], [2.0, 10.0], [2.0, 3.0]"] * 30)  # ~900 m
    sc = scenario(tmp_path, waypoints=f"[{laps}]")
    out = tmp_path / "out"
    proc = spawn_mps(["sim", str(sc), "--out", str(out), "--quiet", "--no-render", "--duration", "600"])
    deadline = time.monotonic() + 60
    while not (out / "run.mcap").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)  # let it step for a while
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=60)[1].decode()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True and s["stop_reason"] == "interrupted"
    assert 0 < s["sim_time_s"] < 600
    from sim.mcap_inspect import inspect_mcap

    info = inspect_mcap(out / "run.mcap")
    assert info.complete and info.channel("/tf").count > 10


def test_start_in_blocked_cell(tmp_path, capsys):
    sc = scenario(tmp_path)
    sc.write_text(sc.read_text() + "\n[obstacles]\ncells = [[3, 3]]\n", encoding="utf-8")
    line = _bad_sim(tmp_path, capsys, sc)
    assert "agents[0].start" in line and "blocked" in line


def test_unknown_follow_name(tmp_path, capsys):
    sc = scenario(tmp_path)
    line = _bad_sim(tmp_path, capsys, sc, "--follow", "ghost")
    assert "--follow" in line and "ghost" in line


@pytest.mark.parametrize("name", ["sim_builtin.toml", "sim_procedural.toml"])
def test_shipped_sim_examples_are_valid(name):
    """The examples load, their terrain builds and every start and waypoint is acceptable."""
    from mission.scenario import load_scenario
    from models.builtin import builtin_dem_path
    from sim.run_common import check_starts, scenario_terrain

    sc = load_scenario(Path(__file__).resolve().parents[1] / "examples" / name)
    if sc.terrain.source == "builtin" and not builtin_dem_path().is_file():
        pytest.skip("the built-in DEM is not fetched (python -m models.builtin --fetch)")
    terrain = scenario_terrain(sc)
    assert terrain.shape == sc.terrain.size
    check_starts(sc, terrain)
    assert all(a.waypoints for a in sc.agents)
    assert {a.kind for a in sc.agents} == {"ugv", "uav"}
