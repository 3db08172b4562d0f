"""The one stepping loop of ``sim/``: a :class:`Runner` steps a ``World`` under a :class:`Task` with hooks.

dm_control's Task idea: the task object holds the rules and never steps physics; the runner owns the
loop. Every episode in the project (``mps run``, ``mps sim``, ``mps validate``'s physics drives, the
calibration and route trials, the sensed-vs-true drive, the physics Gymnasium env) is a task handed to
a runner; only ``sim/world.py`` calls MuJoCo's stepping functions (a test greps for it).

API::

    class Task(Protocol):                                    # the rules of one episode
        def initialize_episode(self, world: World) -> None   # once, from Runner.reset()
        def before_step(self, world: World) -> None          # every control tick, before the physics
        def after_step(self, world: World) -> None           # every control tick, after the physics
        def termination(self, world: World) -> str | None    # None: go on; else why it ended

    RateCallback(hz, fn, name="", at_start=True)             # fn(world, t_s) every round(control_hz / hz)
                                                             # ticks (LiDAR, logging, video, progress)
    runner = Runner(world, task, callbacks=(), *, max_time_s=None, timer=None, on_physics_step=None)
    runner.reset()                  # task.initialize_episode(world), the callbacks due at tick 0, termination
    runner.tick() -> str | None     # one control tick (below); the end reason, or None
    runner.run(until=None, max_ticks=None) -> str | None    # ticks until the task ends (its reason),
                                    # or until() holds / max_ticks ticks are done (None: the episode goes on)
    runner.ticks, runner.reason     # control ticks since reset(); the end reason (None while it goes on)

One control tick (:meth:`Runner.tick`)::

    task.before_step(world)                          # controllers write their actuator commands
    world.step_control(on_physics_step)              # control_substeps physics steps, checked
    task.after_step(world)                           # bookkeeping, rules
    ticks += 1; every callback due at ``ticks``      # in the order given
    reason = task.termination(world) or ("time_limit" once world.time_s >= max_time_s)

A callback is due at tick ``n`` when ``n % every == 0`` with ``every = max(1, round(control_hz / hz))``
(control ticks; at ``hz`` >= the control rate, every tick); ``at_start=False`` skips tick 0 (a LiDAR
scans after the first period, a logger logs the start state). The task's termination comes first, so a
task that ends on the same tick as the time limit names its own reason. ``timer(name)``, when given, is a
context-manager factory (sim.episode.SectionTimer) timing the hooks as ``"control"`` and the physics as
``"physics"``. ``on_physics_step(world)`` runs after every physics step (sim.trials.WheelMeter integrates
wheel work per step with it).

``run`` returns control to its caller mid-episode without losing anything: the world, the task, the
tick count and the callbacks' phase stay as they were, so a caller that decides between runs (a policy at
each cell arrival, the Gymnasium env's ``step``) calls ``run(until=...)`` once per decision. ``until`` is
checked after each tick, so every ``run`` advances time by at least one tick; the task's end comes
before ``until`` (a tick that ends the episode returns its reason). Once the task has
ended, ``tick`` and ``run`` return its reason without stepping; ``reset`` starts the next episode (the
task's ``initialize_episode`` puts the world back, e.g. ``world.reset()``, when it reuses one). An
exception from a hook or the physics (a ``PhysicsError`` on divergence, a ``KeyboardInterrupt``) goes
straight to the caller, which writes its outputs as before.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from models.errors import InputError, RunError

if TYPE_CHECKING:
    from sim.world import World

TIME_LIMIT = "time_limit"
"""The end reason once ``max_time_s`` of sim time has passed (and the task has not ended itself)."""


class Task(Protocol):
    """The rules of one episode (module docstring); a task never steps the physics itself."""

    def initialize_episode(self, world: World) -> None:
        """Set the episode up (routes, state); called once by :meth:`Runner.reset`."""

    def before_step(self, world: World) -> None:
        """Write the controls for the coming control tick."""

    def after_step(self, world: World) -> None:
        """Read the state after the control tick's physics steps."""

    def termination(self, world: World) -> str | None:
        """None while the episode goes on; else a short reason (``"completed"``, ``"tipover"``, ...)."""


