"""The `Policy` interface: pick the next cell (N, S, E or W) from an observation, by registry name.

``load_policy(name, weights=None)`` returns a :class:`Policy`; names are the keys of :data:`POLICIES`
(an unknown name raises InputError listing them). Network and table policies load their weights from
``policies/weights/`` by default (the model card is ``policies/weights/MODEL_CARD.md``); each weights
file ``X`` has a sidecar ``X.json`` with at least ``{"algo", "variant"}``.

The physics runner builds the observation itself (:func:`policies.env.thesis_observation` from the
subgoal direction and the 8 neighbour taus), then calls ``policy.next_cell(obs, cell)`` to get the
waypoint cell ``(row, col)``. Privileged baselines (``astar``, the oracle on the true tau-weighted
grid) read the environment through :meth:`Policy.reset` and refuse to run without one.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from models.errors import InputError, RunError
from models.registry import Registry
from policies.grid4 import MOVES, cheapest_path

#: Folder of the shipped weights.
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"

#: Exploration probability of the stochastic mode of value-based policies (Q table, DQN).
STOCHASTIC_EPSILON = 0.05


class Policy:
    """Maps an observation to an action index (0..3 = N, S, E, W) and to the next cell.

    Attributes:
        name: registry name.
        variant: observation variant it reads (``thesis`` or ``patch``).
        privileged: True when it reads the environment's true state instead of the observation.
    """

    name = "policy"
    variant = "thesis"
    privileged = False

    def reset(self, env: Any = None) -> None:
        """Called at each episode start with the (unwrapped) env; privileged policies read it."""

    def act(self, observation, *, deterministic: bool = True, rng: np.random.Generator | None = None) -> int:
        """The action index for ``observation``; the stochastic mode samples with ``rng``."""
        raise NotImplementedError

    def next_cell(
        self,
        observation,
        cell: tuple[int, int],
        *,
        deterministic: bool = True,
        rng: np.random.Generator | None = None,
    ) -> tuple[int, int]:
        """The cell ``(row, col)`` one move from ``cell`` in the chosen direction (N = +row, E = +col).

        The result may be blocked or off the map (the policy chose to bump); the caller then stays put,
        as the environment does.
        """
        dr, dc = MOVES[self.act(observation, deterministic=deterministic, rng=rng)]
        return int(cell[0]) + dr, int(cell[1]) + dc


def _need_rng(rng):
    if rng is None:
        raise InputError("the stochastic mode needs a numpy Generator", field="rng")
    return rng


class RandomPolicy(Policy):
    """Uniform random actions (the floor every learned policy must beat)."""

    name = "random"

    def act(self, observation, *, deterministic=True, rng=None) -> int:
        """A uniform action (always random; ``deterministic`` is ignored)."""
        return int(_need_rng(rng).integers(4))


class GreedyPolicy(Policy):
    """Rule baseline: step toward the subgoal direction, never into an obstacle (tau slot -1).

    Reads the thesis observation: of the four moves to a free cardinal neighbour, the one whose direction
    is closest to theta (ties to the lower action index); if all four are blocked, N.
    """

    name = "greedy"
    _DIRS = ((math.pi / 2, 2 + 0), (-math.pi / 2, 2 + 4), (0.0, 2 + 2), (math.pi, 2 + 6))  # N, S, E, W

    def act(self, observation, *, deterministic=True, rng=None) -> int:
        """The free move best aligned with the subgoal direction (stochastic: a random free move 5 %)."""
        o = np.asarray(observation, dtype=np.float64).reshape(-1)
        theta = math.atan2(o[0], o[1])
        free = [a for a, (_, k) in enumerate(self._DIRS) if o[k] >= 0.0]
        if not free:
            return 0
        if not deterministic and _need_rng(rng).random() < STOCHASTIC_EPSILON:
            return int(free[int(rng.integers(len(free)))])
        return max(free, key=lambda a: (math.cos(theta - self._DIRS[a][0]), -a))


class AstarPolicy(Policy):
    """Oracle: the reward-optimal 4-connected path on the true grid (cell cost ``1 - c1 * tau``).

    With eq. 3.25's geodesic shaping this path maximises the undiscounted return; it is privileged (it
    sees every obstacle and the whole tau map), so it bounds what a learned policy can reach.

    With ``limits`` (:class:`mission.robot_limits.RobotLimits`, as ``mps validate`` passes them) the
    oracle also knows the robot: it keeps off the cells whose tau is under ``limits.tau_threshold``
    (start and goal excepted) whenever a path around them exists, and takes the plain oracle path
    otherwise.
    """

    name = "astar"
    privileged = True

    def __init__(self, limits: Any = None) -> None:
        self._plan: list[tuple[int, int]] = []
        self._env = None
        self.limits = limits

    def reset(self, env: Any = None) -> None:
        """Plan the oracle path of the env's current layout."""
        if env is None or getattr(env, "layout", None) is None:
            raise RunError("the astar oracle needs the environment (reset(env) after env.reset())")
        self._env = env
        lay = env.layout
        c1 = env.config.reward.c1_tau
        cost = 1.0 - c1 * np.clip(lay.tau, 0.0, 1.0) + 1e-6
        path = None
        if self.limits is not None:
            weak = np.asarray(lay.tau) < self.limits.tau_threshold
            weak[lay.start] = weak[lay.goal] = False
            path = cheapest_path(lay.blocked | weak, lay.start, lay.goal, cost)
        if path is None:
            path = cheapest_path(lay.blocked, lay.start, lay.goal, cost)
        if path is None:
            raise RunError(f"goal {lay.goal} unreachable from {lay.start}")
        self._plan = path

    def act(self, observation, *, deterministic=True, rng=None) -> int:
        """The move along the oracle path from the env's current cell."""
        if self._env is None:
            raise RunError("the astar oracle was not reset with an environment")
        here = tuple(self._env.cell)
        i = self._plan.index(here) if here in self._plan else None
        if i is None or i + 1 >= len(self._plan):
            return 0
        nxt = self._plan[i + 1]
        return MOVES.index((nxt[0] - here[0], nxt[1] - here[1]))


