"""Message schemas, key expressions and the two transports (loopback, Zenoh in one and two processes)."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import textwrap
import time

import msgpack
import pytest

from mission.distributed import keys
from mission.distributed.clock import ManualClock
from mission.distributed.messages import (
    SCHEMAS,
    Alive,
    CbcaShare,
    IacaBids,
    MessageError,
    RobotState,
    RouteCommand,
    decode,
    encode,
)
from mission.distributed.transport import LoopbackBus

SAMPLES = [
    RobotState(1.5, "world", robot="ugv1", position=(1.0, 2.0, 0.1), cell=(3, 4), braking=True),
    RouteCommand(2.0, "ugv1", robot="ugv1", waypoints=((1.0, 2.0), (3.0, 4.5)), tasks=("a", "b")),
    IacaBids(
        0.25,
        "uav1",
        version=3,
        seq=7,
        bundle=(2, 0),
        bids=(90.5, 80.25),
        locked=1,
        done=(2,),
        heard={"uav1": 3, "ugv1": 2},
        winners=("uav1", "", "uav1"),
        winning_bids=(80.25, float("-inf"), 90.5),
    ),
    CbcaShare(3.0, "ugv2", tick=6, cell=(1, 1), next_cell=(1, 2), key=(0, 12, -1), window=((1, 2), (1, 3))),
    Alive(0.0, "ugv2", role="agent", pid=1234),
]


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: m.SCHEMA)
def test_every_sampled_message_round_trips(msg):
    assert decode(encode(msg)) == msg


def test_every_schema_has_a_sample_or_defaults_round_trip():
    for cls in SCHEMAS.values():
        msg = cls(0.5, "x")
        assert decode(encode(msg)) == msg
        assert dataclasses.fields(msg)[0].name == "t"  # sim time first, in every schema


def test_decode_refuses_unknown_schema_version_and_fields():
    good = msgpack.unpackb(encode(SAMPLES[0]))
    with pytest.raises(MessageError, match="unknown schema 'nope'"):
        decode(msgpack.packb({**good, "schema": "nope"}))
    with pytest.raises(MessageError, match="version 1, this build reads version 2"):
        decode(msgpack.packb({**good, "v": 1}))  # robot_state v2 added `done`
    with pytest.raises(MessageError, match=r"missing fields \['braking'\]"):
        decode(msgpack.packb({k: v for k, v in good.items() if k != "braking"}))
    with pytest.raises(MessageError, match="not msgpack"):
        decode(b"\xc1")


def test_key_expressions_match_like_zenoh():
    k = keys.iaca("r1", "ugv1")
    assert k == "mps/r1/iaca/ugv1"
    assert keys.matches("mps/r1/iaca/*", k)
    assert keys.matches("mps/r1/**", k)
    assert keys.matches("mps/**/ugv1", k)
    assert not keys.matches("mps/r2/iaca/*", k)
    assert not keys.matches("mps/r1/*", k)
    assert keys.last_chunk(keys.alive("r1", "uav3")) == "uav3"
    with pytest.raises(Exception, match="one key chunk"):
        keys.iaca("r1", "bad/name")


def test_loopback_round_trip_and_liveliness_on_sim_time():
    clock = ManualClock()
    bus = LoopbackBus(clock)
    a, b = bus.transport("a"), bus.transport("b")
    got, live = [], []
    b.subscribe("mps/r/iaca/*", lambda k, p: got.append((clock.now(), k, decode(p))))
    b.watch_liveliness(keys.alive("r", "*"), lambda k, alive: live.append((k, alive)))
    a.declare_token(keys.alive("r", "a"))
    clock.advance(1.0)
    a.publish(keys.iaca("r", "a"), encode(SAMPLES[2]))
    a.publish("mps/r/other/a", b"ignored")
    assert got == []  # delivery is a clock event, not a nested call
    clock.advance(1.0)
    assert got == [(1.0, "mps/r/iaca/a", SAMPLES[2])]
    a.close()
    clock.advance(2.0)
    assert live == [("mps/r/alive/a", True), ("mps/r/alive/a", False)]


def _wait(pred, transport, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        transport.poll()
        if pred():
            return True
        time.sleep(0.01)
    return False


def test_zenoh_round_trip_between_two_sessions_in_one_process():
    from mission.distributed.zenoh_transport import ZenohTransport

    a = ZenohTransport("a")
    b = ZenohTransport("b", connect=[a.endpoint])
    try:
        got, live = [], []
        a.subscribe("mps/z1/iaca/*", lambda k, p: got.append((k, decode(p))))
        a.watch_liveliness(keys.alive("z1", "*"), lambda k, alive: live.append((k, alive)))
        tok = b.declare_token(keys.alive("z1", "b"))
        assert _wait(lambda: live == [("mps/z1/alive/b", True)], a)
        for _ in range(50):  # the subscription needs a moment to reach b
            b.publish(keys.iaca("z1", "b"), encode(SAMPLES[2]))
            if _wait(lambda: got, a, timeout=0.1):
                break
        assert got and got[0] == ("mps/z1/iaca/b", SAMPLES[2])
        tok.undeclare()
        assert _wait(lambda: live[-1] == ("mps/z1/alive/b", False), a)
    finally:
        b.close()
        a.close()


_ECHO = textwrap.dedent(
    """
    import sys, time
    from mission.distributed import keys
    from mission.distributed.zenoh_transport import ZenohTransport
    t = ZenohTransport("echo", connect=[sys.argv[1]])
    t.declare_token(keys.alive("z2", "echo"))
    t.subscribe("mps/z2/ping", lambda k, p: t.publish("mps/z2/pong", p))
    while True:
        t.poll()
        time.sleep(0.005)
    """
)


def test_zenoh_round_trip_between_two_processes_and_sigkill_loses_the_token():
    from mission.distributed.zenoh_transport import ZenohTransport

    me = ZenohTransport("me")
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    child = subprocess.Popen([sys.executable, "-c", _ECHO, me.endpoint], env=env)
    try:
        got, live = [], []
        me.subscribe("mps/z2/pong", lambda k, p: got.append(decode(p)))
        me.watch_liveliness(keys.alive("z2", "*"), lambda k, alive: live.append(alive))
        assert _wait(lambda: live == [True], me, timeout=30.0), "the child's token never appeared"
        msg = SAMPLES[0]
        for _ in range(100):
            me.publish("mps/z2/ping", encode(msg))
            if _wait(lambda: got, me, timeout=0.1):
                break
        assert got[0] == msg
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
        assert _wait(lambda: live[-1] is False, me, timeout=20.0), "SIGKILL did not drop the token"
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=10)
        me.close()
