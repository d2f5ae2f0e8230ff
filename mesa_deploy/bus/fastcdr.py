"""Fast CDR for the two bus messages whose rosbags (de)serialisation is too slow for their rate.

``geometry_msgs/msg/PoseArray`` (particle clouds of thousands of poses) is vectorised with numpy;
``visualization_msgs/msg/MarkerArray`` (humans/markers, 31 markers at 10 Hz) is packed with one
precompiled :class:`struct.Struct` per marker (see the MarkerArray section below). Both write OMG
CDR 1.0, little endian; alignment is relative to the byte after the 4-byte encapsulation header.

PoseArray: rosbags builds one Python object per pose (~12 µs each), so a 2000-particle cloud costs
~25 ms each way. The layout is simple enough to write with numpy:

    int32 sec | uint32 nanosec | uint32 len(frame_id)+1 | frame_id bytes + NUL | pad to 4 |
    uint32 N | pad to 8 (only if N > 0) | N × 7 float64 [x y z qx qy qz qw]

tests/bus/test_bus_fastcdr.py checks byte equality with rosbags' serialiser for random inputs (for
MarkerArray under both distros).
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import CodecError
from .codec import Distro, get_codec, parse_distro
from .geometry import NS_PER_S, Pose, Quat, Vec3, as_array

HEADER = b"\x00\x01\x00\x00"  # CDR little endian


def _pad(pos: int, align: int) -> int:
    return (-pos) % align


def encode_pose_array(stamp_ns: int, frame_id: str, poses: np.ndarray) -> bytes:
    """PoseArray CDR payload (with header) from ``(N, 7)`` poses."""
    arr = as_array(poses, np.dtype("<f8"), (-1, 7), "PoseArray.poses")
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    if not -(2**31) <= sec < 2**31:
        raise CodecError(f"stamp_ns={stamp_ns} is outside ROS time (int32 seconds)")
    frame = frame_id.encode("utf-8") + b"\x00"
    body = bytearray(struct.pack("<iII", sec, nanosec, len(frame)))
    body += frame
    body += bytes(_pad(len(body), 4))
    body += struct.pack("<I", arr.shape[0])
    if arr.shape[0]:
        body += bytes(_pad(len(body), 8))
        body += arr.tobytes()
    return HEADER + bytes(body)


def decode_pose_array(payload: bytes) -> tuple[int, str, np.ndarray]:
    """Inverse of :func:`encode_pose_array` → ``(stamp_ns, frame_id, poses (N, 7))``.

    Raises:
        CodecError: truncated, oversized or otherwise malformed payload.
    """
    if payload[:2] != HEADER[:2] or len(payload) < 4:
        raise CodecError("geometry_msgs/msg/PoseArray: fast path needs a little-endian CDR payload")
    body = memoryview(payload)[4:]
    try:
        sec, nanosec, slen = struct.unpack_from("<iII", body, 0)
        pos = 12
        if slen == 0 or pos + slen > len(body):
            raise CodecError(f"frame_id length {slen} does not fit the {len(body)}-byte body")
        raw = bytes(body[pos : pos + slen])
        if raw[-1] != 0:
            raise CodecError("frame_id is not NUL-terminated")
        frame_id = raw[:-1].decode("utf-8")
        pos += slen
        pos += _pad(pos, 4)
        (n,) = struct.unpack_from("<I", body, pos)
        pos += 4
        if n:
            pos += _pad(pos, 8)
        end = pos + 56 * n
        if end > len(body) or len(body) - end > 3:
            raise CodecError(f"{n} poses need {end} body bytes, payload has {len(body)}")
        poses = np.frombuffer(body, dtype="<f8", count=7 * n, offset=pos).reshape(n, 7).astype(np.float64)
    except CodecError as exc:
        raise CodecError(f"cannot decode geometry_msgs/msg/PoseArray: {exc}") from None
    except (struct.error, UnicodeDecodeError, ValueError) as exc:
        raise CodecError(f"cannot decode geometry_msgs/msg/PoseArray ({len(payload)} bytes): {exc}") from exc
    return sec * NS_PER_S + nanosec, frame_id, poses


# -- visualization_msgs/msg/MarkerArray ---------------------------------------------------------
#
# rosbags spends 20-25 µs per Marker (one Python object per nested field, on both sides), ~0.7 ms
# each way for the detector's 31 markers. A :class:`~mesa_deploy.bus.messages_misc.Marker` record carries only
# header, ns, id, type, action, pose, scale, color, lifetime and text; every other field is sent at
# its zero value, so one marker is (``s4`` = uint32 length incl. NUL, bytes, NUL, pad to 4):
#
#     header: int32 sec | uint32 nanosec | frame_id s4
#     ns s4 | int32 id, type, action | pad to 8 | pose 7 × float64 | scale 3 × float64 |
#     color 4 × float32 | lifetime int32 sec, uint32 nanosec | bool frame_locked (0) | pad to 4 |
#     _MARKER_MID (points, colors, texture_resource, texture, uv_coordinates: all empty) |
#     text s4 | _MARKER_TAIL (mesh_resource, mesh_file empty; mesh_use_embedded_materials 0)
#
# and the array is ``uint32 N`` followed by N markers, each starting on a 4-byte boundary. Only the
# pad before the pose depends on where the marker starts; everything else is fixed by the three
# string lengths, hence one Struct per (header length, ns length, pose pad, text length).
#
# The layout is the rosbags typestore's, checked per distro (marker_layout_supported): Humble and
# Jazzy share it (Jazzy only adds the constant ARROW_STRIP = 12); a distro whose definition differs
# gets None from both functions below, and the caller takes the rosbags path.

MARKER_ARRAY_TYPE = "visualization_msgs/msg/MarkerArray"

# The field lines (constants dropped) of the typestore's msgdef of MarkerArray this code was written
# for; the ``====`` / ``MSG:`` separators are dropped too.
MARKER_WIRE_DEF = """\
visualization_msgs/Marker[] markers
std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked
geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors
string texture_resource
sensor_msgs/CompressedImage texture
visualization_msgs/UVCoordinate[] uv_coordinates
string text
string mesh_resource
visualization_msgs/MeshFile mesh_file
bool mesh_use_embedded_materials
builtin_interfaces/Time stamp
string frame_id
int32 sec
uint32 nanosec
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
float64 x
float64 y
float64 z
float64 x
float64 y
float64 z
float64 w
float64 x
float64 y
float64 z
float32 r
float32 g
float32 b
float32 a
int32 sec
uint32 nanosec
std_msgs/Header header
string format
uint8[] data
float32 u
float32 v
string filename
uint8[] data
"""

_EMPTY_STRING = struct.pack("<I4x", 1)  # "" as s4: length 1, NUL, 3 pad bytes
_MARKER_MID = (
    struct.pack("<II", 0, 0)  # points[], colors[]
    + _EMPTY_STRING  # texture_resource
    + struct.pack("<iI", 0, 0) + _EMPTY_STRING  # texture.header (stamp, frame_id)
    + _EMPTY_STRING + struct.pack("<I", 0)  # texture.format, texture.data[]
    + struct.pack("<I", 0)  # uv_coordinates[]
)  # fmt: skip
# mesh_resource, mesh_file.filename, mesh_file.data[], mesh_use_embedded_materials (the last byte,
# which the decoder does not check: the record drops it, as from_ros does).
_MARKER_TAIL = _EMPTY_STRING + _EMPTY_STRING + struct.pack("<I", 0) + b"\x00"
_MARKER_TAIL_CHECKED = _MARKER_TAIL[:-1]

_U32 = struct.Struct("<I")
_TIME_AND_LEN = struct.Struct("<iII")  # Time (sec, nanosec) + the length of the string after it
# id, type, action | pose pad (index: 0 or 4 bytes) | pose, scale, color, lifetime | frame_locked
_MARKER_FIXED = {pad: struct.Struct(f"<3i{pad}x10d4fiIB") for pad in (0, 4)}

# Encoding Structs by (header bytes, ns s4 bytes, pose pad, text s4 bytes); bounded so that a
# publisher of ever-new strings cannot grow it without limit.
_MARKER_STRUCTS: dict[tuple[int, int, int, int], struct.Struct] = {}
_MARKER_STRUCTS_MAX = 512


def _s4(nbytes: int) -> int:
    """Bytes taken by a string's characters + NUL + padding to 4 (its length word not included)."""
    return (nbytes + 4) & ~3


