"""SIGINT/SIGTERM at every moment of the real CLI: exit 130, one line, every output finalised or absent.

Each test spawns ``python -m scripts.mps`` on a tiny scenario and signals it at a moment it can see
from outside: the handlers are in place (``/proc/<pid>/status``), the folder is claimed (manifest.json,
planning), the MCAP grows (stepping), the map is being drawn (finalisation of a normal end), or a
second signal shortly after the first (finalisation of an interrupted run).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest
from run_scenarios import SMALL, scenario_text

from sim.interrupt_probe import (
    MomentMissed,
    file_grows,
    finish,
    handlers_in_place,
    signal_again,
    spawn_mps,
    wait_for,
)

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals, /proc")

LONG = SMALL.replace("time_limit_s = 40.0", "time_limit_s = 600.0").replace("[9.5, 2.5]", "[14.5, 14.5]")
SIM = scenario_text("signals_sim")


def _wait_for(proc, ready, poll_s: float = 0.002) -> None:
    try:
        wait_for(proc, ready, poll_s=poll_s)
    except MomentMissed as exc:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail(f"the moment never came: {exc}")


def _assert_interrupted(outcome, command: str) -> None:
    assert outcome.clean(command), outcome


def _assert_folder(out: Path) -> dict:
    """The folder's outputs are finalised or absent, and its manifest says so."""
    from sim.report import audit_run_folder

    audit = audit_run_folder(out)
    assert audit["ok"], audit["problem"]
    assert audit["status"] == "interrupted"
    assert not list(out.glob(".*partial*")), list(out.iterdir())
    return audit


