"""The declarative node base: a node states its inputs, outputs, periodic work and health; the base does the rest.

A pipeline node subclasses :class:`StampedNode`::

    class PlannerNode(StampedNode):
        name = "planner"
        inputs = ("amcl_pose",)              # joined on header stamp
        outputs = ("subgoal", "plan")

        def setup(self) -> None: ...         # the pure core, extra subscriptions (self.subscribe)
        def on_inputs(self, got, stamp_ns):  # one complete input set → its answer (self.send) or None
            ...

    setup, main = PlannerNode.start, PlannerNode.main   # the node-module contract of nodes/runtime.py

and gets, from the base:

* **join on stamp** (:class:`~.sync.StampedInputs`): one call of :meth:`StampedNode.on_inputs` per stamp,
  once every input has it (the pipeline stamps every output with its scan's stamp);
* **the latest-answer cache and replay**: what ``on_inputs`` sent (:meth:`StampedNode.send`, at once, so a
  node can send part of its answer before a slow step) is remembered; a
  repeated input stamp (a lockstep retry, or the restore after a restart) re-sends it instead of computing
  again, so no state is updated twice;
* **delayed and reordered inputs**: a sample older than the freshest already seen on its topic is dropped
  and counted (``late/<topic>`` in the diagnostics), on the joined inputs and on every subscription made
  with ``stamped=True``; the age of a sample is judged on its own stamp (:attr:`StampedNode.clock`, a
  :class:`~.sync.StampClock`: ``--stamp-clock wall`` when stamps are the wall clock, else anchored on the
  least-delayed input), never on its arrival;
* **health**: ``/diagnostics`` every ``--diag-period`` (:mod:`.runtime`), with the input counters and the
  node's :meth:`StampedNode.health_values` after each answer;
* **periodic work** (:meth:`StampedNode.every`, under the node's lock) and **lockstep**
  (:attr:`StampedNode.lockstep`: no wall-clock rules; the sim waits for every answer).

The process frame (flags, signals, bus session, ready file, heartbeat) is :func:`.runtime.run_node`.
"""

from __future__ import annotations

import argparse
import threading
from collections.abc import Callable
from typing import Any, ClassVar

from .runtime import NodeContext, run_node
from .sync import StampClock, StampedInputs

Answer = list[tuple[Callable[[Any], Any], Any]]  # (publish, what it published) pairs: StampedNode.send


