"""Real zenoh sessions on loopback (scouting off): pub/sub, namespaces, latched map, two processes."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mesa_deploy.bus import Bus, ZenohSettings, free_loopback_port, hub_settings, node_settings
from mesa_deploy.bus.messages import CmdVel, LaserScan, OccupancyGrid, Pose, encode
from mesa_deploy.errors import ConfigError

pytest.importorskip("zenoh")
HERE = Path(__file__).resolve().parent


class Inbox:
    """Thread-safe list that can wait for n items."""

    def __init__(self) -> None:
        self.items: list = []
        self._cv = threading.Condition()

    def __call__(self, item) -> None:
        with self._cv:
            self.items.append(item)
            self._cv.notify_all()

    def wait(self, n: int, timeout_s: float = 10.0) -> list:
        with self._cv:
            self._cv.wait_for(lambda: len(self.items) >= n, timeout=timeout_s)
            return list(self.items)


@pytest.fixture
def pair():
    port = free_loopback_port()
    with Bus(hub_settings(port)) as a, Bus(node_settings(port)) as b:
        assert b.wait_for_peers(1, timeout_s=10)
        yield a, b, port


def publish_until(pub, msg, inbox: Inbox, n: int = 1, timeout_s: float = 10.0) -> list:
    """Publish repeatedly until the subscriber got ``n`` samples (declarations propagate asynchronously)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and len(inbox.items) < n:
        pub.publish(msg)
        inbox.wait(n, 0.05)
    return inbox.wait(n, 0.5)


def test_laser_scan_travels_between_two_sessions(pair):
    a, b, _ = pair
    inbox = Inbox()
    sub = b.subscribe("scan", inbox)
    ranges = np.linspace(0.1, 3.5, 360, dtype=np.float32)
    got = publish_until(
        a.publisher("scan"), LaserScan(stamp_ns=42, frame_id="base_scan", ranges_m=ranges), inbox
    )
    assert got and isinstance(got[0], LaserScan)
    assert got[0].stamp_ns == 42 and got[0].frame_id == "base_scan"
    np.testing.assert_array_equal(got[0].ranges_m, ranges)
    assert sub.dropped == 0 and sub.received >= 1


def test_undecodable_payloads_are_dropped_and_counted(pair):
    a, b, _ = pair
    good = Inbox()
    sub = b.subscribe("cmd_vel", good)
    pub = a.publisher("cmd_vel")
    publish_until(pub, CmdVel(0.1, 0.2), good)
    n = len(good.items)
    for payload in (b"", b"junk", encode(LaserScan())):
        pub.publish(payload)
    pub.publish(CmdVel(0.05, 0.0))
    got = good.wait(n + 1)
    assert got[-1] == CmdVel(0.05, 0.0, 0, "")
    deadline = time.monotonic() + 5
    while sub.dropped < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert sub.dropped == 3 and "geometry_msgs/msg/Twist" in sub.last_error
    # an exception in the callback is counted, not fatal
    sub2 = b.subscribe("cmd_vel", lambda m: 1 / 0)
    n = len(good.items)
    deadline = time.monotonic() + 10
    while sub2.callback_errors == 0 and time.monotonic() < deadline:
        pub.publish(CmdVel(0.0, 0.0))
        time.sleep(0.05)
    assert sub2.callback_errors >= 1 and "ZeroDivisionError" in sub2.last_error
    assert good.wait(n + 1)[-1] == CmdVel(0.0, 0.0, 0, "")  # the other subscriber still works


def test_namespace_prefixes_keys_and_isolates(pair):
    _a, _b, port = pair
    with Bus(node_settings(port, ZenohSettings(namespace="robot1"))) as r1, \
         Bus(node_settings(port, ZenohSettings(namespace="robot2"))) as r2, \
         Bus(node_settings(port, ZenohSettings(namespace="robot1"))) as r1b:  # fmt: skip
        for bus in (r1, r2, r1b):
            assert bus.wait_for_peers(1)
        raw, same, other = Inbox(), Inbox(), Inbox()
        _a.subscribe_raw("robot1/**", lambda key, payload, enc: raw(key))
        r1b.subscribe("scan", same)
        r2.subscribe("scan", other)
        pub = r1.publisher("scan")
        assert pub.key == "robot1/scan"
        publish_until(pub, LaserScan(stamp_ns=1), same)
        publish_until(pub, LaserScan(stamp_ns=1), raw)
        assert raw.items[0] == "robot1/scan"
        time.sleep(0.2)
        assert other.items == []


def test_latched_map_answers_a_late_joiner(pair):
    a, _b, port = pair
    grid = np.zeros((4, 6), np.int8)
    grid[1, 2] = 100
    pub = a.publisher("map")
    pub.publish(
        OccupancyGrid(stamp_ns=9, resolution_m=0.05, origin=Pose.from_xy_yaw(-1.0, -2.0, 0.0), data=grid)
    )
    with Bus(node_settings(port)) as late:
        assert late.wait_for_peers(1)
        deadline = time.monotonic() + 10
        got = None
        while got is None and time.monotonic() < deadline:
            got = late.get("map", timeout_s=1.0)  # a query: no new publication needed
        assert got is not None and got.stamp_ns == 9 and got.origin.position_m.x == -1.0
        np.testing.assert_array_equal(got.data, grid)
        inbox = Inbox()
        late.subscribe("map", inbox)  # subscribing to a latched topic fetches the current value too
        assert inbox.wait(1) and inbox.items[0].data[1, 2] == 100
    assert pub.sent == 1


