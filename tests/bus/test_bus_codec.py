"""Codec: every record type round-trips through CDR bytes (Humble and Jazzy); garbage → CodecError."""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest
from corrupt import corrupted
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.bus import messages as M
from mesa_deploy.bus.codec import DOCS_MSG_DIR, MESA_MSG_FILES, Distro, get_codec, strip_msg_comments
from mesa_deploy.bus.topics import topic_table
from mesa_deploy.errors import CodecError, MesaError

f64 = st.floats(allow_nan=False, allow_infinity=False, width=64)
f32 = st.floats(allow_nan=False, allow_infinity=False, width=32)
stamp = st.integers(0, 2**31 * 10**9 - 1)
text = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=12)
vec3 = st.builds(M.Vec3, f64, f64, f64)
quat = st.builds(M.Quat, f64, f64, f64, f64)
pose = st.builds(M.Pose, vec3, quat)


def arr(dtype, shape_n, elem):
    return st.integers(0, 6).flatmap(
        lambda n: st.lists(elem, min_size=n * shape_n, max_size=n * shape_n).map(
            lambda v: np.array(v, dtype=dtype).reshape((n, shape_n) if shape_n > 1 else (n,))
        )
    )


cov = st.lists(f64, min_size=36, max_size=36).map(np.array)
poses = arr(np.float64, 7, f64)
marker = st.builds(
    M.Marker, text, st.integers(-(2**31), 2**31 - 1), st.integers(0, 11), st.integers(0, 3), pose, vec3,
    st.tuples(f32, f32, f32, f32), stamp, text,
)  # fmt: skip
status = st.builds(
    M.DiagnosticStatus,
    st.integers(0, 3),
    text,
    text,
    text,
    st.lists(st.tuples(text, text), max_size=3).map(tuple),
)


@st.composite
def humans(draw):
    n = draw(st.integers(0, 6))
    return M.TrackedHumans(
        draw(stamp), draw(text), np.array(draw(st.lists(st.integers(0, 2**32 - 1), min_size=n, max_size=n)), np.uint32),
        np.array(draw(st.lists(f64, min_size=2 * n, max_size=2 * n))).reshape(n, 2),
        np.array(draw(st.lists(f64, min_size=2 * n, max_size=2 * n))).reshape(n, 2),
        np.array(draw(st.lists(f64, min_size=n, max_size=n))),
    )  # fmt: skip


@st.composite
def grid(draw):
    h, w = draw(st.integers(0, 5)), draw(st.integers(0, 5))
    data = np.array(draw(st.lists(st.integers(-128, 127), min_size=h * w, max_size=h * w)), np.int8).reshape(
        h, w
    )
    return M.OccupancyGrid(draw(stamp), draw(text), draw(f32), draw(pose), data, draw(stamp))


STRATEGIES = {
    M.Clock: st.builds(M.Clock, stamp),
    M.CmdVel: st.builds(M.CmdVel, f64, f64, stamp, text),
    M.LaserScan: st.builds(M.LaserScan, stamp, text, f32, f32, f32, f32, f32, f32, f32,
                           arr(np.float32, 1, f32), arr(np.float32, 1, f32)),
    M.Odometry: st.builds(M.Odometry, stamp, text, text, pose, vec3, vec3, cov, cov),
    M.TFMessage: st.builds(M.TFMessage, st.lists(st.builds(M.TransformStamped, stamp, text, text, vec3, quat),
                                                 max_size=3).map(tuple)),
    M.OccupancyGrid: grid(),
    M.PoseWithCovarianceStamped: st.builds(M.PoseWithCovarianceStamped, stamp, text, pose, cov),
    M.PoseStamped: st.builds(M.PoseStamped, stamp, text, pose),
    M.PoseArray: st.builds(M.PoseArray, stamp, text, poses),
    M.Path: st.builds(M.Path, stamp, text, poses),
    M.PointStamped: st.builds(M.PointStamped, stamp, text, vec3),
    M.TrackedHumans: humans(),
    M.MarkerArray: st.builds(M.MarkerArray, stamp, text, st.lists(marker, max_size=3).map(tuple)),
    M.DiagnosticArray: st.builds(M.DiagnosticArray, stamp, st.lists(status, max_size=3).map(tuple)),
}  # fmt: skip