@dataclass(frozen=True)
class RateCallback:
    """``fn(world, t_s)`` every ``round(control_hz / hz)`` control ticks (``hz`` in Hz, > 0).

    ``name`` labels it in errors; ``at_start`` False skips tick 0 (the call from :meth:`Runner.reset`).
    """

    hz: float
    fn: Callable[[World, float], None]
    name: str = ""
    at_start: bool = True


def _no_timer(_name: str) -> AbstractContextManager[None]:
    return contextlib.nullcontext()


class Runner:
    """Steps ``world`` under ``task`` one control tick at a time (module docstring)."""

    def __init__(
        self,
        world: World,
        task: Task,
        callbacks: Sequence[RateCallback] = (),
        *,
        max_time_s: float | None = None,
        timer: Callable[[str], AbstractContextManager[None]] | None = None,
        on_physics_step: Callable[[World], None] | None = None,
    ) -> None:
        if max_time_s is not None and not max_time_s > 0:
            raise InputError(f"expected a positive number of seconds, got {max_time_s!r}", field="max_time_s")
        self.world = world
        self.task = task
        self.max_time_s = max_time_s
        self.timer = timer if timer is not None else _no_timer
        self.on_physics_step = on_physics_step
        control_hz = world.rates.control_hz
        self._callbacks: list[tuple[int, bool, Callable[[World, float], None]]] = []
        for cb in callbacks:
            if not (isinstance(cb.hz, int | float) and cb.hz > 0):
                raise InputError(
                    f"callback {cb.name!r}: expected a positive rate in Hz, got {cb.hz!r}", field="hz"
                )
            self._callbacks.append((max(1, round(control_hz / cb.hz)), cb.at_start, cb.fn))
        self.ticks = 0
        self.reason: str | None = None
        self._started = False

    def every(self, index: int) -> int:
        """Control ticks between two calls of the ``index``-th callback."""
        return self._callbacks[index][0]

    def reset(self) -> None:
        """Start an episode: ``task.initialize_episode``, the callbacks due at tick 0, the end check."""
        self.ticks = 0
        self.reason = None
        self._started = True
        self.task.initialize_episode(self.world)
        self._fire()
        self.reason = self._termination()

    def tick(self) -> str | None:
        """One control tick (module docstring); returns the end reason, or None while the episode goes on."""
        if not self._started:
            raise RunError("Runner.tick before Runner.reset: call reset() to start the episode")
        if self.reason is not None:
            return self.reason
        world, task, timer = self.world, self.task, self.timer
        with timer("control"):
            task.before_step(world)
        with timer("physics"):
            world.step_control(self.on_physics_step)
        with timer("control"):
            task.after_step(world)
        self.ticks += 1
        self._fire()
        self.reason = self._termination()
        return self.reason

    def run(self, until: Callable[[], bool] | None = None, max_ticks: int | None = None) -> str | None:
        """Tick until the episode ends (its reason) or ``until()`` holds / ``max_ticks`` are done (None).

        ``until`` is checked after every tick (a run takes at least one tick, unless ``max_ticks`` is 0 or
        the episode has ended); with neither bound the run goes to the end of the episode (give the runner
        ``max_time_s`` or a task that ends).
        """
        if not self._started:
            raise RunError("Runner.run before Runner.reset: call reset() to start the episode")
        n = 0
        while self.reason is None:
            if max_ticks is not None and n >= max_ticks:
                return None
            if self.tick() is not None:
                break
            n += 1
            if until is not None and until():
                return None
        return self.reason

    def _fire(self) -> None:
        n = self.ticks
        if not self._callbacks:
            return
        t = self.world.time_s
        for every, at_start, fn in self._callbacks:
            if n % every == 0 and (n or at_start):
                fn(self.world, t)

    def _termination(self) -> str | None:
        reason = self.task.termination(self.world)
        if reason is None and self.max_time_s is not None and self.world.time_s >= self.max_time_s - 1e-9:
            reason = TIME_LIMIT
        return reason


__all__ = ["TIME_LIMIT", "RateCallback", "Runner", "Task"]
