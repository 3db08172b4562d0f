"""scripts/compare_summaries.py: two summaries are the same when only their wall-clock fields differ."""

from __future__ import annotations

import json

from scripts.compare_summaries import compare_files, main


def _write(path, doc):
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def test_wall_clock_fields_are_ignored_and_real_differences_named(tmp_path, capsys):
    base = {"seed": 0, "wall_time_s": 1.0, "timing_s": {"physics": 0.5}, "agents": {"u": {"distance_m": 3.0}}}
    a = _write(tmp_path / "a.json", base)
    b = _write(tmp_path / "b.json", {**base, "wall_time_s": 9.0, "timing_s": {"physics": 7.0}})
    assert compare_files(a, b) == []
    assert main([str(a), str(b)]) == 0 and capsys.readouterr().out.strip() == "same"
    c = _write(tmp_path / "c.json", {**base, "agents": {"u": {"distance_m": 3.5}}, "extra": [1]})
    assert compare_files(a, c) == ["agents.u.distance_m: 3.0 != 3.5", "extra: absent != [1]"]
    assert main([str(a), str(c)]) == 1
    assert compare_files(a, c, frozenset({"agents", "extra"})) == []
    assert main([str(a), str(tmp_path / "missing.json")]) == 2
