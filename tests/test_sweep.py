"""Sweeps: grid of runs, dotted overrides, streamed results, resume, failed runs, --ray hint."""

from __future__ import annotations

import builtins
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
from run_scenarios import scenario_text

from mission.scenario import load_scenario, parse_scenario
from models.errors import InputError, ScenarioError
from scripts.mps import main
from sim.sweep import (
    build_scenario,
    have_pyarrow,
    load_sweep,
    read_results,
    run_sweep,
    to_toml,
)
from sim.sweep.overrides import read_base

ROOT = Path(__file__).resolve().parents[1]

TINY = scenario_text("sweep_tiny")


def write_sweep(tmp_path: Path, body: str, name: str = "sweep.toml") -> Path:
    (tmp_path / "tiny.toml").write_text(TINY, encoding="utf-8")
    p = tmp_path / name
    head = 'base = "tiny.toml"\n' + ("" if "command =" in body else 'command = "plan"\n')
    p.write_text(head + body, encoding="utf-8")
    return p


# -------------------------------------------------------------------------------------------------
# grid and overrides


def test_grid_is_product_of_axes_times_seeds(tmp_path):
    spec = load_sweep(
        write_sweep(
            tmp_path,
            'seeds = 2\n[axes]\n"comm.loss" = [0.0, 0.2, 0.4]\n"comm.topology" = ["ring", "line"]\n',
        )
    )
    cells = spec.cells()
    assert len(cells) == 6
    assert cells[0] == {"comm.loss": 0.0, "comm.topology": "ring"}
    assert cells[1] == {"comm.loss": 0.0, "comm.topology": "line"}
    runs = spec.runs(tmp_path / "out")
    assert len(runs) == 12
    assert len({r.run_id for r in runs}) == 12
    assert sorted({r.seed for r in runs}) == [0, 1]
    # ids are stable: the same sweep gives the same ids; the seed and values are applied
    assert [r.run_id for r in spec.runs(tmp_path / "out")] == [r.run_id for r in runs]
    s = parse_scenario(runs[-1].scenario_toml, path=tmp_path / "tiny.toml")
    assert (s.comm.loss, s.comm.topology, s.seed) == (0.4, "line", 1)


def test_seed_list_and_fixed_overrides(tmp_path):
    spec = load_sweep(write_sweep(tmp_path, 'seeds = [3, 9]\n[set]\n"avoidance.window" = 7\n'))
    runs = spec.runs(tmp_path / "o")
    assert [r.seed for r in runs] == [3, 9]
    assert parse_scenario(runs[0].scenario_toml).avoidance.window == 7


def test_dotted_overrides_reach_the_scenario(tmp_path):
    (tmp_path / "tiny.toml").write_text(TINY, encoding="utf-8")
    data = read_base(tmp_path / "tiny.toml")
    s, _ = build_scenario(
        data,
        {
            "comm.loss": 0.3,
            "agents.speed": 2.0,
            "agents[2].speed": 4.0,
            "agents.controller": "ga",
            "terrain.size": [14, 16],
        },
        base_path=tmp_path / "tiny.toml",
        seed=5,
    )
    assert s.seed == 5 and s.comm.loss == 0.3 and s.terrain.size == (14, 16)
    assert [a.speed for a in s.agents] == [2.0, 2.0, 4.0]
    assert [a.controller for a in s.agents if a.kind == "ugv"] == ["ga", "ga"]
    # the base data is not changed by an override
    assert data["comm"] == {"topology": "ring"}


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("comm.losss", 0.1, "losss"),
        ("comm.loss", 1.5, "comm.loss"),
        ("comm.topology", "hexagon", "hexagon"),
        ("agents[7].speed", 1.0, "agents[7]"),
        ("team.robots", 3, "team.robots"),
        ("avoidance.window", "wide", "avoidance.window"),
    ],
)
def test_bad_key_or_value_is_named_before_anything_runs(tmp_path, key, value, needle):
    v = json.dumps(value)
    p = write_sweep(tmp_path, f'seeds = 1\n[axes]\n"{key}" = [{v}]\n')
    spec = load_sweep(p)
    with pytest.raises(ScenarioError) as exc:
        run_sweep(spec, tmp_path / "out", workers=0, quiet=True)
    assert needle in str(exc.value)
    assert not (tmp_path / "out" / "results.jsonl").exists()
    # and the CLI exits 2 with one line
    assert main(["sweep", str(p), "--out", str(tmp_path / "out2"), "--quiet"]) == 2


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ("seeds = 0\n", "seeds"),
        ('seeds = 1\ncommand = "fly"\n', "fly"),
        ('seeds = 1\n[axes]\n"comm.loss" = []\n', "comm.loss"),
        ("seeds = 1\nspeed = 3\n", "speed"),
        ("seeds = 1\n[options]\nturbo = true\n", "turbo"),
    ],
)
def test_bad_sweep_file(tmp_path, body, needle):
    with pytest.raises(InputError) as exc:
        load_sweep(write_sweep(tmp_path, body))
    assert needle in str(exc.value)


