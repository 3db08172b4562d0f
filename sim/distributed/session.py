"""The parent's side of a distributed run: world session, agent processes, and their orderly end.

API::

    with DistributedSession(scenario, brain="module:factory", log_dir=out / "agents") as ds:
        node = ds.world(plan, followers, rng=rng)       # sim.distributed.world_node.WorldParticipant
        node.wait_ready()
        ... the episode loop on ``node`` ...
    # leaving the block: 'stop' to every agent, then sim.distributed.launcher.ProcessGroup.close

The parent opens the world's Zenoh session listening on a free port of 127.0.0.1, writes the
agents' setup (the scenario and ``extra``) into a private temporary folder, and starts one
``python -m sim.distributed.agent_node`` per agent. ``pids`` names each agent's process.
"""

from __future__ import annotations

import contextlib
import pickle
import secrets
import shutil
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sim.distributed.launcher import ProcessGroup, free_port
from sim.distributed.wire import Bus

if TYPE_CHECKING:
    import numpy as np

    from mission.plan import Plan
    from mission.scenario import Scenario
    from sim.distributed.world_node import WorldConfig, WorldParticipant

STOP_GRACE_S = 1.0
"""Wall seconds the agents get after 'stop' to close their sessions before the group ends them."""


class DistributedSession:
    """Module docstring. ``extra`` goes into every agent's setup next to the scenario and brain."""

    def __init__(
        self,
        scenario: Scenario,
        *,
        brain: str,
        extra: dict[str, Any] | None = None,
        log_dir: Path | None = None,
        grace_s: float = 3.0,
    ) -> None:
        self.scenario = scenario
        self.run_id = secrets.token_hex(4)
        self._tmp = Path(tempfile.mkdtemp(prefix="mps-dist-"))
        self.port = free_port()
        self.bus = Bus.open(self.run_id, listen=self.port)
        self.group = ProcessGroup(grace_s=grace_s, log_dir=log_dir)
        self.node: WorldParticipant | None = None
        setup = {"scenario": scenario, "brain": brain, **(extra or {})}
        path = self._tmp / "setup.pkl"
        path.write_bytes(pickle.dumps(setup))
        try:
            for a in scenario.agents:
                argv = ["-m", "sim.distributed.agent_node", "--run", self.run_id, "--port", str(self.port)]
                self.group.start(a.name, [*argv, "--name", a.name, "--setup", str(path)])
        except BaseException:
            self.close()
            raise

    @property
    def pids(self) -> dict[str, int]:
        """Agent name -> OS process id."""
        return self.group.pids()

    def world(
        self,
        plan: Plan,
        followers: dict[str, Any],
        *,
        rng: np.random.Generator,
        config: WorldConfig | None = None,
        mission: Any = None,
    ) -> WorldParticipant:
        """The world participant on this session's bus (sim.distributed.world_node)."""
        from sim.distributed.world_node import WorldParticipant

        self.node = WorldParticipant(
            plan, followers, self.bus, config=config, mission=mission, rng=rng, pids=self.pids
        )
        return self.node

    def __enter__(self) -> DistributedSession:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def close(self) -> None:
        """Tell the agents to stop, give them ``STOP_GRACE_S``, end the processes, close the bus."""
        with contextlib.suppress(Exception):
            if not self.bus.closed:
                self.bus.put(self.bus.keys.control(), {"cmd": "stop"})
                deadline = time.monotonic() + STOP_GRACE_S
                while time.monotonic() < deadline and any(
                    c is None for c in self.group.exit_codes().values()
                ):
                    time.sleep(0.02)
        self.group.close()
        self.bus.close()
        shutil.rmtree(self._tmp, ignore_errors=True)
