"""Exact-stamp joins between topics, and the answer cache that makes lockstep retries idempotent.

Every node of the pipeline stamps its outputs with the stamp of the scan they derive from (DESIGN §7:
"nodes stamp with the time of the data they used"), so a node that needs several inputs for one
control step joins them on equal stamps. :class:`StampJoin` keeps the last few messages of each
input and fires once per stamp, when every input has it; older stamps are discarded.

Lockstep retries: the sim node re-publishes a step when no ``cmd_vel`` came back in time (a sample
lost while the sessions were still connecting, or a node restarted). A node that gets an input stamp
it already handled re-sends what it answered then (:class:`AnswerCache`) instead of computing again,
so state (particle filter, tracker) is never updated twice and the chain completes.

:class:`StampedInputs` puts the two together with the freshness rule for delayed and reordered samples,
and :class:`StampClock` judges a sample's age on its own stamp (the node base, :mod:`.base`, uses both).

Pure Python; no bus.
"""

from __future__ import annotations

import time
from collections import OrderedDict, deque
from collections.abc import Callable
from typing import Any


class StampJoin:
    """Join messages from ``inputs`` on equal ``stamp_ns``.

    ``add(name, stamp_ns, msg)`` returns ``{name: msg}`` for every input when the set for
    ``stamp_ns`` is complete for the first time, else None. A stamp at or below the last completed
    one is ignored (returns None; :attr:`late` counts it). At most ``depth`` stamps are kept per input.
    """

    def __init__(self, inputs: tuple[str, ...], depth: int = 32) -> None:
        if not inputs:
            raise ValueError("StampJoin needs at least one input")
        self.inputs = tuple(inputs)
        self.depth = depth
        self._buf: dict[str, OrderedDict[int, Any]] = {n: OrderedDict() for n in inputs}
        self.last_stamp_ns: int | None = None
        self.late = 0
        self.completed = 0

    def reset(self) -> None:
        for b in self._buf.values():
            b.clear()
        self.last_stamp_ns = None

    def add(self, name: str, stamp_ns: int, item: Any) -> dict[str, Any] | None:
        if name not in self._buf:
            raise KeyError(f"StampJoin: unknown input {name!r}; inputs are {list(self.inputs)}")
        stamp_ns = int(stamp_ns)
        if self.last_stamp_ns is not None and stamp_ns <= self.last_stamp_ns:
            self.late += 1
            return None
        buf = self._buf[name]
        buf[stamp_ns] = item
        while len(buf) > self.depth:
            buf.popitem(last=False)
        if not all(stamp_ns in self._buf[n] for n in self.inputs):
            return None
        out = {n: self._buf[n][stamp_ns] for n in self.inputs}
        for b in self._buf.values():
            for s in [s for s in b if s <= stamp_ns]:
                del b[s]
        self.last_stamp_ns = stamp_ns
        self.completed += 1
        return out


class AnswerCache:
    """Remembers what a node published for its last handled stamp, to re-send on a retry.

    ``check(stamp_ns)``: ``"new"`` (handle it), ``"repeat"`` (re-send :meth:`replay`) or ``"old"``
    (ignore). ``remember(stamp_ns, [(publish_fn, payload), ...])`` after handling.
    """

    def __init__(self) -> None:
        self.stamp_ns: int | None = None
        self._answers: list[tuple[Callable[[Any], Any], Any]] = []
        self.replays = 0

    def reset(self) -> None:
        self.stamp_ns = None
        self._answers = []

    def check(self, stamp_ns: int) -> str:
        if self.stamp_ns is None or stamp_ns > self.stamp_ns:
            return "new"
        return "repeat" if stamp_ns == self.stamp_ns else "old"

    def remember(self, stamp_ns: int, answers: list[tuple[Callable[[Any], Any], Any]]) -> None:
        self.stamp_ns = int(stamp_ns)
        self._answers = list(answers)

    def replay(self) -> None:
        self.replays += 1
        for publish, payload in self._answers:
            publish(payload)


