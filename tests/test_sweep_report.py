"""mps sweep-report: tables and plots by axis with confidence intervals."""

from __future__ import annotations

import json
import math

import pytest
from run_scenarios import scenario_text

from models.errors import InputError
from scripts.mps import main
from sim.sweep import load_sweep, run_sweep
from sim.sweep_report import make_report
from sim.sweep_stats import mean_ci, wilson

TINY = scenario_text("sweep_report_tiny")


def write_sweep(tmp_path, body):
    (tmp_path / "tiny.toml").write_text(TINY, encoding="utf-8")
    p = tmp_path / "sweep.toml"
    p.write_text('base = "tiny.toml"\ncommand = "plan"\n' + body, encoding="utf-8")
    return p


def test_wilson_interval_contains_the_rate_and_stays_in_0_1():
    for k, n in [(0, 5), (5, 5), (3, 10), (50, 100)]:
        e = wilson(k, n)
        assert 0.0 <= e.lo <= e.mean <= e.hi <= 1.0
    assert wilson(0, 5).lo == 0.0 and wilson(0, 5).hi > 0.0
    narrow, wide = wilson(50, 100), wilson(5, 10)
    assert narrow.hi - narrow.lo < wide.hi - wide.lo
    assert wilson(0, 0).mean is None


def test_mean_ci_matches_the_t_interval():
    e = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert e.mean == 2.5
    half = 3.182446305284263 * math.sqrt(5.0 / 3.0) / 2.0  # t(0.975, 3) * s / sqrt(n)
    assert e.hi - e.mean == pytest.approx(half, rel=1e-6)
    assert mean_ci([7.0]).lo is None and mean_ci([]).mean is None


def test_report_writes_tables_and_plots(tmp_path, capsys):
    p = write_sweep(
        tmp_path,
        'seeds = 2\n[axes]\n"comm.loss" = [0.0, 0.4]\n"obstacles.rects" = [[], [[0, 0, 3, 3]]]\n',
    )
    out = tmp_path / "out"
    run_sweep(load_sweep(p), out, workers=0, quiet=True)
    assert main(["sweep-report", str(out)]) == 0
    assert "8 runs, 4 failed" in capsys.readouterr().err
    md = (out / "report.md").read_text()
    assert "## By `comm.loss`" in md and "## By `obstacles.rects`" in md
    assert "success rate" in md and "messages" in md and "score / optimum" in md
    assert "Failed runs" in md
    doc = json.loads((out / "report.json").read_text())
    assert doc["runs"] == 8 and doc["failed"] == 4
    by_rect = {g["value"]: g for g in doc["axes"]["obstacles.rects"]}
    assert by_rect["[]"]["success"]["mean"] == 1.0
    assert by_rect["[[0,0,3,3]]"]["success"]["mean"] == 0.0
    assert by_rect["[[0,0,3,3]]"]["success"]["n"] == 4
    for png in ("sweep_comm_loss.png", "sweep_obstacles_rects.png"):
        assert (out / png).stat().st_size > 1000


def test_report_of_an_empty_folder_is_an_input_error(tmp_path):
    with pytest.raises(InputError):
        make_report(tmp_path)
    assert main(["sweep-report", str(tmp_path)]) == 2
