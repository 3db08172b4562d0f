"""The one stepping loop (sim/runner.py): hook order, callback rates, termination, until / max_ticks.

Also the contract behind it: only sim/world.py calls MuJoCo's stepping functions.
"""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from models.errors import InputError, RunError
from models.scene import RobotPlacement
from models.terrain import flat
from sim.follower import make_follower
from sim.runner import TIME_LIMIT, RateCallback, Runner
from sim.world import World

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def world() -> World:
    return World.build(flat(12, 12), [RobotPlacement("u", "ugv", 6.0, 6.0, 0.0)])


class Recorder:
    """A task that records every hook call (and the sim time it saw) and ends at ``end_tick``."""

    def __init__(self, end_tick: int | None = None) -> None:
        self.calls: list[tuple[str, float]] = []
        self.end_tick = end_tick
        self.ticks = 0

    def initialize_episode(self, world: World) -> None:
        self.calls.append(("init", world.time_s))
        world.reset()
        self.ticks = 0

    def before_step(self, world: World) -> None:
        self.calls.append(("before", world.time_s))

    def after_step(self, world: World) -> None:
        self.ticks += 1
        self.calls.append(("after", world.time_s))

    def termination(self, world: World) -> str | None:
        self.calls.append(("term", world.time_s))
        return "done" if self.end_tick is not None and self.ticks >= self.end_tick else None


def _names(calls):
    return [c[0] for c in calls]


def test_hooks_run_in_order_around_one_control_tick(world):
    task = Recorder()
    log = []
    runner = Runner(world, task, [RateCallback(1000.0, lambda w, t: log.append(t), "every tick")])
    runner.reset()
    assert _names(task.calls) == ["init", "term"] and log == [0.0]
    assert runner.tick() is None
    assert _names(task.calls[2:]) == ["before", "after", "term"]
    dt = world.rates.control_dt
    assert task.calls[2][1] == 0.0 and task.calls[3][1] == pytest.approx(dt)  # physics between them
    assert log == [0.0, pytest.approx(dt)] and runner.ticks == 1


def test_callbacks_fire_at_their_rates_in_control_ticks(world):
    seen: dict[str, list[int]] = {"tf": [], "lidar": [], "slow": []}

    def cb(name):
        return lambda w, t: seen[name].append(runner.ticks)

    runner = Runner(
        world,
        Recorder(),
        [
            RateCallback(25.0, cb("tf"), "tf"),  # every 2 ticks at 50 Hz, from tick 0
            RateCallback(world.rates.lidar_hz, cb("lidar"), "lidar", at_start=False),  # every 5, not at 0
            RateCallback(3.0, cb("slow"), "slow"),  # round(50 / 3) = 17 ticks
        ],
    )
    runner.reset()
    assert runner.run(max_ticks=20) is None
    assert runner.ticks == 20
    assert seen["tf"] == list(range(0, 21, 2))
    assert seen["lidar"] == [5, 10, 15, 20]
    assert seen["slow"] == [0, 17]
    assert (runner.every(0), runner.every(1), runner.every(2)) == (2, 5, 17)


def test_callbacks_run_in_the_order_given_after_the_hooks(world):
    order = []
    task = Recorder()
    runner = Runner(
        world,
        task,
        [
            RateCallback(50.0, lambda w, t: order.append(("a", len(task.calls))), "a"),
            RateCallback(50.0, lambda w, t: order.append(("b", len(task.calls))), "b"),
        ],
    )
    runner.reset()
    runner.tick()
    # tick 1: before, after (calls 2..3 after init/term), then a, b; termination last
    assert order[-2:] == [("a", 4), ("b", 4)]
    assert task.calls[-1][0] == "term"


def test_termination_stops_the_run_and_further_ticks_do_not_step(world):
    task = Recorder(end_tick=7)
    runner = Runner(world, task)
    runner.reset()
    assert runner.run() == "done"
    assert runner.ticks == 7 and runner.reason == "done"
    t_end = world.time_s
    assert runner.tick() == "done" and runner.run() == "done"
    assert world.time_s == t_end and runner.ticks == 7
    runner.reset()  # a new episode on the same world (the task resets it)
    assert runner.reason is None and runner.ticks == 0 and world.time_s == 0.0
    assert runner.run() == "done" and runner.ticks == 7


