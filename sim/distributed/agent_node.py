"""One agent's OS process in a distributed run: its brain between its robot and the other agents.

Run by sim.distributed.session through sim.distributed.launcher::

    python -m sim.distributed.agent_node --run RUN --connect tcp/127.0.0.1:PORT --name ugv1 --setup-fd FD

``FD`` is a file descriptor inherited from the parent (an anonymous file: nothing on disk; or
``--setup FILE``, a path, by hand): the pickle of the validated scenario, the brain's factory
(``module:function``, called with ``(name, setup)``, returning a mission.distributed.node.Brain)
and the network seed: the mission file every robot is loaded with, never the world's memory. The
process (docs/distributed.md "Agent process"):

1. guards its parent (sim.distributed.launcher.guard_parent) and handles SIGINT/SIGTERM
   (models.signals); any exit closes its Zenoh session, which withdraws its liveliness token;
2. opens a ZenohTransport peer connected to the world's endpoint, wraps it in the network model
   for the radio (mission.distributed.network) and runs its brain in a mission.distributed.node
   Node on a ManualClock. Its robot's keys (``robot/<name>/state`` and ``/cmd``) bypass the
   network model: they are the robot's onboard link (:class:`OnboardSplit`);
3. for each RobotState the world publishes at a sync point (sim time t): advances its clock to
   t, hands the state to the brain, runs what the radio delivered by t, and acks t
   (``mps/<run>/sim/ack/<name>``, with its traffic counts) after everything the brain sent; a
   LidarScan of its robot (``robot/<name>/lidar``, onboard too) is handed over the same way, at
   its sim time, without an ack;
4. ends on the world's ``stop``, or when its robot's state says ``braking`` (the world saw it
   fail): it withdraws, so the others see its token vanish exactly as for a killed process.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pickle
import queue
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mission.distributed.transport import Handle, LivelinessCallback, MessageCallback, Transport
from sim.distributed.launcher import guard_parent


def load_factory(spec: str) -> Any:
    """The callable ``module:function`` names."""
    module, _, func = spec.partition(":")
    return getattr(importlib.import_module(module), func)


class _Held(Handle):
    def __init__(self, table: list, item: Any) -> None:
        self.table, self.item = table, item

    def undeclare(self) -> None:
        if self.item in self.table:
            self.table.remove(self.item)


class OnboardSplit(Transport):
    """The brain's transport: its robot's state/command keys on board, everything else by radio.

    ``raw`` is the process's ZenohTransport, ``radio`` the network-modelled wrapper of it.
    Subscriptions to the robot's state are not made on Zenoh: the agent loop delivers each state
    itself (:meth:`deliver_state`) after advancing the clock to its time.
    """

    def __init__(
        self, raw: Transport, radio: Transport, state_key: str, cmd_key: str, lidar_key: str | None = None
    ) -> None:
        self.name = raw.name
        self.raw, self.radio = raw, radio
        self.state_key, self.cmd_key = state_key, cmd_key
        self.state_callbacks: list[MessageCallback] = []
        self.onboard: dict[str, list[MessageCallback]] = {state_key: self.state_callbacks}
        if lidar_key is not None:
            self.onboard[lidar_key] = []

    def publish(self, key: str, payload: bytes) -> None:
        """The robot's commands go on board, the rest by radio."""
        (self.raw if key == self.cmd_key else self.radio).publish(key, payload)

    def subscribe(self, key_expr: str, callback: MessageCallback) -> Handle:
        """The robot's state (and scans) are delivered by the agent loop; every other key comes by radio."""
        if key_expr in self.onboard:
            self.onboard[key_expr].append(callback)
            return _Held(self.onboard[key_expr], callback)
        return self.radio.subscribe(key_expr, callback)

    def declare_token(self, key: str) -> Handle:
        """Liveliness is Zenoh's (never modelled)."""
        return self.raw.declare_token(key)

    def watch_liveliness(self, key_expr: str, callback: LivelinessCallback) -> Handle:
        """Liveliness is Zenoh's (never modelled)."""
        return self.raw.watch_liveliness(key_expr, callback)

    def deliver_state(self, payload: bytes) -> None:
        """Hand a RobotState payload to the brain's subscription."""
        self.deliver(self.state_key, payload)

    def deliver(self, key: str, payload: bytes) -> None:
        """Hand an onboard payload (its robot's state or scan) to the brain's subscriptions of ``key``."""
        for cb in list(self.onboard.get(key, ())):
            cb(key, payload)

    def poll(self) -> int:
        """Run what Zenoh has delivered (the radio schedules it on the clock)."""
        return self.raw.poll()

    def close(self) -> None:
        """Close the Zenoh session (the token goes with it)."""
        self.raw.close()


