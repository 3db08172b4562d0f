"""Training of the three learners of thesis 3.4: tabular Q (ours), DQN and A2C (stable-baselines3).

One module (over 500 lines) because it is one procedure: configure, build the vectorised envs, train
with checkpoints and evaluation, summarise convergence and write the artefacts; the parts share one
config and one output folder and are not used apart.

``train(TrainConfig(...), out_dir)`` writes into ``out_dir``:

* ``model.zip`` (A2C/DQN) or ``model.npz`` (tabular Q) and its sidecar ``model.json`` (algo, variant,
  size, seed, steps, wall time: what :func:`policies.policy.load_policy` reads);
* ``monitor.csv`` - one row per finished training episode (``r`` return, ``l`` steps, ``t`` seconds,
  ``is_success``), SB3's Monitor format;
* ``progress.csv`` - SB3's logger (losses, rollout means; TensorBoard too when it is installed);
* ``evaluations.npz`` and ``stochastic/evaluations.npz`` - the EvalCallbacks' periodic validation with
  the argmax and with sampled actions (fresh draws on the *training* tiles; the held-out evaluation
  tile is left to ``mps eval``), and ``checkpoints/``;
  fixed-environment tabular Q (``q_mode="fixed"``) writes its greedy roll-out after each episode into
  ``evaluations.npz`` in the same format;
* ``curves.png`` - return, steps and success per episode with running means (like Figs. 3.13/3.16/3.18);
* ``train.json`` - the summary: wall time, episodes, the episode of convergence (:func:`summarise`),
  success and average steps of the last ``CONVERGENCE_WINDOW`` training episodes.

Vectorised envs: ``vec="dummy"`` (default) steps the ``n_envs`` envs in this process (DummyVecEnv);
``vec="subproc"`` runs one process per env (SubprocVecEnv, across the cores). One env step costs about
60 us, less than a SubprocVecEnv round trip, so on this 2-core machine DummyVecEnv trains 4-10x faster
(docs/rl.md has the measurement); SubprocVecEnv pays off when env steps get expensive (RRT* re-plans on
large maps, physics). Both give the same episodes for a seed (SB3 seeds env i with ``seed + i``).
Callers that use ``subproc`` must guard their entry point with ``if __name__ == "__main__"``.

Other envs and fine-tuning: ``train(cfg, out, make_env=...)`` trains on the envs ``make_env(nav)`` builds
instead of :class:`~policies.env.TerrainNavEnv` (same spaces; the physics env of ``sim.nav_physics`` is
handed in this way by ``mps train --env physics``, so this floor never imports sim), and
``TrainConfig.init`` starts A2C or DQN from saved weights (``model.zip``) instead of a fresh network.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mission.names import learned_controllers
from models.errors import InputError
from policies.env import OBSERVATIONS, NavConfig, TerrainNavEnv
from policies.plots import plot_curves as _plot_curves
from policies.tiles import tau_model_id

#: The learners (the learned controllers of :data:`mission.names.CONTROLLERS`).
ALGOS = learned_controllers()
Q_MODES = ("varied", "fixed")
#: Fixed-environment tabular Q: epsilon decays over this many steps per cell of map side (2000 at 20x20).
FIXED_EPSILON_DECAY = 100
CONVERGENCE_WINDOW = 100
CONVERGENCE_SUCCESS = 0.9

#: Default hyper-parameters per algorithm (SB3 keyword arguments; ``policy_kwargs`` net sizes).
DEFAULT_HYPER: dict[str, dict[str, Any]] = {
    "a2c": {
        "n_steps": 8,
        "gamma": 0.98,
        "learning_rate": 7e-4,
        "ent_coef": 0.01,
        "vf_coef": 0.5,
        "gae_lambda": 0.95,
        "policy_kwargs": {"net_arch": [64, 64]},
    },
    "dqn": {},  # policies.dqn.DQN_HYPER (the CNN over the tau patch and its replay/target settings)
    "q": {},
}


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        algo: ``q``, ``dqn`` or ``a2c``.
        size: map side in cells.
        steps: environment steps (all envs together).
        seed: seeds the envs, the network initialisation and exploration.
        variant: observation variant (tabular Q needs ``thesis``).
        source: training terrain (``train`` = the train split plus procedural).
        n_envs: parallel envs (A2C, DQN).
        vec: ``subproc`` or ``dummy`` vectorisation.
        eval_freq: validation every this many steps (0 = never); eval_episodes per validation.
        checkpoint_freq: checkpoint every this many steps (0 = never).
        env: further :class:`policies.env.NavConfig` fields (e.g. ``{"path_planner": "astar"}``).
        hyper: overrides of :data:`DEFAULT_HYPER` (DQN: of :data:`policies.dqn.DQN_HYPER`).
        q_mode: tabular Q only: ``varied`` (new episode every reset) or ``fixed`` (the thesis's one
            environment, exact table, stop once the greedy policy reaches the goal ``q_patience`` times
            in a row; :mod:`policies.tabular`).
        q_patience: greedy successes in a row that end a ``fixed`` run.
        init: A2C/DQN only: weights file (an SB3 ``.zip`` of the same algorithm and variant) to start
            from (fine-tuning); ``hyper`` then overrides the saved settings (not the network sizes).
        max_wall_s: A2C/DQN only: stop learning after this many seconds of wall time (None = run all
            ``steps``); the model so far is saved as usual (bounded runs on slow envs).
    """

    algo: str
    size: int = 20
    steps: int = 100_000
    seed: int = 0
    variant: str = "thesis"
    source: str = "train"
    n_envs: int = 16
    vec: str = "dummy"
    eval_freq: int = 20_000
    eval_episodes: int = 20
    checkpoint_freq: int = 100_000
    env: dict = field(default_factory=dict)
    hyper: dict = field(default_factory=dict)
    q_mode: str = "varied"
    q_patience: int = 10
    init: str | None = None
    max_wall_s: float | None = None

    def __post_init__(self) -> None:
        if self.q_mode not in Q_MODES:
            raise InputError(f"expected one of {list(Q_MODES)}, got {self.q_mode!r}", field="q_mode")
        if self.q_mode != "varied" and self.algo != "q":
            raise InputError("only tabular Q has a fixed-environment mode", field="q_mode")
        if self.algo not in ALGOS:
            raise InputError(f"unknown algorithm {self.algo!r}; expected one of {list(ALGOS)}", field="algo")
        if isinstance(self.steps, bool) or not isinstance(self.steps, int) or self.steps < 1:
            raise InputError(f"expected an integer >= 1, got {self.steps!r}", field="steps")
        if self.vec not in ("subproc", "dummy"):
            raise InputError(f"expected 'subproc' or 'dummy', got {self.vec!r}", field="vec")
        if not isinstance(self.n_envs, int) or self.n_envs < 1:
            raise InputError(f"expected an integer >= 1, got {self.n_envs!r}", field="n_envs")
        OBSERVATIONS.check(self.variant)
        if self.algo == "q" and self.variant != "thesis":
            raise InputError("tabular Q discretises the thesis state only", field="variant")
        if self.init is not None:
            _check_init(self)
        w = self.max_wall_s
        if w is not None and not (isinstance(w, int | float) and math.isfinite(w) and w > 0):
            raise InputError(f"expected a positive number of seconds, got {w!r}", field="max_wall_s")

    def nav(self, **more: Any) -> NavConfig:
        """The env configuration of this run."""
        return NavConfig(
            **{"size": self.size, "variant": self.variant, "source": self.source, **self.env, **more}
        )


