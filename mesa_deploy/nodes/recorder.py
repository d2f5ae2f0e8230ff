"""recorder node: every topic of the namespace into one MCAP file (mesa_deploy.bus.recorder), with health.

``python -m mesa_deploy.nodes.recorder --out runs/run.mcap [zenoh flags]``. The file is flushed every
``--flush-period`` seconds, so a SIGKILL loses at most that much and ``mesa-deploy recover`` completes
it; SIGINT/SIGTERM close it properly (summary + footer).

Latched topics (``map``, ``tf_static``) are also asked for with a zenoh query until answered, so a
recorder that joins after their one publication (or is restarted) still has them; a latched sample
equal to the last one recorded for its topic is not written twice. With ``--expect NODE`` the node
becomes ready (ready file) only after it has recorded a diagnostics message of every named node, so a
launcher that waits for it knows the recorder hears them all.
"""

from __future__ import annotations

import argparse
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
    """A :class:`BusRecorder` that writes a latched topic's value once (until it changes)."""

    def __init__(self, bus: Any, recorder: McapRecorder) -> None:
        self._latched = {t.name for t in bus.topics.values() if t.qos.latched}
        self._last: dict[str, bytes] = {}
        self.seen: set[str] = set()
        self._guard = threading.Lock()
        self.heard: set[str] = set()  # names of the nodes whose diagnostics were recorded
        super().__init__(bus, recorder)

    def _on_sample(self, key: str, payload: bytes, encoding: str, attachment: bytes | None = None) -> None:
        name = (topic_for_key(key, self._namespace) or "").lstrip("/")
        if name in self._latched:
            with self._guard:
                if self._last.get(name) == payload:
                    return
                self._last[name] = payload
                self.seen.add(name)
        elif name == "diagnostics":
            try:
                names = {st.name for st in decode(DiagnosticArray, payload, self.bus.codec).statuses}
            except CodecError:
                names = set()
            with self._guard:
                self.heard |= names
        super()._on_sample(key, payload, encoding, attachment)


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
    p.add_argument("--nice", type=int, default=DEFAULT_NICE,
                   help="raise the process's niceness by this much (0: leave it): the recorder is not on "
                        "the control path and yields the CPU to the nodes that are")  # fmt: skip


def setup(ctx: NodeContext) -> Any:
    out = Path(ctx.args.out)
    if not out.parent.exists():
        raise MesaError(f"{out}: directory {out.parent} does not exist")
    rec = McapRecorder(out, ctx.bus.codec, RecorderConfig(flush_period_s=ctx.args.flush_period))
    sink = LatchedOnceRecorder(ctx.bus, rec)
    if ctx.args.nice:  # only once recording: a restart at nice 10 on a busy machine starts (and records) later
        ctx.health.values["nice"] = os.nice(ctx.args.nice)
    ctx.health.values["file"] = str(out)
    latched = [t for t in ctx.bus.topics.values() if t.qos.latched]
    deadline = time.monotonic() + ctx.args.expect_timeout
    while not set(ctx.args.expect) <= sink.heard:
        if time.monotonic() > deadline or ctx.stop.wait(0.05):
            rec.close()
            missing = sorted(set(ctx.args.expect) - sink.heard)
            raise MesaError(f"recorder: no diagnostics from {missing} within {ctx.args.expect_timeout:.0f} s")

    def spin(ctx: NodeContext) -> None:
        try:
            while not ctx.stop.wait(0.2):
                fetch_latched(ctx.bus, [t for t in latched if t.name not in sink.seen], sink)
                ctx.health.values.update(messages=rec.count, skipped=sum(sink.skipped.values()),
                                         undecodable=sum(sink.undecodable.values()),
                                         duplicates=sum(sink.duplicates.values()))
        finally:
            sink.subscription.undeclare()
            rec.close()
            bad = sum(sink.undecodable.values())
            print(f"recorder: {rec.count} messages written to {out}"
                  + (f"; {bad} undecodable payloads not recorded ({sink.last_undecodable})" if bad else ""),
                  file=sys.stderr)  # fmt: skip

    return spin


def main(argv: list[str] | None = None) -> int:
    return run_node("recorder", argv, add_arguments, setup)


if __name__ == "__main__":
    sys.exit(main())
