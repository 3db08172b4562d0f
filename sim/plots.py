"""The sim floor's figures (matplotlib's object API on the Agg canvas; the backend is never switched).

Sweep figures: :func:`plot_axis` (every figure against one axis) and :func:`plot_lines` (against a
second axis, one line per value of the first), with 95 % interval bars from :mod:`sim.sweep_stats`.
``mps validate``'s figures (sim.validation_report): :func:`plot_validation_success`,
:func:`plot_validation_tau`, :func:`plot_validation_paths`. ``mps run``'s map.png (sim.mission_outputs):
:func:`plot_run_map`. The callers compute the data; these only draw and save.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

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


# ------------------------------------------------------------------------------------------------------
# mps validate (sim.validation_report)


def plot_validation_success(result: dict, png: Path) -> None:
    """success.png: grid, grid-twin and physics success rate per controller, one panel per tile."""
    from matplotlib.figure import Figure

    rows = result["rows"]
    tiles = [t["tile"] for t in result["tiles"]]
    ctrls = result["controllers"]
    fig = Figure(figsize=(4.5 * len(tiles), 3.6))
    axes = fig.subplots(1, len(tiles), squeeze=False)
    for ax, tile in zip(axes[0], tiles, strict=True):
        rs = {r["controller"]: r for r in rows if r["tile"] == tile}
        x = np.arange(len(ctrls))
        ax.bar(x - 0.27, [rs[c]["success_grid"] for c in ctrls], 0.27, label="grid (perfect motion)")
        ax.bar(x, [rs[c]["success_predicted"] for c in ctrls], 0.27, label="grid twin (predicted)")
        ax.bar(x + 0.27, [rs[c]["success_physics"] for c in ctrls], 0.27, label="physics")
        ax.set_xticks(x, ctrls)
        ax.set_ylim(0, 1.05)
        ax.set_title(tile, fontsize=9)
        ax.set_ylabel("success rate")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def plot_validation_tau(result: dict, png: Path) -> None:
    """tau.png: each episode's mean tau along the grid path against that along the executed path."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 4.5))
    ax = fig.subplots()
    for c in result["controllers"]:
        eps = [e for e in result["episodes"] if e["controller"] == c]
        g = [e["grid"]["mean_tau"] for e in eps]
        p = [e["physics"]["mean_tau"] for e in eps]
        ok = [(a, b) for a, b in zip(g, p, strict=True) if a is not None and b is not None]
        if ok:
            grid_tau, phys_tau = zip(*ok, strict=True)
            ax.scatter(grid_tau, phys_tau, s=18, label=c)
    ax.plot([0, 1], [0, 1], "k:", lw=0.8)
    ax.set_xlabel("mean tau along the grid path")
    ax.set_ylabel("mean tau along the executed (physics) path")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def plot_validation_paths(tiles: list[str], first: dict[str, tuple[Any, list[dict]]], png: Path) -> None:
    """paths.png: one panel per tile, the tau map (blocked cells blank) with each controller's paths.

    ``first``: tile -> (its layout, the episodes of its first index); dotted the grid path (cells),
    solid the executed path (metres); a tile missing from ``first`` leaves its panel empty.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.8 * len(tiles), 4.6))
    axes = fig.subplots(1, len(tiles), squeeze=False)
    for ax, tile in zip(axes[0], tiles, strict=True):
        if tile not in first:
            continue
        lay, eps = first[tile]
        n = lay.tau.shape[0]
        img = np.where(lay.blocked, np.nan, lay.tau)
        im = ax.imshow(img, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, extent=(0, n, 0, n))
        for k, e in enumerate(eps):
            color = f"C{k}"
            gc = np.asarray(e["grid"]["cells"], dtype=float).reshape(-1, 2) + 0.5
            ax.plot(gc[:, 1], gc[:, 0], color=color, lw=0.8, ls=":")
            pp = np.asarray(e["physics"]["path_xy"], dtype=float).reshape(-1, 2)
            if len(pp):
                ax.plot(
                    pp[:, 0],
                    pp[:, 1],
                    color=color,
                    lw=1.4,
                    label=f"{e['controller']} ({e['physics']['outcome']})",
                )
        s, g = eps[0]["start"], eps[0]["goal"]
        ax.plot(s[1] + 0.5, s[0] + 0.5, "ko")
        ax.plot(g[1] + 0.5, g[0] + 0.5, "k*", ms=12)
        ax.set_title(f"{tile} episode 0 (dotted: grid, solid: physics)", fontsize=8)
        ax.legend(fontsize=7, loc="best")
        fig.colorbar(im, ax=ax, shrink=0.8, label="tau")
    fig.tight_layout()
    fig.savefig(png, dpi=110)


# ------------------------------------------------------------------------------------------------------
# mps run (sim.mission_outputs)


def plot_run_map(
    fig: Any,
    colours: dict[str, Any],
    trails: dict[str, list],
    failed: set[str],
    done_xy: list[tuple[float, float]],
    notes: list[str],
    png: Path,
) -> None:
    """map.png: on the plan figure ``fig``, the executed trails (metres, white-edged), done tasks, notes.

    ``failed``: the agents whose trail ends in a cross; ``done_xy``: the done tasks' positions (metres);
    ``notes``: the text lines put below the legend.
    """
    from matplotlib.lines import Line2D

    ax = fig.axes[0]
    for n, pts in trails.items():
        if len(pts) >= 2:
            xy = np.array(pts)[:, :2]
            ax.plot(xy[:, 0], xy[:, 1], color="white", lw=3.6, alpha=0.9, zorder=6)
            ax.plot(xy[:, 0], xy[:, 1], color=colours[n], lw=1.8, zorder=7)
            ax.plot(*xy[-1], marker="o", ms=6, mfc=colours[n], mec="black", zorder=8)
        if n in failed:
            ax.plot(*np.array(pts[-1][:2]), marker="x", ms=12, mew=3, color="black", zorder=9)
    for x, y in done_xy:
        ax.plot(x, y, marker="o", ms=14, mfc="none", mec="#00c000", mew=2.0, zorder=9)
    old = ax.get_legend()
    handles = list(old.legend_handles) if old is not None else []
    labels = [t.get_text() for t in old.get_texts()] if old is not None else []
    handles += [
        Line2D([], [], color="grey", lw=1.8),
        Line2D([], [], ls="none", marker="o", ms=10, mfc="none", mec="#00c000", mew=2.0),
        Line2D([], [], ls="none", marker="x", ms=9, mew=2.5, color="black"),
    ]
    labels += ["executed trail", "task done", "agent failed"]
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    ax.text(1.02, 0.0, "\n".join(notes), transform=ax.transAxes, va="bottom", ha="left", fontsize=8)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)