@functools.cache
def _layout_supported(distro: Distro) -> bool:
    text = get_codec(distro).msgdef(MARKER_ARRAY_TYPE)
    lines = (line.strip() for line in text.splitlines())
    fields = [ln for ln in lines if ln and "=" not in ln and not ln.startswith("MSG:")]
    return "\n".join(fields) + "\n" == MARKER_WIRE_DEF


def marker_layout_supported(distro: str | Distro) -> bool:
    """Whether ``distro``'s Marker definition (from its rosbags typestore) is the one written here."""
    return _layout_supported(parse_distro(distro))


def _marker_struct(head_len: int, ns_len: int, pose_pad: int, text_len: int) -> struct.Struct:
    key = (head_len, ns_len, pose_pad, text_len)
    st = _MARKER_STRUCTS.get(key)
    if st is None:
        if len(_MARKER_STRUCTS) >= _MARKER_STRUCTS_MAX:
            _MARKER_STRUCTS.clear()
        # header | ns length, ns | id type action | pad | 10 float64, 4 float32, lifetime | frame_locked
        # + pad | MID | text length, text | TAIL + pad to 4 (the next marker's; cut after the last)
        mid, tail = len(_MARKER_MID), len(_MARKER_TAIL) + 3
        st = struct.Struct(f"<{head_len}sI{ns_len}s3i{pose_pad}x10d4fiI4x{mid}sI{text_len}s{tail}s")
        _MARKER_STRUCTS[key] = st
    return st


