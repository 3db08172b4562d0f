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
from sim.plots import plot_validation_paths, plot_validation_success, plot_validation_tau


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
    """success.png, tau.png and paths.png (sim.plots draws them); the first episode's layouts redrawn."""
    from policies.validation_grid import draw_episodes

    cfg = result["config"]
    first = {}
    for t in result["tiles"]:
        idx = min((e["index"] for e in result["episodes"] if e["tile"] == t["tile"]), default=None)
        eps = [e for e in result["episodes"] if e["tile"] == t["tile"] and e["index"] == idx]
        if eps:
            lay = draw_episodes(
                t["source"],
                size=cfg["size"],
                seeds=[eps[0]["seed"]],
                obstacle_fraction=cfg["obstacle_fraction"],
                path_planner=cfg["path_planner"],
            )[0].layout
            first[t["tile"]] = (lay, eps)
    paths = {
        "success_plot": out / "success.png",
        "tau_plot": out / "tau.png",
        "paths_plot": out / "paths.png",
    }
    plot_validation_success(result, paths["success_plot"])
    plot_validation_tau(result, paths["tau_plot"])
    plot_validation_paths([t["tile"] for t in result["tiles"]], first, paths["paths_plot"])
    return paths