def test_team_keys_generate_seeded_teams(tmp_path):
    (tmp_path / "tiny.toml").write_text(TINY, encoding="utf-8")
    data = read_base(tmp_path / "tiny.toml")
    over = {"team.ugvs": 3, "team.uavs": 2, "team.tasks": 7}
    a, _ = build_scenario(data, over, base_path=tmp_path / "tiny.toml", seed=1)
    b, _ = build_scenario(data, over, base_path=tmp_path / "tiny.toml", seed=1)
    c, _ = build_scenario(data, over, base_path=tmp_path / "tiny.toml", seed=2)
    assert sum(x.kind == "ugv" for x in a.agents) == 3 and sum(x.kind == "uav" for x in a.agents) == 2
    assert len(a.tasks) == 7
    assert a == b and a != c
    spots = [x.start for x in a.agents] + [t.position for t in a.tasks]
    assert len(set(spots)) == len(spots)


def test_to_toml_round_trips_a_scenario():
    text = (ROOT / "examples" / "fig_3_20.toml").read_text(encoding="utf-8")
    data = tomllib.loads(text)
    assert tomllib.loads(to_toml(data)) == data
    ref = load_scenario(ROOT / "examples" / "fig_3_20.toml")
    assert parse_scenario(to_toml(data), path=ROOT / "examples" / "fig_3_20.toml") == ref


# -------------------------------------------------------------------------------------------------
# running, streaming, resume


def test_sweep_writes_a_row_per_run_and_resumes(tmp_path):
    p = write_sweep(tmp_path, 'seeds = 3\n[axes]\n"comm.loss" = [0.0, 0.3]\n')
    out = tmp_path / "out"
    first = run_sweep(load_sweep(p), out, workers=2, quiet=True, max_runs=2)
    assert (first.total, first.ran, first.skipped) == (6, 2, 0)
    assert first.table.name == ("results.parquet" if have_pyarrow() else "results.csv")
    assert len(read_table(first.table)) == 2
    second = run_sweep(load_sweep(p), out, workers=1, quiet=True)
    assert (second.ran, second.skipped, second.failed) == (4, 2, 0)
    table = read_table(second.table)
    assert len(table) == 6 and len({r["run_id"] for r in table}) == 6
    assert {r["comm.loss"] for r in table} == {0.0, 0.3}
    for r in table:
        assert r["status"] == "ok" and r["tasks_total"] == 3 and r["messages"] > 0
        assert r["optimum"] is not None and r["score"] <= r["optimum"] + 1e-6
        assert r["cpu_s"] > 0.0
    lossy = [r for r in table if r["comm.loss"] == 0.3]
    assert sum(r["messages_lost"] for r in lossy) > 0
    third = run_sweep(load_sweep(p), out, workers=0, quiet=True)
    assert third.ran == 0 and third.skipped == 6
    # a sweep that grows (more seeds) runs only the new runs
    p.write_text(p.read_text().replace("seeds = 3", "seeds = 4"))
    assert run_sweep(load_sweep(p), out, workers=0, quiet=True).ran == 2
    assert len(read_table(second.table)) == 8


