"""ROS 2 CDR codec for bus payloads, built on the ``rosbags`` typestore.

A payload on the bus is exactly what a ROS 2 DDS participant (and zenoh-bridge-ros2dds) puts on the
wire: the 4-byte CDR encapsulation header (``00 01 00 00`` = CDR little-endian, no options) followed
by the CDR body. :class:`Codec` wraps one typestore (ROS 2 Humble by default, Jazzy selectable) in
which our own ``mesa_msgs/msg/TrackedHuman`` and ``mesa_msgs/msg/TrackedHumans`` are registered from
the ``.msg`` text in ``docs/msg/`` (a copy is embedded below, and a test checks that the two agree).

Every failure, on either side, is a :class:`~mesa_deploy.errors.CodecError`: a node that receives
garbage drops the sample and counts it; it never dies.

The plain-Python message records that nodes use live in :mod:`mesa_deploy.bus.messages`; this module
only knows rosbags' generated classes.
"""

from __future__ import annotations

import enum
import functools
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from ..errors import CodecError

# The CDR encapsulation header (OMG DDS-XTypes 7.6.3.1.2): byte 0 is 0, byte 1 is 0 (big endian) or
# 1 (little endian) for plain CDR; bytes 2-3 are options (0 in ROS 2).
CDR_HEADER_LEN = 4
_CDR_KINDS = (0x00, 0x01)

# docs/msg/*.msg, embedded so that an installed package (no docs/ tree) still knows the types.
TRACKED_HUMAN_MSG = """\
uint32 id
geometry_msgs/Point position
geometry_msgs/Vector3 velocity
float64 radius
"""
TRACKED_HUMANS_MSG = """\
std_msgs/Header header
mesa_msgs/TrackedHuman[] humans
"""
MESA_MSG_FILES = {
    "mesa_msgs/msg/TrackedHuman": "TrackedHuman.msg",
    "mesa_msgs/msg/TrackedHumans": "TrackedHumans.msg",
}
DOCS_MSG_DIR = Path(__file__).resolve().parents[2] / "docs" / "msg"


class Distro(str, enum.Enum):
    """ROS 2 distribution whose message definitions the bus speaks."""

    HUMBLE = "humble"
    JAZZY = "jazzy"


_STORES = {Distro.HUMBLE: Stores.ROS2_HUMBLE, Distro.JAZZY: Stores.ROS2_JAZZY}


def parse_distro(value: str | Distro) -> Distro:
    """``"humble"`` / ``"jazzy"`` (any case) → :class:`Distro`; anything else raises CodecError."""
    if isinstance(value, Distro):
        return value
    try:
        return Distro(str(value).lower())
    except ValueError:
        raise CodecError(f"unknown ROS 2 distro {value!r}; known: {[d.value for d in Distro]}") from None


def strip_msg_comments(text: str) -> str:
    """Remove ``#`` comments and blank lines from ``.msg`` text (for comparing definitions)."""
    lines = (line.split("#", 1)[0].strip() for line in text.splitlines())
    return "\n".join(line for line in lines if line) + "\n"


