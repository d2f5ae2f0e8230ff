"""Fuzz the CDR decoding of every type on the bus ("bad input"): only CodecError, no huge allocation.

The types come from the topic table of both distros (:func:`~mesa_deploy.bus.topics.topic_table`), so a
topic added there is fuzzed without touching this file. For each type a *rich* valid payload is built
generically from the typestore's field definitions (every sequence and string non-empty, so every
length field is present), then mutated deterministically —

* every truncation (``truncate``), a sample of 1–64 extra bytes (``extend``);
* every 4-aligned ``uint32`` set to 2^31, 2^31-1, 2^32-1 and to one more than it was (``huge``: hits
  every sequence/string length, and the off-by-one length);
* every 8-aligned ``float64`` and every 4-aligned ``float32`` set to NaN (``nan``);
* broken encapsulation headers (``header``: PL_CDR, XCDR2, garbage, short) and valid ones that do not
  fit the body (``header_odd``: big endian, non-zero options);
* every other type's rich payload (``wrong_type``);

— and with random bytes and random byte flips drawn by hypothesis (``derandomize=True``: CI sees the
same cases). The contract (docs/bus.md): :func:`~mesa_deploy.bus.messages.decode` returns a record or
raises :class:`~mesa_deploy.errors.CodecError` — never ``MemoryError``, ``IndexError``,
``struct.error``, ``UnicodeDecodeError``, ... — and a length field of 2^31 is not allocated (peak
traced memory over the whole corpus stays below 32 MiB; numpy's buffers are traced too).
"""

from __future__ import annotations

import struct
import tracemalloc
from collections import Counter
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mesa_deploy.bus import messages as M
from mesa_deploy.bus.codec import Codec, Distro, get_codec
from mesa_deploy.bus.topics import topic_table
from mesa_deploy.errors import CodecError

MIN_CASES = 10_000  # at least this many malformed payloads in total
PEAK_LIMIT_B = 32 * 2**20


def bus_types() -> list[tuple[Distro, str, type]]:
    """(distro, ROS type, record class) for every distinct type in the topic tables."""
    out = {}
    for distro in Distro:
        for topic in topic_table(distro).values():
            out[(distro, topic.msgtype)] = topic.record
    return [(d, t, r) for (d, t), r in sorted(out.items(), key=lambda kv: (kv[0][0].value, kv[0][1]))]


TYPES = bus_types()


def rich_message(codec: Codec, msgtype: str) -> Any:
    """A rosbags message with every field set: numbers 1, strings "ab", sequences of one element."""
    cls = codec.msg_class(msgtype)
    _consts, fields = codec.typestore.fielddefs[msgtype]
    return cls(**{name: _rich(codec, desc) for name, desc in fields})


_NP = {"float32": np.float32, "float64": np.float64, "int8": np.int8, "uint8": np.uint8, "int16": np.int16,
       "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64,
       "byte": np.uint8, "char": np.uint8, "octet": np.uint8, "bool": np.bool_}  # fmt: skip


def _rich(codec: Codec, desc: tuple[Any, Any]) -> Any:
    kind, rest = int(desc[0]), desc[1]
    if kind == 1:
        name = rest[0]
        if name in ("string", "wstring"):
            return "ab"
        if name == "bool":
            return True
        return 0.5 if name.startswith("float") else 1
    if kind == 2:
        return rich_message(codec, rest)
    elem, length = rest
    n = length if kind == 3 else 1
    if int(elem[0]) == 1 and elem[1][0] in _NP:
        return np.ones(n, dtype=_NP[elem[1][0]])
    return [_rich(codec, elem) for _ in range(n)]


def rich_payload(distro: Distro, msgtype: str) -> bytes:
    codec = get_codec(distro)
    return codec.encode(msgtype, rich_message(codec, msgtype))


RICH = {(d, t): rich_payload(d, t) for d, t, _ in TYPES}

# Not plain CDR (PL_CDR, XCDR2, garbage) or too short: always rejected.
BAD_HEADERS = [b"", b"\x00", b"\x00\x01", b"\x00\x01\x00", b"\x00\x02\x00\x00", b"\x00\x03\x00\x00",
               b"\x00\x07\x00\x00", b"\x00\x0b\x00\x00", b"\x01\x01\x00\x00", b"\xff\xff\xff\xff"]  # fmt: skip
# Valid headers that do not fit the body: big endian over a little-endian body; non-zero options (XTypes
# uses them for the padding count, so they are accepted). Decoded or rejected, never anything else.
ODD_HEADERS = [b"\x00\x00\x00\x00", b"\x00\x01\xff\xff", b"\x00\x00\x00\x03"]


