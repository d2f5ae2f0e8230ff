"""Fault injection on the receiving side of the bus: drop, delay and jitter subscribed samples.

A lossy Wi-Fi link or a loaded robot computer loses best-effort samples and delivers the rest late
and out of order. :class:`FaultInjector` reproduces that inside one process, on purpose, for the
reliability tests (docs/reliability.md) and ``mesa-deploy sim --fault-drop 0.2 --fault-delay-ms 50``:

* every sample of a subscription whose topic matches :attr:`FaultConfig.topics` is dropped with
  probability ``drop_prob``;
* a kept sample is delivered ``delay_s + U(-jitter_s, +jitter_s)`` (clipped at 0) seconds later by
  one scheduler thread, so with jitter samples can overtake each other;
* each (scope, topic) pair has its own random stream seeded from ``(seed, scope, topic)``: the faults
  a topic gets depend only on the seed and on how many samples of that topic arrived before, not on
  thread timing, and two nodes with the same seed do not drop the same samples.

Only the sample stream of :meth:`Bus.subscribe <mesa_deploy.bus.node_io.Bus.subscribe>` is affected:
queries (``Bus.get``, the latched fetch of ``map``) and raw subscriptions (the recorder records what
was on the wire) are not, and neither is anything published.
"""

from __future__ import annotations

import fnmatch
import heapq
import itertools
import logging
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from ..errors import ConfigError

log = logging.getLogger(__name__)

# Periodic streams: losing one sample is what a lossy link does. One-shot topics (goal_pose,
# initialpose), latched ones (map, tf_static) and diagnostics are left alone unless asked for.
DEFAULT_FAULT_TOPICS = ("scan", "odom", "tf", "clock", "amcl_pose", "particle_cloud", "humans", "humans/markers",
                        "subgoal", "plan", "cmd_vel")  # fmt: skip


@dataclass(frozen=True)
class FaultConfig:
    """What to do to subscribed samples (see module doc). The default does nothing."""

    drop_prob: float = 0.0  # probability that a matching sample is dropped [0, 1)
    delay_s: float = 0.0  # added delivery delay of a kept sample [s]
    jitter_s: float = 0.0  # uniform ± jitter added to the delay (result clipped at 0) [s]
    seed: int = 0  # seeds the per-topic random streams
    topics: tuple[str, ...] = DEFAULT_FAULT_TOPICS  # fnmatch patterns on topic names ("*" = all)

    def __post_init__(self) -> None:
        if not 0.0 <= self.drop_prob < 1.0:
            raise ConfigError(f"FaultConfig: field 'drop_prob' must be in [0, 1), got {self.drop_prob!r}")
        for k in ("delay_s", "jitter_s"):
            v = getattr(self, k)
            if not (v >= 0.0 and v < 60.0):
                raise ConfigError(f"FaultConfig: field '{k}' must be in [0, 60) s, got {v!r}")
        if isinstance(self.topics, str) or not all(isinstance(t, str) and t for t in self.topics):
            raise ConfigError(
                f"FaultConfig: field 'topics' must be a tuple of non-empty patterns, got {self.topics!r}"
            )

    @property
    def enabled(self) -> bool:
        return self.drop_prob > 0.0 or self.delay_s > 0.0 or self.jitter_s > 0.0

    def matches(self, topic_name: str) -> bool:
        """True when ``topic_name`` (table name, no leading ``/``) matches one of :attr:`topics`."""
        name = topic_name.lstrip("/")
        return any(fnmatch.fnmatchcase(name, pat.lstrip("/")) for pat in self.topics)


def parse_topics(text: str) -> tuple[str, ...]:
    """``"scan,odom , cmd_vel"`` → ``("scan", "odom", "cmd_vel")``. Raises ConfigError when empty."""
    items = tuple(t.strip() for t in text.split(",") if t.strip())
    if not items:
        raise ConfigError(f"--fault-topics: expected comma-separated topic patterns, got {text!r}")
    return items


class FaultInjector:
    """Applies a :class:`FaultConfig` to the samples of one process's subscriptions.

    ``wrap(topic, deliver)`` returns the function a subscription should call with each payload;
    it drops, delays or passes the payload on to ``deliver``. Counters: :attr:`dropped`,
    :attr:`delayed`, :attr:`passed` (per topic).
    """

    def __init__(self, config: FaultConfig, scope: str = "") -> None:
        self.config = config
        self.scope = scope
        self.dropped: dict[str, int] = {}
        self.delayed: dict[str, int] = {}
        self.passed: dict[str, int] = {}
        self._rngs: dict[str, random.Random] = {}
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._queue: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = itertools.count()
        self._closed = False
        self._thread: threading.Thread | None = None

    def _rng(self, topic: str) -> random.Random:
        rng = self._rngs.get(topic)
        if rng is None:  # str seeds are hashed with SHA-512: stable across processes and runs
            rng = self._rngs[topic] = random.Random(f"{self.config.seed}/{self.scope}/{topic}")
        return rng

    def decide(self, topic: str) -> float | None:
        """None: drop this sample; else its delivery delay [s] (0 = now). Counts the decision."""
        cfg = self.config
        with self._lock:
            rng = self._rng(topic)
            if cfg.drop_prob > 0.0 and rng.random() < cfg.drop_prob:
                self.dropped[topic] = self.dropped.get(topic, 0) + 1
                return None
            delay = cfg.delay_s + (rng.uniform(-cfg.jitter_s, cfg.jitter_s) if cfg.jitter_s > 0 else 0.0)
            delay = max(0.0, delay)
            counter = self.delayed if delay > 0.0 else self.passed
            counter[topic] = counter.get(topic, 0) + 1
            return delay

    def wrap(self, topic: str, deliver: Callable[[bytes], None]) -> Callable[[bytes], None]:
        """``deliver`` itself for topics that do not match; else a faulty front for it."""
        if not (self.config.enabled and self.config.matches(topic)):
            return deliver

        def faulty(payload: bytes) -> None:
            delay = self.decide(topic)
            if delay is None:
                return
            if delay == 0.0:
                deliver(payload)
            else:
                self._schedule(delay, lambda: deliver(payload))

        return faulty

    def _schedule(self, delay_s: float, fn: Callable[[], None]) -> None:
        with self._cond:
            if self._closed:
                return
            heapq.heappush(self._queue, (time.monotonic() + delay_s, next(self._seq), fn))
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name=f"faults-{self.scope}", daemon=True)
                self._thread.start()
            self._cond.notify()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._closed and (not self._queue or self._queue[0][0] > time.monotonic()):
                    timeout = None if not self._queue else max(0.0, self._queue[0][0] - time.monotonic())
                    self._cond.wait(timeout)
                if self._closed:
                    return
                _, _, fn = heapq.heappop(self._queue)
            try:
                fn()  # outside the lock: the callback may take the node's lock
            except Exception:  # the subscription counts its own errors; keep delivering
                log.exception("delayed delivery failed")

    def close(self) -> None:
        """Stop the scheduler; samples still waiting are discarded."""
        with self._cond:
            self._closed = True
            self._queue.clear()
            self._cond.notify_all()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(1.0)

    def counters(self) -> dict[str, int]:
        """Totals for diagnostics: ``faults/dropped``, ``faults/delayed``, ``faults/passed``."""
        with self._lock:
            return {"faults/dropped": sum(self.dropped.values()), "faults/delayed": sum(self.delayed.values()),
                    "faults/passed": sum(self.passed.values())}  # fmt: skip