def _check_init(cfg: TrainConfig) -> None:
    """InputError unless ``cfg.init`` is a readable SB3 file of ``cfg.algo`` and ``cfg.variant``."""
    path = Path(str(cfg.init))
    if cfg.algo == "q":
        raise InputError("fine-tuning (--init) is for a2c and dqn", field="init")
    if not path.is_file():
        raise InputError("weights file not found", path=str(path), field="init")
    if "policy_kwargs" in cfg.hyper:
        raise InputError("the network sizes come from the --init weights", field="hyper.policy_kwargs")
    side = path.with_suffix(".json")
    meta = json.loads(side.read_text()) if side.is_file() else {}
    for key, want in (("algo", cfg.algo), ("variant", cfg.variant)):
        if meta.get(key, want) != want:
            raise InputError(
                f"the weights are {key} {meta[key]!r}, not {want!r}", path=str(path), field="init"
            )


@dataclass(frozen=True)
class TrainResult:
    """What a run produced (paths inside the output folder, seconds, episodes)."""

    model_path: Path
    wall_s: float
    episodes: int
    summary: dict


# ------------------------------------------------------------------------------------------------------
# Episode log, curves and the summary


class EpisodeLog:
    """Writes ``monitor.csv`` rows as episodes finish (the tabular learner's Monitor)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.t0 = time.perf_counter()
        self._fh = open(path, "w", newline="")
        head = {"t_start": time.time(), "env_id": "policies.env:TerrainNavEnv"}
        self._fh.write("#" + json.dumps(head) + "\n")
        self._w = csv.writer(self._fh)
        self._w.writerow(["r", "l", "t", "is_success"])

    def add(self, ep: dict) -> None:
        """Append one episode ``{"r", "l", "is_success"}``."""
        self._w.writerow(
            [round(ep["r"], 6), ep["l"], round(time.perf_counter() - self.t0, 6), ep["is_success"]]
        )

    def close(self) -> None:
        """Flush and close the file."""
        self._fh.close()


def read_monitor(path: Path) -> dict[str, np.ndarray]:
    """Columns of a Monitor CSV (first line is a JSON comment) as arrays: r, l, t, is_success."""
    with open(path) as fh:
        lines = [ln for ln in fh if not ln.startswith("#")]
    rows = list(csv.DictReader(lines))
    out = {
        k: np.array([float(r[k]) if r[k] not in ("True", "False") else float(r[k] == "True") for r in rows])
        for k in ("r", "l", "t")
    }
    out["is_success"] = np.array([1.0 if r.get("is_success") in ("True", "1", "1.0") else 0.0 for r in rows])
    return out


def running_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Mean over the last ``window`` values at each index (fewer at the start)."""
    if x.size == 0:
        return x
    c = np.cumsum(np.concatenate([[0.0], x]))
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