class TabularPolicy(Policy):
    """A learned :class:`policies.tabular.QTable` (thesis variant)."""

    name = "q"

    def __init__(self, weights: Path) -> None:
        from policies.tabular import QTable

        self.table = QTable.load(weights)

    def act(self, observation, *, deterministic=True, rng=None) -> int:
        """Greedy in the table; stochastic: epsilon-greedy with :data:`STOCHASTIC_EPSILON`."""
        if deterministic:
            return self.table.act(observation)
        return self.table.act(observation, epsilon=STOCHASTIC_EPSILON, rng=_need_rng(rng))


class SB3Policy(Policy):
    """A stable-baselines3 A2C or DQN model; the stochastic mode samples with the caller's generator."""

    def __init__(self, algo: str, weights: Path, variant: str) -> None:
        import torch
        from stable_baselines3 import A2C, DQN

        torch.set_num_threads(1)
        cls: Any = {"a2c": A2C, "dqn": DQN}[algo]  # A2C or DQN: _probs reads each one's own networks
        try:
            self.model = cls.load(str(weights), device="cpu")
        except (OSError, ValueError, KeyError, RuntimeError) as exc:
            raise InputError(f"cannot load a {algo} model: {exc}", path=str(weights)) from None
        self.name = algo
        self.variant = variant
        self._torch = torch

    def _probs(self, o: np.ndarray) -> np.ndarray:
        with self._torch.no_grad():
            t = self._torch.as_tensor(o[None, :], dtype=self._torch.float32)
            if self.name == "a2c":
                return self.model.policy.get_distribution(t).distribution.probs[0].numpy()
            q = self.model.q_net(t)[0].numpy()
            p = np.zeros_like(q)
            p[int(np.argmax(q))] = 1.0
            return p

    def act(self, observation, *, deterministic=True, rng=None) -> int:
        """Argmax action; stochastic: A2C samples its distribution, DQN is epsilon-greedy."""
        o = np.asarray(observation, dtype=np.float32).reshape(-1)
        p = self._probs(o)
        if deterministic:
            return int(np.argmax(p))
        rng = _need_rng(rng)
        if self.name == "dqn":
            return int(rng.integers(4)) if rng.random() < STOCHASTIC_EPSILON else int(np.argmax(p))
        p = np.asarray(p, dtype=np.float64)
        return int(rng.choice(4, p=p / p.sum()))


def _weights_meta(path: Path) -> dict:
    side = path.with_suffix(".json")
    if not side.is_file():
        return {}
    try:
        return json.loads(side.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"unreadable weights metadata: {exc}", path=str(side)) from None


def _default_weights(name: str) -> Path:
    return WEIGHTS_DIR / {"q": "q.npz", "dqn": "dqn.zip", "a2c": "a2c.zip"}[name]


def _learned(name: str):
    def make(weights: str | Path | None = None) -> Policy:
        path = Path(weights) if weights is not None else _default_weights(name)
        if not path.is_file():
            hint = (
                "" if weights is not None else f" (no shipped {name} weights; train with `mps train {name}`)"
            )
            raise InputError(f"weights file not found{hint}", path=str(path), field="weights")
        meta = _weights_meta(path)
        if meta.get("algo", name) != name:
            raise InputError(f"the weights are for {meta['algo']!r}, not {name!r}", path=str(path))
        trained_on = meta.get("tau_model")
        if trained_on is not None:
            from policies.tiles import tau_model_id

            if trained_on != tau_model_id():
                warnings.warn(
                    f"{path}: trained with tau model {trained_on}, the fuzzy defaults are now "
                    f"{tau_model_id()}; retrain for the new tau",
                    stacklevel=3,
                )
        if name == "q":
            return TabularPolicy(path)
        return SB3Policy(name, path, str(meta.get("variant", "thesis")))

    return make


def _plain(cls):
    def make(weights: str | Path | None = None) -> Policy:
        if weights is not None:
            raise InputError(f"the {cls.name} policy takes no weights, got {weights!r}", field="weights")
        return cls()

    return make


#: Policy makers by name; each takes an optional weights path. Every name is a controller of
#: :data:`mission.names.CONTROLLERS` marked ``policy`` (tests/test_registries.py checks both ways).
POLICIES: Registry[Callable[[str | Path | None], Policy]] = Registry(
    "policy",
    {
        "q": _learned("q"),
        "dqn": _learned("dqn"),
        "a2c": _learned("a2c"),
        "astar": _plain(AstarPolicy),
        "greedy": _plain(GreedyPolicy),
        "random": _plain(RandomPolicy),
    },
    field="policy",
)


def load_policy(name: str, weights: str | Path | None = None) -> Policy:
    """The policy registered as ``name`` (learned ones from ``weights`` or the shipped file)."""
    return POLICIES.get(name)(weights)
