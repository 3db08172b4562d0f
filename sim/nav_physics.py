"""``mps/TerrainNavPhysics-v0``: the terrain-navigation MDP of thesis 3.4 executed by the MuJoCo UGV.

One step is one decision of the grid env (:class:`policies.env.TerrainNavEnv`, N/S/E/W one cell) driven
by the physics UGV of ``mps validate`` (sim.validation's drive: the same World, follower, LiDAR and local
map, stepped by its :class:`sim.runner.Runner`: one ``runner.run(until=arrived)`` per decision); the
step returns once the robot is within ``reach_m`` of the chosen cell's centre, reaches the goal, or
fails.

What is shared with the grid env, so weights move between the two:

* **Episodes.** A lockstep :class:`~policies.env.TerrainNavEnv` draws every episode (``reset(seed=s)``
  draws exactly the crop, obstacles, start and goal the grid env draws for ``s``; unseeded resets
  continue its stream) and keeps the approximate path, its subgoal and re-plans; the robot drives on
  the crop padded by ``pad_cells`` of the real tile (:func:`sim.validation.physics_terrain`).
* **Spaces.** The grid env's observation and action spaces of the same variant (``thesis`` by default:
  ``[sin theta, cos theta, tau_1..tau_8]``; ``patch`` too). The tau values are read from the UGV's
  **sensed** map by the one neighbour-tau function (a neighbour not sensed yet reads ``unknown_tau``,
  obstacles and off-grid cells -1), as ``mps validate`` reads them.
* **Reward.** Eq. 3.25 as the grid env computes it for the move (its ``step`` scores it), plus the
  physics outcomes: ``stuck``, ``tipover``, ``off_patch`` (slid off the tile) and ``diverged`` end the
  episode as failures (terminated, ``- failure_penalty``); reaching the goal cell in physics
  terminates with success (``+ goal_bonus`` if the grid move itself did not enter the goal). The grid's
  step limit (``8 x size`` decisions) and the physics time limit (``step limit x s_per_cell`` s of sim
  time) truncate. A move into an obstacle or off the grid is a bump: the robot stays and no physics
  time passes, as in the grid env.

``info`` carries the grid env's keys, ``is_success`` (the physics verdict), ``outcome`` (``None`` while
running, else ``success``, ``stuck``, ``tipover``, ``off_patch``, ``diverged``, ``timeout``,
``step_limit``), ``sim_time_s`` (since release) and, once the episode ends, ``physics`` (the record of
``mps validate``: time, path, energy, roll/pitch, the end context).

Cost: one step is about a second of sim time (one 1 m cell at 1 m/s), tens of milliseconds of wall time
and several hundred times a grid step (``scripts/bench_rl.py stepcost`` measures the ratio; docs/rl.md).
Vectorise with SB3's ``SubprocVecEnv`` or Gymnasium's ``AsyncVectorEnv`` over the cores
(:func:`physics_env_factory` is picklable).
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np

from models.errors import InputError, PhysicsError, RunError
from policies.env import NavConfig, TerrainNavEnv
from policies.validation_grid import Episode
from sim.validation import ValidationConfig, _Drive, _observation

#: Physics outcomes that end an episode as a failure (terminated, with the failure penalty).
FAILURES: frozenset[str] = frozenset({"stuck", "tipover", "off_patch", "diverged"})

#: Subtracted from the step's eq. 3.25 reward when a physics failure ends the episode (reward units).
#: About the return of a whole successful 30 x 30 episode (c1 x mean tau x ~22 moves + goal bonus), so
#: the progress made before a failure never pays for it.
FAILURE_PENALTY = 10.0


class TerrainNavPhysicsEnv(gym.Env):
    """The grid env's MDP, each decision driven by the physics UGV (module docstring).

    Args:
        config: the episode distribution (:class:`policies.env.NavConfig`); keywords override fields.
        physics: robot, follower, sensing and limit settings (:class:`sim.validation.ValidationConfig`;
            its ``size``, ``episodes``, ``seed``, ``obstacle_fraction`` and ``path_planner`` are not
            used: ``config`` draws the episodes).
        failure_penalty: see :data:`FAILURE_PENALTY`.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium's class attribute

    def __init__(
        self,
        config: NavConfig | None = None,
        physics: ValidationConfig | None = None,
        failure_penalty: float = FAILURE_PENALTY,
        **overrides: Any,
    ) -> None:
        if not (isinstance(failure_penalty, int | float) and math.isfinite(failure_penalty)):
            raise InputError(f"expected a finite number, got {failure_penalty!r}", field="failure_penalty")
        self.grid = TerrainNavEnv(replace(config or NavConfig(), **overrides))
        self.config = self.grid.config
        if self.config.variant not in ("thesis", "patch"):
            raise InputError(
                f"the physics env reads the 'thesis' or 'patch' state, not {self.config.variant!r}",
                field="variant",
            )
        self.physics = physics if physics is not None else ValidationConfig()
        self.failure_penalty = float(failure_penalty)
        self.observation_space = self.grid.observation_space
        self.action_space = self.grid.action_space
        self.drive: _Drive | None = None
        self.episode: Episode | None = None
        self.outcome: str | None = None
        self.bumps = 0
        self._episodes = 0
        self._waypoints: list[tuple[float, float]] = []
        self._target: tuple[float, float] | None = None
        self._detail: str | None = None
        self._stats = {"readings": 0, "unknown": 0, "abs_err": 0.0, "known": 0}

    @property
    def variant(self) -> str:
        """The observation variant (the grid env's)."""
        return self.config.variant

    # -- gymnasium API -----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Draw the grid env's episode for ``seed``, build the physics tile, settle the UGV, first scan."""
        super().reset(seed=seed)
        g = self.grid
        _, info = g.reset(seed=seed, options=options)
        lay = g.active_layout
        # The physics noise (start yaw jitter, LiDAR noise) comes from this env's own generator, so the
        # grid env's draws, and hence the episodes, are those of the grid env for the same seed.
        rng = np.random.default_rng(int(self.np_random.integers(2**63)))
        self.episode = Episode(self.config.source, self._episodes, -1 if seed is None else int(seed), lay)
        self._episodes += 1
        self.drive = _Drive(self.episode, self.physics, rng, g.subgoal_xy())
        self.drive.settle()
        # From here the runner's task ends the episode at the goal, a failure or the time limit.
        self.drive.arm(self.drive.xy_of(lay.goal), self.time_limit_s)
        self.outcome = None
        self.bumps = 0
        self._waypoints = [self.drive.xy_of(lay.start)]
        self._target = None
        self._detail = None
        self._stats = {"readings": 0, "unknown": 0, "abs_err": 0.0, "known": 0}
        return self._obs(), self._with_physics(info)

    def step(self, action):
        """One decision: the grid move scored by eq. 3.25, then the UGV drives to that cell (or fails)."""
        if self.drive is None or self.outcome is not None:
            raise RunError("step() called before reset() or after the episode ended")
        g, drive = self.grid, self.drive
        before = g.cell
        _, reward, at_goal, truncated, info = g.step(action)
        terminated = False
        if g.cell == before:  # a bump: the robot stays, no physics time passes
            self.bumps += 1
        else:
            self._target = drive.xy_of(g.cell)
            self._waypoints.append(self._target)
            drive.new_route([self._target])
            end = self._drive_to(self._target)
            if end == "success":
                terminated = True
                reward += 0.0 if at_goal else self.config.reward.goal_bonus
            elif end in FAILURES:
                terminated = True
                reward -= self.failure_penalty
            elif end == "timeout":
                truncated = True
            self.outcome = end
        if self.outcome is None and truncated:
            self.outcome = "step_limit"
        info = self._with_physics(info)
        if self.outcome is not None:
            info["physics"] = self.record()
        return self._obs(), float(reward), terminated, bool(truncated and not terminated), info

    # -- physics -----------------------------------------------------------------------------------
    @property
    def time_limit_s(self) -> float:
        """Sim-time bound of an episode (the grid's step limit x ``s_per_cell``), seconds."""
        return self.config.step_limit * self.physics.s_per_cell

    def _drive_to(self, target: tuple[float, float]) -> str | None:
        """Run the drive's runner until the robot is within ``reach_m`` of ``target`` (returns None).

        Or until the episode ends: its outcome (``success``, a failure, ``timeout``; ``diverged`` on a
        PhysicsError).
        """
        drive = self.drive
        assert drive is not None
        reach = self.physics.reach_m

        def arrived() -> bool:
            x, y = drive._last
            return math.hypot(target[0] - x, target[1] - y) <= reach

        try:
            end = drive.runner.run(until=arrived)
            self._detail = drive.detail
        except PhysicsError as exc:
            end, self._detail = "diverged", str(exc)
        return end

    def _obs(self) -> np.ndarray:
        assert self.drive is not None
        return _observation(self.drive, self.grid, self.variant, self._stats)

    def _with_physics(self, info: dict) -> dict:
        assert self.drive is not None
        return {
            **info,
            "is_success": self.outcome == "success",
            "outcome": self.outcome,
            "sim_time_s": float(self.drive.world.time_s - self.drive.t0),
        }

    def record(self) -> dict:
        """The ``mps validate`` physics record of the episode so far (sim.validation's ``_Drive.record``)."""
        if self.drive is None or self.episode is None:
            raise RunError("record() called before reset()")
        st = self._stats
        extra = {
            "decisions": int(self.grid.steps),
            "bumps": self.bumps,
            "replans": int(self.grid.replans),
            "tau8_mae": st["abs_err"] / st["known"] if st["known"] else None,
            "unknown_share": st["unknown"] / st["readings"] if st["readings"] else None,
        }
        outcome = self.outcome or "running"
        return self.drive.record(outcome, self._detail, self.episode, self._waypoints, extra, self._target)


def physics_env_factory(
    physics: ValidationConfig | None = None, failure_penalty: float = FAILURE_PENALTY
) -> functools.partial:
    """A picklable ``make(nav: NavConfig) -> TerrainNavPhysicsEnv`` for vectorised envs and training."""
    return functools.partial(TerrainNavPhysicsEnv, physics=physics, failure_penalty=failure_penalty)


__all__ = ["FAILURES", "FAILURE_PENALTY", "TerrainNavPhysicsEnv", "physics_env_factory"]