def _converged_from(values: np.ndarray, valid: np.ndarray | None = None) -> int | None:
    """First index i with values[i] >= the threshold and the mean of values[i:] >= it too.

    None when the last value is below the threshold (the run ended unconverged). The tail mean lets a
    single noisy dip after convergence pass, while a relapse for good does not.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0 or v[-1] < CONVERGENCE_SUCCESS:
        return None
    tail = np.cumsum(v[::-1])[::-1] / np.arange(v.size, 0, -1)
    ok = (v >= CONVERGENCE_SUCCESS) & (tail >= CONVERGENCE_SUCCESS)
    if valid is not None:
        ok &= valid
    hit = np.flatnonzero(ok)
    return int(hit[0]) if hit.size else None


def summarise(
    mon: dict[str, np.ndarray],
    wall_s: float,
    evaluations: Path | None = None,
    label: str | None = None,
) -> dict:
    """Episodes, convergence and last-window figures of a run.

    Convergence: with periodic validations (``evaluations.npz`` of the EvalCallback), the first
    validation whose success rate, and the mean of it and all later ones, reach ``CONVERGENCE_SUCCESS``
    (:func:`_converged_from`), reported as the number of training episodes finished by then and the
    wall time; without them (tabular Q, one env), the same rule on the running success over the last
    ``CONVERGENCE_WINDOW`` training episodes. A run whose last value is below is not converged. (The
    monitor of many parallel envs lists short, successful episodes first, so its running success is
    biased early on and is not used for convergence.)
    """
    n = int(mon["r"].size)
    conv, conv_s, conv_step, how = None, None, None, "running success of the training episodes"
    ends = np.cumsum(mon["l"]) if n else np.zeros(0)
    if evaluations is not None and evaluations.is_file():
        how = label or "deterministic validation success"
        with np.load(evaluations) as z:
            steps = np.asarray(z["timesteps"])
            succ = np.asarray(z["successes"]).mean(axis=1) if "successes" in z else np.zeros(len(steps))
        first = _converged_from(succ)
        if first is not None:
            conv_step = int(steps[first])
            # VecMonitor rows are in finishing order; total steps so far ~ sum of finished lengths.
            k = int(np.searchsorted(ends, conv_step, side="right"))
            conv = max(1, min(k, n))
            conv_s = float(mon["t"][conv - 1]) if n else None
    else:
        succ = running_mean(mon["is_success"], CONVERGENCE_WINDOW)
        full = np.arange(1, n + 1) >= min(CONVERGENCE_WINDOW, max(n, 1))
        first = _converged_from(succ, full)
        if first is not None:
            conv = first + 1
            conv_s = float(mon["t"][conv - 1])
            conv_step = int(ends[conv - 1])
    last = slice(max(0, n - CONVERGENCE_WINDOW), n)
    return {
        "episodes": n,
        "wall_s": wall_s,
        "converged": conv is not None,
        "convergence_by": how,
        "convergence_episode": conv,
        "convergence_step": conv_step,
        "convergence_s": conv_s,
        "last_success_rate": float(mon["is_success"][last].mean()) if n else None,
        "last_mean_steps": float(mon["l"][last].mean()) if n else None,
        "last_mean_return": float(mon["r"][last].mean()) if n else None,
    }


def _validation(out: Path, mon: dict[str, np.ndarray]) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(label, episode index, success) of the run's validations, placed at the episodes finished then."""
    ends = np.cumsum(mon["l"])
    found = []
    for label, f in (
        ("validation, argmax", out / "evaluations.npz"),
        ("validation, sampled", out / "stochastic" / "evaluations.npz"),
    ):
        if f.is_file() and ends.size:
            with np.load(f) as z:
                if "successes" in z and len(z["timesteps"]):
                    ep = np.searchsorted(ends, np.asarray(z["timesteps"]), side="right")
                    found.append((label, ep, np.asarray(z["successes"]).mean(axis=1)))
    return found