class StampedInputs:
    """A node's declared inputs: per-topic freshness, the exact-stamp join and the answer cache in one gate.

    ``offer(topic, stamp_ns, item)`` returns what to do with one sample:

    * ``"late"``: its stamp is older than the freshest already seen on ``topic`` (a delayed or reordered
      sample): dropped, counted in :attr:`late` (a sample is never used after a newer one of its topic);
    * ``"replay"``: its stamp is the one last answered and ``topic`` is in ``replay_on``: re-send the answer
      (:meth:`replay`; a lockstep retry), never compute twice;
    * ``"old"``: at or below the last answered stamp otherwise: ignored;
    * ``"wait"``: kept until every input has its stamp;
    * a ``{topic: item}`` dict: the set for a new stamp is complete; handle it, then :meth:`remember`.

    :meth:`reset` (a new episode, a re-localised robot) forgets the join and the answer, not the freshness.
    """

    def __init__(
        self, topics: tuple[str, ...], replay_on: tuple[str, ...] | None = None, depth: int = 32
    ) -> None:
        self.topics = tuple(topics)
        self.join = StampJoin(self.topics, depth)
        self.cache = AnswerCache()
        self.replay_on = frozenset(self.topics if replay_on is None else replay_on)
        self.freshest: dict[str, int] = {}
        self.late: dict[str, int] = dict.fromkeys(self.topics, 0)

    def offer(self, topic: str, stamp_ns: int, item: Any) -> str | dict[str, Any]:
        stamp_ns = int(stamp_ns)
        newest = self.freshest.get(topic)
        if newest is not None and stamp_ns < newest:
            self.late[topic] += 1
            return "late"
        self.freshest[topic] = stamp_ns
        st = self.cache.check(stamp_ns)
        if st == "repeat":
            return "replay" if topic in self.replay_on else "old"
        if st == "old":
            return "old"
        got = self.join.add(topic, stamp_ns, item)
        return "wait" if got is None else got

    def replay(self) -> None:
        self.cache.replay()

    def remember(self, stamp_ns: int, answers: list[tuple[Callable[[Any], Any], Any]]) -> None:
        self.cache.remember(stamp_ns, answers)

    def reset(self) -> None:
        self.join.reset()
        self.cache.reset()

    def counters(self) -> dict[str, int]:
        """``replays`` and ``late/<topic>`` (samples dropped as older than their topic's freshest)."""
        return {"replays": self.cache.replays, **{f"late/{t}": n for t, n in self.late.items()}}


STAMP_CLOCKS = ("data", "wall")


class StampClock:
    """The current time on the stamp clock, to judge a sample's age by its own stamp (not by its arrival).

    ``source="wall"``: stamps are wall-clock time (``time.time_ns()``): a robot whose clock is synchronised
    with this computer's (as Nav2 assumes for its ``transform_tolerance``), or the sim in real-time mode,
    which anchors its stamps to the wall clock. The age of a sample is then exact, a delay common to
    every input included.

    ``source="data"`` (no common clock): the stamp clock is anchored on the least-delayed sample of the
    last ``window_s``: ``now = max_k(stamp_k − arrival_k) + local_now`` over the samples :meth:`observe`
    saw (a sliding-window maximum). A sample delayed, or reordered, more than the fastest recent one is
    seen as old by that much; a delay common to every input is not seen.
    """

    def __init__(self, source: str = "data", window_s: float = 2.0) -> None:
        if source not in STAMP_CLOCKS:
            raise ValueError(f"StampClock: source must be one of {STAMP_CLOCKS}, got {source!r}")
        self.source = source
        self.window_ns = int(window_s * 1e9)
        self._offsets: deque[tuple[int, int]] = deque()  # (arrival, stamp - arrival), offsets decreasing

    def observe(self, stamp_ns: int, arrival_ns: int | None = None) -> None:
        """A sample stamped ``stamp_ns`` arrived now (``time.monotonic_ns()``, or ``arrival_ns``)."""
        if self.source == "wall":
            return
        t = time.monotonic_ns() if arrival_ns is None else int(arrival_ns)
        off = int(stamp_ns) - t
        q = self._offsets
        while q and q[-1][1] <= off:
            q.pop()
        q.append((t, off))
        while q[0][0] < t - self.window_ns:
            q.popleft()

    def now_ns(self, local_ns: int | None = None) -> int | None:
        """Now on the stamp clock; None (data source) before any sample."""
        if self.source == "wall":
            return time.time_ns()
        t = time.monotonic_ns() if local_ns is None else int(local_ns)
        q = self._offsets
        while len(q) > 1 and q[0][0] < t - self.window_ns:
            q.popleft()
        return None if not q else q[0][1] + t

    def age_s(self, stamp_ns: int, local_ns: int | None = None) -> float:
        """How old a sample stamped ``stamp_ns`` is now [s] (0 while the clock knows nothing)."""
        now = self.now_ns(local_ns)
        return 0.0 if now is None else (now - int(stamp_ns)) * 1e-9