def encode_marker_array(
    stamp_ns: int, frame_id: str, markers: Sequence[Any], distro: str | Distro
) -> bytes | None:
    """MarkerArray CDR payload (with header), byte for byte what rosbags writes for
    ``MarkerArray(stamp_ns, frame_id, markers).to_ros(codec)``.

    ``markers`` are :class:`~mesa_deploy.bus.messages_misc.Marker` records (anything with their
    attributes). Returns None where this function does not decide: ``distro``'s layout is not the
    one above, or a value struct cannot pack as given (a float id, a str coordinate, a stamp outside
    int32 seconds, a 3-tuple colour, ...). The rosbags path then converts it exactly as before, or
    raises the CodecError it always raised.
    """
    if not marker_layout_supported(distro):
        return None
    try:
        markers = tuple(markers)
        if not markers:  # the array's stamp and frame live in the markers: nothing else is sent
            return HEADER + _U32.pack(0)
        sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
        if not -(2**31) <= sec < 2**31:
            return None
        frame = frame_id.encode("utf-8")
        head_len = 12 + _s4(len(frame))
        head = _TIME_AND_LEN.pack(sec, nanosec, len(frame) + 1) + frame  # Struct pads with NULs
        parts = [HEADER, _U32.pack(len(markers))]
        pos = 4  # body offset of the current marker (always a multiple of 4)
        structs = _MARKER_STRUCTS
        mid, tail = _MARKER_MID, _MARKER_TAIL
        for m in markers:
            ns = m.ns.encode("utf-8")
            text = m.text.encode("utf-8")
            ns_len, text_len = _s4(len(ns)), _s4(len(text))
            pose_pad = (pos + head_len + 4 + ns_len + 12) & 4  # 0 or 4: pose on an 8-byte boundary
            st = structs.get((head_len, ns_len, pose_pad, text_len)) or _marker_struct(
                head_len, ns_len, pose_pad, text_len
            )
            pose, scale = m.pose, m.scale_m
            p, q = pose.position_m, pose.orientation
            life_sec, life_ns = divmod(m.lifetime_ns, NS_PER_S)
            parts.append(st.pack(
                head, len(ns) + 1, ns, m.id, m.type, m.action, p.x, p.y, p.z, q.x, q.y, q.z, q.w,
                scale.x, scale.y, scale.z, *m.color_rgba, life_sec, life_ns, mid, len(text) + 1, text, tail,
            ))  # fmt: skip
            pos += st.size
    except (struct.error, TypeError, ValueError, OverflowError, AttributeError):
        return None
    return b"".join(parts)[:-3]  # no pad after the last marker


def _str_at(body: bytes, pos: int, size: int, what: str) -> bytes:
    """The characters of the CDR string at ``pos`` whose length word says ``size``; checked as rosbags
    checks it (at least the NUL, inside the body, NUL-terminated)."""
    if size == 0 or pos + size > len(body) or body[pos + size - 1] != 0:
        raise CodecError(f"{what}: bad string (length {size} at body byte {pos - 4} of {len(body)})")
    return body[pos : pos + size - 1]