def mutations(distro: Distro, msgtype: str) -> list[tuple[str, bytes]]:
    """The deterministic malformed payloads for one type (see module doc)."""
    good = RICH[(distro, msgtype)]
    out: list[tuple[str, bytes]] = [("truncate", good[:cut]) for cut in range(len(good))]
    out += [("extend", good + bytes(range(1, k + 1))) for k in (1, 2, 3, 4, 7, 8, 9, 16, 33, 64)]
    for off in range(4, len(good) - 3, 4):
        (cur,) = struct.unpack_from("<I", good, off)
        for val in (2**31, 2**32 - 1, 2**31 - 1, (cur + 1) % 2**32):  # huge, and one more than it was
            b = bytearray(good)
            b[off : off + 4] = struct.pack("<I", val)
            out.append(("huge", bytes(b)))
        b = bytearray(good)
        b[off : off + 4] = struct.pack("<f", float("nan"))
        out.append(("nan", bytes(b)))
    for off in range(4, len(good) - 7, 8):
        b = bytearray(good)
        b[off : off + 8] = struct.pack("<d", float("nan"))
        out.append(("nan", bytes(b)))
    out += [("header", hdr + good[4:] if len(hdr) == 4 else hdr) for hdr in BAD_HEADERS]
    out += [("header_odd", hdr + good[4:]) for hdr in ODD_HEADERS]
    out += [("wrong_type", p) for (d, t), p in RICH.items() if (d, t) != (distro, msgtype)]
    return out


def decode_outcome(cls: type, payload: bytes, codec: Codec) -> str:
    """'decoded' or 'rejected'; anything but CodecError propagates (and fails the test)."""
    try:
        M.decode(cls, payload, codec)
    except CodecError:
        return "rejected"
    return "decoded"


def test_every_topic_type_is_fuzzed_and_its_rich_payload_decodes():
    assert {t for _, t, _ in TYPES} >= {
        "sensor_msgs/msg/LaserScan",
        "nav_msgs/msg/Odometry",
        "geometry_msgs/msg/Twist",
        "geometry_msgs/msg/TwistStamped",
        "nav_msgs/msg/OccupancyGrid",
        "mesa_msgs/msg/TrackedHumans",
        "tf2_msgs/msg/TFMessage",
        "nav_msgs/msg/Path",
        "rosgraph_msgs/msg/Clock",
        "geometry_msgs/msg/PointStamped",
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/PoseWithCovarianceStamped",
    }
    for distro, msgtype, cls in TYPES:
        rec = M.decode(cls, RICH[(distro, msgtype)], get_codec(distro))  # the baseline is valid
        assert isinstance(rec, cls)


@pytest.mark.timeout(120)
def test_deterministic_corpus_raises_only_codec_error_and_never_allocates_a_huge_length(capsys):
    tally: Counter[tuple[str, str]] = Counter()
    tracemalloc.start()
    try:
        base, _ = tracemalloc.get_traced_memory()
        for distro, msgtype, cls in TYPES:
            codec = get_codec(distro)
            for kind, payload in mutations(distro, msgtype):
                tally[(kind, decode_outcome(cls, payload, codec))] += 1
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    total = sum(tally.values())
    with capsys.disabled():
        kinds = sorted({k for k, _ in tally})
        print(
            f"\nCDR fuzz corpus: {total} payloads over {len(TYPES)} (distro, type) pairs, peak {peak - base} B traced"
        )
        for k in kinds:
            print(
                f"  {k:10s} {tally[(k, 'rejected')] + tally[(k, 'decoded')]:6d}  rejected {tally[(k, 'rejected')]:6d}"
                f"  decoded {tally[(k, 'decoded')]:6d}"
            )
    assert total >= MIN_CASES
    assert peak - base < PEAK_LIMIT_B
    # a length field of 2^31 can never fit a small payload; truncations and bad headers never decode
    assert tally[("truncate", "decoded")] == 0 and tally[("header", "decoded")] == 0
    assert tally[("huge", "rejected")] > 0


@pytest.mark.parametrize(
    "distro,msgtype,cls", TYPES, ids=[f"{d.value}-{t.split('/')[-1]}" for d, t, _ in TYPES]
)
@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_payloads_raise_only_codec_error(distro, msgtype, cls, data):
    good = RICH[(distro, msgtype)]
    kind = data.draw(st.sampled_from(["random", "random_with_header", "flip", "splice"]))
    if kind == "random":
        bad = data.draw(st.binary(max_size=256))
    elif kind == "random_with_header":
        bad = b"\x00\x01\x00\x00" + data.draw(st.binary(max_size=256))
    elif kind == "flip":
        b = bytearray(good)
        for _ in range(data.draw(st.integers(1, 8))):
            b[data.draw(st.integers(4, len(b) - 1))] = data.draw(st.integers(0, 255))
        bad = bytes(b)
    else:  # a random slice of the body replaced by random bytes
        i = data.draw(st.integers(4, len(good)))
        j = data.draw(st.integers(i, len(good)))
        bad = good[:i] + data.draw(st.binary(max_size=32)) + good[j:]
    decode_outcome(cls, bad, get_codec(distro))


def test_a_huge_length_is_rejected_without_reading_past_the_payload():
    """Closed form: LaserScan with ``ranges`` claiming 2^31 floats (8 GiB) → CodecError, at once."""
    good = M.encode(M.LaserScan(frame_id="base_scan", ranges_m=np.ones(4, np.float32)))
    off = 4 + 4 + 4 + 4 + len(b"base_scan\x00") + 2 + 7 * 4  # header, stamp, frame_id (+pad), 7 floats
    assert struct.unpack_from("<I", good, off)[0] == 4  # the ranges length field
    bad = bytearray(good)
    bad[off : off + 4] = struct.pack("<I", 2**31)
    with pytest.raises(CodecError):
        M.decode(M.LaserScan, bytes(bad))
