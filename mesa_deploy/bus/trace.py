"""Opt-in bus tracing: when and how long each sample is handled, per process, for latency analysis.

With ``MESA_BUS_TRACE=DIR`` in the environment, every :class:`~.node_io.Bus` of the process logs

* ``pub``: topic, stamp, and ``CLOCK_MONOTONIC`` [ns] at encode start, at the zenoh ``put`` and after it;
* ``rx``: topic, stamp, and the time the payload reached our handler (before decoding) and the time
  the callback returned;
* ``gc``: every garbage collection of the process: ``gen0``/``gen1``/``gen2``, the objects it freed,
  its start and end (Python's ``gc.callbacks``), so a pause in a node shows up beside the samples;

and writes them at interpreter exit to ``DIR/<process>-<pid>.tsv`` (``process``: the script or
``-m`` module's file name, e.g. ``policy``). ``CLOCK_MONOTONIC`` is system-wide on Linux, so times from
different processes of one machine compare directly (``tools/bench/stack_trace.py`` joins them). The
stamp is the record's ``stamp_ns`` (-1 for a record without one, or a raw-bytes re-send).

Off by default; when off, the cost is one ``None`` check per sample. At most :data:`MAX_EVENTS`
events are kept per process (the oldest stay; later ones are counted as dropped).
"""

from __future__ import annotations

import atexit
import gc
import os
import sys
import threading
import time
from pathlib import Path

ENV = "MESA_BUS_TRACE"
MAX_EVENTS = 2_000_000


class BusTrace:
    """The process-wide event log (one per process, shared by its buses)."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.events: list[tuple] = []
        self.dropped = 0
        # re-entrant: a collection can start while this thread holds the lock (an allocation in write()),
        # and its callback adds an event
        self._lock = threading.RLock()
        self._gc_start = 0
        gc.callbacks.append(self._on_gc)
        atexit.register(self.write)

    def _on_gc(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._gc_start = time.monotonic_ns()
        else:
            self.add(
                ("gc", f"gen{info['generation']}", info["collected"], self._gc_start, time.monotonic_ns())
            )

    def add(self, event: tuple) -> None:
        with self._lock:
            if len(self.events) < MAX_EVENTS:
                self.events.append(event)
            else:
                self.dropped += 1

    def write(self) -> Path | None:
        """Write the log (at exit); None when the directory is gone (a caller's temporary one)."""
        if not self.directory.is_dir():
            return None
        name = Path(sys.argv[0]).stem if sys.argv and sys.argv[0] else "python"
        path = self.directory / f"{name}-{os.getpid()}.tsv"
        with self._lock:
            lines = ["\t".join(map(str, e)) for e in self.events]
            dropped = self.dropped
        path.write_text(f"# {name} dropped {dropped}\n" + "\n".join(lines) + ("\n" if lines else ""))
        return path


_trace: BusTrace | None = None
_trace_lock = threading.Lock()


def get_trace() -> BusTrace | None:
    """The process's trace when ``MESA_BUS_TRACE`` names a directory, else None (created on first use)."""
    global _trace
    directory = os.environ.get(ENV)
    if not directory:
        return None
    with _trace_lock:
        if _trace is None:
            d = Path(directory)
            d.mkdir(parents=True, exist_ok=True)
            _trace = BusTrace(d)
        return _trace


def now_ns() -> int:
    return time.monotonic_ns()


def read_traces(directory: Path) -> dict[str, list[tuple]]:
    """Every ``*.tsv`` of ``directory`` → ``{process name: [(kind, topic, stamp, t1, t2[, t3]), ...]}``
    with integer stamps and times (a process name seen twice, e.g. a restarted node, is merged)."""
    out: dict[str, list[tuple]] = {}
    for f in sorted(Path(directory).glob("*.tsv")):
        lines = f.read_text().splitlines()
        if not lines or not lines[0].startswith("# "):
            continue
        name = lines[0].split()[1]
        events = out.setdefault(name, [])
        for line in lines[1:]:
            kind, topic, *nums = line.split("\t")
            events.append((kind, topic, *map(int, nums)))
    return out