def plot_curves(mon: dict[str, np.ndarray], path: Path, title: str) -> Path:
    """``curves.png`` of the run whose monitor is ``mon`` (policies.plots.plot_curves draws it).

    The success panel adds the periodic validations (when the run has them) at the episode count
    reached when each ran.
    """
    w = CONVERGENCE_WINDOW
    means = {k: running_mean(mon[k], w) for k in ("r", "l", "is_success")}
    return _plot_curves(
        mon, means, _validation(path.parent, mon), path, title, window=w, success_line=CONVERGENCE_SUCCESS
    )


# ------------------------------------------------------------------------------------------------------
# Learners


#: Builds one training env from the run's NavConfig (default: :class:`policies.env.TerrainNavEnv`).
EnvMaker = Callable[[NavConfig], Any]


def _make_env_fn(nav: NavConfig, make_env: EnvMaker | None = None):
    maker = make_env if make_env is not None else TerrainNavEnv

    def make():
        return maker(nav)

    return make


def _tqdm(total: int, quiet: bool, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, disable=quiet, desc=desc, unit="step", smoothing=0.1, mininterval=1.0)


def _train_q(cfg: TrainConfig, out: Path, quiet: bool) -> Path:
    from policies.tabular import FixedLayout, QConfig, greedy_reaches_goal, train_q

    env: TerrainNavEnv | FixedLayout = TerrainNavEnv(cfg.nav())
    log = EpisodeLog(out / "monitor.csv")
    bar = _tqdm(cfg.steps, quiet, "train q")
    hyper = {**DEFAULT_HYPER["q"], **cfg.hyper}
    hyper.setdefault("epsilon_decay_steps", max(1, cfg.steps // 2))
    stop = None
    checks: list[tuple[int, bool, int]] = []  # (steps, greedy reached the goal, greedy steps)
    if cfg.q_mode == "fixed":
        hyper.setdefault("state", "exact")
        hyper["epsilon_decay_steps"] = cfg.hyper.get("epsilon_decay_steps", FIXED_EPSILON_DECAY * cfg.size)
        fixed = FixedLayout.first_draw(env, cfg.seed)
        probe = FixedLayout(TerrainNavEnv(cfg.nav()), fixed.options, cfg.seed)
        env = fixed

        def stop(table, t: int) -> bool:
            ok, k = greedy_reaches_goal(table, probe)
            checks.append((t, ok, k))
            return len(checks) >= cfg.q_patience and all(c[1] for c in checks[-cfg.q_patience :])

    qcfg = QConfig(**hyper)
    try:
        table = train_q(
            env,
            cfg.steps,
            rng=np.random.default_rng(cfg.seed),
            config=qcfg,
            seed=cfg.seed,
            on_episode=log.add,
            on_step=lambda t: bar.update(1),
            stop=stop,
        )
    finally:
        bar.close()
        log.close()
    if checks:  # the greedy roll-outs in the EvalCallback's format, so summarise() reads them alike
        t, ok, k = (np.array(c) for c in zip(*checks, strict=True))
        np.savez(
            out / "evaluations.npz",
            timesteps=t,
            successes=ok[:, None].astype(bool),
            ep_lengths=k[:, None],
            results=np.zeros((len(t), 1)),
        )
    from models.outputs import atomic_path
    from models.signals import finalising

    with finalising(), atomic_path(out / "model.npz") as tmp:
        table.save(tmp)
    return out / "model.npz"


class _ProgressCallback:
    """SB3 callback factory: a tqdm bar over the timesteps (SB3's own bar needs `rich`)."""

    @staticmethod
    def make(total: int, quiet: bool):
        from stable_baselines3.common.callbacks import BaseCallback

        class Bar(BaseCallback):
            def _on_training_start(self) -> None:
                self.bar = _tqdm(total, quiet, "train")

            def _on_step(self) -> bool:
                self.bar.update(min(self.training_env.num_envs, max(0, total - self.bar.n)))
                return True

            def _on_training_end(self) -> None:
                self.bar.close()

        return Bar()

    @staticmethod
    def wall_limit(max_wall_s: float):
        """A callback that stops learning once ``max_wall_s`` seconds of wall time have passed."""
        from stable_baselines3.common.callbacks import BaseCallback

        class WallLimit(BaseCallback):
            def _on_training_start(self) -> None:
                self.t_end = time.perf_counter() + max_wall_s

            def _on_step(self) -> bool:
                return time.perf_counter() < self.t_end

        return WallLimit()


def _train_sb3(
    cfg: TrainConfig, out: Path, quiet: bool, make_env: EnvMaker | None = None
) -> tuple[Path, int]:
    import torch
    from stable_baselines3 import A2C, DQN
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor

    torch.set_num_threads(1)
    nav = cfg.nav()
    fns = [_make_env_fn(nav, make_env) for _ in range(cfg.n_envs)]
    venv: VecEnv = SubprocVecEnv(fns) if cfg.vec == "subproc" and cfg.n_envs > 1 else DummyVecEnv(fns)
    venv.seed(cfg.seed)
    venv = VecMonitor(venv, filename=str(out / "monitor.csv"), info_keywords=("is_success",))
    hyper = {**DEFAULT_HYPER[cfg.algo], **cfg.hyper}
    if cfg.algo == "dqn":
        from policies.dqn import DQN_HYPER, dqn_kwargs

        hyper = dqn_kwargs({**DQN_HYPER, **cfg.hyper}, cfg.variant)
    cls: type[A2C] | type[DQN] = A2C if cfg.algo == "a2c" else DQN
    if cfg.init is not None:  # fine-tuning: the saved network and settings, `hyper` overriding them
        model = cls.load(cfg.init, env=venv, device="cpu", **cfg.hyper)
        model.set_random_seed(cfg.seed)
    else:
        model = cls("MlpPolicy", venv, seed=cfg.seed, device="cpu", verbose=0, **hyper)
    formats = ["csv"]
    try:
        import tensorboard  # noqa: F401

        formats.append("tensorboard")
    except ImportError:
        pass
    model.set_logger(configure(str(out), formats))
    callbacks = [_ProgressCallback.make(cfg.steps, quiet)]
    if cfg.max_wall_s is not None:
        callbacks.append(_ProgressCallback.wall_limit(cfg.max_wall_s))
    per_env = max(1, cfg.n_envs)
    if cfg.eval_freq > 0:
        eval_env: VecEnv = DummyVecEnv([_make_env_fn(nav, make_env)])
        eval_env.seed(cfg.seed + 10_000)
        eval_env = VecMonitor(eval_env)
        for det, log in ((True, out), (False, out / "stochastic")):
            callbacks.append(
                EvalCallback(
                    eval_env,
                    n_eval_episodes=cfg.eval_episodes,
                    eval_freq=max(1, cfg.eval_freq // per_env),
                    log_path=str(log),
                    deterministic=det,
                    verbose=0,
                )
            )
    if cfg.checkpoint_freq > 0:
        callbacks.append(
            CheckpointCallback(
                max(1, cfg.checkpoint_freq // per_env), str(out / "checkpoints"), name_prefix=cfg.algo
            )
        )
    try:
        model.learn(total_timesteps=cfg.steps, callback=CallbackList(callbacks))
    finally:
        venv.close()
    from models.outputs import atomic_path
    from models.signals import finalising

    path = out / "model.zip"
    with finalising(), atomic_path(path) as tmp:
        model.save(str(tmp))
    # the steps this run took: fewer than asked when --max-wall-s stopped it (learn() counts from 0,
    # also for an --init model)
    return path, int(model.num_timesteps)


def train(
    cfg: TrainConfig,
    out_dir: str | Path,
    *,
    quiet: bool = False,
    make_env: EnvMaker | None = None,
    env_label: str = "grid",
) -> TrainResult:
    """Run one training and write the files of the module docstring into ``out_dir``.

    ``make_env`` builds the training and validation envs from the run's NavConfig (A2C/DQN; default the
    grid env); ``env_label`` names them in model.json (``trained_in``).

    The folder is made only after the configuration is accepted (bad input leaves no empty folder);
    model.json, train.json and curves.png are written atomically with SIGINT/SIGTERM held.
    """
    from models.outputs import atomic_path, check_out_dir, prepare_out_dir, write_json
    from models.signals import finalising

    if make_env is not None and cfg.algo == "q":
        raise InputError("tabular Q trains on the grid env only", field="env")
    check_out_dir(out_dir)
    TerrainNavEnv(cfg.nav()).reset(seed=cfg.seed)  # fail fast on a bad config or missing tiles
    out = prepare_out_dir(out_dir)
    t0 = time.perf_counter()
    if cfg.algo == "q":
        model_path, trained = _train_q(cfg, out, quiet), cfg.steps
    else:
        model_path, trained = _train_sb3(cfg, out, quiet, make_env)
    wall = time.perf_counter() - t0
    mon = read_monitor(out / "monitor.csv")
    sb3_evals = cfg.algo != "q" and cfg.eval_freq > 0
    evals = sb3_evals or cfg.q_mode == "fixed"
    summary = {
        "config": _jsonable(asdict(cfg)),
        **summarise(
            mon,
            wall,
            out / "evaluations.npz" if evals else None,
            "greedy roll-out on the fixed environment" if cfg.q_mode == "fixed" else None,
        ),
    }
    if sb3_evals:
        sto = summarise(mon, wall, out / "stochastic" / "evaluations.npz")
        summary["stochastic"] = {
            k: sto[k] for k in ("converged", "convergence_episode", "convergence_step", "convergence_s")
        }
    meta = {
        "algo": cfg.algo,
        "variant": cfg.variant,
        "size": cfg.size,
        "seed": cfg.seed,
        "steps": trained,
        "steps_requested": cfg.steps,
        "wall_s": wall,
        "source": cfg.source,
        "env": _jsonable(cfg.env),
        "tau_model": tau_model_id(),
        "trained_in": env_label,
    }
    if cfg.init is not None:
        meta["init"] = str(cfg.init)
    if cfg.hyper:
        meta["hyper"] = _jsonable(cfg.hyper)
    if cfg.algo == "q":
        meta["q_mode"] = cfg.q_mode
    with finalising():
        write_json(model_path.with_suffix(".json"), meta, indent=1)
        write_json(out / "train.json", summary, indent=1)
        with atomic_path(out / "curves.png") as tmp:
            plot_curves(mon, tmp, f"{cfg.algo.upper()} {cfg.size}x{cfg.size} ({cfg.variant})")
    return TrainResult(model_path, wall, int(mon["r"].size), summary)


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
