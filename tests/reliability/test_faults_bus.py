"""Fault injection of the bus (mesa_deploy.bus.faults): config checks, seeded decisions, delayed
delivery, and the exact set of samples two real zenoh sessions on loopback deliver under it."""

from __future__ import annotations

import threading
import time

import pytest

from mesa_deploy.bus import Bus, free_loopback_port, hub_settings, node_settings
from mesa_deploy.bus.faults import FaultConfig, FaultInjector, parse_topics
from mesa_deploy.bus.messages import Clock
from mesa_deploy.errors import ConfigError
from mesa_deploy.nodes.runtime import base_parser, fault_argv, fault_config_from_args


@pytest.mark.parametrize(("kw", "field"), [({"drop_prob": 1.0}, "drop_prob"), ({"drop_prob": -0.1}, "drop_prob"),
                                           ({"delay_s": -1.0}, "delay_s"), ({"jitter_s": float("nan")}, "jitter_s"),
                                           ({"topics": "scan"}, "topics"), ({"topics": ("",)}, "topics")])  # fmt: skip
def test_bad_fault_config_names_the_field(kw, field):
    with pytest.raises(ConfigError, match=f"'{field}'"):
        FaultConfig(**kw)


def test_topic_patterns_and_flags_round_trip():
    cfg = FaultConfig(
        drop_prob=0.25, delay_s=0.05, jitter_s=0.02, seed=7, topics=parse_topics("scan, ground_truth/*")
    )
    assert cfg.matches("scan") and cfg.matches("/ground_truth/pose") and not cfg.matches("map")
    assert not FaultConfig().enabled and cfg.enabled
    assert fault_config_from_args(base_parser("x", "y").parse_args(fault_argv(cfg))) == cfg
    assert fault_config_from_args(base_parser("x", "y").parse_args([])) is None
    with pytest.raises(ConfigError, match="--fault-topics"):
        parse_topics(" , ")


def test_decisions_are_seeded_per_scope_and_topic_and_drop_the_asked_fraction():
    cfg = FaultConfig(drop_prob=0.2, delay_s=0.01, jitter_s=0.005, seed=3)
    a, b, other = FaultInjector(cfg, "planner"), FaultInjector(cfg, "planner"), FaultInjector(cfg, "detector")
    da = [a.decide("scan") for _ in range(10_000)]
    assert da == [b.decide("scan") for _ in range(10_000)]  # same seed, scope, topic: same faults
    assert da != [other.decide("scan") for _ in range(10_000)]  # another node loses other samples
    drops = sum(d is None for d in da)
    assert a.dropped["scan"] == drops and a.delayed["scan"] == 10_000 - drops
    assert 1800 < drops < 2200  # binomial(10 000, 0.2): mean 2000, sd 40
    delays = [d for d in da if d is not None]
    assert min(delays) >= 0.005 and max(delays) <= 0.015


def test_delayed_samples_all_arrive_not_before_their_delay_and_jitter_reorders():
    inj = FaultInjector(FaultConfig(delay_s=0.03, jitter_s=0.02, seed=1, topics=("*",)), "t")
    got: list[tuple[int, float]] = []
    done = threading.Event()

    def deliver(payload: bytes) -> None:
        got.append((int(payload), time.monotonic()))
        if len(got) == 200:
            done.set()

    front = inj.wrap("scan", deliver)
    sent = {}
    for i in range(200):
        sent[i] = time.monotonic()
        front(str(i).encode())
    assert done.wait(10)
    inj.close()
    assert sorted(i for i, _ in got) == list(range(200))
    assert all(t - sent[i] >= 0.01 - 1e-3 for i, t in got)  # delay − jitter is a lower bound
    assert [i for i, _ in got] != list(range(200))  # ± 20 ms jitter on 200 back-to-back samples reorders
    only_scan = FaultInjector(FaultConfig(delay_s=0.03, topics=("scan",)), "t")
    assert only_scan.wrap("map", deliver) is deliver and only_scan.wrap("scan", deliver) is not deliver


def test_two_sessions_deliver_exactly_the_samples_the_seeded_faults_keep():
    cfg = FaultConfig(drop_prob=0.3, delay_s=0.005, jitter_s=0.004, seed=11, topics=("clock",))
    port = free_loopback_port()
    got: list[int] = []
    lock = threading.Lock()

    def on_clock(c: Clock) -> None:
        with lock:
            got.append(c.stamp_ns)

    with Bus(hub_settings(port)) as a, Bus(node_settings(port), faults=cfg, fault_scope="sub") as b:
        assert b.wait_for_peers(1, timeout_s=10)
        sub = b.subscribe("clock", on_clock)
        pub = a.publisher("clock")
        deadline = time.monotonic() + 10
        while not got and time.monotonic() < deadline:  # declarations propagate asynchronously
            pub.publish(Clock(1))
            time.sleep(0.02)
        time.sleep(0.3)
        assert b.faults is not None
        warmup = sum(b.faults.counters().values())  # decisions already taken for the warm-up samples
        with lock:
            got.clear()
        n = 400
        for i in range(n):
            pub.publish(Clock(1000 + i))
        deadline = time.monotonic() + 10
        while sum(b.faults.counters().values()) < warmup + n and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.1)  # the last delayed samples
        assert sum(b.faults.counters().values()) == warmup + n
    replay = FaultInjector(cfg, "sub")
    for _ in range(warmup):
        replay.decide("clock")
    kept = {1000 + i for i in range(n) if replay.decide("clock") is not None}
    assert set(got) == kept and len(got) == len(kept)
    assert 0.6 * n < len(kept) < 0.8 * n
    assert sub.dropped == 0  # fault drops are not decode drops
