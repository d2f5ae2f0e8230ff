"""Reading MCAP files robustly: :func:`inspect` (per-topic summary) and :func:`recover` (damaged → valid).

Both walk the file front to back record by record (chunk CRCs checked), so they work on a file whose
recorder was killed (no summary, no footer, maybe a partial last record) and on one with damaged
bytes: a record that fails to parse or whose chunk fails its CRC is skipped by its length, or, where
the length itself is damaged, reading resumes at the next chunk that checks. A chunk is all-or-nothing
(it is compressed as a whole); everything else is kept.
"""

from __future__ import annotations

import io
import mmap
import os
import struct
import tempfile
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

from ..errors import MesaError
from .messages import CmdVel, DiagnosticArray, decode

MAGIC = b"\x89MCAP0\r\n"


class McapFileError(MesaError):
    """An MCAP file is missing, unreadable or not MCAP at all."""


@dataclass
class TopicSummary:
    topic: str
    msgtype: str
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0

    @property
    def rate_hz(self) -> float:
        """Mean rate ``(count - 1) / (last - first)``; 0 with fewer than two messages."""
        span = (self.last_ns - self.first_ns) * 1e-9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class McapSummary:
    path: str
    profile: str = ""
    topics: dict[str, TopicSummary] = field(default_factory=dict)
    complete: bool = False  # True when the footer was reached and no record was damaged
    error: str = ""  # the first damage (or truncation) met, if any
    skipped_records: int = 0  # damaged records (chunks) skipped
    skipped_bytes: int = 0  # bytes of the input in them

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def start_ns(self) -> int:
        return min((t.first_ns for t in self.topics.values() if t.count), default=0)

    @property
    def end_ns(self) -> int:
        return max((t.last_ns for t in self.topics.values() if t.count), default=0)

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9

    def format(self) -> str:
        """Human-readable table (what ``mesa-deploy inspect`` prints)."""
        if self.complete:
            state = "complete"
        else:
            kind = (
                "DAMAGED" if self.skipped_records > int(self.error.startswith("truncated")) else "TRUNCATED"
            )
            skipped = f"; {self.skipped_records} damaged records ({self.skipped_bytes} bytes) skipped"
            state = f"{kind} ({self.error}{skipped if kind == 'DAMAGED' else ''}); run `mesa-deploy recover`"
        lines = [
            f"file:      {self.path}",
            f"profile:   {self.profile or '-'}",
            f"state:     {state}",
            f"messages:  {self.message_count}",
            f"duration:  {self.duration_s:.3f} s",
            "",
            f"{'topic':<28} {'type':<46} {'count':>8} {'rate [Hz]':>10}",
        ]
        for t in sorted(self.topics.values(), key=lambda t: t.topic):
            lines.append(f"{t.topic:<28} {t.msgtype:<46} {t.count:>8} {t.rate_hz:>10.2f}")
        return "\n".join(lines)


def _open(path: str | Path) -> tuple[BinaryIO, int]:
    p = Path(path)
    try:
        stream = open(p, "rb")  # noqa: SIM115 - returned to the caller, closed there
        size = os.fstat(stream.fileno()).st_size
    except OSError as exc:
        raise McapFileError(f"{p}: cannot read ({exc.strerror or exc})") from exc
    magic = stream.read(len(MAGIC))
    if magic != MAGIC:
        stream.close()
        raise McapFileError(f"{p}: not an MCAP file (starts with {magic!r}, expected {MAGIC!r})")
    stream.seek(0)
    return stream, size


_RECORD_HEADER = struct.Struct("<BQ")  # opcode, content length (MCAP spec: every record)
_KNOWN_OPCODES = frozenset(int(o) for o in Opcode)


def iter_valid_records(path: str | Path, state: McapSummary | None = None) -> Iterator[object]:
    """Yield the Header/Schema/Channel/Message records of every intact record of ``path``.

    The file is walked record by record (opcode, length, content). A record that fails to parse or
    whose chunk fails its CRC is skipped by its length; where the length itself is damaged (it runs
    past the end of the file or lands on no valid record), reading resumes at the next chunk whose CRC
    checks. A chunk is all-or-nothing (it is compressed as a whole). ``state`` gets ``complete``
    (footer reached, nothing damaged), ``error`` (the first damage or the truncation),
    ``skipped_records`` and ``skipped_bytes``.

    Raises:
        McapFileError: the file is missing or not MCAP.
    """
    stream, size = _open(path)
    with stream:
        data = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
        try:
            yield from _walk(data, state if state is not None else McapSummary(str(path)))
        finally:
            if isinstance(data, mmap.mmap):
                data.close()


