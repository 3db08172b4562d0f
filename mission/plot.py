"""plan.png: the planned mission on its terrain, with the thesis's Fig. 2.2 legend.

Drawn in the tile frame, north up (y grows upward, grid row 0 at the bottom), axes in metres:
terrain hillshade (grey), blocked cells (dark red, translucent), comm links between agent starts
(thin grey lines), each agent's path in its own colour (UGVs solid along their executed cells, UAVs
dashed straight legs), agents at their starts and tasks at their positions. Markers follow Fig. 2.2:

- UAV agent: filled triangle;  UGV agent: filled square;
- UAV task: hollow triangle;  UGV task: hollow square;  heterogeneous (``any``) task: hollow diamond.

Unassigned tasks are drawn in grey. Uses matplotlib's object API with the Agg canvas (no pyplot
state, no display needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LightSource, ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from mission.plan import Plan

AGENT_MARKERS = {"uav": "^", "ugv": "s"}
TASK_MARKERS = {"uav": "^", "ugv": "s", "any": "D"}
PALETTE = (
    "#1f77b4",
    "#d62728",
    "#2ca02c",
    "#9467bd",
    "#ff7f0e",
    "#17becf",
    "#e377c2",
    "#8c564b",
    "#bcbd22",
    "#7f7f7f",
)


def agent_colours(plan: Plan) -> dict[str, str]:
    """Map each agent name to its colour (the palette in scenario order, cycling)."""
    return {a.name: PALETTE[k % len(PALETTE)] for k, a in enumerate(plan.scenario.agents)}


def _hillshade(height: np.ndarray, cell_size: float) -> np.ndarray:
    """Hillshade in [0, 1] for a south-first height grid (LightSource expects north-first rows)."""
    if float(np.ptp(height)) == 0.0:
        return np.full(height.shape, 0.8)
    ls = LightSource(azdeg=315, altdeg=45)
    return ls.hillshade(height[::-1], vert_exag=2.0, dx=cell_size, dy=cell_size)[::-1]


def _mark(ax, xy, label: str, offset: tuple[int, int], text: dict, **scatter) -> None:
    """One point at ``xy`` (metres; ``scatter``: its style) and its boxed ``label`` ``offset`` points away."""
    ax.scatter([xy[0]], [xy[1]], **scatter)
    box = {"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7}
    ax.annotate(label, xy, textcoords="offset points", xytext=offset, zorder=6, bbox=box, **text)


def plot_plan(plan: Plan, out: str | Path, *, dpi: int = 130) -> Path:
    """Draw ``plan`` to the PNG file ``out`` and return its path."""
    out = Path(out)
    fig = plan_figure(plan, dpi=dpi)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def plan_figure(plan: Plan, *, dpi: int = 130) -> Figure:
    """Build the plan.png figure (one axes, metres, north up) without saving it."""
    grid, terrain, sc = plan.grid, plan.terrain, plan.scenario
    width, depth = grid.extent_m
    extent = (0.0, width, 0.0, depth)
    fig = Figure(figsize=(9.0, 7.6), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.imshow(
        _hillshade(terrain.height, terrain.cell_size),
        cmap="gray",
        vmin=0,
        vmax=1,
        origin="lower",
        extent=extent,
        interpolation="nearest",
        alpha=0.9,
    )
    blocked = np.ma.masked_where(~grid.blocked, np.ones(grid.shape))
    ax.imshow(
        blocked,
        cmap=ListedColormap(["#5a1010"]),
        origin="lower",
        extent=extent,
        interpolation="nearest",
        alpha=0.75,
    )

    starts = {a.name: a.start for a in sc.agents}
    names = [a.name for a in sc.agents]
    for i, j in sorted(plan.graph.edges):
        (x0, y0), (x1, y1) = starts[names[i]], starts[names[j]]
        ax.plot([x0, x1], [y0, y1], color="0.55", lw=0.8, zorder=2)

    colours = agent_colours(plan)
    owner = {t: n for n, ap in plan.agents.items() for t in ap.bundle}
    for name, ap in plan.agents.items():
        if len(ap.path) > 1:
            xs, ys = zip(*ap.path, strict=True)
            ax.plot(
                xs,
                ys,
                color=colours[name],
                lw=2.0 if ap.kind == "ugv" else 1.6,
                ls="-" if ap.kind == "ugv" else "--",
                zorder=3,
                alpha=0.95,
            )
    for t in sc.tasks:
        colour = colours.get(owner.get(t.name, ""), "0.45")
        _mark(
            ax,
            t.position,
            t.name,
            (6, 5),
            {"fontsize": 7, "color": "black"},
            marker=TASK_MARKERS[t.kind],
            s=110,
            facecolors="white",
            edgecolors=colour,
            linewidths=2.0,
            zorder=4,
        )
    for a in sc.agents:
        _mark(
            ax,
            a.start,
            a.name,
            (6, -11),
            {"fontsize": 8, "fontweight": "bold", "color": colours[a.name]},
            marker=AGENT_MARKERS[a.kind],
            s=130,
            color=colours[a.name],
            edgecolors="black",
            linewidths=0.8,
            zorder=5,
        )

    legend = [
        Line2D([], [], ls="", marker="^", ms=9, color="0.2", label="UAV agent"),
        Line2D([], [], ls="", marker="s", ms=8, color="0.2", label="UGV agent"),
        Line2D([], [], ls="", marker="^", ms=9, mfc="white", mec="0.2", mew=1.6, label="UAV task"),
        Line2D([], [], ls="", marker="s", ms=8, mfc="white", mec="0.2", mew=1.6, label="UGV task"),
        Line2D(
            [],
            [],
            ls="",
            marker="D",
            ms=8,
            mfc="white",
            mec="0.2",
            mew=1.6,
            label="heterogeneous task",
        ),
        Line2D([], [], color="0.55", lw=0.8, label="comm link"),
        Line2D([], [], color="0.2", lw=2.0, label="UGV path (A* + CBCA)"),
        Line2D([], [], color="0.2", lw=1.6, ls="--", label="UAV path (straight)"),
        Line2D([], [], ls="", marker="s", ms=8, color="#5a1010", alpha=0.75, label="blocked"),
    ]
    ax.legend(handles=legend, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    av = plan.avoidance
    ax.set_title(
        f"{sc.name}  (seed {sc.seed})   score {plan.score:.1f}   "
        f"re-runs {len(plan.reruns)}   conflicts {av.conflicts if av else 0}",
        fontsize=10,
    )
    ax.set_xlim(0, width)
    ax.set_ylim(0, depth)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    fig.tight_layout()
    return fig
