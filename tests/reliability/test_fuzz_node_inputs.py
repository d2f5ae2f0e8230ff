"""Malformed payloads delivered to real node subscriptions: dropped and counted, the node keeps running.

No processes and no network: a :class:`FakeSession` stands in for the zenoh session under a real
:class:`~mesa_deploy.bus.Bus` and :class:`~mesa_deploy.nodes.runtime.NodeContext`, and each node's own
``setup`` (localization, detector, planner, policy) declares its subscriptions on it. The fake session
hands every payload to the handler exactly as zenoh's thread would (``sample.payload.to_bytes()``), so
what is exercised is the production path: ``Bus.subscribe``'s decode → ``NodeContext.subscribe``'s
lock and error accounting → the node's callback. One test uses a real zenoh session in-process.
"""

from __future__ import annotations

import argparse
import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mesa_deploy.bus import Bus, ZenohSettings
from mesa_deploy.bus import messages as M
from mesa_deploy.bus.topics import key_for
from mesa_deploy.nav.map_file import load_map
from mesa_deploy.nodes import detector, localization, planner, policy
from mesa_deploy.nodes.convert import grid_record
from mesa_deploy.nodes.runtime import NodeContext, base_parser


class _Bytes:
    def __init__(self, b: bytes) -> None:
        self._b = b

    def to_bytes(self) -> bytes:
        return self._b


class _Sample:
    def __init__(self, key: str, payload: bytes) -> None:
        self.key_expr, self.payload, self.encoding = key, _Bytes(payload), "application/cdr"


class _Reply:
    def __init__(self, payload: bytes) -> None:
        self.ok = _Sample("map", payload)


class _Handle:
    def undeclare(self) -> None:
        pass


class _Pub(_Handle):
    def __init__(self, session: FakeSession, key: str) -> None:
        self.session, self.key = session, key

    def put(self, payload: bytes, attachment: bytes | None = None) -> None:
        self.session.published.append((self.key, bytes(payload)))


class FakeSession:
    """The parts of ``zenoh.Session`` that Bus uses; ``deliver`` plays zenoh's receive thread."""

    def __init__(self, latched: dict[str, bytes] | None = None) -> None:
        self.subs: dict[str, list[Callable[[Any], None]]] = {}
        self.published: list[tuple[str, bytes]] = []
        self.latched = latched or {}

    def declare_subscriber(self, key: str, cb: Callable[[Any], None]) -> _Handle:
        self.subs.setdefault(key, []).append(cb)
        return _Handle()

    def declare_publisher(self, key: str, **_: Any) -> _Pub:
        return _Pub(self, key)

    def declare_queryable(self, key: str, _cb: Any) -> _Handle:
        return _Handle()

    def get(self, key: str, handler: Any = None, timeout: float | None = None) -> list[_Reply]:
        replies = [_Reply(self.latched[key])] if key in self.latched else []
        if handler is not None:
            for r in replies:
                handler(r)
            return []
        return replies

    def close(self) -> None:
        pass

    def deliver(self, key: str, payload: bytes) -> None:
        for cb in self.subs.get(key, []):
            cb(_Sample(key, payload))


def corridor_map_payload() -> bytes:
    return M.encode(grid_record(load_map(Path(__file__).resolve().parents[2] / "maps" / "corridor.yaml")))


MAP = corridor_map_payload()


def node_context(module: Any, name: str, argv: list[str]) -> tuple[NodeContext, FakeSession]:
    parser = base_parser(name, name)
    module.add_arguments(parser)
    args: argparse.Namespace = parser.parse_args(["--lockstep", *argv])
    bus = Bus(ZenohSettings())
    session = FakeSession({"map": MAP})
    bus._session = session  # the one seam: everything above the session is production code
    ctx = NodeContext(name, args, bus)
    module.setup(ctx)
    return ctx, session


NODES = {
    "localization": (
        localization,
        ["--initial-pose", "3.0", "0.0", "0.0", "--min-particles", "100", "--max-particles", "200"],
    ),
    "detector": (detector, []),
    "planner": (planner, []),
    "policy": (policy, ["--checkpoint", "straight-line"]),
}


def malformed(good: bytes) -> list[bytes]:
    """Truncations, huge lengths at every 4-aligned offset, garbage, a bad header: 2·len + 4 payloads."""
    out = [good[:cut] for cut in range(len(good))]
    for off in range(4, len(good) - 3, 4):
        b = bytearray(good)
        b[off : off + 4] = struct.pack("<I", 2**31)
        out.append(bytes(b))
    out += [b"", b"\xff" * 64, b"\x00\x02\x00\x00" + good[4:], bytes(range(256))]
    return out


