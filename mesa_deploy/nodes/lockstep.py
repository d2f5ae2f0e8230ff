"""Lockstep bookkeeping of the sim node: answers paired with scans by stamp, and the resend timer.

:class:`AnswerBook` keeps the ``cmd_vel`` answering each scan, keyed by the stamp of the scan it
answers (the TwistStamped header on Jazzy; on Humble the attachment of
:mod:`mesa_deploy.bus.stamp_tag`). Pairing by stamp, not by count, means an extra command — a node's
answer replayed after a resend, a stale one from before a restart, a stranger's — cannot shift the
command → step mapping: the first answer to a published scan stamp is kept, a second one is a
duplicate, a command for a stamp the sim never published is unexpected, one without a stamp is
unstamped; all three are dropped and counted (the sim reports them per episode).

:class:`ResendTimer` is how long the sim waits for an answer before it re-publishes the step's
inputs: the smoothed answer latency plus four deviations (Jacobson/Karels, as TCP's retransmission
timeout, RFC 6298 §2), within ``[min_s, max_s]``. A loss on loopback is random, not congestion, so
the first ``flat`` resends of a step keep that timeout; after them it doubles per resend (RFC 6298
§5.5) up to ``max_s``, so a node being restarted (seconds) is waited for with few more resends. A
lost sample then costs about one answer latency, not a fixed two seconds.

Pure Python; no bus.
"""

from __future__ import annotations

import threading
import time


class AnswerBook:
    """``cmd_vel`` answers by the scan stamp they answer (see module doc). Thread-safe."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._expected: set[int] = set()
        self._answers: dict[int, tuple[float, float]] = {}
        self._arrival: dict[int, float] = {}
        self.duplicates = 0
        self.unexpected = 0
        self.unstamped = 0
        self.last_mismatch = ""

    def new_episode(self) -> None:
        """Forget the last episode's stamps (a late answer to one of them is then unexpected)."""
        with self._cond:
            self._expected.clear()
            self._answers.clear()
            self._arrival.clear()

    def expect(self, stamp_ns: int) -> None:
        """A scan stamped ``stamp_ns`` is about to be published: an answer to it is welcome."""
        with self._cond:
            self._expected.add(int(stamp_ns))

    def add(self, v_mps: float, w_radps: float, stamp_ns: int | None) -> str:
        """Record one command; returns ``"answer"``, ``"duplicate"``, ``"unexpected"`` or ``"unstamped"``."""
        with self._cond:
            if stamp_ns is None:
                self.unstamped += 1
                self.last_mismatch = "cmd_vel without the stamp of the scan it answers"
                return "unstamped"
            stamp_ns = int(stamp_ns)
            if stamp_ns in self._answers:
                self.duplicates += 1
                return "duplicate"
            if stamp_ns not in self._expected:
                self.unexpected += 1
                self.last_mismatch = f"cmd_vel for stamp {stamp_ns}, which this episode never published"
                return "unexpected"
            self._answers[stamp_ns] = (float(v_mps), float(w_radps))
            self._arrival[stamp_ns] = time.perf_counter()
            self._cond.notify_all()
            return "answer"

    def wait(self, stamp_ns: int, timeout_s: float) -> bool:
        """Block until the answer to ``stamp_ns`` is in; False after ``timeout_s``."""
        with self._cond:
            return self._cond.wait_for(lambda: stamp_ns in self._answers, timeout_s)

    def get(self, stamp_ns: int) -> tuple[float, float]:
        with self._cond:
            return self._answers[stamp_ns]

    def arrival(self, stamp_ns: int) -> float | None:
        """``time.perf_counter()`` when the answer to ``stamp_ns`` arrived; None if it did not."""
        with self._cond:
            return self._arrival.get(stamp_ns)

    def latencies(self, stamps: list[int], pub_times: list[float]) -> list[float]:
        """Scan published → its answer received [s], for the answered ones of ``stamps``."""
        with self._cond:
            return [
                self._arrival[s] - t for s, t in zip(stamps, pub_times, strict=True) if s in self._arrival
            ]

    def counters(self) -> dict[str, int]:
        with self._cond:
            return {"cmd_duplicates": self.duplicates, "cmd_unexpected": self.unexpected,
                    "cmd_unstamped": self.unstamped}  # fmt: skip


class ResendTimer:
    """Adaptive resend timeout (module doc). ``wait(n)``: how long to wait after the step's ``n``-th
    resend (0: its first publication); ``observe(latency)`` with each answer's latency from the last
    time its inputs were sent. (Karn's rule would learn nothing from resent steps; on a lossy link most
    steps are, and the timer would stay at its start-up value. An answer to an earlier send reads
    short, which only errs toward resending sooner, bounded by ``min_s``.)"""

    def __init__(self, min_s: float = 0.05, max_s: float = 2.0, flat: int = 4, alpha: float = 0.125,
                 beta: float = 0.25) -> None:  # fmt: skip
        if not 0 < min_s <= max_s:
            raise ValueError(f"ResendTimer: need 0 < min_s <= max_s, got {min_s}, {max_s}")
        self.min_s, self.max_s, self.flat = float(min_s), float(max_s), int(flat)
        self.alpha, self.beta = alpha, beta  # RFC 6298 §2.3 gains
        self.srtt: float | None = None
        self.rttvar = 0.0

    def observe(self, latency_s: float) -> None:
        r = max(0.0, float(latency_s))
        if self.srtt is None:  # RFC 6298 §2.2
            self.srtt, self.rttvar = r, r / 2
        else:  # §2.3
            self.rttvar = (1 - self.beta) * self.rttvar + self.beta * abs(self.srtt - r)
            self.srtt = (1 - self.alpha) * self.srtt + self.alpha * r

    def timeout(self) -> float:
        if self.srtt is None:
            return self.max_s  # nothing measured yet (start-up: first traces, connections)
        return min(self.max_s, max(self.min_s, self.srtt + 4 * self.rttvar))

    def wait(self, resends: int) -> float:
        base = self.timeout()
        return base if resends <= self.flat else min(self.max_s, base * 2.0 ** (resends - self.flat))