def commands_and_status(path: str | Path) -> tuple[list[CmdVel], dict[str, dict[str, str]]]:
    """(every ``/cmd_vel`` record, the newest ``/diagnostics`` values per status name) of a recording.

    Reads what :func:`iter_valid_records` reads, so a file without its footer works too.
    """
    channels: dict[int, str] = {}
    cmds: list[CmdVel] = []
    status: dict[str, dict[str, str]] = defaultdict(dict)
    for rec in iter_valid_records(path):
        if isinstance(rec, Channel):
            channels[rec.id] = rec.topic
        elif isinstance(rec, Message) and channels.get(rec.channel_id) == "/cmd_vel":
            cmds.append(decode(CmdVel, bytes(rec.data)))
        elif isinstance(rec, Message) and channels.get(rec.channel_id) == "/diagnostics":
            for st in decode(DiagnosticArray, bytes(rec.data)).statuses:
                status[st.name].update(dict(st.values))
    return cmds, dict(status)


def _parse(data: bytes | mmap.mmap, pos: int) -> tuple[int, list[object]]:
    """The record at ``pos``: (its end, the records it holds). Raises on any damage."""
    op, length = _RECORD_HEADER.unpack_from(data, pos)
    end = pos + _RECORD_HEADER.size + length
    if op not in _KNOWN_OPCODES or end > len(data):
        raise ValueError(f"no valid record header (opcode 0x{op:02x}, length {length})")
    body = ReadDataStream(io.BytesIO(data[pos + _RECORD_HEADER.size : end]))
    if op == Opcode.CHUNK:
        return end, list(breakup_chunk(Chunk.read(body), validate_crc=True))
    if op == Opcode.MESSAGE:
        return end, [Message.read(body, length)]
    reader = {
        Opcode.HEADER: Header,
        Opcode.SCHEMA: Schema,
        Opcode.CHANNEL: Channel,
        Opcode.FOOTER: Footer,
    }.get(op)
    return end, [reader.read(body)] if reader is not None else []


def _resync(data: bytes | mmap.mmap, start: int) -> int | None:
    """Offset of the first chunk at or after ``start`` that parses and passes its CRC, else None."""
    chunk_op = bytes([int(Opcode.CHUNK)])
    pos = data.find(chunk_op, start)
    while pos != -1:
        try:
            _parse(data, pos)
            return pos
        except Exception:  # noqa: BLE001 - not a chunk start
            pos = data.find(chunk_op, pos + 1)
    return None


def _walk(data: bytes | mmap.mmap, state: McapSummary) -> Iterator[object]:
    pos, n = len(MAGIC), len(data)

    def damaged(at: int, why: str) -> None:
        state.skipped_records += 1
        if not state.error:
            state.error = f"{why} at byte {at}"

    while pos < n:
        if n - pos < _RECORD_HEADER.size:
            damaged(pos, "truncated record")
            state.skipped_bytes += n - pos
            return
        try:
            end, recs = _parse(data, pos)
        except Exception as exc:  # noqa: BLE001 - EndOfFile, struct.error, CRCValidationError, zstd errors, ...
            _, length = _RECORD_HEADER.unpack_from(data, pos)
            end = pos + _RECORD_HEADER.size + length
            why = f"{type(exc).__name__} {exc}".strip()
            if end > n and _resync(data, pos + 1) is None:
                damaged(pos, f"truncated record ({why})")
                state.skipped_bytes += n - pos
                return
            damaged(pos, why)
            # skip by its length when that lands on a valid record, else find the next good chunk
            nxt = end if end < n and _is_record(data, end) else _resync(data, pos + 1)
            if nxt is None:
                state.skipped_bytes += n - pos
                return
            state.skipped_bytes += nxt - pos
            pos = nxt
            continue
        for rec in recs:
            if isinstance(rec, Footer):
                state.complete = state.skipped_records == 0
                return
            if isinstance(rec, (Header, Schema, Channel, Message)):
                yield rec
        pos = end
    if not state.error:
        state.error = f"no footer (file ends at byte {n})"


def _is_record(data: bytes | mmap.mmap, pos: int) -> bool:
    try:
        _parse(data, pos)
        return True
    except Exception:  # noqa: BLE001
        return False


