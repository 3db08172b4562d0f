"""The sim floor's figures (matplotlib's object API on the Agg canvas; the backend is never switched).

Sweep figures: :func:`plot_axis` (every figure against one axis) and :func:`plot_lines` (against a
second axis, one line per value of the first), with 95 % interval bars from :mod:`sim.sweep_stats`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from sim.sweep_stats import FIGURES, LINE_FIGURES, Estimate, label_value, summarise


def plot_axis(axis: str, ests: list[tuple[Any, dict[str, Estimate]]], figs: list[str], png: Path) -> None:
    """Each figure in ``figs`` against the values of ``axis`` (mean, 95 % CI bars) into ``png``."""
    from matplotlib.figure import Figure

    values = [v for v, _ in ests]
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    xs = values if numeric else list(range(len(values)))
    n = len(figs)
    ncol = min(3, n)
    nrow = math.ceil(n / ncol)
    fig = Figure(figsize=(4.0 * ncol, 3.0 * nrow))
    axs = fig.subplots(nrow, ncol, squeeze=False)
    names = dict(FIGURES)
    for i, f in enumerate(figs):
        ax = axs[i // ncol][i % ncol]
        pts = [(x, e[f]) for x, (_, e) in zip(xs, ests, strict=True) if f in e and e[f].mean is not None]
        if pts:
            px = [p[0] for p in pts]
            m = [p[1].mean for p in pts]
            lo, hi = zip(*(p[1].error_bar() for p in pts), strict=True)
            ax.errorbar(px, m, yerr=[lo, hi], marker="o", capsize=3)
        ax.set_title(names[f], fontsize=10)
        ax.set_xlabel(axis)
        if not numeric:
            ax.set_xticks(xs, [label_value(v) for v in values], rotation=30, fontsize=8)
        ax.grid(alpha=0.3)
    for j in range(n, nrow * ncol):
        axs[j // ncol][j % ncol].set_visible(False)
    fig.suptitle(f"by {axis} (mean, 95 % CI)")
    fig.tight_layout()
    fig.savefig(png, dpi=100)


def plot_lines(rows, a: str, avals: list, b: str, bvals: list, png: Path) -> bool:
    """Each figure against axis ``b``, one line per value of axis ``a`` (95 % CI bars); False if none."""
    from matplotlib.figure import Figure

    figs = [f for f in LINE_FIGURES if any(r.get(f) is not None for r in rows)]
    if not figs:
        return False
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in bvals)
    xs = bvals if numeric else list(range(len(bvals)))
    ncol = min(3, len(figs))
    nrow = math.ceil(len(figs) / ncol)
    fig = Figure(figsize=(4.2 * ncol, 3.2 * nrow))
    axs = fig.subplots(nrow, ncol, squeeze=False)
    names = dict(FIGURES)
    for i, f in enumerate(figs):
        ax = axs[i // ncol][i % ncol]
        for va in avals:
            pts = []
            for x, vb in zip(xs, bvals, strict=True):
                e = summarise([r for r in rows if r.get(a) == va and r.get(b) == vb], "").get(f)
                if e is not None and e.mean is not None:
                    pts.append((x, e))
            if pts:
                m = [e.mean for _, e in pts]
                lo, hi = zip(*(e.error_bar() for _, e in pts), strict=True)
                ax.errorbar(
                    [x for x, _ in pts], m, yerr=[lo, hi], marker="o", ms=3, capsize=2, label=label_value(va)
                )
        ax.set_title(names[f], fontsize=10)
        ax.set_xlabel(b)
        if numeric and min(bvals) > 0 and max(bvals) / min(bvals) >= 20:
            ax.set_xscale("log")
        if not numeric:
            ax.set_xticks(xs, [label_value(v) for v in bvals], rotation=30, fontsize=8)
        if f in ("plan_wall_s", "messages") and all(
            (r.get(f) or 0) > 0 for r in rows if r.get("status") == "ok"
        ):
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axs[0][0].legend(title=a, fontsize=7, title_fontsize=8)
    for j in range(len(figs), nrow * ncol):
        axs[j // ncol][j % ncol].set_visible(False)
    fig.suptitle(f"by {b}, one line per {a} (mean, 95 % CI)")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    return True