def read_table(path: Path) -> list[dict]:
    """The results table itself (parquet or CSV), not the journal."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pylist()
    (path.parent / "results.jsonl").rename(path.parent / "results.jsonl.hidden")
    try:
        return read_results(path.parent)
    finally:
        (path.parent / "results.jsonl.hidden").rename(path.parent / "results.jsonl")


def test_csv_table_when_pyarrow_is_missing(tmp_path, monkeypatch):
    import sim.sweep.store as store

    monkeypatch.setattr(store, "have_pyarrow", lambda: False)
    p = write_sweep(tmp_path, "seeds = 3\n")
    out = run_sweep(load_sweep(p), tmp_path / "out", workers=0, quiet=True)
    assert out.table.name == "results.csv" and not (tmp_path / "out" / "results.parquet").exists()
    rows = read_table(out.table)
    assert len(rows) == 3 and all(r["status"] == "ok" and r["tasks_total"] == 3 for r in rows)


def test_killed_sweep_resumes_without_losing_or_repeating_runs(tmp_path):
    p = write_sweep(tmp_path, "seeds = 40\n")
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "scripts.mps",
            "sweep",
            str(p),
            "--out",
            str(out),
            "--workers",
            "0",
            "--quiet",
        ],
        cwd=ROOT,
        env=env,
        stderr=subprocess.DEVNULL,
    )
    journal = out / "results.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if journal.exists() and len(journal.read_text().splitlines()) >= 3:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = read_results(out)
    assert 3 <= len(before) < 40
    again = run_sweep(load_sweep(p), out, workers=0, quiet=True)
    assert again.skipped == len(before) and again.ran == 40 - len(before)
    rows = read_results(out)
    assert len(rows) == 40 and len({r["run_id"] for r in rows}) == 40


def test_crashing_run_is_recorded_as_failed(tmp_path):
    # a blocked rectangle over ugv1's start: the scenario loads, the plan refuses it at run time
    p = write_sweep(tmp_path, 'seeds = 2\n[axes]\n"obstacles.rects" = [[], [[0, 0, 3, 3]]]\n')
    out = run_sweep(load_sweep(p), tmp_path / "out", workers=2, quiet=True, use_parquet=False)
    assert (out.ran, out.failed) == (4, 2)
    assert out.table.name == "results.csv"
    rows = read_results(tmp_path / "out")
    bad = [r for r in rows if r["status"] == "failed"]
    assert len(bad) == 2 and all("ugv1" in r["error"] or "blocked" in r["error"] for r in bad)
    assert all(r["obstacles.rects"] == "[[0,0,3,3]]" for r in bad)
    # failed runs count as recorded; --retry-failed runs them again
    assert run_sweep(load_sweep(p), tmp_path / "out", workers=0, quiet=True, use_parquet=False).ran == 0
    assert (
        run_sweep(
            load_sweep(p), tmp_path / "out", workers=0, quiet=True, use_parquet=False, retry_failed=True
        ).ran
        == 2
    )
    csv_lines = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert len(csv_lines) == 1 + 4


def die_on_seed_1(task):
    """A run function whose run with seed 1 kills its worker process (a native crash)."""
    if task.seed == 1:
        os._exit(3)
    from sim.sweep.runners import execute_run

    return execute_run(task)


def test_worker_crash_is_recorded_as_failed_and_the_pool_goes_on(tmp_path):
    from sim.sweep.executors import run_local

    spec = load_sweep(write_sweep(tmp_path, "seeds = 4\n"))
    rows: list[dict] = []
    run_local(spec.runs(tmp_path / "o"), rows.append, workers=2, fn=die_on_seed_1)
    assert sorted(r["seed"] for r in rows) == [0, 1, 2, 3]
    by_seed = {r["seed"]: r for r in rows}
    assert by_seed[1]["status"] == "failed" and "WorkerCrashed" in by_seed[1]["error"]
    assert all(by_seed[s]["status"] == "ok" for s in (0, 2, 3))


def test_folder_of_another_sweep_is_refused(tmp_path):
    p = write_sweep(tmp_path, "seeds = 1\n")
    run_sweep(load_sweep(p), tmp_path / "out", workers=0, quiet=True)
    q = write_sweep(tmp_path, 'seeds = 1\n[set]\n"comm.loss" = 0.1\n', name="other.toml")
    with pytest.raises(InputError, match="different sweep"):
        run_sweep(load_sweep(q), tmp_path / "out", workers=0, quiet=True)


def test_resume_after_the_base_changed_is_refused_with_one_line(tmp_path, capsys):
    p = write_sweep(tmp_path, "seeds = 2\n")
    out = tmp_path / "out"
    assert run_sweep(load_sweep(p), out, workers=0, quiet=True, max_runs=1).ran == 1
    meta = json.loads((out / "sweep.json").read_text())
    assert len(meta["identity"]["base_sha256"]) == 64 and len(meta["sweep_sha256"]) == 64
    base = tmp_path / "tiny.toml"
    base.write_text(TINY.replace("[10.5, 1.5]", "[10.5, 2.5]"), encoding="utf-8")
    rows_before = (out / "results.jsonl").read_text()
    assert main(["sweep", str(p), "--out", str(out), "--workers", "0", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "base scenario" in err and "changed" in err, err
    assert (out / "results.jsonl").read_text() == rows_before  # nothing ran, nothing was rewritten
    # the base restored: the sweep resumes and runs only the run it has not recorded
    base.write_text(TINY, encoding="utf-8")
    assert run_sweep(load_sweep(p), out, workers=0, quiet=True).ran == 1


def test_binary_sweep_or_base_file_is_one_line(tmp_path, capsys):
    blob = bytes(range(256)) * 3
    bad = tmp_path / "bad.toml"
    bad.write_bytes(blob)
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a sweep file" in err and "UTF-8" in err, err
    assert main(["plan", str(bad), "--out", str(tmp_path / "o")]) == 2  # same bytes as a scenario
    assert "not a scenario file" in capsys.readouterr().err
    p = write_sweep(tmp_path, "seeds = 1\n")
    (tmp_path / "tiny.toml").write_bytes(blob)
    assert main(["sweep", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a base scenario" in err, err
    assert not (tmp_path / "o").exists()


def test_ray_without_ray_gives_the_install_hint(tmp_path, monkeypatch, capsys):
    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    monkeypatch.delitem(sys.modules, "ray", raising=False)
    p = write_sweep(tmp_path, "seeds = 1\n")
    assert main(["sweep", str(p), "--out", str(tmp_path / "out"), "--ray", "auto"]) == 2
    err = capsys.readouterr().err
    assert "pip install" in err and "cluster" in err
    assert not (tmp_path / "out").exists()


def test_cli_sweep_runs(tmp_path, capsys):
    p = write_sweep(tmp_path, 'seeds = 2\n[axes]\n"comm.topology" = ["ring", "complete"]\n')
    assert main(["sweep", str(p), "--out", str(tmp_path / "out"), "--workers", "2"]) == 0
    err = capsys.readouterr().err
    assert "4 runs" in err and "0 failed" in err
    assert len(read_results(tmp_path / "out")) == 4


def test_examples_sweeps_are_valid():
    files = sorted((ROOT / "examples" / "sweeps").glob("*.toml"))
    assert files
    shared = (ROOT.parent / "shared" / "data").is_dir()
    for f in files:
        if "shared/data" in f.read_text() and not shared:
            continue  # its DEMs live in shared/data, absent here
        spec = dataclasses.replace(load_sweep(f), seeds=(0,))
        assert len(spec.runs(Path("/nonexistent"))) == len(spec.cells())  # every cell builds and validates


@pytest.mark.slow
def test_sweep_on_local_ray(tmp_path):
    pytest.importorskip("ray")
    p = write_sweep(tmp_path, 'seeds = 2\n[axes]\n"comm.loss" = [0.0, 0.3]\n')
    out = run_sweep(load_sweep(p), tmp_path / "out", ray_address="local", ray_num_cpus=2, quiet=True)
    assert (out.ran, out.failed) == (4, 0)
    rows = read_results(tmp_path / "out")
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)


# -------------------------------------------------------------------------------------------------
# validate sweeps


def write_validate(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "val.toml"
    p.write_text('command = "validate"\nseeds = 2\n' + body, encoding="utf-8")
    return p


def run_validate_sweep(tmp_path: Path, body: str, workers: int):
    """Run the validate sweep of ``body`` into ``tmp_path/out`` (quiet)."""
    spec = load_sweep(write_validate(tmp_path, body))
    return run_sweep(spec, tmp_path / "out", workers=workers, quiet=True)


def test_validate_sweep_runs_one_episode_per_run(tmp_path, monkeypatch):
    import sim.validation

    calls = []

    def fake_validate(controllers, sources, cfg, progress=None):
        calls.append((controllers, sources, cfg.seed, cfg.episodes, cfg.size))
        ok = controllers[0] == "astar"
        return {
            "episodes": [
                {
                    "shortest_steps": 9,
                    "grid": {"success": True, "time_s": 9.0, "path_m": 9.0, "mean_tau": 0.2},
                    "physics": {
                        "success": ok,
                        "outcome": "success" if ok else "tipover",
                        "time_s": 11.0,
                    },
                }
            ]
        }

    monkeypatch.setattr(sim.validation, "validate", fake_validate)
    body = '[set]\n"validate.size" = 12\n[axes]\n"validate.controller" = ["astar", "greedy"]\n'
    out = run_validate_sweep(tmp_path, body + '"validate.dem" = ["procedural"]\n', workers=0)
    assert (out.ran, out.failed) == (4, 0)
    assert sorted(calls) == sorted(
        [(["astar"], ["procedural"], s, 1, 12) for s in (0, 1)]
        + [(["greedy"], ["procedural"], s, 1, 12) for s in (0, 1)]
    )
    rows = {(r["validate.controller"], r["seed"]): r for r in read_results(tmp_path / "out")}
    assert rows[("astar", 0)]["success"] and not rows[("astar", 0)]["grid_only"]
    assert rows[("greedy", 1)]["grid_only"] and rows[("greedy", 1)]["tipped"]
    assert main(["sweep-report", str(tmp_path / "out"), "--quiet"]) == 0
    assert "grid-only failures" in (tmp_path / "out" / "report.md").read_text()


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ('[axes]\n"validate.controller" = ["astar"]\n', "validate.dem"),
        ('[axes]\n"validate.controller" = ["astar"]\n"validate.dem" = ["nope.tif"]\n', "nope.tif"),
        ('[axes]\n"validate.controller" = ["warp"]\n"validate.dem" = ["procedural"]\n', "warp"),
        (
            '[axes]\n"validate.dem" = ["procedural"]\n"validate.controller" = ["astar"]\n'
            '"comm.loss" = [0.1]\n',
            "comm.loss",
        ),
        (
            '[set]\n"validate.size" = "big"\n[axes]\n"validate.dem" = ["flat"]\n'
            '"validate.controller" = ["astar"]\n',
            "validate.size",
        ),
    ],
)
def test_bad_validate_sweep(tmp_path, body, needle):
    with pytest.raises(InputError) as exc:
        load_sweep(write_validate(tmp_path, body))
    assert needle in str(exc.value)


@pytest.mark.slow
def test_validate_sweep_in_physics(tmp_path):
    body = '[set]\n"validate.size" = 8\n"validate.dem" = "procedural"\n'
    body += '[axes]\n"validate.controller" = ["astar"]\n'
    out = run_validate_sweep(tmp_path, body, workers=2)
    assert (out.ran, out.failed) == (2, 0)
    rows = read_results(tmp_path / "out")
    assert all(r["success_grid"] for r in rows) and all(r["outcome"] for r in rows)