def test_unknown_topic_and_closed_bus():
    bus = Bus()
    with pytest.raises(ConfigError, match="unknown topic 'nope'"):
        bus.topic("nope")
    with pytest.raises(Exception, match="bus is not open"):
        bus.publisher("scan")


@pytest.mark.slow
def test_laser_scan_between_two_processes():
    port = free_loopback_port()
    env = dict(os.environ, PYTHONPATH=str(HERE.parents[1]))
    with Bus(hub_settings(port)) as hub:
        inbox = Inbox()
        hub.subscribe("scan", inbox)
        proc = subprocess.Popen(
            [sys.executable, str(HERE / "bus_peer.py"), "--connect", f"tcp/127.0.0.1:{port}", "--count", "20"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            _out, err = proc.communicate(timeout=90)
        finally:
            proc.kill()
        assert proc.returncode == 0, err
        got = inbox.wait(20, timeout_s=5)
    stamps = [m.stamp_ns for m in got]
    assert len(got) >= 18 and stamps == sorted(stamps)  # a scan is best effort: allow a rare loss
    for m in got:
        assert m.ranges_m.shape == (360,) and np.all(m.ranges_m == m.stamp_ns)


def test_lossless_publisher_blocks_instead_of_dropping(pair):
    """The lockstep sim's scans must all arrive: a lossless publisher is reliable and blocking even on a
    best-effort topic, and a burst far larger than zenoh's transmit queue arrives whole to a slow reader
    (the same burst through the plain best-effort publisher loses samples)."""
    import zenoh

    a, b, _ = pair
    plain, lossless = a.publisher("scan"), a.publisher("scan", lossless=True)
    assert plain._pub.congestion_control == zenoh.CongestionControl.DROP
    assert plain._pub.reliability == zenoh.Reliability.BEST_EFFORT
    assert lossless._pub.congestion_control == zenoh.CongestionControl.BLOCK
    assert lossless._pub.reliability == zenoh.Reliability.RELIABLE
    inbox = Inbox()

    def slow_reader(scan: LaserScan) -> None:  # a busy node: the samples back up to the sender's queue
        time.sleep(0.0005)
        inbox(scan.stamp_ns)

    b.subscribe("scan", slow_reader)
    ranges = np.linspace(0.1, 3.5, 3600, dtype=np.float32)
    publish_until(lossless, LaserScan(stamp_ns=0, ranges_m=ranges), inbox)  # the subscription is known
    time.sleep(0.2)
    inbox.items.clear()
    n = 2000
    payloads = [encode(LaserScan(stamp_ns=k + 1, ranges_m=ranges)) for k in range(n)]
    for p in payloads:  # as fast as the sender can: the queue fills, the publisher must wait, not drop
        lossless.publish(p)
    got = inbox.wait(n, timeout_s=30)
    assert got == list(range(1, n + 1))


@pytest.mark.parametrize("ordered", [True, False])
def test_ordered_bus_delivers_topics_in_arrival_order(ordered):
    """A node's Bus (ordered=True) hands samples of different topics to its callbacks in the order they
    came over its link; zenoh-python's default (a thread per subscription) does not promise that."""
    from mesa_deploy.bus.messages import PointStamped, PoseWithCovarianceStamped

    port = free_loopback_port()
    with Bus(hub_settings(port)) as hub, Bus(node_settings(port), ordered=ordered) as node:
        seen: list[tuple[str, int]] = []
        lock = threading.Lock()

        def on(topic):
            def cb(rec):
                if topic == "amcl_pose":
                    time.sleep(0.0002)  # a slower handler for one topic
                with lock:
                    seen.append((topic, rec.stamp_ns))

            return cb

        node.subscribe("amcl_pose", on("amcl_pose"))
        node.subscribe("subgoal", on("subgoal"))
        pose, sub = hub.publisher("amcl_pose"), hub.publisher("subgoal")
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not seen:  # declarations propagate asynchronously
            sub.publish(PointStamped(stamp_ns=0))
            time.sleep(0.05)
        time.sleep(0.2)
        with lock:
            seen.clear()
        n = 300
        for k in range(1, n + 1):
            pose.publish(PoseWithCovarianceStamped(stamp_ns=k))
            sub.publish(PointStamped(stamp_ns=k))
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and len(seen) < 2 * n:
            time.sleep(0.05)
    expected = [(t, k) for k in range(1, n + 1) for t in ("amcl_pose", "subgoal")]
    assert sorted(seen) == sorted(expected)  # nothing lost either way
    if ordered:
        assert seen == expected
    else:  # the default interleaves the two topics' threads: shown here so the test above can fail
        assert seen != expected
