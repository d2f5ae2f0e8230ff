"""The fast PoseArray and MarkerArray CDR equal rosbags' serialiser byte for byte, and reject what
rosbags rejects."""

from __future__ import annotations

import numpy as np
import pytest
from corrupt import corrupted
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.bus import fastcdr
from mesa_deploy.bus import messages as M
from mesa_deploy.bus.codec import Distro, get_codec
from mesa_deploy.bus.fastcdr import (
    decode_marker_array,
    decode_pose_array,
    encode_marker_array,
    encode_pose_array,
    marker_layout_supported,
)
from mesa_deploy.errors import CodecError
from mesa_deploy.nav.tracking import TrackedHuman
from mesa_deploy.nodes.detector import markers_record

f64 = st.floats(allow_nan=False, width=64)


@settings(max_examples=150, deadline=None)
@given(
    stamp=st.integers(-(2**31) * 10**9, 2**31 * 10**9 - 1),
    frame=st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=9),
    n=st.integers(0, 5),
    data=st.data(),
)
def test_fast_pose_array_equals_rosbags(stamp, frame, n, data):
    poses = np.array(data.draw(st.lists(f64, min_size=7 * n, max_size=7 * n))).reshape(n, 7)
    codec = get_codec()
    rec = M.PoseArray(stamp, frame, poses)
    slow = codec.encode(M.PoseArray.MSGTYPE, rec.to_ros(codec))
    assert encode_pose_array(stamp, frame, poses) == slow == M.encode(rec)
    s, f, p = decode_pose_array(slow)
    slow_back = M.PoseArray.from_ros(codec.decode(M.PoseArray.MSGTYPE, slow))
    assert (s, f) == (slow_back.stamp_ns, slow_back.frame_id) == (stamp, frame)
    np.testing.assert_array_equal(p, slow_back.poses)
    np.testing.assert_array_equal(p, poses)


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_fast_decoder_rejects_exactly_like_rosbags(data):
    good = M.encode(M.PoseArray(5, "map", np.arange(21.0).reshape(3, 7)))
    kind = data.draw(st.sampled_from(["truncate", "flip", "extend"]))
    if kind == "truncate":
        bad = good[: data.draw(st.integers(0, len(good) - 1))]
    elif kind == "flip":
        b = bytearray(good)
        b[data.draw(st.integers(2, len(b) - 1))] = data.draw(st.integers(0, 255))
        bad = bytes(b)
    else:
        bad = good + data.draw(st.binary(min_size=1, max_size=16))
    codec = get_codec()
    try:
        ref = M.PoseArray.from_ros(codec.decode(M.PoseArray.MSGTYPE, bad))
    except CodecError:
        with pytest.raises(CodecError):
            decode_pose_array(bad)
        return
    s, f, p = decode_pose_array(bad)
    assert (s, f) == (ref.stamp_ns, ref.frame_id)
    np.testing.assert_array_equal(p, ref.poses)


# -- visualization_msgs/msg/MarkerArray --------------------------------------------------------

MARKERS = M.MarkerArray.MSGTYPE
any_text = st.text(st.characters(codec="utf-8"), max_size=14)  # NUL, non-ASCII, every length mod 4
stamp_ns = st.integers(-(2**31) * 10**9, 2**31 * 10**9 - 1)


def marker_st(real, colour):
    vec = st.builds(M.Vec3, real, real, real)
    pose = st.builds(M.Pose, vec, st.builds(M.Quat, real, real, real, real))
    return st.builds(
        M.Marker, any_text, st.integers(-(2**31), 2**31 - 1), st.integers(0, 12), st.integers(0, 3),
        pose, vec, st.tuples(colour, colour, colour, colour), stamp_ns, any_text,
    )  # fmt: skip


def marker_array_st(real, colour):
    markers = st.sampled_from([0, 1, 2, 31]).flatmap(
        lambda n: st.lists(marker_st(real, colour), min_size=n, max_size=n).map(tuple)
    )
    return st.builds(M.MarkerArray, stamp_ns, any_text, markers)


# Byte equality: any float64 (NaN, inf, -0.0) and colours that float32 rounds; round trip: values
# the message holds exactly.
bytes_arrays = marker_array_st(st.floats(), st.one_of(st.floats(width=32), st.floats(-1e38, 1e38)))
exact_arrays = marker_array_st(st.floats(allow_nan=False), st.floats(width=32, allow_nan=False))


def rosbags_bytes(rec, codec):
    return codec.encode(MARKERS, rec.to_ros(codec))


def rosbags_record(payload, codec):
    return M.MarkerArray.from_ros(codec.decode(MARKERS, payload))


@pytest.mark.parametrize("distro", list(Distro))
def test_marker_layout_is_the_typestores(distro):
    assert marker_layout_supported(distro)


