"""``mps run`` with ``[comm] transport = "zenoh"``: one OS process per agent, asynchronous IACA.

Each test runs a small three-robot mission (two UGVs, one UAV, six tasks on a flat 20 x 20 m tile)
through sim.episode.run_mission: the agents' brains (sim.distributed.mission_brain) in their own
processes, the world in this one. The same mission in process is the reference allocation.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mission.scenario import parse_scenario
from sim.distributed.launcher import process_gone
from sim.episode import RunOptions, run_mission

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals, /proc")
ROOT = Path(__file__).resolve().parents[1]
OPTS = RunOptions(render=False, quiet=True, sensing=False)

TEAM = """
name = "tiny-team"
seed = 5
[terrain]
source = "flat"
size = [20, 20]
[comm]
topology = "complete"
{comm}
[allocation]
ugv_estimator = "dijkstra"
[run]
time_limit_s = 90.0
[[agents]]
name = "ugv1"
kind = "ugv"
start = [2.5, 2.5]
speed = 1.5
bundle_limit = 4
{fail}
[[agents]]
name = "ugv2"
kind = "ugv"
start = [2.5, 17.5]
speed = 1.5
bundle_limit = 4
[[agents]]
name = "uav1"
kind = "uav"
start = [10.5, 10.5]
speed = 3.0
altitude = 3.0
[[tasks]]
name = "a"
kind = "ugv"
position = [8.5, 2.5]
[[tasks]]
name = "b"
kind = "ugv"
position = [15.5, 3.5]
[[tasks]]
name = "c"
kind = "ugv"
position = [8.5, 17.5]
[[tasks]]
name = "d"
kind = "ugv"
position = [15.5, 16.5]
[[tasks]]
name = "e"
kind = "uav"
position = [17.5, 10.5]
[[tasks]]
name = "f"
kind = "any"
position = [4.5, 10.5]
"""


def _scenario(comm: str = "", fail: str = "", transport: str = "zenoh", ugv_speed: float = 1.5):
    text = TEAM.format(comm=f'transport = "{transport}"\n{comm}', fail=fail)
    return parse_scenario(text.replace("speed = 1.5", f"speed = {ugv_speed}"))


def _each_task_once(s: dict) -> None:
    """Every task done, by exactly one agent, never done again by another."""
    assert s["tasks_completed"] == s["tasks_total"]
    done_by = {n: t["agent"] for n, t in s["tasks"].items() if t["state"] == "done"}
    assert len(done_by) == s["tasks_total"]
    completed = [t for a in s["agents"].values() for t in a["completed"]]
    assert sorted(completed) == sorted(done_by)  # each task in one agent's list only
    assert s["distributed"]["done_twice"] == []


def test_one_process_per_agent_and_the_in_process_allocation(tmp_path):
    ref = run_mission(_scenario(transport="inprocess"), tmp_path / "in", OPTS)
    s = run_mission(_scenario(), tmp_path / "zenoh", OPTS)
    assert s["transport"] == "zenoh" and "transport" not in ref
    pids = {n: a["pid"] for n, a in s["agents"].items()}
    assert len(set(pids.values())) == 3 and os.getpid() not in pids.values()
    assert all(process_gone(p) for p in pids.values())  # every agent process has ended
    assert s["success"] and s["stop_reason"] == "completed"
    _each_task_once(s)
    assert s["allocation"] == ref["allocation"] == s["plan_allocation"]
    assert s["messages"]["sent"] > 0 and s["messages"]["lost"] == 0
    assert s["consensus"]["time_s"] is not None and s["consensus"]["time_s"] < 2.0
    assert s["distributed"]["sync"]["late_acks"] == 0
    on_disk = json.loads((tmp_path / "zenoh" / "summary.json").read_text())
    assert on_disk["agents"]["ugv1"]["pid"] == pids["ugv1"]


def test_lossy_late_network_still_assigns_each_task_once(tmp_path):
    s = run_mission(_scenario("loss = 0.3\nlatency_ms = 50.0\njitter_ms = 20.0"), tmp_path / "lossy", OPTS)
    assert s["stop_reason"] == "completed"
    _each_task_once(s)
    assert s["distributed"]["same_cell"] == []  # never two UGVs in one cell
    assert s["distributed"]["cell_driven"] == ["ugv1", "ugv2"]  # CBCA over messages drove them
    m = s["messages"]
    assert m["lost"] > 0.15 * (m["received"] + m["lost"])  # the network did lose messages
    assert s["consensus"]["time_s"] is not None


def test_partition_of_one_ugv_for_20_s_heals(tmp_path):
    scenario = _scenario('partitions = [[3.0, 23.0, ["ugv1"]]]', ugv_speed=0.4)  # a mission of ~33 s
    s = run_mission(scenario, tmp_path / "cut", OPTS)
    assert s["stop_reason"] == "completed" and s["mission_time_s"] > 25.0
    _each_task_once(s)
    assert s["messages"]["agents"]["ugv1"]["cut"] > 0  # the cut was real
    # healed: after the partition every agent saw agreement again on the same claims
    agents = s["consensus"]["agents"]
    assert all(max(a["agreements_s"]) >= 23.0 for a in agents.values())


def test_killed_agent_process_its_tasks_go_to_the_others(tmp_path):
    s = run_mission(_scenario(fail="fail_at_s = 3.0"), tmp_path / "kill", OPTS)
    d = s["distributed"]
    assert d["killed"] == {"ugv1": 3.0}
    det = d["detections"]["ugv1"]
    assert det["since"] == "kill"
    assert det["detect_delay_sim_s"] <= 0.1 + 1e-9 and det["detect_delay_wall_s"] < 1.0  # the next sync point
    ugv1 = s["agents"]["ugv1"]
    assert ugv1["failed"] and "liveliness" in ugv1["failure"]
    lost = [t for t in s["allocation"]["ugv1"] if t not in ugv1["completed"]]
    assert lost  # it died holding tasks
    assert s["stop_reason"] == "completed"
    _each_task_once(s)
    assert all(s["tasks"][t]["agent"] == "ugv2" for t in lost)  # re-auctioned and done by ugv2
    x, y, _ = ugv1["final_position"]
    assert (x - 2.5) ** 2 + (y - 2.5) ** 2 < 6.0**2  # braked where it was at 3 s, never went on


def test_an_agent_that_cannot_start_fails_the_run_at_once(tmp_path):
    import numpy as np

    from mission.plan import plan_mission
    from models.errors import RunError
    from sim.distributed.session import DistributedSession

    sc = _scenario()
    plan = plan_mission(sc)
    t0 = time.monotonic()
    with DistributedSession(sc, brain="sim.distributed.no_such_brain:make") as ds:
        with pytest.raises(RunError, match="ended with status 1 before the run began"):
            ds.world(plan, {}, rng=np.random.default_rng(0), ready_timeout_s=120.0)
        pids = list(ds.pids.values())
    assert time.monotonic() - t0 < 60.0
    assert all(process_gone(p) for p in pids)


def _mps_run(tmp_path: Path) -> subprocess.Popen:
    text = TEAM.format(comm='transport = "zenoh"', fail="")
    text = text.replace("time_limit_s = 90.0", "time_limit_s = 600.0")
    path = tmp_path / "team.toml"
    path.write_text(text.replace("speed = 1.5", "speed = 0.05"))  # a long run: the test ends it
    (tmp_path / "tmp").mkdir()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(tmp_path / "tmp")}
    cmd = [sys.executable, "-m", "scripts.mps", "run", str(path), "--out", str(tmp_path / "out")]
    return subprocess.Popen([*cmd, "--no-render", "--no-lidar", "--quiet"], env=env, stderr=subprocess.PIPE)


def _children(pid: int, n: int, timeout_s: float = 60.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        if len(kids) >= n:
            return [int(k) for k in kids]
        time.sleep(0.05)
    pytest.fail(f"mps run started {kids} of {n} agent processes")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_mps_run_leaves_no_agent_process_behind(tmp_path, sig):
    proc = _mps_run(tmp_path)
    kids = _children(proc.pid, 3)
    time.sleep(1.0)
    proc.send_signal(sig)
    rc = proc.wait(timeout=60)
    assert rc == (130 if sig == signal.SIGTERM else -signal.SIGKILL)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not all(process_gone(k) for k in kids):
        time.sleep(0.05)
    assert all(process_gone(k) for k in kids)
    # nor anything on disk: the agents' setup and logs were anonymous files (even after SIGKILL)
    assert sorted(p.name for p in (tmp_path / "tmp").iterdir() if p.name.startswith("mps-")) == []
