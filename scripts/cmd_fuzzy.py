"""``mps fuzzy --out DIR [--config FILE]``: plot the fuzzy traversability model.

Plot the Mamdani traversability model: the slope, roughness and tau membership functions and the tau surface
over slope x roughness, as PNGs in DIR.

Writes ``membership_slope.png``, ``membership_roughness.png``, ``membership_tau.png`` (the sets of
each variable), ``tau_surface.png`` (tau over slope x roughness, from the fast path) and
``fuzzy_config.json`` (the configuration that was plotted; loadable with ``--config``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

HELP = "plot the fuzzy traversability model (membership functions, tau surface)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``mps fuzzy``."""
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="a fuzzy model .toml/.json (the layout of fuzzy_config.json); default: built-in",
    )


def _plot_sets(var, path: Path, xmax: float | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mission.fuzzy import trap_membership

    lo, hi = var.universe
    top = hi if xmax is None else min(hi, xmax)
    x = np.linspace(lo, top, 1000)
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for name, trap in var.sets:
        ax.plot(x, trap_membership(x, trap), label=name, lw=2)
    ax.set_xlabel(f"{var.name} ({var.unit})")
    ax.set_ylabel("membership")
    ax.set_ylim(-0.02, 1.05)
    ax.set_xlim(lo, top)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Write the plots; returns the exit status."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mission.fuzzy import FuzzyModel
    from mission.fuzzy_config import FuzzyConfig
    from models.outputs import check_out_dir, prepare_out_dir

    check_out_dir(args.out)
    cfg = FuzzyConfig.from_file(args.config) if args.config is not None else FuzzyConfig()
    out = prepare_out_dir(args.out)
    model = FuzzyModel(cfg)
    s_max = min(cfg.slope.universe[1], cfg.slope.cap * 1.4)
    r_max = min(cfg.roughness.universe[1], cfg.roughness.cap * 1.4)
    _plot_sets(cfg.slope, out / "membership_slope.png", s_max)
    _plot_sets(cfg.roughness, out / "membership_roughness.png", r_max)
    _plot_sets(cfg.tau, out / "membership_tau.png")
    s = np.linspace(cfg.slope.universe[0], s_max, 281)
    r = np.linspace(cfg.roughness.universe[0], r_max, 281)
    ss, rr = np.meshgrid(s, r, indexing="ij")
    tau = model.tau(ss, rr)
    fig, ax = plt.subplots(figsize=(6, 4.6))
    im = ax.pcolormesh(rr, ss, tau, cmap="RdYlGn", vmin=0, vmax=1, shading="auto")
    cs = ax.contour(rr, ss, tau, levels=[0.2, 0.4, 0.6, 0.8], colors="k", linewidths=0.7)
    ax.clabel(cs, fontsize=7)
    ax.set_xlabel(f"roughness ({cfg.roughness.unit})")
    ax.set_ylabel(f"slope ({cfg.slope.unit})")
    ax.set_title("Mamdani traversability tau")
    fig.colorbar(im, ax=ax, label="tau")
    fig.tight_layout()
    fig.savefig(out / "tau_surface.png", dpi=120)
    plt.close(fig)
    (out / "fuzzy_config.json").write_text(json.dumps(cfg.to_dict(), indent=2))
    print(f"mps fuzzy: wrote 4 plots and fuzzy_config.json to {out}")
    print(f"tau range on the plotted grid: {np.nanmin(tau):.3f} .. {np.nanmax(tau):.3f}")
    return 0
