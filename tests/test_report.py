"""`mps report DIR`: the one-page Markdown report of a run folder."""

from __future__ import annotations

import json

import numpy as np
import pytest
from run_scenarios import scenario_text

from models.errors import InputError


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A real (tiny) run with a short video, made once."""
    from mission.scenario import parse_scenario
    from sim.episode import RunOptions, run_mission
    from sim.render import RenderConfig

    text = scenario_text("report_run")
    out = tmp_path_factory.mktemp("report")
    rc = RenderConfig(width=160, height=128, fps=4.0)
    run_mission(parse_scenario(text), out, RunOptions(quiet=True, render_config=rc))
    return out


def test_report_has_table_map_frames_and_channels(run_dir):
    from scripts.mps import main

    assert main(["report", str(run_dir)]) == 0
    text = (run_dir / "report.md").read_text()
    assert text.startswith("# Mission report: report-run (seed 2)")
    assert "| tasks completed | 1/1 |" in text
    assert "| ugv1 | ugv | t1 | t1 |" in text
    assert "![map](map.png)" in text
    frames = sorted((run_dir / "report_frames").glob("frame_*.png"))
    assert len(frames) == 3
    import imageio.v3 as iio

    img = iio.imread(frames[-1])
    assert img.shape[1] == 2 * 160 and float(np.std(img)) > 5.0  # a real picture, not a blank
    for f in frames:
        assert f"]({f.relative_to(run_dir).as_posix()})" in text
    assert "`/tf`" in text and "`/allocation`" in text


def test_report_without_a_video_still_writes(run_dir, tmp_path):
    from models.outputs import RUN_OUTPUTS, RunFolder

    summary = json.loads((run_dir / "summary.json").read_text())
    with RunFolder(tmp_path, "test", RUN_OUTPUTS):  # a run that wrote its summary only
        (tmp_path / "summary.json").write_text(json.dumps(summary))
    from sim.report import write_report

    text = write_report(tmp_path, frames=2).read_text()
    assert "_no video_" in text and "_no run.mcap_" in text and "_no map.png_" in text


def test_report_refuses_a_folder_without_summary(tmp_path):
    from models.outputs import RunFolder
    from sim.report import write_report

    with pytest.raises(InputError, match=r"manifest\.json"):
        write_report(tmp_path)
    with RunFolder(tmp_path, "test"):  # interrupted before it wrote anything
        pass
    with pytest.raises(InputError, match=r"summary\.json"):
        write_report(tmp_path)
    with RunFolder(tmp_path, "test"):
        (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(InputError, match="JSON"):
        write_report(tmp_path)


def _copy(run_dir, dest):
    import shutil

    shutil.copytree(run_dir, dest, ignore=shutil.ignore_patterns("report*"))
    return dest


def test_report_refuses_files_that_are_not_from_the_one_run(run_dir, tmp_path):
    from scripts.mps import main
    from sim.report import audit_run_folder, write_report

    assert audit_run_folder(run_dir)["ok"]
    swapped = _copy(run_dir, tmp_path / "swapped")  # the summary of another run, same names
    s = json.loads((swapped / "summary.json").read_text())
    s["tasks_completed"] = 0
    (swapped / "summary.json").write_text(json.dumps(s))
    with pytest.raises(InputError, match=r"summary\.json is not the file run \w+ wrote"):
        write_report(swapped)
    stale = _copy(run_dir, tmp_path / "stale")  # a --no-render run beside an older run.mp4
    manifest = json.loads((stale / "manifest.json").read_text())
    del manifest["files"]["run.mp4"]
    (stale / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(InputError, match=r"run\.mp4 not written by run"):
        write_report(stale)
    killed = _copy(run_dir, tmp_path / "killed")  # a run that never wrote its final manifest
    manifest = json.loads((killed / "manifest.json").read_text())
    (killed / "manifest.json").write_text(json.dumps({**manifest, "complete": False, "files": {}}))
    assert main(["report", str(killed)]) == 2
    assert not (killed / "report.md").exists()
