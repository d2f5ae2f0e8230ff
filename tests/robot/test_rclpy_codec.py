"""Our CDR against ROS 2 Jazzy's own (rclpy.serialization over the FastDDS type support), every message
type the stack sends or receives, both ways:

* rclpy's ``deserialize_message`` of our bytes is the message we meant (field by field);
* our decoder reads rclpy's ``serialize_message`` bytes back to the same record;
* the two byte strings have the same length and differ only in alignment padding (FastCDR leaves
  padding bytes uninitialised; we write zeros).

Not covered here: ``tf2_msgs/msg/TFMessage`` (no tf2_msgs wheel for Jazzy on the package registry)
and ``mesa_msgs/msg/TrackedHumans`` (our own type, no ROS package). Humble is checked against rosbags'
stock Humble store in tests/bus; its cmd_vel type (Twist, the same definition in Jazzy) here too.
"""

from __future__ import annotations

import pytest
from cdr_layout import as_typed, padding_positions, plain, rclpy_class
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_bus_codec import STRATEGIES, fields_equal

from mesa_deploy.bus import messages as M
from mesa_deploy.bus.codec import Distro, get_codec

NO_WHEEL = {M.TFMessage: "tf2_msgs has no Jazzy wheel", M.TrackedHumans: "our own mesa_msgs type"}
CHECKED = [c for c in M.RECORD_TYPES if c not in NO_WHEEL]
CODEC = get_codec(Distro.JAZZY)


def _check(rec, codec=CODEC) -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    cls = type(rec)
    msgtype = M.msgtype_of(cls, codec)
    ours = M.encode(rec, codec)
    theirs_cls = rclpy_class(msgtype)
    msg = deserialize_message(ours, theirs_cls)
    assert plain(msg) == as_typed(rec.to_ros(codec), theirs_cls), msgtype
    theirs = serialize_message(msg)
    back = M.decode(cls, theirs, codec)
    expected = M.decode(cls, ours, codec)  # the record as it travels (float32 fields rounded; tests/bus)
    assert fields_equal(back, expected), (rec, back)
    assert len(theirs) == len(ours), msgtype
    diff = {i for i, (a, b) in enumerate(zip(ours, theirs)) if a != b}
    assert diff <= padding_positions(msg), (msgtype, sorted(diff - padding_positions(msg)))
    assert all(ours[i] == 0 for i in padding_positions(msg))  # ours: zeros in the padding


def test_every_type_is_checked_or_named(rclpy_env):
    assert set(CHECKED) | set(NO_WHEEL) == set(M.RECORD_TYPES)
    assert M.msgtype_of(M.CmdVel, CODEC) == "geometry_msgs/msg/TwistStamped"


def test_laser_scan_as_a_tb3_driver_writes_it(rclpy_env):
    import numpy as np

    rec = M.LaserScan(1_700_000_000_123_456_789, "base_scan", 0.0, 6.2657, 0.0174533, 0.0, 0.2, 0.12, 3.5,
                      np.linspace(0.2, 3.4, 360, dtype=np.float32), np.full(360, 100.0, np.float32))  # fmt: skip
    _check(rec)
    # header: stamp 8 bytes at 4..11, frame_id length at 12..15, "base_scan\0" 16..25 → 26, 27 pad to 28
    from rclpy.serialization import deserialize_message

    msg = deserialize_message(M.encode(rec, CODEC), rclpy_class("sensor_msgs/msg/LaserScan"))
    assert padding_positions(msg) == {26, 27}


@pytest.mark.parametrize("cls", CHECKED, ids=lambda c: c.__name__)
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_our_bytes_and_rclpys_agree(rclpy_env, cls, data):
    _check(data.draw(STRATEGIES[cls]))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_humble_twist_cmd_vel_against_rclpy(rclpy_env, data):
    """Humble's cmd_vel is geometry_msgs/Twist, whose definition Jazzy shares: checked against rclpy too."""
    codec = get_codec(Distro.HUMBLE)
    assert M.msgtype_of(M.CmdVel, codec) == "geometry_msgs/msg/Twist"
    _check(data.draw(STRATEGIES[M.CmdVel]), codec)