class StampedNode:
    """Base of the pipeline nodes (module doc). Subclasses set :attr:`name`, :attr:`inputs` and implement
    :meth:`setup` and :meth:`on_inputs`; ``add_arguments`` adds the node's own flags."""

    name: ClassVar[str] = ""
    inputs: tuple[str, ...] = ()  # joined on header stamp (setup may change it, e.g. by mode)
    replay_on: tuple[str, ...] | None = None  # inputs whose repeated stamp re-sends the answer (None: all)
    outputs: tuple[str, ...] = ()  # topics with a publisher in self.pub

    def __init__(self, ctx: NodeContext) -> None:
        self.ctx = ctx
        self.args = ctx.args
        self.lockstep = bool(ctx.args.lockstep)
        self.clock = StampClock(ctx.args.stamp_clock)
        self.pub: dict[str, Any] = {}
        self.gate: StampedInputs | None = None
        self._freshest: dict[str, int] = {}
        self._late: dict[str, int] = {}

    # ------------------------------------------------------------------ what a node declares
    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        """The node's own flags (besides :func:`.runtime.base_parser`'s)."""

    def setup(self) -> None:
        """Build the pure core, subscribe the extra topics; runs before the inputs are subscribed."""

    def on_inputs(self, got: dict[str, Any], stamp_ns: int) -> Answer | None:
        """One complete input set (``{topic: record}``, all stamped ``stamp_ns``) → the answer it sent
        (:meth:`send` pairs) to remember, or None (no answer: nothing is remembered, a repeat computes again)."""
        raise NotImplementedError

    def health_values(self) -> dict[str, Any]:
        """Values for the node's diagnostics status after each answer."""
        return {}

    # ------------------------------------------------------------------ what the base offers
    @staticmethod
    def send(publish: Callable[[Any], Any], record: Any) -> tuple[Callable[[Any], Any], Any]:
        """Publish ``record`` now; the pair to put in the answer (a replay re-sends what was published)."""
        return publish, publish(record)

    def publisher(self, topic: Any) -> Any:
        return self.ctx.bus.publisher(topic)

    def subscribe(self, topic: str, callback: Callable[[Any], None], stamped: bool = False) -> None:
        """Subscribe under the node's lock; ``stamped``: drop (and count) a sample older than the freshest one
        of ``topic`` and feed the stamp clock."""
        if not stamped:
            self.ctx.subscribe(topic, callback)
            return
        self._late.setdefault(topic, 0)

        def fresh(rec: Any) -> None:
            if self._is_late(topic, rec.stamp_ns):
                return
            callback(rec)

        self.ctx.subscribe(topic, fresh)

    def every(self, period_s: float, fn: Callable[[], None], name: str = "periodic") -> None:
        """Run ``fn`` every ``period_s`` seconds of wall time under the node's lock until the node stops."""

        def loop() -> None:
            while not self.ctx.stop.wait(period_s):
                with self.ctx.lock:
                    fn()

        threading.Thread(target=loop, name=f"{self.name}-{name}", daemon=True).start()

    def reset_inputs(self) -> None:
        """Forget the pending join and the last answer (a new episode, a re-localised robot, a new goal)."""
        if self.gate is not None:
            self.gate.reset()

    def counters(self) -> dict[str, int]:
        out = {} if self.gate is None else self.gate.counters()
        out.update({f"late/{t}": n for t, n in self._late.items()})
        return out

    # ------------------------------------------------------------------ the machinery
    def _is_late(self, topic: str, stamp_ns: int) -> bool:
        stamp_ns = int(stamp_ns)
        newest = self._freshest.get(topic)
        if newest is not None and stamp_ns < newest:
            self._late[topic] += 1
            return True
        self._freshest[topic] = stamp_ns
        self.clock.observe(stamp_ns)
        return False

    def _offer(self, topic: str, rec: Any) -> None:
        assert self.gate is not None
        got = self.gate.offer(topic, rec.stamp_ns, rec)
        if got == "late":
            return
        self.clock.observe(rec.stamp_ns)
        if got == "replay":  # the lockstep sim pairs by stamp and drops duplicates
            self.gate.replay()
            return
        if not isinstance(got, dict):
            return
        answer = self.on_inputs(got, int(rec.stamp_ns))
        if answer is None:
            return
        self.gate.remember(rec.stamp_ns, answer)
        self.ctx.health.values.update(self.counters())
        self.ctx.health.values.update(self.health_values())

    def _start(self) -> None:
        for topic in self.outputs:
            self.pub[topic] = self.publisher(topic)
        self.setup()
        if self.inputs:
            self.gate = StampedInputs(tuple(self.inputs), self.replay_on)
            for topic in self.inputs:
                self.ctx.subscribe(topic, lambda rec, topic=topic: self._offer(topic, rec))

    @classmethod
    def start(cls, ctx: NodeContext) -> StampedNode:
        """The node on an open context: publishers, :meth:`setup`, then the input subscriptions (the
        ``setup(ctx)`` of :func:`.runtime.run_node`'s node-module contract)."""
        node = cls(ctx)
        node._start()
        return node

    @classmethod
    def main(cls, argv: list[str] | None = None) -> int:
        def setup(ctx: NodeContext) -> None:  # no spin: the node works in its callbacks and timers
            cls.start(ctx)

        return run_node(cls.name, argv, cls.add_arguments, setup)