def test_max_time_is_a_time_limit_after_the_tasks_own_end(world):
    runner = Runner(world, Recorder(), max_time_s=0.1)
    runner.reset()
    assert runner.run() == TIME_LIMIT
    assert world.time_s == pytest.approx(0.1) and runner.ticks == 5
    both = Runner(world, Recorder(end_tick=5), max_time_s=0.1)  # both hold at tick 5: the task's reason
    both.reset()
    assert both.run() == "done"


def test_run_returns_mid_episode_and_goes_on_where_it_stopped(world):
    task = Recorder(end_tick=30)
    runner = Runner(world, task)
    runner.reset()
    dt = world.rates.control_dt
    assert runner.run(until=lambda: world.time_s >= 10 * dt - 1e-9) is None
    assert runner.ticks == 10
    # until is checked after each tick: a run whose condition already holds still takes one tick
    assert runner.run(until=lambda: True) is None and runner.ticks == 11
    assert runner.run(max_ticks=4) is None and runner.ticks == 15
    assert runner.run(max_ticks=0) is None and runner.ticks == 15
    assert runner.run(until=lambda: False, max_ticks=100) == "done" and runner.ticks == 30


def test_a_run_interleaved_with_decisions_matches_one_straight_run():
    """Returning to the caller between runs loses nothing: same trajectory as ticking straight through."""

    def drive(split: bool) -> np.ndarray:
        w = World.build(flat(12, 12), [RobotPlacement("u", "ugv", 3.0, 6.0, 0.0)])
        f = make_follower(w, "u", speed=1.0)

        class Follow(Recorder):
            def initialize_episode(self, world):
                f.set_route([[8.0, 6.0]])

            def before_step(self, world):
                f.update()

        runner = Runner(w, Follow(end_tick=60))
        runner.reset()
        if split:
            while runner.run(max_ticks=7) is None:
                pass
        else:
            runner.run()
        return w.data.qpos.copy()

    np.testing.assert_array_equal(drive(True), drive(False))


def test_per_physics_step_hook_sees_every_step_and_leaves_the_trajectory_unchanged():
    def build():
        w = World.build(flat(12, 12), [RobotPlacement("u", "ugv", 3.0, 6.0, 0.0)])
        f = make_follower(w, "u", speed=1.0)
        f.set_route([[8.0, 6.0]])
        return w, f

    a, fa = build()
    b, fb = build()
    times = []
    for _ in range(5):
        fa.update()
        fb.update()
        a.step_control()
        b.step_control(lambda w: times.append(w.time_s))
        np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
        np.testing.assert_array_equal(a.data.sensordata, b.data.sensordata)
    n = a.rates.control_substeps
    assert len(times) == 5 * n
    np.testing.assert_allclose(np.diff(times), a.rates.physics_dt, atol=1e-12)


def test_bad_use_is_refused(world):
    runner = Runner(world, Recorder())
    with pytest.raises(RunError, match="reset"):
        runner.tick()
    with pytest.raises(RunError, match="reset"):
        runner.run()
    with pytest.raises(InputError, match="rate"):
        Runner(world, Recorder(), [RateCallback(0.0, lambda w, t: None, "zero")])
    with pytest.raises(InputError, match="max_time_s"):
        Runner(world, Recorder(), max_time_s=-1.0)


_STEPPING = re.compile(r"\bmj_step[12]?\b")


def test_only_the_world_steps_the_physics():
    """No module of sim/ or scripts/ but sim/world.py calls mj_step / mj_step1 / mj_step2."""
    offenders = []
    for folder in ("sim", "scripts"):
        for path in sorted((REPO / folder).rglob("*.py")):
            if path == REPO / "sim" / "world.py":
                continue
            for k, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                code = line.split("#", 1)[0]
                if _STEPPING.search(code):
                    offenders.append(f"{path.relative_to(REPO)}:{k}: {line.strip()}")
    assert offenders == []
    assert _STEPPING.search("mujoco.mj_step(m, d)") and _STEPPING.search("mujoco.mj_step2(m, d)")
    assert hasattr(mujoco, "mj_step1")  # the names grepped for exist
