"""Reliability of `mps run`: determinism, SIGTERM, runs that cannot succeed, failures and re-auction."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from run_scenarios import SMALL

from mission.scenario import parse_scenario
from models.errors import ScenarioError

REPO = Path(__file__).resolve().parents[1]
VOLATILE = {"wall_time_s", "real_time_factor", "timing_s"}


def _run(text: str, out: Path, **kw):
    from sim.episode import RunOptions, run_mission

    return run_mission(parse_scenario(text), out, RunOptions(render=False, quiet=True, **kw))


def _stable(summary: dict) -> dict:
    s = {k: v for k, v in summary.items() if k not in VOLATILE}
    s["reauctions"] = [{k: v for k, v in r.items() if k != "wall_s"} for r in s["reauctions"]]
    return s


def test_same_scenario_and_seed_give_the_same_summary(tmp_path):
    a = _run(SMALL, tmp_path / "a", duration_s=4.0)
    b = _run(SMALL, tmp_path / "b", duration_s=4.0)
    assert _stable(a) == _stable(b)
    assert a["agents"]["ugv1"]["distance_m"] > 1.0  # it did move: physics is part of what repeats


def test_unreachable_task_ends_with_the_reason_not_a_hang(tmp_path):
    walled = SMALL.replace(
        "[comm]", "[obstacles]\nrects = [[0, 5, 15, 5]]\n\n[comm]", 1
    )  # a full-height wall at col 5: the UGV task (col 9) is cut off from the UGV (col 2)
    t0 = time.perf_counter()
    s = _run(walled, tmp_path)
    assert time.perf_counter() - t0 < 30.0
    assert s["stop_reason"] == "unassignable"
    assert s["unassigned"] == ["t_ugv"]
    assert s["tasks_completed"] == 1 and not s["success"]
    assert s["tasks"]["t_ugv"]["state"] == "failed"


def test_cli_exit_status_1_when_the_mission_cannot_succeed(tmp_path):
    from scripts.mps import main

    walled = SMALL.replace("[comm]", "[obstacles]\nrects = [[0, 5, 15, 5]]\n\n[comm]", 1)
    path = tmp_path / "walled.toml"
    path.write_text(walled)
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-render", "--quiet"]) == 1
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["stop_reason"] == "unassignable"


def test_failed_ugv_returns_its_tasks_to_the_auction(tmp_path):
    from sim.mission_state import MissionConfig

    two = SMALL.replace(
        '[[tasks]]\nname = "t_ugv"',
        '[[agents]]\nname = "ugv2"\nkind = "ugv"\nstart = [2.5, 6.5]\nspeed = 1.5\n\n'
        '[[tasks]]\nname = "t_ugv"',
        1,
    )
    # a stuck timeout far below the time a UGV needs to get going makes the first UGV to pause fail
    text = two.replace("time_limit_s = 40.0", "time_limit_s = 40.0\nstuck_timeout_s = 0.3")
    s = _run(text, tmp_path, mission=MissionConfig(stuck_radius_m=5.0))
    assert s["failures"], "a UGV should have been marked stuck"
    failed = {f["agent"] for f in s["failures"]}
    assert all(s["agents"][n]["stuck"] for n in failed)
    assert any("failed" in r["reason"] for r in s["reauctions"])
    assert s["stop_reason"] in ("completed", "unassignable")


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_sigterm_finalises_the_mcap_and_marks_the_summary(tmp_path):
    path = tmp_path / "long.toml"
    long = SMALL.replace("time_limit_s = 40.0", "time_limit_s = 600.0").replace("[9.5, 2.5]", "[14.5, 14.5]")
    path.write_text(long)
    out = tmp_path / "o"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "scripts.mps", "run", str(path), "--out", str(out), "--no-render", "--quiet"],
        cwd=REPO,
        env=env,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.time() + 60
        while not (out / "run.mcap").exists() or (out / "run.mcap").stat().st_size < 20_000:
            if time.time() > deadline or proc.poll() is not None:
                break
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 130, proc.stderr.read().decode()
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] and s["stop_reason"] == "interrupted"
    from sim.mcap_inspect import inspect_mcap

    info = inspect_mcap(out / "run.mcap")
    assert info.complete, info.problem
    assert info.message_count > 10


def test_assessment_gap_past_zeta_reauctions_the_remaining_tasks(tmp_path, monkeypatch):
    import sim.mission_reauction as mt

    # stand-in for a route that turned out much longer than its bid: the gap jumps to 0.9 once the
    # UGV has driven 1 m since its last bid (max_reruns 3, at least 5 s apart)
    monkeypatch.setattr(mt, "route_gap", lambda executed, remaining, estimate: 0.9 if executed > 1.0 else 0.0)
    s = _run(SMALL, tmp_path)
    sa = [r for r in s["reauctions"] if r["reason"].startswith("assessment")]
    assert 1 <= len(sa) <= 3
    assert s["reruns"] == s["plan_reruns"] + len(sa)
    assert all(r["budget_s"] > 0.01 for r in sa)  # the estimator budget grows per re-run
    assert sa[0]["bundles"]["ugv1"] == ["t_ugv"]  # the task not yet done, auctioned again
    assert s["success"]


def test_injected_uav_failure_returns_its_task_to_the_other_uav(tmp_path: Path) -> None:
    two_uavs = SMALL.replace(
        "[[tasks]]",
        '[[agents]]\nname = "uav2"\nkind = "uav"\nstart = [12.5, 2.5]\nspeed = 3.0\n'
        "altitude = 3.0\n\n[[tasks]]",
        1,
    )
    base = _run(two_uavs, tmp_path / "base")
    assert base["allocation"]["uav1"] == ["t_uav"]  # the nearer UAV wins the task
    failing = two_uavs.replace("altitude = 3.0\n", "altitude = 3.0\nfail_at_s = 0.5\n", 1)
    s = _run(failing, tmp_path / "fail")
    assert s["agents"]["uav1"]["failed"] and "injected" in s["agents"]["uav1"]["failure"]
    assert s["agents"]["uav1"]["completed"] == []
    assert s["agents"]["uav2"]["completed"] == ["t_uav"]
    assert s["tasks_completed"] == s["tasks_total"] == 2
    assert s["reauctions"], "the failure must re-auction the returned task"


def test_fail_at_must_be_positive() -> None:
    with pytest.raises(ScenarioError, match=r"agents\[1\]\.fail_at_s"):
        parse_scenario(SMALL.replace("altitude = 3.0\n", "altitude = 3.0\nfail_at_s = -1.0\n", 1))