def decode_marker_array(
    payload: bytes, distro: str | Distro
) -> tuple[int, str, list[tuple[Any, ...]]] | None:
    """Inverse of :func:`encode_marker_array` → ``(stamp_ns, frame_id, marker_fields)``, where each
    item of ``marker_fields`` is the argument tuple of one ``Marker(...)`` and stamp/frame are the
    first marker's (0/"" when empty), as ``MarkerArray.from_ros`` gives them.

    Returns None for a payload this decoder does not handle but rosbags may accept: a big-endian
    payload, a distro whose layout differs, or a marker with anything in the fields the record
    drops (points, colors, texture, meshes, or non-zero padding there). Another node's markers may
    carry those; the caller then decodes with rosbags.

    Raises:
        CodecError: a payload rosbags rejects too: truncated, a bad string (zero length, no NUL,
            not UTF-8), or more than 3 bytes after the last marker.
    """
    if len(payload) < 4:
        raise CodecError(f"{MARKER_ARRAY_TYPE}: not a CDR payload ({len(payload)} bytes)")
    if payload[:2] != HEADER[:2] or not marker_layout_supported(distro):
        return None
    body = bytes(payload[4:])
    end = len(body)
    ns_per_s = NS_PER_S
    u32, time_and_len, fixed = _U32.unpack_from, _TIME_AND_LEN.unpack_from, _MARKER_FIXED
    mid, mid_len = _MARKER_MID, len(_MARKER_MID)
    tail, tail_len = _MARKER_TAIL_CHECKED, len(_MARKER_TAIL)
    out: list[tuple[Any, ...]] = []
    stamp_ns, frame_id, first_frame = 0, "", b""
    try:
        (n,) = u32(body, 0)
        pos = 4
        for i in range(n):
            pos += -pos & 3
            sec, nanosec, size = time_and_len(body, pos)
            pos += 12
            frame = _str_at(body, pos, size, "header.frame_id")
            if i == 0:
                stamp_ns, frame_id, first_frame = sec * ns_per_s + nanosec, frame.decode("utf-8"), frame
            elif frame != first_frame:
                frame.decode("utf-8")  # dropped, but rosbags rejects a bad one
            pos += size
            pos += -pos & 3
            (size,) = u32(body, pos)
            ns = _str_at(body, pos + 4, size, "ns").decode("utf-8")
            pos += 4 + size
            pos += -pos & 3
            st = fixed[(pos + 12) & 4]
            v = st.unpack_from(body, pos)
            pos += st.size
            pos += -pos & 3
            if body[pos : pos + mid_len] != mid:
                if pos + mid_len > end:
                    raise CodecError("truncated in the marker's empty fields")
                return None  # points, colors or a texture: not ours
            pos += mid_len
            (size,) = u32(body, pos)
            text = _str_at(body, pos + 4, size, "text").decode("utf-8")
            pos += 4 + size
            pos += -pos & 3
            if body[pos : pos + tail_len - 1] != tail:
                if pos + tail_len > end:
                    raise CodecError("truncated in the marker's mesh fields")
                return None  # a mesh: not ours
            pos += tail_len
            if pos > end:
                raise CodecError("truncated at mesh_use_embedded_materials")
            out.append((
                ns, v[0], v[1], v[2], Pose(Vec3(v[3], v[4], v[5]), Quat(v[6], v[7], v[8], v[9])),
                Vec3(v[10], v[11], v[12]), (v[13], v[14], v[15], v[16]), v[17] * ns_per_s + v[18], text,
            ))  # fmt: skip
        if end - pos > 3:
            raise CodecError(f"size mismatch: {n} markers end at body byte {pos}, body has {end}")
    except CodecError as exc:
        raise CodecError(f"cannot decode {MARKER_ARRAY_TYPE} ({len(payload)} bytes): {exc}") from None
    except (struct.error, UnicodeDecodeError) as exc:
        raise CodecError(f"cannot decode {MARKER_ARRAY_TYPE} ({len(payload)} bytes): {exc}") from exc
    return stamp_ns, frame_id, out
