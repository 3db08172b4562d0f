"""One agent's OS process in a distributed run: its brain between its robot and the other agents.

Run by sim.distributed.launcher (never by hand in a run, though it runs alone for debugging)::

    python -m sim.distributed.agent_node --run RUN --port PORT --name ugv1 --setup SETUP.pkl

``SETUP.pkl`` (written by the parent, sim.distributed.session) holds the validated scenario and
the brain's settings: the mission file every robot is loaded with, not the world's memory. The
process (docs/distributed.md "Agent process"):

1. guards its parent (sim.distributed.launcher.guard_parent) and handles SIGINT/SIGTERM
   (models.signals): any exit closes the Zenoh session, which withdraws its liveliness token;
2. opens its Zenoh peer session (sim.distributed.wire.Bus, connected to the world's port) and
   declares its liveliness token ``alive/<name>``;
3. on each ``state/<name>`` from the world (sync point k, sim time t): hands the state to its
   brain, lets the brain act (:meth:`Brain.step`), publishes the brain's robot command
   (``cmd/<name>``) when it changed and its events (``event/<name>``), then acks k;
4. ends when the world says ``stop`` on ``control`` or its robot is reported failed (then it
   withdraws, so the others see the token vanish exactly as for a killed process).

The brain is any object with the :class:`Brain` methods; ``setup["brain"]`` names its factory
(``module:function``, called with ``(name, setup, radio)``), where ``radio`` is what the brain
uses to talk to the other agents.
"""

from __future__ import annotations

import argparse
import importlib
import pickle
import queue
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

from sim.distributed.launcher import guard_parent


class Brain(Protocol):
    """What the agent process needs of a brain (the mission floor's agent)."""

    def on_state(self, state: dict[str, Any]) -> None:
        """Its robot's state at a sync point (sim.distributed.world_node "States")."""

    def step(self, t: float) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
        """Act at sim time ``t``: return (the robot command if it changed, else None; events)."""
        ...

    def close(self) -> None:
        """The run ended: release what it holds."""


def load_factory(spec: str) -> Any:
    """The callable ``module:function`` names."""
    module, _, func = spec.partition(":")
    return getattr(importlib.import_module(module), func)


class AgentProcess:
    """Steps 2-4 of the module docstring for one agent."""

    def __init__(self, name: str, run_id: str, port: int, setup: dict[str, Any]) -> None:
        from sim.distributed.wire import Bus, ControlPlane

        self.name = name
        self.setup = setup
        self.bus = Bus.open(run_id, connect=port)
        self.plane = ControlPlane(self.bus, run_id)
        self._states: queue.Queue[dict[str, Any] | None] = queue.Queue()
        factory = load_factory(setup["brain"])
        self.brain: Brain = factory(name, setup, self.bus)
        keys = self.plane.keys
        self.plane.on(keys.state(name), lambda _a, m: self._states.put(m))
        self.plane.on(keys.control(), self._control)
        self.seq = 0
        self.bus.declare_token(keys.alive(name))

    def _control(self, _agent: str, msg: dict[str, Any]) -> None:
        if msg.get("cmd") == "stop":
            self._states.put(None)

    def run(self) -> int:
        """Serve sync points until the world stops the run or the robot fails; return the exit code."""
        keys = self.plane.keys
        while True:
            state = self._states.get()
            if state is None:
                return 0
            self.brain.on_state(state)
            cmd, events = self.brain.step(float(state["t"]))
            if cmd is not None:
                self.seq += 1
                self.plane.put(keys.cmd(self.name), {**cmd, "t": state["t"], "seq": self.seq})
            for ev in events:
                self.plane.put(keys.event(self.name), {**ev, "t": state["t"]})
            self.plane.put(keys.ack(self.name), {"k": state["k"], "t": state["t"]})
            if state.get("failure"):
                return 0  # withdraw: closing the session takes the liveliness token away

    def close(self) -> None:
        """Close the brain and the session (the token goes with it)."""
        try:
            self.brain.close()
        finally:
            self.bus.close()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (module docstring); exit 0 at the run's end, 130 on SIGINT/SIGTERM."""
    guard_parent()
    from models.signals import interrupts

    p = argparse.ArgumentParser(prog="python -m sim.distributed.agent_node")
    p.add_argument("--run", required=True)
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--name", required=True)
    p.add_argument("--setup", type=Path, required=True)
    args = p.parse_args(argv)
    with interrupts():
        node = None
        try:
            setup = pickle.loads(args.setup.read_bytes())
            node = AgentProcess(args.name, args.run, args.port, setup)
            return node.run()
        except KeyboardInterrupt:
            return 130
        finally:
            if node is not None:
                node.close()


if __name__ == "__main__":
    sys.exit(main())
