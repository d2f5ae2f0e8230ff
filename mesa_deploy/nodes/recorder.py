"""recorder node: every topic of the namespace into one MCAP file (mesa_deploy.bus.recorder), with health.

``python -m mesa_deploy.nodes.recorder --out runs/run.mcap [zenoh flags]``. The file is flushed every
``--flush-period`` seconds, so a SIGKILL loses at most that much and ``mesa-deploy recover`` completes
it; SIGINT/SIGTERM close it properly (summary + footer).

Latched topics (``map``, ``tf_static``) are also asked for with a zenoh query until answered, so a
recorder that joins after their one publication (or is restarted) still has them; a latched sample
equal to the last one recorded for its topic is not written twice. With ``--expect NODE`` the node
becomes ready (ready file) only after it has recorded a diagnostics message of every named node, so a
launcher that waits for it knows the recorder hears them all.

Warm standby (``--standby``, started by the launcher beside the active recorder): the same subscription,
but nothing is written; every sample of the last ``--standby-window`` seconds is held in memory (with
its receive time), the newest value of each latched topic for good. The active recorder puts a
heartbeat on ``[NS/]mesa/recorder/active`` every ``HEARTBEAT_PERIOD_S``; after ``HEARTBEAT_TIMEOUT_S``
without one (and unless it is itself being stopped) the standby opens its own ``--out`` file, writes
what it holds (overlapping the tail the dead recorder had not flushed) and goes on as the active
recorder. A recorder started without ``--standby`` stays a standby when it hears an active one (the
killed recorder's restart becomes the new standby). Dedup and the undecodable check apply to held
samples as to live ones.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

from ..bus.messages import DiagnosticArray, decode
from ..bus.recorder import BusRecorder, McapRecorder, RecorderConfig, fetch_latched
from ..bus.topics import topic_for_key
from ..errors import CodecError, MesaError
from .runtime import NodeContext, run_node


class LatchedOnceRecorder(BusRecorder):
    """A :class:`BusRecorder` that writes a latched topic's value once (until it changes). With
    ``recorder=None`` it is a standby: samples are held (``hold_s`` seconds; latched: the newest for
    good) until :meth:`take_over` gives it a file."""

    def __init__(self, bus: Any, recorder: McapRecorder | None, hold_s: float = 0.0) -> None:
        self._latched = {t.name for t in bus.topics.values() if t.qos.latched}
        self._last: dict[str, bytes] = {}
        self.seen: set[str] = set()
        self._guard = threading.RLock()
        self.heard: set[str] = set()  # names of the nodes whose diagnostics were recorded
        self.hold_s = hold_s
        self._held: collections.deque[tuple[int, str, bytes, str, bytes | None]] | None = (
            collections.deque() if recorder is None else None)  # fmt: skip
        self._held_latched: dict[str, tuple[int, str, bytes, str, bytes | None]] = {}
        self._rx = time.monotonic()
        super().__init__(bus, recorder)

    def rx_age_s(self) -> float:
        """Seconds since the last sample arrived (heartbeats aside)."""
        return time.monotonic() - self._rx

    @property
    def standby(self) -> bool:
        return self._held is not None

    def take_over(self, recorder: McapRecorder) -> int:
        """Write what is held to ``recorder`` (latched values first, then in receive order, each with its
        receive time) and record live from now on; returns the number of samples replayed."""
        with self._guard:
            held = sorted(self._held_latched.values()) + list(self._held or ())
            self._held, self._held_latched = None, {}
            self.recorder = recorder
            for t_ns, key, payload, encoding, attachment in held:
                self._record(key, payload, encoding, attachment, t_ns)
        return len(held)

    def _on_sample(self, key: str, payload: bytes, encoding: str, attachment: bytes | None = None,
                   log_time_ns: int | None = None) -> None:  # fmt: skip
        if key.endswith(ACTIVE_KEY):  # the recorders' own heartbeat (ActiveWatch) is not recorded
            return
        self._rx = time.monotonic()
        name = (topic_for_key(key, self._namespace) or "").lstrip("/")
        if name == "diagnostics" and self.standby:  # a standby's --expect needs them now
            self._hear(payload)
        with self._guard:
            if self._held is not None:
                entry = (
                    time.time_ns() if log_time_ns is None else log_time_ns,
                    key,
                    payload,
                    encoding,
                    attachment,
                )
                if name in self._latched:
                    self._held_latched[name] = entry
                    self.seen.add(name)
                    return
                self._held.append(entry)
                while self._held and entry[0] - self._held[0][0] > self.hold_s * 1e9:
                    self._held.popleft()
                return
        self._record(key, payload, encoding, attachment, log_time_ns)

    def _hear(self, payload: bytes) -> None:
        try:
            names = {st.name for st in decode(DiagnosticArray, payload, self.bus.codec).statuses}
        except CodecError:
            names = set()
        with self._guard:
            self.heard |= names

    def _record(self, key: str, payload: bytes, encoding: str, attachment: bytes | None,
                log_time_ns: int | None) -> None:  # fmt: skip
        name = (topic_for_key(key, self._namespace) or "").lstrip("/")
        if name in self._latched:
            with self._guard:
                if self._last.get(name) == payload:
                    return
                self._last[name] = payload
                self.seen.add(name)
        elif name == "diagnostics":
            self._hear(payload)
        super()._on_sample(key, payload, encoding, attachment, log_time_ns)


ACTIVE_KEY = "mesa/recorder/active"  # [NS/]ACTIVE_KEY: the active recorder's heartbeat (payload: its zid)
HEARTBEAT_PERIOD_S = 0.1
# A standby takes over after this long without a heartbeat while other samples still arrive (so a lost
# hub, which silences everything, is not taken for a dead recorder; a zenoh liveliness token cannot
# tell the two apart: a client sees every remote token deleted when its router goes). Nothing is lost
# while it waits: it holds STANDBY_WINDOW_S of samples, more than this plus a diagnostics period plus
# the active's flush period (0.5 s). A whole-stack stop sends SIGTERM to both recorders at once.
HEARTBEAT_TIMEOUT_S = 1.0
STANDBY_WINDOW_S = 4.0


class ActiveWatch:
    """The active recorders' heartbeats; ``zid``: this process's session (its own heartbeat's payload)."""

    def __init__(self, bus: Any, zid: str) -> None:
        ns = bus.settings.namespace
        self.key = f"{ns}/{ACTIVE_KEY}" if ns else ACTIVE_KEY
        self.zid = zid.encode()
        self._session = bus.session
        self._last: dict[bytes, float] = {}  # other active recorder → monotonic time of its last heartbeat
        self._lock = threading.Lock()
        self._sub = bus.session.declare_subscriber(self.key, self._on_beat)
        self._stop = threading.Event()
        self._beat: threading.Thread | None = None

    def _on_beat(self, sample: Any) -> None:
        who = sample.payload.to_bytes()
        if who != self.zid:
            with self._lock:
                self._last[who] = time.monotonic()

    def silent_s(self) -> float:
        """Seconds since the newest heartbeat of another active recorder (inf: none ever)."""
        with self._lock:
            return time.monotonic() - max(self._last.values()) if self._last else float("inf")

    def others(self, wait_s: float = 3 * HEARTBEAT_PERIOD_S) -> bool:
        """True when another recorder is active (a heartbeat within ``wait_s``, waiting that long)."""
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and self.silent_s() > wait_s:
            time.sleep(0.02)
        return self.silent_s() <= wait_s

    def declare(self) -> None:
        """Start this process's heartbeat (it is the active recorder from now on)."""

        def beat() -> None:
            while not self._stop.is_set():
                self._session.put(self.key, self.zid)
                self._stop.wait(HEARTBEAT_PERIOD_S)

        self._beat = threading.Thread(target=beat, name="recorder-heartbeat", daemon=True)
        self._beat.start()

    def close(self) -> None:
        self._stop.set()
        if self._beat is not None:
            self._beat.join(1.0)
        self._sub.undeclare()


# Niceness increment of the recorder process. It hears every sample and compresses a chunk every flush
# period; at the default priority that work competes with the scan -> cmd_vel chain for the cores. At
# nice 10 (CFS weight ~1/10) it takes the idle time instead: with recording on, lockstep p99 per
# episode fell from 11.6 to 10.9 ms on average, lower in all 6 alternating pairs (docs/stack.md).
DEFAULT_NICE = 10


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="MCAP file to write")
    p.add_argument(
        "--expect",
        action="append",
        default=[],
        metavar="NODE",
        help="become ready only once this node's diagnostics were recorded (repeatable): "
        "then its messages reach the recorder",
    )
    p.add_argument(
        "--expect-timeout", type=float, default=120.0, help="seconds to wait for --expect nodes [s]"
    )
    p.add_argument("--flush-period", type=float, default=RecorderConfig.flush_period_s,
                   help="seconds between forced flushes (what a SIGKILL can lose) [s]")  # fmt: skip
    p.add_argument(
        "--standby",
        action="store_true",
        help="start as the warm standby: hold the last --standby-window seconds, write nothing "
        "until the active recorder's heartbeat stops, then take over",
    )
    p.add_argument(
        "--restarted",
        action="store_true",
        help="a restart of the active recorder: start as a standby (as --standby, keeping the name "
        "'recorder'), so the standby that holds the samples since the kill takes over, not this process",
    )
    p.add_argument(
        "--standby-window",
        type=float,
        default=STANDBY_WINDOW_S,
        help="seconds of samples a standby holds (covers the active's unflushed tail) [s]",
    )
    p.add_argument("--nice", type=int, default=DEFAULT_NICE,
                   help="raise the process's niceness by this much (0: leave it): the recorder is not on "
                        "the control path and yields the CPU to the nodes that are")  # fmt: skip