def good_payload(topic: str) -> bytes:
    stamp = 5_000_000_000
    samples = {
        "scan": M.LaserScan(stamp_ns=stamp, angle_min_rad=0.0, angle_max_rad=359 * 2 * np.pi / 360,
                            angle_increment_rad=2 * np.pi / 360, range_min_m=0.12, range_max_m=3.5,
                            ranges_m=np.full(360, 1.0, np.float32)),
        "odom": M.Odometry(stamp_ns=stamp, pose=M.Pose.from_xy_yaw(3.0, 0.0, 0.0)),
        "amcl_pose": M.PoseWithCovarianceStamped(stamp_ns=stamp, pose=M.Pose.from_xy_yaw(3.0, 0.0, 0.0)),
        "initialpose": M.PoseWithCovarianceStamped(stamp_ns=stamp, pose=M.Pose.from_xy_yaw(3.0, 0.0, 0.0),
                                                   covariance=np.eye(6).ravel() * 0.01),
        "humans": M.TrackedHumans(stamp_ns=stamp, ids=[1], positions_m=[[5.0, 0.5]], velocities_mps=[[0.0, 0.0]],
                                  radii_m=[0.3]),
        "subgoal": M.PointStamped(stamp_ns=stamp, point_m=M.Vec3(5.0, 0.0, 0.0)),
        "goal_pose": M.PoseStamped(stamp_ns=stamp, pose=M.Pose.from_xy_yaw(11.0, 0.0, 0.0)),
        "diagnostics": M.DiagnosticArray(stamp, (M.DiagnosticStatus(0, "sim/episode", "start", "mesa-deploy",
                                                                    (("episode", "0"),)),)),
        "map": None,
    }  # fmt: skip
    rec = samples[topic]
    return MAP if rec is None else M.encode(rec)


@pytest.mark.parametrize("node", sorted(NODES))
def test_malformed_payloads_on_every_subscription_are_dropped_and_counted(node):
    module, argv = NODES[node]
    ctx, session = node_context(module, node, argv)
    subs = {s.topic.name: s for s in ctx.bus._subscriptions if s.topic is not None}
    assert subs, f"{node} subscribed to nothing"
    total = 0
    for topic, sub in sorted(subs.items()):
        good = good_payload(topic)
        bad = malformed(good)
        before_cb = ctx.callback_errors
        for payload in bad:
            session.deliver(sub.key, payload)  # must not raise on "zenoh's thread"
        rejected = sub.dropped
        # every payload was either dropped as undecodable or decoded and handled without an error
        assert rejected + sub.received == len(bad), (topic, rejected, sub.received)
        assert rejected >= len(good), (
            f"{node}/{topic}: {rejected} dropped of {len(bad)}"
        )  # all truncations at least
        assert sub.last_error.startswith("cannot decode") or sub.last_error.startswith("geometry_msgs")
        assert ctx.callback_errors == before_cb, f"{node}/{topic}: {ctx.health.message}"
        total += len(bad)
        session.deliver(sub.key, good)  # the subscription still works afterwards
        assert sub.received >= 1 + (len(bad) - rejected)
    assert not ctx.stop.is_set()  # the node was not asked to stop
    ctx.publish_diagnostics(0)  # and still reports its health
    diag = M.decode(M.DiagnosticArray, session.published[-1][1])
    assert diag.statuses[0].name == node and int(dict(diag.statuses[0].values)["callback_errors"]) == 0
    assert total > 500


def test_a_failing_callback_is_counted_and_the_next_sample_still_handled():
    ctx, session = node_context(planner, "planner", [])
    seen = []

    def cb(rec: M.Clock) -> None:
        seen.append(rec.stamp_ns)
        if rec.stamp_ns == 2:
            raise ValueError("boom")

    sub = ctx.subscribe("clock", cb)
    for s in (1, 2, 3):
        session.deliver(sub.key, M.encode(M.Clock(s)))
    assert seen == [1, 2, 3] and sub.callback_errors == 1 and ctx.callback_errors == 1
    assert "ValueError: boom" in sub.last_error and "boom" in ctx.health.message


def test_dropped_payloads_appear_in_the_diagnostics():
    ctx, session = node_context(planner, "planner", [])
    sub = next(s for s in ctx.bus._subscriptions if s.topic is not None and s.topic.name == "amcl_pose")
    session.deliver(sub.key, b"\x00\x01\x00\x00garbage")
    ctx.publish_diagnostics(0)
    values = dict(M.decode(M.DiagnosticArray, session.published[-1][1]).statuses[0].values)
    assert any("dropped" in k and v == "1" for k, v in values.items()), values


def test_real_zenoh_session_drops_garbage_and_delivers_the_next_good_sample():
    """The same path through a real (loopback, in-process) zenoh session."""
    with Bus(ZenohSettings()) as bus:
        got: list[int] = []
        sub = bus.subscribe("clock", lambda c: got.append(c.stamp_ns))
        pub = bus.session.declare_publisher(key_for("clock"))
        for payload in (b"", b"\x00\x01\x00\x00\x01", b"\xff" * 12, M.encode(M.Clock(42))):
            pub.put(payload)
        deadline = time.monotonic() + 5.0
        while not got and time.monotonic() < deadline:
            time.sleep(0.01)
        assert got == [42] and sub.dropped == 3 and sub.callback_errors == 0
