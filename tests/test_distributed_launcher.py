"""sim.distributed.launcher: every child ends on every exit path of its parent, and no orphan stays.

Each test runs a parent interpreter (``python -c``) that starts three children through
:class:`ProcessGroup`, prints their pids, then ends one way: normally, by an exception, by SIGTERM
(models.signals), or killed by SIGKILL (no cleanup at all: the children's parent guard must act).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sim.distributed.launcher import ProcessGroup, process_gone

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals, /proc")
ROOT = Path(__file__).resolve().parents[1]
CHILD = "from sim.distributed.launcher import guard_parent; guard_parent(); import time; time.sleep(60)"
STUBBORN = (
    "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
    "from sim.distributed.launcher import guard_parent; guard_parent(); time.sleep(60)"
)


def _wait_gone(pids: list[int], timeout_s: float) -> list[int]:
    """Wait until every pid has gone; return those still running after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        left = [p for p in pids if not process_gone(p)]
        if not left:
            return []
        time.sleep(0.02)
    return [p for p in pids if not process_gone(p)]


def _parent(ending: str) -> subprocess.Popen:
    code = textwrap.dedent(
        f"""
        import sys, time
        from models.signals import interrupts
        from sim.distributed.launcher import ProcessGroup
        try:
            with interrupts(), ProcessGroup(grace_s=1.0) as g:
                for k in range(3):
                    g.start(f"c{{k}}", ["-c", {CHILD!r}])
                print(" ".join(str(p) for p in g.pids().values()), flush=True)
                time.sleep(0.5 if {ending!r} in ("normal", "error") else 60)  # the test sees them run
                if {ending!r} == "error":
                    raise RuntimeError("boom")
        except KeyboardInterrupt:
            sys.exit(130)
        """
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True
    )


def _pids(proc: subprocess.Popen) -> list[int]:
    assert proc.stdout is not None
    line = proc.stdout.readline()
    pids = [int(p) for p in line.split()]
    assert len(pids) == 3, (line, proc.stderr.read() if proc.stderr else "")
    assert not any(process_gone(p) for p in pids)
    return pids


@pytest.mark.parametrize("ending", ["normal", "error"])
def test_children_end_with_the_parent(ending):
    proc = _parent(ending)
    pids = _pids(proc)
    rc = proc.wait(timeout=20)
    assert rc == (0 if ending == "normal" else 1)
    assert _wait_gone(pids, 1.0) == []


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_to_the_parent_ends_every_child(sig):
    proc = _parent("wait")
    pids = _pids(proc)
    proc.send_signal(sig)
    assert proc.wait(timeout=20) == 130
    assert _wait_gone(pids, 1.0) == []


def test_parent_killed_leaves_no_orphan():
    """SIGKILL gives the parent no chance to clean up: the children's guard ends them."""
    proc = _parent("wait")
    pids = _pids(proc)
    proc.kill()
    proc.wait(timeout=10)
    assert _wait_gone(pids, 5.0) == []


def test_a_child_that_ignores_sigterm_is_killed_after_the_grace():
    with ProcessGroup(grace_s=0.3) as g:
        c = g.start("stubborn", ["-c", STUBBORN])
        g.children["stubborn"].proc.stdin.close()  # its guard sees EOF and sends itself SIGTERM: ignored
        time.sleep(0.5)
        assert g.alive("stubborn")
        t0 = time.monotonic()
    assert c.proc.returncode == -signal.SIGKILL
    assert time.monotonic() - t0 < 3.0


def test_kill_one_child_reports_its_signal():
    with ProcessGroup(grace_s=0.5) as g:
        for k in range(2):
            g.start(f"c{k}", ["-c", CHILD])
        g.kill("c0", signal.SIGKILL)
        g.children["c0"].proc.wait(timeout=5)
        assert not g.alive("c0") and g.alive("c1")
        assert g.exit_codes()["c0"] == -signal.SIGKILL
    assert all(c.proc.returncode is not None for c in g.children.values())


def test_anonymous_logs_and_an_inherited_setup_leave_no_file(tmp_path, monkeypatch):
    import tempfile

    from sim.distributed.launcher import anonymous_file

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where an anonymous file would be named
    setup = anonymous_file()
    setup.write(b"x" * 200_000)  # larger than a pipe's buffer
    setup.flush()
    fd = setup.fileno()
    reader = f"import os; from sim.distributed.agent_node import read_fd; print(len(read_fd({fd})), 'bytes')"
    with ProcessGroup(grace_s=0.5, capture=True) as g:
        for k in range(2):
            g.start(f"c{k}", ["-c", reader], pass_fds=[fd])
        for c in g.children.values():
            c.proc.wait(timeout=30)
        assert [g.log_tail(n) for n in ("c0", "c1")] == [["200000 bytes"]] * 2  # each read it all
        assert os.pread(fd, 3, 0) == b"xxx"  # still whole for the parent
    setup.close()
    assert list(tmp_path.iterdir()) == []  # nothing of either ever had a name there
