"""Scenario texts shared by the tests (pytest puts tests/ on sys.path).

The texts are data files in ``tests/scenarios/`` (:func:`scenario_text`); the ones several test modules
share have a name here.
"""

from pathlib import Path

SCENARIOS = Path(__file__).resolve().parent / "scenarios"


def write_scenario(folder: Path, text: str, name: str = "s.toml") -> Path:
    """Write ``text`` as ``folder/name`` (UTF-8) and return the path."""
    p = folder / name
    p.write_text(text, encoding="utf-8")
    return p


def scenario_text(name: str) -> str:
    """The text of ``tests/scenarios/<name>.toml``, exactly as written (some are ``str.format`` templates)."""
    return (SCENARIOS / f"{name}.toml").read_text(encoding="utf-8")


# the tiny mission: one UGV and one UAV task on a flat 16 x 16 tile
SMALL = scenario_text("run_small")

# two UGVs in a 1-cell corridor (row 1 of a 3 x 20 tile): ugv2 parks on its task "here", which
# ugv1 has to pass to reach "east"; tests/test_plan.py gives the corridor a bay to step aside into
CORRIDOR_TEAM = scenario_text("corridor_team")

# the same corridor without a bay: a real deadlock, so no complete plan exists
DEAD_CORRIDOR = scenario_text("dead_corridor_head") + CORRIDOR_TEAM

# a lone UGV: row 1 is a wall but for its 2 east cells, so the task 2 cells north of the start is
# 120 cells away along the only route, which first leads 60 cells away from it (past the stall limit)
HAIRPIN = scenario_text("hairpin")

# one UGV, two tasks: the first at the end of a one-cell dead-end corridor, the second back the way it came
# (the bundle's legs reverse direction at the dead end)
DEAD_END = scenario_text("dead_end")