@pytest.mark.parametrize("distro", list(Distro))
@settings(max_examples=60, deadline=None)
@given(rec=bytes_arrays)
def test_fast_marker_array_equals_rosbags(distro, rec):
    codec = get_codec(distro)
    fast = encode_marker_array(rec.stamp_ns, rec.frame_id, rec.markers, distro)
    assert fast is not None  # the fast path decided (no silent fallback)
    assert fast == rosbags_bytes(rec, codec) == M.encode(rec, codec)


@pytest.mark.parametrize("distro", list(Distro))
@settings(max_examples=60, deadline=None)
@given(rec=exact_arrays)
def test_fast_marker_array_round_trip(distro, rec):
    codec = get_codec(distro)
    payload = M.encode(rec, codec)
    back = M.MarkerArray.from_cdr(payload, distro)
    assert back is not None
    if not rec.markers:  # the header lives in the markers (documented)
        rec = M.MarkerArray(0, "", ())
    assert back == rec
    assert M.decode(M.MarkerArray, payload, codec) == rec


@pytest.mark.parametrize("distro", list(Distro))
@settings(max_examples=60, deadline=None)
@given(rec=bytes_arrays)
def test_fast_marker_decoder_equals_rosbags_decoder(distro, rec):
    codec = get_codec(distro)
    slow = rosbags_bytes(rec, codec)
    fast = M.MarkerArray.from_cdr(slow, distro)
    assert fast is not None
    assert repr(fast) == repr(rosbags_record(slow, codec))  # repr: NaN-aware, keeps -0.0


def two_markers():
    return M.MarkerArray(12_500_000_000, "map", (
        M.Marker("humans", 4, M.Marker.CYLINDER, pose=M.Pose.from_xy_yaw(1.0, 2.0, 0.0), text="ä"),
        M.Marker("h", 5, M.Marker.ARROW, color_rgba=(1, 0, 0, 1), lifetime_ns=1),
    ))  # fmt: skip


@pytest.mark.parametrize("distro", list(Distro))
def test_truncated_and_extended_marker_arrays_raise_codec_error(distro):
    good = M.encode(two_markers(), get_codec(distro))
    for cut in range(len(good)):
        with pytest.raises(CodecError):  # raised by the fast decoder itself, not by a fallback
            decode_marker_array(good[:cut], distro)
        with pytest.raises(CodecError):
            M.decode(M.MarkerArray, good[:cut], get_codec(distro))
    assert decode_marker_array(good + bytes(3), distro) is not None  # rosbags allows 3 bytes of padding
    with pytest.raises(CodecError, match="size mismatch"):
        decode_marker_array(good + bytes(4), distro)


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_fast_marker_decoder_rejects_exactly_like_rosbags(data):
    codec = get_codec()
    good = M.encode(two_markers())
    bad = corrupted(
        data, good, ("truncate", "flip", "extend"), flips=(1, 3), first_flip_byte=2, extend=(1, 16)
    )
    try:
        ref = rosbags_record(bad, codec)
    except CodecError:
        try:
            got = decode_marker_array(bad, Distro.HUMBLE)
        except CodecError:
            return
        assert got is None  # not decided here: decode() asks rosbags, which raises
        with pytest.raises(CodecError):
            M.decode(M.MarkerArray, bad)
        return
    fast = M.MarkerArray.from_cdr(bad, Distro.HUMBLE)  # None only where a dropped field is set
    assert repr(M.decode(M.MarkerArray, bad)) == repr(ref)
    if fast is not None:
        assert repr(fast) == repr(ref)


DROPPED_FIELDS = [
    "points", "colors", "texture_resource", "texture", "uv_coordinates", "mesh_resource", "mesh_file",
    "mesh_use_embedded_materials", "frame_locked",
]  # fmt: skip