def _run(tmp_path: Path, text: str = LONG, *extra: str):
    scenario = tmp_path / "s.toml"
    scenario.write_text(text)
    out = tmp_path / "o"
    return spawn_mps(["run", str(scenario), "--out", str(out), "--quiet", *extra]), out


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_run_signalled_during_start_up(tmp_path, sig):
    proc, out = _run(tmp_path, LONG, "--no-render")
    _wait_for(proc, lambda: handlers_in_place(proc))
    proc.send_signal(sig)
    _assert_interrupted(finish(proc), "run")
    assert not out.exists() or _assert_folder(out)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_run_signalled_during_planning(tmp_path, sig):
    proc, out = _run(tmp_path, LONG, "--no-render")
    _wait_for(proc, lambda: (out / "manifest.json").exists())
    proc.send_signal(sig)
    _assert_interrupted(finish(proc), "run")
    audit = _assert_folder(out)
    if "summary.json" in audit["files"]:  # it got as far as the MCAP: then both are there
        assert audit["files"]["summary.json"]["interrupted"] and "run.mcap" in audit["files"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_run_signalled_while_stepping_and_again_while_finalising(tmp_path, sig):
    proc, out = _run(tmp_path, LONG, "--no-render")
    _wait_for(proc, file_grows(out / "run.mcap", 20_000))
    proc.send_signal(sig)
    signal_again(proc, sig, times=3, every_s=0.15)  # the impatient user, while the outputs are written
    _assert_interrupted(finish(proc), "run")
    audit = _assert_folder(out)
    assert sorted(audit["files"]) == ["map.png", "run.mcap", "summary.json"]
    assert audit["files"]["summary.json"] == {"interrupted": True, "stop_reason": "interrupted"}
    assert audit["files"]["run.mcap"]["messages"] > 10


def test_run_signalled_while_finalising_a_normal_end_finishes_first(tmp_path):
    proc, out = _run(tmp_path, SMALL, "--no-render", "--duration", "1.0")
    _wait_for(proc, lambda: any(out.glob(".map.partial-*")))
    proc.send_signal(signal.SIGTERM)
    _assert_interrupted(finish(proc), "run")
    audit = _assert_folder(out)
    assert sorted(audit["files"]) == ["map.png", "run.mcap", "summary.json"]
    assert audit["files"]["summary.json"] == {"interrupted": False, "stop_reason": "time_limit"}


def test_sim_ctrl_c_twice_keeps_a_playable_video(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SIM)
    out = tmp_path / "o"
    proc = spawn_mps(["sim", str(scenario), "--out", str(out), "--quiet", "--size", "160x128", "--fps", "10"])
    _wait_for(proc, file_grows(out / "run.mcap", 20_000))
    os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C reaches the whole group (ffmpeg too)
    signal_again(proc, signal.SIGINT, times=1, every_s=0.1, group=True)
    _assert_interrupted(finish(proc), "sim")
    audit = _assert_folder(out)
    assert audit["files"]["summary.json"]["interrupted"]
    assert audit["files"].get("run.mp4", {"frames": 1})["frames"] >= 1  # playable, or absent
    outputs = json.loads((out / "summary.json").read_text())["outputs"]
    assert (outputs["mp4"] is not None) == (out / "run.mp4").exists()


@pytest.mark.parametrize(
    "command, args, outputs",
    [
        ("validate", ["--controller", "astar", "--dem", "flat", "--episodes", "200"], ["validation.json"]),
        ("train", ["q", "--size", "6", "--steps", "10000000"], ["model.npz", "train.json", "curves.png"]),
    ],
)
def test_long_commands_signalled_mid_work_leave_no_partial_outputs(tmp_path, command, args, outputs):
    out = tmp_path / "o"
    proc = spawn_mps([command, *args, "--out", str(out), "--quiet"])
    _wait_for(proc, lambda: handlers_in_place(proc))
    time.sleep(4.0)  # well into the episodes / training
    proc.send_signal(signal.SIGTERM)
    signal_again(proc, signal.SIGTERM, times=1, every_s=0.1)
    _assert_interrupted(finish(proc), command)
    for name in outputs:
        assert not (out / name).exists(), name
    assert not list(out.glob(".*partial*")) if out.exists() else True


def test_sweep_signalled_mid_run_keeps_a_readable_journal(tmp_path):
    sweep = tmp_path / "sw.toml"
    scenario = tmp_path / "base.toml"
    scenario.write_text(SMALL)
    sweep.write_text(
        f'name = "sig"\nbase = "{scenario.name}"\ncommand = "plan"\nseeds = 400\n'
        '[axes]\n"comm.loss" = [0.0, 0.1]\n'
    )
    out = tmp_path / "o"
    proc = spawn_mps(["sweep", str(sweep), "--out", str(out), "--workers", "0", "--quiet"])
    _wait_for(proc, file_grows(out / "results.jsonl"))
    proc.send_signal(signal.SIGINT)
    _assert_interrupted(finish(proc), "sweep")
    rows = [json.loads(ln) for ln in (out / "results.jsonl").read_text().splitlines()]
    assert rows and all(r["status"] == "ok" for r in rows)
    assert json.loads((out / "sweep.json").read_text())["runs"] == 800
    assert not list(out.glob(".*partial*"))


def test_a_killed_run_leaves_no_earlier_runs_outputs_and_report_refuses_it(tmp_path):
    from scripts.mps import main

    out = tmp_path / "o"
    out.mkdir()
    for name in ("summary.json", "map.png", "run.mp4"):  # an earlier, successful run's
        (out / name).write_text('{"success": true}')
    proc, out = _run(tmp_path, LONG, "--no-render")
    _wait_for(proc, file_grows(out / "run.mcap", 20_000))
    os.killpg(proc.pid, signal.SIGKILL)
    assert finish(proc).returncode == -signal.SIGKILL
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "run.mcap"]
    assert json.loads((out / "manifest.json").read_text())["complete"] is False
    assert main(["report", str(out)]) == 2


def test_an_mp4_without_index_is_refused(tmp_path):
    import numpy as np

    from sim.run_common import mp4_has_index
    from sim.video_writer import VideoWriter

    path = tmp_path / "v.mp4"
    with VideoWriter(path, 10.0) as writer:
        for _ in range(5):
            writer.append(np.zeros((64, 96, 3), np.uint8))
    assert mp4_has_index(path)
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size - 200])  # the moov box is at the end
    stub = tmp_path / "stub.mp4"
    stub.write_bytes(path.read_bytes()[:48])
    assert not mp4_has_index(cut) and not mp4_has_index(stub)


@pytest.mark.parametrize(
    ("filename", "unsafe"),
    [
        ("<frozen importlib._bootstrap>", True),
        (os.path.join(os.sep, "venv", "site-packages", "numba", "core", "compiler.py"), True),
        (os.path.join(os.sep, "venv", "site-packages", "llvmlite", "binding", "ffi.py"), True),
        (os.path.join(os.sep, "repo", "sim", "episode.py"), False),
    ],
)
def test_a_signal_inside_an_import_or_the_jit_compiler_is_deferred(filename, unsafe):
    # a KeyboardInterrupt inside llvmlite's object construction left a traceback from ObjectRef.__del__
    from models.signals import _in_unsafe_code

    frame = eval(compile("__import__('sys')._getframe()", filename, "eval"))
    assert _in_unsafe_code(frame) is unsafe
