"""The policies floor's figures (matplotlib's object API on the Agg canvas; the backend is never switched).

:func:`plot_curves` draws ``mps train``'s curves.png from data policies.train computes (the monitor's
per-episode series, their running means and the periodic validations).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_curves(
    mon: dict[str, np.ndarray],
    means: dict[str, np.ndarray],
    validations: list[tuple[str, np.ndarray, np.ndarray]],
    path: Path,
    title: str,
    *,
    window: int,
    success_line: float,
) -> Path:
    """``curves.png``: return, steps and success per training episode with running means.

    ``means``: the running mean over ``window`` episodes of ``mon["r"]``, ``mon["l"]`` and
    ``mon["is_success"]``; ``validations``: (label, episode index, success rate) of each periodic
    validation, drawn on the success panel with a dashed line at ``success_line``.
    """
    from matplotlib.figure import Figure

    ep = np.arange(1, mon["r"].size + 1)
    w = window
    fig = Figure(figsize=(7, 8))
    axes = fig.subplots(3, 1, sharex=True)
    for ax, key, label in ((axes[0], "r", "episode reward"), (axes[1], "l", "steps per episode")):
        ax.plot(ep, mon[key], lw=0.5, alpha=0.4, label="episode")
        ax.plot(ep, means[key], lw=1.5, label=f"mean of last {w}")
        ax.set_ylabel(label)
        ax.legend(loc="best", fontsize=8)
    axes[2].plot(ep, means["is_success"], lw=1.5, color="C2", label=f"training, last {w}")
    for k, (label, vx, vy) in enumerate(validations):
        axes[2].plot(vx, vy, marker="o", ms=3, lw=0.8, color=f"C{3 + k}", label=label)
    axes[2].legend(loc="lower right", fontsize=8)
    axes[2].axhline(success_line, color="grey", ls="--", lw=0.8)
    axes[2].set_ylabel("success rate")
    axes[2].set_ylim(0, 1.02)
    axes[2].set_xlabel("episode")
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