class AgentProcess:
    """Steps 2-4 of the module docstring for one agent."""

    def __init__(self, name: str, run: str, connect: str, setup: dict[str, Any]) -> None:
        from mission.distributed import keys
        from mission.distributed.clock import ManualClock
        from mission.distributed.network import NetworkModel
        from mission.distributed.node import Node
        from mission.distributed.zenoh_transport import ZenohTransport
        from sim.distributed.wire import ControlPlane

        self.name = name
        sc = setup["scenario"]
        self.clock = ManualClock()
        self.raw = ZenohTransport(name, connect=[connect])
        self.radio = NetworkModel(sc.comm.network, int(setup["network_seed"])).wrap(self.raw, self.clock)
        self.lidar_key = keys.lidar(run, name)
        self.transport = OnboardSplit(
            self.raw, self.radio, keys.robot_state(run, name), keys.command(run, name), self.lidar_key
        )
        self.plane = ControlPlane(self.raw, run)
        self._inbox: queue.Queue[bytes | None] = queue.Queue()
        session = self.raw.session  # wake-ups straight from Zenoh's thread: a blocking queue
        self._subs = [
            session.declare_subscriber(
                keys.robot_state(run, name), lambda s: self._inbox.put(s.payload.to_bytes())
            ),
            session.declare_subscriber(self.plane.keys.control(), lambda _s: self._inbox.put(None)),
            session.declare_subscriber(self.lidar_key, lambda s: self._inbox.put(s.payload.to_bytes())),
        ]
        try:
            self.brain = load_factory(setup["brain"])(name, setup)
            self.node = Node(self.brain, self.transport, self.clock, run=run)
            self.node.start()
        except BaseException:
            self.raw.close()  # else Zenoh's threads keep a failed process alive
            raise

    def run(self) -> int:
        """Serve sync points until the world stops the run or the robot fails; return the exit code."""
        from mission.distributed.messages import LidarScan, RobotState, decode

        while True:
            payload = self._inbox.get()
            if payload is None:
                return 0
            state = decode(payload)
            if isinstance(state, LidarScan):  # its robot's scan: to the brain at the scan's sim time
                self.clock.advance(max(float(state.t), self.clock.now()))
                self.transport.deliver(self.lidar_key, payload)
                continue
            if not isinstance(state, RobotState):
                continue
            t = max(float(state.t), self.clock.now())
            self.clock.advance(t)
            self.transport.deliver_state(payload)
            self.transport.poll()
            self.clock.advance(t)
            ack: dict[str, Any] = {"t": float(state.t), "traffic": self.radio.traffic.as_dict()}
            report = getattr(self.brain, "consensus_report", None)
            if callable(report):
                ack["consensus"] = report()
            self.plane.put(self.plane.keys.ack(self.name), ack)
            if state.braking:
                return 0  # withdraw: closing the session takes the liveliness token away

    def close(self) -> None:
        """Stop the node (its transport closes and the liveliness token goes)."""
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:  # the session may be closing already
                pass
        self.node.stop()


def read_fd(fd: int) -> bytes:
    """The whole content of file descriptor ``fd`` from offset 0 (``pread``: its shared offset stays)."""
    size = os.fstat(fd).st_size
    chunks, at = [], 0
    while at < size:
        chunk = os.pread(fd, size - at, at)
        if not chunk:
            break
        chunks.append(chunk)
        at += len(chunk)
    os.close(fd)
    return b"".join(chunks)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (module docstring); exit 0 at the run's end, 130 on SIGINT/SIGTERM."""
    guard_parent()
    from models.signals import interrupts

    p = argparse.ArgumentParser(prog="python -m sim.distributed.agent_node")
    p.add_argument("--run", required=True)
    p.add_argument("--connect", required=True)
    p.add_argument("--name", required=True)
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--setup", type=Path, help="the setup pickle's path")
    where.add_argument("--setup-fd", type=int, help="an inherited descriptor of the setup pickle")
    args = p.parse_args(argv)
    with interrupts():
        node = None
        try:
            setup = pickle.loads(args.setup.read_bytes() if args.setup else read_fd(args.setup_fd))
            node = AgentProcess(args.name, args.run, args.connect, setup)
            return node.run()
        except KeyboardInterrupt:
            return 130
        except Exception:
            traceback.print_exc()
            return 1
        finally:
            if node is not None:
                node.close()


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # never wait at teardown for a library thread: the session is closed already
