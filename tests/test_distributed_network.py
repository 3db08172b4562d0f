"""The network model over the loopback: loss, latency and jitter, partitions, bandwidth, parsing."""

from __future__ import annotations

import numpy as np
import pytest

from mission.distributed.clock import ManualClock
from mission.distributed.network import NetworkModel, NetworkSpec, Partition, parse_network
from mission.distributed.transport import LoopbackBus
from models.errors import ScenarioError


def _pair(spec, seed=0):
    clock = ManualClock()
    bus = LoopbackBus(clock)
    model = NetworkModel(spec, seed)
    a, b = model.wrap(bus.transport("a"), clock), model.wrap(bus.transport("b"), clock)
    got = []
    b.subscribe("k/*", lambda k, p: got.append((clock.now(), p)))
    return clock, a, b, got


def test_latency_and_jitter_bound_every_delay():
    spec = NetworkSpec(latency_ms=50.0, jitter_ms=20.0)
    clock, a, b, got = _pair(spec)
    for k in range(200):
        clock.advance(k * 0.5)
        a.publish("k/a", str(k).encode())
    clock.advance(200.0)
    delays = [t - int(p) * 0.5 for t, p in got]
    assert len(got) == 200
    assert min(delays) >= 0.030 - 1e-9 and max(delays) <= 0.070 + 1e-9
    assert np.std(delays) > 0.005  # jitter is drawn, not constant
    assert b.traffic.received == 200 and a.traffic.sent == 200


def test_loss_is_seeded_and_near_its_probability():
    spec = NetworkSpec(loss=0.3)
    runs = []
    for _ in range(2):
        clock, a, b, got = _pair(spec, seed=7)
        for _k in range(2000):
            a.publish("k/a", b"x")
        clock.advance(1.0)
        runs.append((len(got), b.traffic.lost))
    assert runs[0] == runs[1]  # same seed, same losses
    assert 0.26 < runs[0][1] / 2000 < 0.34
    assert sum(runs[0]) == 2000


def test_partition_cuts_the_group_from_the_rest_only_in_its_window():
    spec = NetworkSpec(partitions=(Partition(1.0, 2.0, frozenset({"b"})),))
    clock, a, b, got = _pair(spec)
    own = []
    a.subscribe("k/*", lambda k, p: own.append(p))
    for t in (0.5, 1.0, 1.5, 2.0):
        clock.advance(t)
        a.publish("k/a", str(t).encode())
    clock.advance(3.0)
    assert [p for _, p in got] == [b"0.5", b"2.0"]
    assert b.traffic.cut == 2
    assert len(own) == 4  # a participant always hears itself


def test_bandwidth_queues_frames_on_the_senders_link():
    spec = NetworkSpec(bandwidth_kbps=8.0)  # 1000 bytes per second
    clock, a, _, got = _pair(spec)
    for _ in range(3):
        a.publish("k/a", b"x" * 90)  # ~100-byte frames: ~0.1 s each on the link
    clock.advance(5.0)
    times = [t for t, _ in got]
    assert times[0] == 0.0
    assert 0.09 < times[1] - times[0] < 0.12 and 0.09 < times[2] - times[1] < 0.12


def _fail(key, message):
    return ScenarioError(message, field=key)


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"transport": "udp"}, r"comm.transport: expected one of \['inprocess', 'zenoh'\], got 'udp'"),
        ({"latency_ms": -1}, r"comm.latency_ms: expected a value in \[0, inf\], got -1"),
        ({"jitter_ms": "x"}, r"comm.jitter_ms: expected a finite number"),
        ({"partitions": [[5.0, 1.0, ["a"]]]}, r"comm.partitions\[0\]: expected 0 <= t0 < t1"),
        ({"partitions": [[0.0, 1.0, ["zz"]]]}, r"unknown agent names \['zz'\]"),
        ({"partitions": [[0.0, 1.0]]}, r"expected \[t0, t1, \[names...\]\]"),
    ],
)
def test_bad_values_are_one_line_errors(table, match):
    with pytest.raises(ScenarioError, match=match) as err:
        parse_network(table, _fail, agent_names=["a", "b"])
    assert "\n" not in str(err.value)


def test_parse_reads_every_key():
    spec = parse_network(
        {
            "transport": "zenoh",
            "latency_ms": 50,
            "jitter_ms": 20,
            "bandwidth_kbps": 64,
            "partitions": [[30, 50, ["b"]]],
        },
        _fail,
        loss=0.3,
        agent_names=["a", "b"],
    )
    assert spec == NetworkSpec("zenoh", 50.0, 20.0, 0.3, 64.0, (Partition(30.0, 50.0, frozenset({"b"})),))
    assert spec.max_delay_s == pytest.approx(0.07)


def _scenario(extra: str) -> str:
    from tests.test_scenario import BASE

    return BASE.replace('topology = "complete"\n', 'topology = "complete"\nloss = 0.3\n' + extra + "\n")


def test_the_scenario_loader_reads_comm_network_keys_and_names_the_line():
    from mission.scenario import parse_scenario

    s = parse_scenario(_scenario("transport = 'zenoh'\nlatency_ms = 50\njitter_ms = 20"))
    assert s.comm.network == NetworkSpec("zenoh", 50.0, 20.0, 0.3)
    assert parse_scenario(_scenario("")).comm.network == NetworkSpec(loss=0.3)
    with pytest.raises(
        ScenarioError, match=r"s.toml:12: comm.partitions\[0\]: unknown agent names \['ugv9'\]"
    ):
        parse_scenario(_scenario("partitions = [[1.0, 2.0, ['ugv9']]]"), "s.toml")