def setup(ctx: NodeContext) -> Any:
    out = Path(ctx.args.out)
    if not out.parent.exists():
        raise MesaError(f"{out}: directory {out.parent} does not exist")
    config = RecorderConfig(flush_period_s=ctx.args.flush_period)
    watch = ActiveWatch(ctx.bus, str(ctx.bus.session.zid()))
    # a restart never writes first: the warm standby holds the samples since the kill and takes over once
    # the bus moves again; were this process to go active while the bus is stalled, those would be lost
    standby = ctx.args.standby or ctx.args.restarted or watch.others()
    rec = None if standby else McapRecorder(out, ctx.bus.codec, config)
    sink = LatchedOnceRecorder(ctx.bus, rec, hold_s=ctx.args.standby_window)
    if rec is not None:
        watch.declare()
    if (
        ctx.args.nice
    ):  # only once recording: a restart at nice 10 on a busy machine starts (and records) later
        ctx.health.values["nice"] = os.nice(ctx.args.nice)
    ctx.health.values.update(file=str(out), role="standby" if standby else "active")
    latched = [t for t in ctx.bus.topics.values() if t.qos.latched]
    deadline = time.monotonic() + ctx.args.expect_timeout
    while not set(ctx.args.expect) <= sink.heard:
        if time.monotonic() > deadline or ctx.stop.wait(0.05):
            if rec is not None:
                rec.close()
            watch.close()
            missing = sorted(set(ctx.args.expect) - sink.heard)
            raise MesaError(f"recorder: no diagnostics from {missing} within {ctx.args.expect_timeout:.0f} s")
    t_ready = time.monotonic()

    def take_over() -> McapRecorder:
        watch.declare()  # first: a recorder starting now hears an active one and stays a standby
        new = McapRecorder(out, ctx.bus.codec, config)
        n = sink.take_over(new)
        ctx.health.values["role"] = "active"
        print(
            f"recorder: the active recorder is gone: took over, {n} held samples written to {out}",
            file=sys.stderr,
        )
        return new

    def spin(ctx: NodeContext) -> None:
        nonlocal rec
        try:
            while not ctx.stop.wait(0.05 if rec is None else 0.2):
                if rec is None:  # standby: take over once no active recorder's heartbeat is heard
                    quiet = watch.silent_s()
                    orphan = quiet == float("inf") and time.monotonic() - t_ready > 10.0  # none ever came
                    bus_alive = sink.rx_age_s() < min(quiet, 1e9) - HEARTBEAT_TIMEOUT_S / 2
                    if (
                        HEARTBEAT_TIMEOUT_S <= quiet < float("inf") and bus_alive or orphan
                    ) and not ctx.stop.is_set():
                        rec = take_over()
                    continue
                fetch_latched(ctx.bus, [t for t in latched if t.name not in sink.seen], sink)
                ctx.health.values.update(
                    messages=rec.count,
                    skipped=sum(sink.skipped.values()),
                    undecodable=sum(sink.undecodable.values()),
                    duplicates=sum(sink.duplicates.values()),
                )
        finally:
            sink.subscription.undeclare()
            watch.close()
            if rec is None:
                print("recorder: stopped as the standby, nothing written", file=sys.stderr)
            else:
                rec.close()
                bad = sum(sink.undecodable.values())
                print(f"recorder: {rec.count} messages written to {out}"
                      + (f"; {bad} undecodable payloads not recorded ({sink.last_undecodable})" if bad else ""),
                      file=sys.stderr)  # fmt: skip

    return spin


STANDBY_NODE = "recorder_standby"  # the launcher's warm standby (nodes/launch.py): a node of its own


def node_name(argv: list[str]) -> str:
    """The node's name on ``diagnostics``: the supervisor's name for the process, so its heartbeat is the
    process's own (``--standby`` starts the launcher's standby; a later role change keeps the name). A
    process reporting under another node's name looks silent to the supervisor, which kills it as hung
    after its start-up grace (with the file it took over, unclosed)."""
    return STANDBY_NODE if "--standby" in argv else "recorder"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    return run_node(node_name(argv), argv, add_arguments, setup)


if __name__ == "__main__":
    sys.exit(main())
