"""Latched topics (``map``, ``tf_static``) meet zenoh-bridge-ros2dds's TRANSIENT_LOCAL routes both ways.

The bridge (zenoh-plugin-ros2dds route_publisher.rs / route_subscriber.rs) serves a robot-side
TRANSIENT_LOCAL writer with an ``AdvancedPublisher`` (cache of the history depth, publisher detection)
and a robot-side TRANSIENT_LOCAL reader with an ``AdvancedSubscriber`` (history, late-publisher
detection). These tests declare exactly those on a raw zenoh session and check the stack's Bus
against them, on loopback through a router hub, in both start orders.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from mesa_deploy.bus import Bus, free_loopback_port, hub_settings, node_settings
from mesa_deploy.bus.messages import (
    OccupancyGrid,
    Pose,
    Quat,
    TFMessage,
    TransformStamped,
    Vec3,
    decode,
    encode,
)

from .test_bus_pubsub import Inbox

zenoh = pytest.importorskip("zenoh")
zext = pytest.importorskip("zenoh.ext")


def _grid() -> OccupancyGrid:
    g = np.zeros((3, 5), np.int8)
    g[1, 3] = 100
    return OccupancyGrid(stamp_ns=5, resolution_m=0.05, origin=Pose.from_xy_yaw(-1.0, 0.0, 0.0), data=g)


def _tf_static(x: float) -> TFMessage:
    return TFMessage((TransformStamped(7, "base_link", "base_scan", Vec3(x, 0.0, 0.172), Quat()),))


def bridge_reader(session, key: str, inbox: Inbox):
    """The bridge's route toward a robot-side TRANSIENT_LOCAL reader (route_subscriber.rs)."""
    history = zext.HistoryConfig(detect_late_publishers=True, max_samples=1)
    return zext.declare_advanced_subscriber(
        session, key, lambda s: inbox(s.payload.to_bytes()), history=history
    )


def bridge_writer(session, key: str):
    """The bridge's route from a robot-side TRANSIENT_LOCAL writer (route_publisher.rs)."""
    return zext.declare_advanced_publisher(
        session,
        key,
        cache=zext.CacheConfig(max_samples=1),
        publisher_detection=True,
        reliability=zenoh.Reliability.RELIABLE,
    )


@pytest.fixture
def hub():
    port = free_loopback_port()
    with Bus(hub_settings(port)) as h:
        yield port, h


def test_stack_latched_topics_reach_a_late_bridge_reader(hub):
    port, _ = hub
    with Bus(node_settings(port)) as stack:
        assert stack.wait_for_peers(1, 10)
        stack.publisher("map").publish(_grid())
        stack.publisher("tf_static").publish(_tf_static(-0.032))
        time.sleep(0.3)
        with Bus(node_settings(port)) as robot:  # the bridge's session, started after the publication
            assert robot.wait_for_peers(1, 10)
            maps, tfs = Inbox(), Inbox()
            subs = [bridge_reader(robot.session, "map", maps), bridge_reader(robot.session, "tf_static", tfs)]
            got_map, got_tf = maps.wait(1, 5), tfs.wait(1, 5)
            for s in subs:
                s.undeclare()
    assert got_map and decode(OccupancyGrid, got_map[0]).data[1, 3] == 100
    assert got_tf and decode(TFMessage, got_tf[0]).transforms[0].translation_m.x == pytest.approx(-0.032)


def test_bridge_reader_first_gets_the_map_of_a_later_stack(hub):
    port, _ = hub
    with Bus(node_settings(port)) as robot:
        assert robot.wait_for_peers(1, 10)
        maps = Inbox()
        sub = bridge_reader(robot.session, "map", maps)
        time.sleep(0.3)
        with Bus(node_settings(port)) as stack:
            assert stack.wait_for_peers(1, 10)
            stack.publisher("map").publish(_grid())  # once: no republication needed
            got = maps.wait(1, 5)
        sub.undeclare()
    assert got and decode(OccupancyGrid, got[0]).stamp_ns == 5


@pytest.mark.parametrize("stack_first", [False, True], ids=["robot-first", "stack-first"])
def test_stack_gets_the_robots_tf_static_published_before(hub, stack_first):
    port, _ = hub
    payload = encode(_tf_static(-0.064))
    with Bus(node_settings(port)) as robot:
        assert robot.wait_for_peers(1, 10)
        inbox = Inbox()
        if stack_first:
            stack = Bus(node_settings(port)).open()
            assert stack.wait_for_peers(1, 10)
            stack.subscribe("tf_static", inbox)
            time.sleep(0.3)
        pub = bridge_writer(robot.session, "tf_static")
        pub.put(payload)  # the robot_state_publisher's one publication
        time.sleep(0.3)
        if not stack_first:
            stack = Bus(node_settings(port)).open()
            assert stack.wait_for_peers(1, 10)
            stack.subscribe("tf_static", inbox)
        got = inbox.wait(1, 5)
        time.sleep(0.2)
        n = len(inbox.items)
        stack.close()
        pub.undeclare()
    assert got and got[0].transforms[0].translation_m.x == pytest.approx(-0.064)
    assert n == 1  # once, not once per mechanism


def test_plain_get_still_answers(hub):
    port, _ = hub
    with Bus(node_settings(port)) as stack, Bus(node_settings(port)) as late:
        assert stack.wait_for_peers(1, 10) and late.wait_for_peers(1, 10)
        stack.publisher("map").publish(_grid())
        deadline, got = time.monotonic() + 5, None
        while got is None and time.monotonic() < deadline:
            got = late.get("map", timeout_s=0.5)
    assert got is not None and got.data[1, 3] == 100
