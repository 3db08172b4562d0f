"""`mps validate --workers N` (sim/validation_pool.py): the serial results, and a clean interrupt."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from scripts.mps import main
from sim.interrupt_probe import MomentMissed, finish, spawn_mps, wait_for

SMALL = "validate --controller astar --controller greedy --dem procedural --episodes 2 --size 8 --seed 1"
CLOCK = ("wall_s", "command")  # wall-clock and the command line: the only fields that may differ


def _validation(out: Path) -> dict:
    doc = json.loads((out / "validation.json").read_text())
    return {k: v for k, v in doc.items() if k not in CLOCK}


def test_two_workers_write_the_serial_validation_json(tmp_path, capsys):
    assert main([*SMALL.split(), "--quiet", "--out", str(tmp_path / "serial")]) == 0
    capsys.readouterr()
    assert main([*SMALL.split(), "--workers", "2", "--out", str(tmp_path / "pool")]) == 0
    bar = capsys.readouterr().err
    serial, pooled = _validation(tmp_path / "serial"), _validation(tmp_path / "pool")
    assert [(e["controller"], e["index"]) for e in pooled["episodes"]] == [
        ("astar", 0),
        ("greedy", 0),
        ("astar", 1),
        ("greedy", 1),
    ]  # the serial order, whatever order the workers finished in
    assert pooled == serial
    assert "4/4" in bar  # the progress bar counted every drive


def test_workers_below_one_is_an_input_error(tmp_path, capsys):
    rc = main([*SMALL.split(), "--workers", "0", "--quiet", "--out", str(tmp_path / "v")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--workers" in err, err
    assert not (tmp_path / "v").exists()


def _session(sid: int) -> list[int]:
    """Pids of the live processes of session ``sid`` (Linux /proc; zombies count as gone)."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # fields after comm: state, ppid, pgrp, session
            pids.append(int(stat.parent.name))
    return pids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals, /proc")
@pytest.mark.parametrize("sig, group", [(signal.SIGINT, True), (signal.SIGTERM, False)])
def test_a_signal_mid_pool_exits_130_and_leaves_no_process(tmp_path, sig, group):
    out = tmp_path / "o"
    args = ["validate", "--controller", "astar", "--dem", "flat", "--episodes", "200", "--size", "8"]
    proc = spawn_mps([*args, "--workers", "2", "--quiet", "--out", str(out)])
    try:  # the fork server and both workers are up (the parent, alone, is one process)
        wait_for(proc, lambda: len(_session(proc.pid)) >= 4, timeout_s=120.0, poll_s=0.05)
    except MomentMissed as exc:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail(f"the workers never started: {exc}")
    time.sleep(1.0)  # the workers are driving
    os.killpg(proc.pid, sig) if group else proc.send_signal(sig)  # group: a terminal's Ctrl-C
    outcome = finish(proc)
    assert outcome.clean("validate"), outcome
    deadline = time.monotonic() + 10.0
    while _session(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = _session(proc.pid)
    if left:
        os.killpg(proc.pid, signal.SIGKILL)
    assert not left, left
    assert not (out / "validation.json").exists()