@pytest.mark.parametrize("distro", list(Distro))
@pytest.mark.parametrize("field", DROPPED_FIELDS)
def test_markers_with_fields_the_record_drops_decode_like_rosbags(distro, field):
    codec = get_codec(distro)
    rec = two_markers()
    msg = rec.to_ros(codec)
    t, m = codec.typestore.types, msg.markers[1]
    if field == "points":
        m.points = [t["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=3.0)]
    elif field == "colors":
        m.colors = [t["std_msgs/msg/ColorRGBA"](r=1.0, g=0.0, b=0.0, a=1.0)]
    elif field == "texture_resource":
        m.texture_resource = "package://x.png"
    elif field == "texture":
        m.texture.format = "png"
    elif field == "uv_coordinates":
        m.uv_coordinates = [t["visualization_msgs/msg/UVCoordinate"](u=0.5, v=0.5)]
    elif field == "mesh_resource":
        m.mesh_resource = "package://x.dae"
    elif field == "mesh_file":
        m.mesh_file.filename = "x.dae"
    else:
        setattr(m, field, True)
    payload = codec.encode(MARKERS, msg)
    assert payload != M.encode(rec, codec)
    ref = rosbags_record(payload, codec)
    assert ref == rec  # from_ros drops these fields...
    assert M.decode(M.MarkerArray, payload, codec) == ref  # ...and so does decode(), fast path or not
    if field in ("mesh_use_embedded_materials", "frame_locked"):
        assert M.MarkerArray.from_cdr(payload, distro) == ref  # a bool the record ignores: still fast
    else:
        assert decode_marker_array(payload, distro) is None  # not mis-decoded: handed to rosbags


def test_values_the_fast_encoder_cannot_pack_take_the_rosbags_path(monkeypatch):
    codec = get_codec()
    odd_marker = M.Marker("n", id=3.0, pose=M.Pose(M.Vec3("1.5", 0, 0)), lifetime_ns=2.5e9)
    odd = M.MarkerArray(1, "map", (odd_marker,))
    assert encode_marker_array(odd.stamp_ns, odd.frame_id, odd.markers, Distro.HUMBLE) is None
    assert M.encode(odd) == rosbags_bytes(odd, codec)  # rosbags' int()/float() conversions, as before
    with pytest.raises(CodecError, match="outside ROS time"):
        M.encode(M.MarkerArray(2**31 * 10**9, "map", (M.Marker(),)))
    with pytest.raises(CodecError, match="outside ROS time"):
        M.encode(M.MarkerArray(0, "map", (M.Marker(lifetime_ns=-(2**31) * 10**9 - 1),)))
    with pytest.raises(CodecError):
        M.encode(M.MarkerArray(0, "map", (M.Marker(color_rgba=(1.0, 1.0, 1.0)),)))
    # a distro whose Marker differs from the one fastcdr knows: both directions fall back
    monkeypatch.setattr(fastcdr, "marker_layout_supported", lambda distro: False)
    rec = two_markers()
    assert rec.to_cdr(Distro.HUMBLE) is None and M.MarkerArray.from_cdr(M.encode(rec), Distro.HUMBLE) is None
    assert M.encode(rec) == rosbags_bytes(rec, codec) and M.decode(M.MarkerArray, M.encode(rec)) == rec


def reference_markers_record(stamp_ns, tracks):
    """markers_record as it was written before it was optimised: its output must not change."""
    ms = [M.Marker(ns="humans", id=0, action=M.Marker.DELETEALL)]
    for t in tracks:
        x, y = (float(v) for v in t.position_xy)
        vx, vy = (float(v) for v in t.velocity_xy)
        d = 2 * t.radius_m
        ms.append(
            M.Marker(
                ns="humans",
                id=2 * t.id,
                type=M.Marker.CYLINDER,
                pose=M.Pose.from_xy_yaw(x, y, 0.0),
                scale_m=M.Vec3(d, d, 1.7),
                color_rgba=(0.9, 0.5, 0.2, 0.6),
            )
        )
        ms.append(
            M.Marker(
                ns="humans",
                id=2 * t.id + 1,
                type=M.Marker.ARROW,
                pose=M.Pose.from_xy_yaw(x, y, float(np.arctan2(vy, vx))),
                scale_m=M.Vec3(max(float(np.hypot(vx, vy)), 0.01), 0.05, 0.05),
                color_rgba=(1, 0, 0, 1),
            )
        )
    return M.MarkerArray(stamp_ns=stamp_ns, frame_id="map", markers=tuple(ms))


@pytest.mark.filterwarnings("ignore:overflow encountered in hypot:RuntimeWarning")
@settings(max_examples=150, deadline=None)
@given(
    stamp=stamp_ns,
    rows=st.lists(st.tuples(st.integers(0, 10**6),
                            st.lists(st.floats(allow_nan=False), min_size=4, max_size=4),
                            st.floats(0.0, 2.0)), max_size=16),
)  # fmt: skip
def test_detector_markers_record_output_is_unchanged(stamp, rows):
    tracks = [TrackedHuman(i, np.array(v[:2]), np.array(v[2:]), r) for i, v, r in rows]
    new, ref = markers_record(stamp, tracks), reference_markers_record(stamp, tracks)
    assert repr(new) == repr(ref)  # every value, -0.0 and types included
    assert M.encode(new) == M.encode(ref)


def test_detector_markers_record_is_unchanged_to_the_last_bit_for_many_humans():
    # last-ulp differences (math.hypot or math.atan2 instead of numpy's) show up in ~1 % of these
    rng = np.random.default_rng(7)
    scale = 10.0 ** rng.integers(-6, 3, size=(3000, 1))
    pos, vel = rng.normal(size=(3000, 2)) * 20, rng.normal(size=(3000, 2)) * scale
    vel[:50] = np.array([[0.0, 0.0], [-0.0, 0.0], [0.0, -0.0], [-0.0, -0.0], [-1.0, 0.0]] * 10)
    radii = rng.uniform(0.1, 0.5, 3000).tolist()
    tracks = [TrackedHuman(i, pos[i].copy(), vel[i].copy(), radii[i]) for i in range(3000)]
    new, ref = markers_record(123, tracks), reference_markers_record(123, tracks)
    assert repr(new) == repr(ref)
    assert M.encode(new) == M.encode(ref)