def inspect(path: str | Path) -> McapSummary:
    """Topics, types, counts, rates and duration of an MCAP file (complete or truncated)."""
    summary = McapSummary(str(path))
    schemas: dict[int, str] = {}
    channels: dict[int, TopicSummary] = {}
    for rec in iter_valid_records(path, summary):
        if isinstance(rec, Header):
            summary.profile = rec.profile
        elif isinstance(rec, Schema):
            schemas[rec.id] = rec.name
        elif isinstance(rec, Channel):
            ts = summary.topics.get(rec.topic)
            if ts is None:
                ts = summary.topics[rec.topic] = TopicSummary(rec.topic, schemas.get(rec.schema_id, "?"))
            channels[rec.id] = ts
        elif isinstance(rec, Message):
            ts = channels.get(rec.channel_id)
            if ts is None:
                continue
            ts.first_ns = rec.log_time if ts.count == 0 else min(ts.first_ns, rec.log_time)
            ts.last_ns = max(ts.last_ns, rec.log_time)
            ts.count += 1
    return summary


def recover(src: str | Path, dst: str | Path) -> McapSummary:
    """Copy every intact message of ``src`` (a possibly truncated or damaged MCAP) into a complete file ``dst``.

    Schemas and channels are collected from the whole input first (a chunk after a damaged one may hold
    messages of a channel defined anywhere, the summary section included). The output is written to a
    temporary file beside ``dst`` and renamed over it when complete, so a failure leaves no partial
    ``dst``. Returns the summary of what was recovered (``error``/``skipped_*``: the damage met in
    ``src``).

    Raises:
        McapFileError: ``src`` is not MCAP, ``dst`` is ``src`` (same inode: also a hard link or a
            symlink to it), or ``dst`` cannot be written (missing folder, permissions, disk full).
    """
    src, dst = Path(src), Path(dst)
    with _open(src)[0]:  # validates src before anything is created
        pass
    try:
        same = dst.exists() and os.path.samefile(src, dst)
    except OSError as exc:
        raise McapFileError(f"{dst}: cannot read ({exc.strerror or exc})") from exc
    if same:
        raise McapFileError(f"{dst}: output is the input file {src} (same inode); choose another output path")
    scan = McapSummary(str(src))
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    header: Header | None = None
    for rec in iter_valid_records(src, scan):
        if isinstance(rec, Header) and header is None:
            header = rec
        elif isinstance(rec, Schema):
            schemas.setdefault(rec.id, rec)
        elif isinstance(rec, Channel):
            channels.setdefault(rec.id, rec)
    summary = McapSummary(str(dst), error=scan.error, skipped_records=scan.skipped_records,
                          skipped_bytes=scan.skipped_bytes)  # fmt: skip
    summary.profile = header.profile if header else "ros2"
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{dst.name}.", suffix=".tmp", dir=dst.parent)
    except OSError as exc:
        raise McapFileError(f"{dst}: cannot write ({exc.strerror or exc})") from exc
    tmp = Path(tmp_name)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # as open() would have created it (mkstemp makes it 0600)
        with os.fdopen(fd, "wb") as stream:
            _write_recovered(stream, src, header, schemas, channels, summary)
        os.replace(tmp, dst)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise McapFileError(f"{dst}: cannot write ({exc.strerror or exc})") from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return summary


def _write_recovered(stream: BinaryIO, src: Path, header: Header | None, schemas: dict[int, Schema],
                     channels: dict[int, Channel], summary: McapSummary) -> None:  # fmt: skip
    writer = Writer(stream, compression=CompressionType.ZSTD)
    writer.start(profile=header.profile if header else "ros2", library=header.library if header else "")
    schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in schemas.items()}
    channel_ids: dict[int, int] = {}
    channel_topic: dict[int, TopicSummary] = {}
    for cid, ch in channels.items():
        if ch.schema_id and ch.schema_id not in schema_ids:
            continue  # its schema was lost: its messages cannot be decoded anyway
        channel_ids[cid] = writer.register_channel(
            ch.topic, ch.message_encoding, schema_ids.get(ch.schema_id, 0), dict(ch.metadata)
        )
        name = schemas[ch.schema_id].name if ch.schema_id in schemas else "?"
        channel_topic[cid] = summary.topics.setdefault(ch.topic, TopicSummary(ch.topic, name))
    for rec in iter_valid_records(src):
        if isinstance(rec, Message) and rec.channel_id in channel_ids:
            writer.add_message(
                channel_ids[rec.channel_id], rec.log_time, rec.data, rec.publish_time, rec.sequence
            )
            ts = channel_topic[rec.channel_id]
            ts.first_ns = rec.log_time if ts.count == 0 else min(ts.first_ns, rec.log_time)
            ts.last_ns = max(ts.last_ns, rec.log_time)
            ts.count += 1
    writer.finish()
    stream.flush()
    os.fsync(stream.fileno())
