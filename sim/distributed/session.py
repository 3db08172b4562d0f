"""The parent's side of a distributed run: world session, agent processes, and their orderly end.

API::

    with DistributedSession(scenario, brain="module:factory", log_dir=out / "agents") as ds:
        node = ds.world(plan, followers, rng=rng)       # sim.distributed.world_node.WorldParticipant
        node.wait_ready()
        ... the episode loop on ``node`` ...
    # leaving the block: 'stop' to every agent, then sim.distributed.launcher.ProcessGroup.close

The parent opens the world's Zenoh session (mission.distributed.zenoh_transport.ZenohTransport)
listening on a free port of 127.0.0.1: the rendezvous every agent connects to. It writes the
agents' setup (the scenario and ``extra``, pickled) into an anonymous file
(sim.distributed.launcher.anonymous_file: no name on disk) that every agent inherits as a file
descriptor (``--setup-fd``), and starts one ``python -m sim.distributed.agent_node`` per agent.
Their logs are anonymous files too (unless ``log_dir``), so a run killed with SIGKILL leaves
nothing behind on disk. ``pids`` names each agent's process.
"""

from __future__ import annotations

import contextlib
import pickle
import secrets
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sim.distributed.launcher import ProcessGroup, anonymous_file
from sim.distributed.wire import ControlPlane

if TYPE_CHECKING:
    import numpy as np

    from mission.plan import Plan
    from mission.scenario import Scenario
    from sim.distributed.world_node import WorldConfig, WorldParticipant

STOP_GRACE_S = 1.0
DEFAULT_BRAIN = "sim.distributed.mission_brain:make"
"""Factory of the agents' brains in mps run (sim.distributed.agent_node)."""
BRAIN_SETUP: dict[str, Any] = {}
"""Extra setup for the brains of ``mps run`` (benchmarks: ``{"cbca": False}``, see mission_brain)."""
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
        from mission.distributed.zenoh_transport import ZenohTransport

        self.run_id = secrets.token_hex(4)
        self.transport = ZenohTransport("world")  # listens on a free loopback port: the rendezvous
        self.plane = ControlPlane(self.transport, self.run_id)
        self.log_dir = log_dir
        self.group = ProcessGroup(grace_s=grace_s, log_dir=log_dir, capture=log_dir is None)
        self.node: WorldParticipant | None = None
        setup = {
            "scenario": scenario,
            "brain": brain,
            "network_seed": scenario.seed,
            "run": self.run_id,
            **(extra or {}),
        }
        self._setup = anonymous_file()  # every agent reads it through its inherited descriptor
        try:
            self._setup.write(pickle.dumps(setup))
            self._setup.flush()
            fd = self._setup.fileno()
            for a in scenario.agents:
                argv = ["-m", "sim.distributed.agent_node", "--run", self.run_id, "--connect", self.endpoint]
                self.group.start(a.name, [*argv, "--name", a.name, "--setup-fd", str(fd)], pass_fds=[fd])
        except BaseException:
            self.close()
            raise

    @property
    def endpoint(self) -> str:
        """The world's Zenoh endpoint every agent connects to."""
        return self.transport.endpoint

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
        sensors: dict[str, Any] | None = None,
        policies: dict[str, Any] | None = None,
        ready_timeout_s: float | None = None,
    ) -> WorldParticipant:
        """The world participant on this session's bus (sim.distributed.world_node), once all are up.

        RunError when an agent process never comes up or ends first.
        """
        from sim.distributed.world_node import WorldParticipant

        self.node = WorldParticipant(
            plan,
            followers,
            self.plane,
            config=config,
            mission=mission,
            rng=rng,
            pids=self.pids,
            sensors=sensors,
            policies=policies,
            kill=lambda name: self.group.kill(name, signal.SIGKILL),
        )
        self.node.wait_ready(ready_timeout_s, alive=self._children_alive)
        return self.node

    def _children_alive(self) -> str | None:
        """None while every agent process runs; else which ended and the end of its log."""
        for n, rc in self.group.exit_codes().items():
            if rc is not None:
                tail = " ".join(self.group.log_tail(n))
                return f"agent process {n!r} ended with status {rc} before the run began: {tail}"
        return None

    def add_to_summary(self, summary: dict[str, Any]) -> None:
        """Add a distributed run's fields to ``summary`` (docs/distributed.md "summary.json").

        ``transport``, ``messages``, each agent's ``pid``, the agents' own allocation (the plan's
        in-process one moves to ``plan_allocation``), and the world's figures (``distributed``).
        """
        summary["transport"] = "zenoh"
        for name, pid in self.pids.items():
            if name in summary.get("agents", {}):
                summary["agents"][name]["pid"] = pid
        if self.node is None:
            return
        extras = self.node.summary_extras()
        summary["messages"] = extras.pop("messages")
        summary["policy"] = extras.pop("policy")
        consensus = extras.pop("consensus")
        if consensus is not None:
            summary["consensus"] = consensus
        alloc = extras.pop("allocation")
        if alloc is not None:
            summary["plan_allocation"] = summary.get("allocation")
            summary["allocation"] = alloc
        summary["distributed"] = extras

    def __enter__(self) -> DistributedSession:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def close(self) -> None:
        """Tell the agents to stop, give them ``STOP_GRACE_S``, end the processes, close the bus."""
        with contextlib.suppress(Exception):
            if not self.transport.closed:
                self.plane.put(self.plane.keys.control(), {"cmd": "stop"})
                deadline = time.monotonic() + STOP_GRACE_S
                while time.monotonic() < deadline and any(
                    c is None for c in self.group.exit_codes().values()
                ):
                    time.sleep(0.02)
        self.group.close()
        self.transport.close()
        with contextlib.suppress(OSError):
            self._setup.close()


def transport_of(scenario: Scenario) -> str:
    """The scenario's ``[comm] transport`` (``inprocess`` when the key is absent)."""
    return scenario.comm.network.transport


@contextlib.contextmanager
def agent_processes(
    scenario: Scenario, out_dir: Path, onboard: dict[str, Any] | None = None
) -> Iterator[DistributedSession | None]:
    """A :class:`DistributedSession` for a ``zenoh`` scenario, else None.

    The processes end when the block does, however it ends. ``out_dir`` is the run's folder (the
    agents write nothing there). ``onboard``: the run's sensing settings for the agents that run a
    policy (sim.distributed.onboard_policy.onboard_setup).
    """
    if transport_of(scenario) != "zenoh":
        yield None
        return
    extra = {**BRAIN_SETUP, **({"onboard": onboard} if onboard is not None else {})}
    with DistributedSession(scenario, brain=DEFAULT_BRAIN, extra=extra) as ds:
        yield ds
