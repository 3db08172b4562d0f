"""``mps sweep-report DIR``: tables and plots of a sweep's results, by axis, with 95 % intervals.

For every axis of the sweep (``sweep.json``) and every value on it, over all runs with that value
(the other axes pooled): the success rate with its Wilson score interval, and for each figure in
:data:`FIGURES` present in the rows, the mean with a Student-t interval (failed runs count as
unsuccessful and carry no other figure). With two or more axes, a table of the success rate over
the first two (and of the score against the optimum, the mission time and the planning wall
time where the rows have them). Writes ``DIR/report.md``, ``DIR/report.json`` and one
``DIR/sweep_<axis>.png`` per axis, and with two or more axes ``DIR/sweep_<b>_by_<a>.png``: the
figures against the second axis, one line per value of the first.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from models.errors import InputError
from sim.plots import plot_axis, plot_lines
from sim.sweep.store import META, read_results
from sim.sweep_stats import FIGURES, Estimate, label_value, summarise


def _axes(out_dir: Path, rows: Sequence[dict[str, Any]]) -> dict[str, list[Any]]:
    meta_path = out_dir / META
    if meta_path.exists():
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        return {k: [_cell(v) for v in vals] for k, vals in meta.get("axes", {}).items()}
    return {}


def _cell(v: Any) -> Any:
    return json.dumps(v, separators=(",", ":")) if isinstance(v, list | dict) else v


def make_report(out_dir: Path) -> dict[str, Any]:
    """Write report.md, report.json and the per-axis plots of the sweep in ``out_dir``; return the JSON."""
    out_dir = Path(out_dir)
    rows = read_results(out_dir)
    if not rows:
        raise InputError("the sweep has no results yet", path=str(out_dir))
    axes = _axes(out_dir, rows)
    failed = [r for r in rows if r.get("status") != "ok"]
    doc: dict[str, Any] = {
        "runs": len(rows),
        "failed": len(failed),
        "overall": _as_json(summarise(rows, "")),
        "axes": {},
        "errors": _errors(failed),
    }
    md = [
        f"# Sweep report: {out_dir.name}",
        "",
        f"{len(rows)} runs, {len(failed)} failed. Intervals are 95 %: Wilson for the success rate, "
        "Student-t for means (failed runs count as unsuccessful and carry no other figure).",
        "",
        "## All runs",
        "",
        *_table(
            ["figure", "estimate [95 % CI]", "n"],
            [[lbl, e.text(), str(e.n)] for lbl, e in _labelled(summarise(rows, ""))],
        ),
    ]
    for axis, values in axes.items():
        groups = [(v, [r for r in rows if r.get(axis) == v]) for v in values]
        ests = [(v, summarise(g, axis)) for v, g in groups]
        figs = [f for f, _ in FIGURES if any(f in e for _, e in ests)]
        doc["axes"][axis] = [{"value": v, **_as_json(e)} for v, e in ests]
        md += ["", f"## By `{axis}`", ""]
        header = [axis, *(dict(FIGURES)[f] for f in figs), "runs"]
        body = [
            [label_value(v), *(e[f].text() if f in e else "–" for f in figs), str(e["success"].n)]
            for v, e in ests
        ]
        md += _table(header, body)
        png = out_dir / f"sweep_{_slug(axis)}.png"
        plot_axis(axis, ests, figs, png)
        md += ["", f"![{axis}]({png.name})"]
    keys = list(axes)
    if len(keys) >= 2:
        a, b = keys[0], keys[1]
        for fig in ("success", "score_ratio", "mission_time_s", "plan_wall_s", "iterations", "messages"):
            if fig != "success" and not any(r.get(fig) is not None for r in rows):
                continue
            md += ["", f"## {dict(FIGURES)[fig]} by `{a}` x `{b}`", ""]
            body = []
            for va in axes[a]:
                line = [label_value(va)]
                for vb in axes[b]:
                    cell = summarise([r for r in rows if r.get(a) == va and r.get(b) == vb], "")
                    line.append(cell[fig].text(3) if fig in cell else "–")
                body.append(line)
            md += _table([f"{a} \\ {b}", *map(label_value, axes[b])], body)
    if len(keys) >= 2:
        a, b = keys[0], keys[1]
        png = out_dir / f"sweep_{_slug(b)}_by_{_slug(a)}.png"
        if plot_lines(rows, a, axes[a], b, axes[b], png):
            md += ["", f"![{b} by {a}]({png.name})"]
    if failed:
        md += ["", "## Failed runs (first error of each kind)", ""]
        md += _table(["error", "runs"], [[e["error"], str(e["runs"])] for e in doc["errors"]])
    (out_dir / "report.md").write_text("\n".join(md) + "\n", encoding="utf-8")
    (out_dir / "report.json").write_text(json.dumps(doc, indent=1, default=str) + "\n", encoding="utf-8")
    return doc


def _labelled(ests: dict[str, Estimate]) -> list[tuple[str, Estimate]]:
    names = dict(FIGURES)
    return [(names[k], e) for k, e in ests.items()]


def _as_json(ests: dict[str, Estimate]) -> dict[str, Any]:
    return {k: {"mean": e.mean, "lo": e.lo, "hi": e.hi, "n": e.n} for k, e in ests.items()}


def _errors(failed: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    counts: dict[str, int] = {}
    for r in failed:
        msg = str(r.get("error") or "unknown").split("\n")[0][:160]
        counts[msg] = counts.get(msg, 0) + 1
    return [{"error": k, "runs": v} for k, v in sorted(counts.items(), key=lambda kv: -kv[1])]


def _table(header: Sequence[str], body: Sequence[Sequence[str]]) -> list[str]:
    def esc(s: str) -> str:
        return str(s).replace("|", "\\|")

    lines = ["| " + " | ".join(map(esc, header)) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(map(esc, row)) + " |" for row in body]


def _slug(axis: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in axis).strip("_")