def fields_equal(a, b) -> bool:
    """Field-wise equality; numpy arrays compared exactly (dtype and shape included)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    if dataclasses.is_dataclass(a):
        return all(fields_equal(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, tuple):
        return len(a) == len(b) and all(fields_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def test_every_record_type_has_a_strategy_and_a_topic():
    assert set(STRATEGIES) == set(M.RECORD_TYPES)
    used = {t.record for t in topic_table().values()}
    assert used == set(M.RECORD_TYPES)


@pytest.mark.parametrize("distro", list(Distro))
@pytest.mark.parametrize("cls", M.RECORD_TYPES, ids=lambda c: c.__name__)
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_round_trip(cls, distro, data):
    rec = data.draw(STRATEGIES[cls])
    codec = get_codec(distro)
    payload = M.encode(rec, codec)
    assert payload[:4] == b"\x00\x01\x00\x00"  # CDR little endian, no options
    back = M.decode(cls, payload, codec)
    if cls is M.CmdVel and distro is Distro.HUMBLE:  # Twist carries no header
        rec = dataclasses.replace(rec, stamp_ns=0, frame_id="")
    if cls is M.MarkerArray and not rec.markers:  # the header lives in the markers (documented)
        rec = dataclasses.replace(rec, stamp_ns=0, frame_id="")
    assert fields_equal(back, rec), (rec, back)
    assert M.encode(back, codec) == M.encode(rec, codec)


@pytest.mark.parametrize("distro", list(Distro))
def test_warming_round_trips_a_zero_message_of_every_topic_type(distro):
    """Bus publishers and subscriptions warm their type (Codec.warm) at start-up: it must work for every
    topic of the table under both distros, and warming twice does nothing more."""
    from mesa_deploy.bus.codec import Codec

    codec = Codec(distro)  # a fresh codec: nothing warmed yet
    types = {M.msgtype_of(t.record, codec) for t in topic_table().values()}
    for msgtype in sorted(types):
        codec.warm(msgtype)
        codec.warm(msgtype)
    assert codec._warm == types
    with pytest.raises(CodecError, match="unknown message type"):
        codec.warm("nope_msgs/msg/Nothing")


def test_laser_scan_bytes_are_what_rosbags_writes_closed_form():
    scan = M.LaserScan(stamp_ns=3_500_000_000, frame_id="base_scan", angle_increment_rad=0.5,
                       ranges_m=np.array([1.0, 2.0], np.float32))  # fmt: skip
    payload = M.encode(scan)
    # header: sec=3, nanosec=5e8, frame_id "base_scan" (len 10 incl. NUL)
    assert payload[4:12] == struct.pack("<iI", 3, 500_000_000)
    assert payload[12:16] == struct.pack("<I", 10) and payload[16:26] == b"base_scan\x00"
    assert payload.endswith(struct.pack("<I2f", 2, 1.0, 2.0) + struct.pack("<I", 0))


def test_cmd_vel_type_depends_on_distro():
    humble = M.encode_cmd_vel(0.2, -1.5, 7, "humble")
    jazzy = M.encode_cmd_vel(0.2, -1.5, 7, "jazzy")
    assert len(humble) == 4 + 48  # Twist: 6 float64
    assert get_codec("humble").decode("geometry_msgs/msg/Twist", humble).angular.z == -1.5
    stamped = get_codec("jazzy").decode("geometry_msgs/msg/TwistStamped", jazzy)
    assert (stamped.header.stamp.nanosec, stamped.header.frame_id, stamped.twist.linear.x) == (
        7,
        "base_footprint",
        0.2,
    )
    assert M.decode_cmd_vel(jazzy, "jazzy") == M.CmdVel(0.2, -1.5, 7, "base_footprint")
    assert topic_table("jazzy")["cmd_vel"].msgtype == "geometry_msgs/msg/TwistStamped"
    assert topic_table("humble")["cmd_vel"].msgtype == "geometry_msgs/msg/Twist"
    with pytest.raises(CodecError):  # a Twist is too short to be a TwistStamped
        M.decode_cmd_vel(humble, "jazzy")


def test_docs_msg_files_match_the_registered_definitions():
    codec = get_codec()
    for msgtype, fname in MESA_MSG_FILES.items():
        doc = strip_msg_comments((DOCS_MSG_DIR / fname).read_text())
        assert doc == strip_msg_comments(codec.msgdef(msgtype).split("=" * 80)[0]), msgtype


def test_yaw_helpers_closed_form():
    p = M.Pose.from_xy_yaw(1.0, 2.0, 0.75)
    assert p.yaw_rad == pytest.approx(0.75)
    assert p.orientation.z == pytest.approx(math.sin(0.375)) and p.orientation.w == pytest.approx(
        math.cos(0.375)
    )
    assert M.Quat.from_yaw(-3.0).yaw_rad == pytest.approx(-3.0)


@pytest.mark.parametrize(
    "rec, match",
    [
        (M.TrackedHumans(ids=[1, 2], positions_m=[[0, 0]], velocities_mps=[[0, 0], [0, 0]], radii_m=[1, 1]),
         r"positions_m: expected shape \(2, 2\), got \(1, 2\)"),
        (M.Odometry(pose_covariance=np.zeros(35)), r"pose_covariance: expected shape \(36\)"),
        (M.PoseArray(poses=np.zeros((3, 6))), r"PoseArray.poses: expected shape \(N, 7\), got \(3, 6\)"),
        (M.OccupancyGrid(data=np.zeros(5)), r"OccupancyGrid.data: expected shape \(N, N\), got \(5,\)"),
        (M.Clock(stamp_ns=2**31 * 10**9), r"outside ROS time"),
        (M.Clock(stamp_ns=-(2**31) * 10**9 - 1), r"outside ROS time"),
    ],
)  # fmt: skip
def test_bad_records_raise_codec_error_naming_the_field(rec, match):
    with pytest.raises(CodecError, match=match):
        M.encode(rec)


def test_not_a_record_and_unknown_type():
    with pytest.raises(CodecError, match="not a bus message record"):
        M.encode(object())
    with pytest.raises(CodecError, match="unknown message type"):
        get_codec().decode("nope_msgs/msg/Nope", b"\x00\x01\x00\x00")
    with pytest.raises(CodecError, match="no bus record"):
        M.record_class("std_msgs/msg/String")
    assert issubclass(CodecError, MesaError)


def test_occupancy_grid_with_inconsistent_size_is_rejected():
    codec = get_codec()
    msg = M.OccupancyGrid(data=np.zeros((2, 3), np.int8)).to_ros(codec)
    msg.info.width = 4
    with pytest.raises(CodecError, match=r"6 cells but width\*height = 4\*2 = 8"):
        M.decode(M.OccupancyGrid, codec.encode(M.OccupancyGrid.MSGTYPE, msg))


VALID = {cls: M.encode(cls()) for cls in M.RECORD_TYPES}
VALID[M.LaserScan] = M.encode(M.LaserScan(frame_id="base_scan", ranges_m=np.ones(360, np.float32)))
VALID[M.TrackedHumans] = M.encode(M.TrackedHumans(ids=[1, 2], positions_m=np.ones((2, 2)),
                                                  velocities_mps=np.ones((2, 2)), radii_m=[0.3, 0.4]))  # fmt: skip
VALID[M.MarkerArray] = M.encode(M.MarkerArray(markers=(M.Marker(ns="h", text="x"),)))


@pytest.mark.parametrize("cls", M.RECORD_TYPES, ids=lambda c: c.__name__)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_malformed_payloads_raise_only_codec_error(cls, data):
    good = VALID[cls]
    bad = corrupted(data, good, ("random", "truncate", "flip", "extend"))
    try:
        M.decode(cls, bad)  # a corrupted payload may still be a valid message...
    except CodecError:
        pass  # ...or be rejected, but only ever with CodecError


def test_truncations_and_extensions_are_always_rejected():
    for cls, good in VALID.items():
        for cut in range(len(good)):
            with pytest.raises(CodecError):
                M.decode(cls, good[:cut])
        with pytest.raises(CodecError, match="size mismatch|poses need"):
            M.decode(cls, good + bytes(8))