class Codec:
    """Encode/decode ROS 2 messages for one distro.

    Use :func:`get_codec` (cached) rather than the constructor. Thread-safe after construction
    (rosbags' generated (de)serialisers are pure functions).
    """

    def __init__(self, distro: str | Distro = Distro.HUMBLE) -> None:
        self.distro = parse_distro(distro)
        self.typestore = get_typestore(_STORES[self.distro])
        types: dict[str, Any] = {}
        types.update(get_types_from_msg(TRACKED_HUMAN_MSG, "mesa_msgs/msg/TrackedHuman"))
        types.update(get_types_from_msg(TRACKED_HUMANS_MSG, "mesa_msgs/msg/TrackedHumans"))
        self.typestore.register(types)
        self._warm: set[str] = set()

    # -- rosbags objects ----------------------------------------------------------------------
    def msg_class(self, msgtype: str) -> type:
        """The rosbags dataclass for ``msgtype`` (e.g. ``"sensor_msgs/msg/LaserScan"``)."""
        try:
            return self.typestore.types[msgtype]
        except KeyError:
            raise CodecError(
                f"unknown message type {msgtype!r} in the {self.distro.value} typestore"
            ) from None

    def new(self, msgtype: str, **fields: Any) -> Any:
        """Build a rosbags message with every field not given set to its zero value.

        Nested messages are built recursively; sequences are empty; fixed arrays are zero arrays
        of the right dtype; strings are ``""``.
        """
        cls = self.msg_class(msgtype)
        _consts, fielddefs = self.typestore.fielddefs[msgtype]
        values = {}
        for name, desc in fielddefs:
            values[name] = fields.pop(name) if name in fields else self._zero(desc)
        if fields:
            raise CodecError(f"{msgtype} has no field(s) {sorted(fields)}")
        return cls(**values)

    def warm(self, msgtype: str) -> None:
        """Encode and decode a zero ``msgtype`` once, so rosbags builds its (de)serialiser for the type now.

        The first encode of a process costs ~60 ms and each new type 3–6 ms more; a node that warms its
        topics at start-up does not pay that in its first control step.
        """
        if msgtype not in self._warm:
            self.decode(msgtype, self.encode(msgtype, self.new(msgtype)))
            self._warm.add(msgtype)

    def _zero(self, desc: tuple[Any, Any]) -> Any:
        kind, rest = desc
        kind = int(kind)
        if kind == 1:  # BASE: (typename, max string length)
            return _BASE_ZERO[rest[0]]
        if kind == 2:  # NAME: a nested message
            return self.new(rest)
        if kind == 3:  # ARRAY: ((elem desc), length)
            elem, length = rest
            if int(elem[0]) == 1 and elem[1][0] in _NUMPY_DTYPES:
                return np.zeros(length, dtype=_NUMPY_DTYPES[elem[1][0]])
            return [self._zero(elem) for _ in range(length)]
        if kind == 4:  # SEQUENCE: ((elem desc), max length)
            elem, _max = rest
            if int(elem[0]) == 1 and elem[1][0] in _NUMPY_DTYPES:
                return np.zeros(0, dtype=_NUMPY_DTYPES[elem[1][0]])
            return []
        raise CodecError(f"unsupported field kind {desc!r}")  # pragma: no cover - rosbags has no others

    # -- bytes ---------------------------------------------------------------------------------
    def encode(self, msgtype: str, msg: Any) -> bytes:
        """rosbags message → CDR bytes with the 4-byte header (little endian).

        Raises:
            CodecError: unknown type, wrong field types, or values out of the field's range.
        """
        try:
            return bytes(self.typestore.serialize_cdr(msg, msgtype))
        except CodecError:
            raise
        except Exception as exc:  # rosbags raises struct.error, TypeError, ValueError, ...
            raise CodecError(f"cannot encode {msgtype}: {type(exc).__name__}: {exc}") from exc

    def decode(self, msgtype: str, payload: bytes | bytearray | memoryview) -> Any:
        """CDR bytes (with header) → rosbags message.

        Raises:
            CodecError: unknown type, bad header, truncated or otherwise malformed payload.
        """
        self.msg_class(msgtype)
        data = bytes(payload)
        if len(data) < CDR_HEADER_LEN or data[0] != 0 or data[1] not in _CDR_KINDS:
            raise CodecError(
                f"{msgtype}: not a CDR payload (header {data[:CDR_HEADER_LEN].hex() or 'empty'})"
            )
        try:
            msg = self.typestore.deserialize_cdr(data, msgtype)
        except Exception as exc:  # SerdeError, and anything else a corrupted payload may provoke
            raise CodecError(
                f"cannot decode {msgtype} ({len(data)} bytes): {type(exc).__name__}: {exc}"
            ) from exc
        # rosbags (>= 0.11) bounds-checks every read and rejects a payload longer than the message
        # plus alignment padding; tests/bus/test_bus_codec.py pins that behaviour.
        return msg

    def msgdef(self, msgtype: str) -> str:
        """The ``ros2msg`` schema text (the type followed by its dependencies) for MCAP files."""
        self.msg_class(msgtype)
        text, _md5 = self.typestore.generate_msgdef(msgtype, ros_version=2)
        return text


_BASE_ZERO: dict[str, Any] = {
    "bool": False, "byte": 0, "char": 0, "int8": 0, "uint8": 0, "int16": 0, "uint16": 0,
    "int32": 0, "uint32": 0, "int64": 0, "uint64": 0, "float32": 0.0, "float64": 0.0,
    "string": "", "wstring": "", "octet": 0,
}  # fmt: skip
_NUMPY_DTYPES: dict[str, Any] = {
    "bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
    "int64": np.int64, "uint64": np.uint64, "float32": np.float32, "float64": np.float64,
    "octet": np.uint8,
}  # fmt: skip


@functools.cache
def _cached_codec(distro: Distro) -> Codec:
    return Codec(distro)


def get_codec(distro: str | Distro = Distro.HUMBLE) -> Codec:
    """Shared :class:`Codec` for ``distro`` (built once per process)."""
    return _cached_codec(parse_distro(distro))
