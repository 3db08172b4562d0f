"""The outputs of ``mps validate`` (sim.validation): validation.json, validation.md and the plots.

API: ``write_validation(result, out_dir, *, command=None) -> {name: path}`` writes, into ``out_dir``,
validation.json (the result of :func:`sim.validation.validate`, with ``command``), validation.md (the
table of policies.validation_grid.markdown_table, the outcomes, the twin's limits) and success.png
(grid, twin and physics success per controller and tile), tau.png (mean tau along the grid vs the
executed path) and paths.png (the first episode's paths on each tile).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from models.outputs import prepare_out_dir, write_json, write_text
from models.signals import finalising
from policies.validation_grid import markdown_table


def write_validation(result: dict, out_dir: str | Path, *, command: str | None = None) -> dict[str, Path]:
    """Write validation.json, validation.md and the plots into ``out_dir``; returns their paths.

    validation.json and validation.md are written atomically, with SIGINT/SIGTERM held (models.signals).
    """
    with finalising():
        return _write_validation(result, prepare_out_dir(out_dir), command)


def _write_validation(result: dict, out: Path, command: str | None) -> dict[str, Path]:
    paths = {"json": out / "validation.json", "md": out / "validation.md"}
    doc = dict(result)
    if command is not None:
        doc["command"] = command
    write_json(paths["json"], doc, indent=1, allow_nan=False, default=_json_default)
    paths.update(_plots(result, out))
    cfg = result["config"]
    lines = [
        "# Policy validation: grid vs physics",
        "",
        f"{cfg['episodes']} episodes per tile, {cfg['size']}x{cfg['size']} cells of 1 m, seed {cfg['seed']}, "
        f"obstacle fraction {cfg['obstacle_fraction']}, speed {cfg['speed_mps']} m/s, LiDAR "
        f"`{cfg['lidar']}`; wall time {result['wall_s']:.0f} s.",
        "",
    ]
    if command is not None:
        lines += ["```", command, "```", ""]
    lim = cfg["robot"]
    lines += [
        "Grid twin limits (mission.robot_limits): tau >= "
        f"{lim['tau_threshold']:g}, climb <= {lim['max_climb_deg']:g} deg, descent <= "
        f"{lim['max_descent_deg']:g} deg, pivot turns (>= {lim['pivot_turn_deg']:.0f} deg) on cells <= "
        f"{lim['max_pivot_slope_deg']:g} deg.",
        "",
        markdown_table(result["rows"]),
        "Outcomes in physics:",
        "",
    ]
    for r in result["rows"]:
        oc = ", ".join(f"{k} {v}" for k, v in sorted(r["outcomes"].items()))
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(r["failure_kinds"].items())) or "none"
        rules = ", ".join(f"{k} {v}" for k, v in sorted(r["predicted_failures"].items())) or "none"
        lines.append(
            f"- {r['controller']} on {r['tile']}: {oc} (grid-only failures {r['grid_only']}, "
            f"physics-only successes {r['physics_only']}); failure kinds: {kinds}, of them within "
            f"the robot's limits {r['failures_within_limits']}; twin's predicted failures: {rules}"
        )
    lines.append("")
    for key, title in (
        ("success_plot", "Success"),
        ("tau_plot", "Tau along the paths"),
        ("paths_plot", "Paths of the first episode"),
    ):
        if key in paths:
            lines += [f"![{title}]({paths[key].name})", ""]
    write_text(paths["md"], "\n".join(lines))
    return paths


def _json_default(v: Any):
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


def _plots(result: dict, out: Path) -> dict[str, Path]:
    """success.png (grid, twin, physics per controller and tile), tau.png, paths.png (first episode)."""
    from matplotlib.figure import Figure

    rows = result["rows"]
    tiles = [t["tile"] for t in result["tiles"]]
    ctrls = result["controllers"]
    paths: dict[str, Path] = {}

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
    paths["success_plot"] = out / "success.png"
    fig.savefig(paths["success_plot"], dpi=110)

    fig = Figure(figsize=(5, 4.5))
    ax = fig.subplots()
    for c in ctrls:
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
    paths["tau_plot"] = out / "tau.png"
    fig.savefig(paths["tau_plot"], dpi=110)

    fig = Figure(figsize=(4.8 * len(tiles), 4.6))
    axes = fig.subplots(1, len(tiles), squeeze=False)
    for ax, t in zip(axes[0], result["tiles"], strict=True):
        first = min((e["index"] for e in result["episodes"] if e["tile"] == t["tile"]), default=None)
        eps = [e for e in result["episodes"] if e["tile"] == t["tile"] and e["index"] == first]
        if not eps:
            continue
        from policies.validation_grid import draw_episodes as _draw

        cfg = result["config"]
        lay = _draw(
            t["source"],
            size=cfg["size"],
            seeds=[eps[0]["seed"]],
            obstacle_fraction=cfg["obstacle_fraction"],
            path_planner=cfg["path_planner"],
        )[0].layout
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
        ax.set_title(f"{t['tile']} episode 0 (dotted: grid, solid: physics)", fontsize=8)
        ax.legend(fontsize=7, loc="best")
        fig.colorbar(im, ax=ax, shrink=0.8, label="tau")
    fig.tight_layout()
    paths["paths_plot"] = out / "paths.png"
    fig.savefig(paths["paths_plot"], dpi=110)
    return paths
