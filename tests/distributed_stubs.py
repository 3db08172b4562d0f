"""Brain factories for the distributed tests, loaded by name in the agent processes (not tests)."""

from __future__ import annotations

from typing import Any


def make_long_routes(name: str, setup: dict[str, Any]) -> Any:
    """The mission brain, its routes turned out much longer than its bids.

    The stand-in of the in-process test (tests/test_run_reliability.py): the assessment's gap jumps
    to 0.9 once the robot has driven 1 m since its bid, as when the bidder's map lacked a wall.
    """
    import sim.distributed.assessment as assessment
    from sim.distributed.mission_brain import MissionBrain

    assessment.route_gap = lambda executed, remaining, estimate: 0.9 if executed > 1.0 else 0.0
    return MissionBrain(name, setup)
