"""What every node process shares: flags, signals, the bus session, a lock, health and diagnostics.

A node module defines ``add_arguments(parser)`` and ``setup(ctx) -> spin | None`` and ends with::

    def main(argv=None) -> int:
        return run_node("planner", argv, add_arguments, setup)

:func:`run_node` parses the node's flags plus the zenoh flags, turns SIGINT/SIGTERM into a stop
request, opens the :class:`~mesa_deploy.bus.Bus`, calls ``setup`` (which declares publishers and
subscriptions through :meth:`NodeContext.subscribe`, so every callback runs under the node's one
lock and a failing callback is counted and reported), touches ``--ready-file``, publishes
``diagnostics`` every ``--diag-period`` seconds of wall time (from before ``setup``, so a slow set-up
reports "starting" instead of looking hung), and runs ``spin(ctx)`` on the main
thread (or just waits) until stopped. Exit codes: 0 clean stop, 2 user/config error
(:class:`~mesa_deploy.errors.MesaError`, printed without a traceback); a crash propagates (Python
exits 1) and the supervisor restarts the node. A node started by the supervisor (environment variable
``MESA_DEPLOY_SUPERVISOR_PID``) stops by itself within ``--diag-period`` when that process disappears
(e.g. killed with SIGKILL), so no node outlives its launcher.

Logging: every node writes one line per event to standard error, which the supervisor sends to
``RUN_DIR/logs/NAME.log``: start-up (pid, flags), set-up time, the first message seen on each subscribed
topic, every change of the node's health (level and message, checked at each diagnostics period, so at
most one line per period), callback errors (the first 5, then every 100th), a summary of the health
values every ``--log-summary-period`` seconds (60 s) and at exit. Nodes add their own events with
:meth:`NodeContext.log` (the behaviour's transitions, planning failures, ...).

Fault injection (docs/reliability.md): ``--fault-drop P --fault-delay-ms MS --fault-jitter-ms MS
--fault-seed N --fault-topics 'scan,odom'`` make the node's own subscriptions lossy and late
(:mod:`mesa_deploy.bus.faults`, seeded per node name); the counters go out with the diagnostics.
"""

from __future__ import annotations

import argparse
import gc
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .. import malloc_tuning
from ..bus import Bus, add_zenoh_arguments, settings_from_args
from ..bus.faults import DEFAULT_FAULT_TOPICS, FaultConfig, parse_topics
from ..bus.messages import DiagnosticArray, DiagnosticStatus, OccupancyGrid
from ..errors import MesaError
from ..robot_description import ROBOT_NAMES
from .sync import STAMP_CLOCKS

_LEVEL_NAMES = {
    DiagnosticStatus.OK: "OK",
    DiagnosticStatus.WARN: "WARN",
    DiagnosticStatus.ERROR: "ERROR",
    DiagnosticStatus.STALE: "STALE",
}
SUPERVISOR_ENV = "MESA_DEPLOY_SUPERVISOR_PID"  # set by the supervisor; a node whose parent changes stops
Spin = Callable[["NodeContext"], None]
Setup = Callable[["NodeContext"], "Spin | None"]


class Health:
    """A node's self-reported state; becomes one DiagnosticStatus (name = node name)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.level = DiagnosticStatus.OK
        self.message = "starting"
        self.values: dict[str, Any] = {}
        self._lock = threading.Lock()

    def set(self, level: int, message: str) -> None:
        with self._lock:
            self.level, self.message = level, message

    def ok(self, message: str = "ok") -> None:
        self.set(DiagnosticStatus.OK, message)

    def warn(self, message: str) -> None:
        self.set(DiagnosticStatus.WARN, message)

    def error(self, message: str) -> None:
        self.set(DiagnosticStatus.ERROR, message)

    def status(self, stamp_ns: int = 0) -> DiagnosticArray:
        with self._lock:
            values = tuple((k, str(v)) for k, v in sorted(self.values.items()))
            st = DiagnosticStatus(self.level, self.name, self.message, "mesa-deploy", values)
        return DiagnosticArray(stamp_ns=stamp_ns, statuses=(st,))


class NodeContext:
    """Handed to a node's ``setup``: parsed args, the open bus, stop event, lock and health."""

    def __init__(self, name: str, args: argparse.Namespace, bus: Bus) -> None:
        self.name = name
        self.args = args
        self.bus = bus
        self.stop = threading.Event()
        self.lock = threading.RLock()
        self.health = Health(name)
        self.callback_errors = 0
        self.at_exit: list[Callable[[], None]] = []  # run after spin ends, before the session closes
        self._diag = bus.publisher("diagnostics")
        self._seen_topics: set[str] = set()
        self._logged_status: tuple[int, str] | None = None

    def log(self, message: str) -> None:
        """One line to the node's log (standard error): ``HH:MM:SS.mmm NAME: message``."""
        t = time.time()
        stamp = time.strftime("%H:%M:%S", time.gmtime(t)) + f".{int(t % 1 * 1000):03d}"
        print(f"{stamp} {self.name}: {message}", file=sys.stderr, flush=True)

    def publish_diag(self, array: DiagnosticArray) -> None:
        """Publish an extra DiagnosticArray at once (an event other nodes react to, e.g. a transition)."""
        self._diag.publish(array)

    def log_status_change(self) -> None:
        """Log the health's level and message if they changed since the last logged ones."""
        with self.health._lock:
            now = (self.health.level, self.health.message)
        if now != self._logged_status:
            self._logged_status = now
            self.log(f"{_LEVEL_NAMES.get(now[0], str(now[0]))}: {now[1]}")

    def log_summary(self, what: str = "summary") -> None:
        with self.health._lock:
            values = ", ".join(f"{k}={v}" for k, v in sorted(self.health.values.items()))
            msg = self.health.message
        self.log(f"{what}: {msg}; {values}")

    def subscribe(self, topic: str, callback: Callable[[Any], None]) -> Any:
        """Subscribe with ``callback`` run under :attr:`lock`; exceptions are counted and reported."""

        def locked(record: Any) -> None:
            with self.lock:
                if topic not in self._seen_topics:
                    self._seen_topics.add(topic)
                    self.log(f"first '{topic}' received")
                try:
                    callback(record)
                except MesaError as exc:
                    self.callback_errors += 1
                    self.health.error(f"{topic}: {exc}")
                    self._log_error(topic, str(exc))
                except Exception as exc:
                    self.callback_errors += 1
                    self.health.error(f"{topic}: {type(exc).__name__}: {exc}")
                    self._log_error(topic, f"{type(exc).__name__}: {exc}")
                    raise

        return self.bus.subscribe(topic, locked)

    def _log_error(self, topic: str, text: str) -> None:
        n = self.callback_errors
        if n <= 5 or n % 100 == 0:
            self.log(f"callback error #{n} on '{topic}': {text}")

    def publish_diagnostics(self, stamp_ns: int | None = None) -> None:
        self.health.values["callback_errors"] = self.callback_errors
        for sub in self.bus.subscriptions:  # undecodable payloads, per subscribed topic (never silent)
            if sub.topic is not None and sub.dropped:
                self.health.values[f"dropped/{sub.topic.name}"] = sub.dropped
        if self.bus.faults is not None:
            self.health.values.update(self.bus.faults.counters())
        self._diag.publish(self.health.status(time.time_ns() if stamp_ns is None else stamp_ns))

    def wait_for_map(self, timeout_s: float = 30.0) -> OccupancyGrid:
        """The latched ``map`` (asked for until it comes). Raises MesaError on timeout or stop."""
        deadline = time.monotonic() + timeout_s
        while not self.stop.is_set() and time.monotonic() < deadline:
            grid = self.bus.get("map", timeout_s=0.5)
            if grid is not None:
                return grid  # type: ignore[no-any-return]
            self.stop.wait(0.1)
        raise MesaError(f"{self.name}: no 'map' received within {timeout_s:.0f} s (is the map node running?)")


def base_parser(prog: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=description)
    p.add_argument("--ready-file", default=None, help="touch this file once subscribed (for the supervisor)")
    p.add_argument("--diag-period", type=float, default=1.0, help="seconds between diagnostics [s]")
    p.add_argument("--log-summary-period", type=float, default=60.0,
                   help="seconds between health summaries in the node's log [s]")  # fmt: skip
    p.add_argument("--lockstep", action="store_true",
                   help="deterministic lockstep with the sim node (no wall-clock watchdogs)")  # fmt: skip
    p.add_argument("--stamp-clock", choices=STAMP_CLOCKS, default="data",
                   help="how a sample's age is judged from its stamp: 'wall' (stamps are this computer's wall "
                        "clock: the real-time sim, a robot with a synchronised clock) or 'data' (against the "
                        "least-delayed recent input; mesa_deploy.nodes.sync.StampClock)")  # fmt: skip
    p.add_argument(
        "--robot",
        choices=ROBOT_NAMES,
        default="burger",
        help="TurtleBot3 model: LiDAR pose and firmware limits from its URDF (mesa_deploy.robot_description)",
    )
    add_fault_arguments(p)
    add_zenoh_arguments(p)
    return p


def add_fault_arguments(p: argparse.ArgumentParser) -> None:
    """``--fault-*`` flags (shared with ``mesa-deploy sim``, which passes them on to every node)."""
    g = p.add_argument_group("fault injection (tests; see docs/reliability.md)")
    g.add_argument(
        "--fault-drop",
        type=float,
        default=0.0,
        metavar="P",
        help="drop each subscribed sample of --fault-topics with probability P",
    )
    g.add_argument(
        "--fault-delay-ms", type=float, default=0.0, metavar="MS", help="deliver samples MS later [ms]"
    )
    g.add_argument(
        "--fault-jitter-ms",
        type=float,
        default=0.0,
        metavar="MS",
        help="± uniform jitter on the delay (reorders samples) [ms]",
    )
    g.add_argument(
        "--fault-seed", type=int, default=0, help="seed of the fault streams (mixed with the node name)"
    )
    g.add_argument("--fault-topics", default=",".join(DEFAULT_FAULT_TOPICS), metavar="LIST",
                   help="comma-separated topic patterns the faults apply to (default: the periodic streams)")  # fmt: skip


def fault_config_from_args(args: argparse.Namespace) -> FaultConfig | None:
    """The FaultConfig the ``--fault-*`` flags ask for; None when they ask for nothing. Raises ConfigError."""
    cfg = FaultConfig(drop_prob=args.fault_drop, delay_s=args.fault_delay_ms * 1e-3,
                      jitter_s=args.fault_jitter_ms * 1e-3, seed=args.fault_seed,
                      topics=parse_topics(args.fault_topics))  # fmt: skip
    return cfg if cfg.enabled else None


def fault_argv(cfg: FaultConfig | None) -> list[str]:
    """The node flags for ``cfg`` (inverse of :func:`fault_config_from_args`; [] for None)."""
    if cfg is None or not cfg.enabled:
        return []
    return ["--fault-drop", repr(cfg.drop_prob), "--fault-delay-ms", repr(cfg.delay_s * 1e3),
            "--fault-jitter-ms", repr(cfg.jitter_s * 1e3), "--fault-seed", str(cfg.seed),
            "--fault-topics", ",".join(cfg.topics)]  # fmt: skip


def run_node(name: str, argv: list[str] | None, add_arguments: Callable[[argparse.ArgumentParser], None],
             setup: Setup) -> int:  # fmt: skip
    """Run one node process until SIGINT/SIGTERM (or until its spin returns); see module doc."""
    parser = base_parser(f"python -m mesa_deploy.nodes.{name}", f"mesa-deploy {name} node")
    add_arguments(parser)
    args = parser.parse_args(argv)
    malloc_tuning.tune()
    logging.basicConfig(
        level=logging.WARNING, format=f"{name}: %(levelname)s: %(name)s: %(message)s"
    )  # node log
    try:
        settings = settings_from_args(args)
        faults = fault_config_from_args(args)
        with Bus(settings, faults=faults, fault_scope=name, ordered=True, node_name=f"mesa_{name}") as bus:
            ctx = NodeContext(name, args, bus)
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, lambda *_: ctx.stop.set())
            ctx.log(f"starting (pid {os.getpid()}): {' '.join(sys.argv[1:] if argv is None else argv)}")
            supervisor = os.environ.get(SUPERVISOR_ENV)

            def heartbeat() -> None:
                next_summary = time.monotonic() + args.log_summary_period
                while not ctx.stop.wait(max(0.05, args.diag_period)):
                    if supervisor and os.getppid() != int(supervisor):  # orphaned: the supervisor died
                        ctx.log(f"supervisor {supervisor} is gone; stopping")
                        ctx.stop.set()
                        return
                    try:
                        ctx.publish_diagnostics()
                    except (
                        RuntimeError
                    ):  # set-up changed the health values while they were copied: next period
                        continue
                    ctx.log_status_change()
                    if time.monotonic() >= next_summary:
                        next_summary = time.monotonic() + args.log_summary_period
                        ctx.log_summary()

            # heartbeats from the start: a slow set-up (the policy's network on a loaded machine) is alive,
            # "starting", and not taken for a hang by the supervisor; a hung set-up still misses the ready file
            ctx.publish_diagnostics()
            ctx.log_status_change()
            threading.Thread(target=heartbeat, name=f"{name}-diag", daemon=True).start()
            t_setup = time.monotonic()
            spin = setup(ctx)
            ctx.log(f"set up in {time.monotonic() - t_setup:.1f} s")
            # Everything set up so far (imports, network, maps: ~210k objects in the policy node) goes to
            # the collector's permanent generation, so a full collection during the run walks only what the
            # run allocated. Without this, localization and the sim each paused 27-33 ms once per corridor
            # episode (tools/bench/stack_trace.py's collection report); the policy's full collection takes
            # ~75 ms. The price: a start-up object that later becomes cyclic garbage is never freed (bounded
            # by what setup allocated, once).
            gc.collect()
            gc.freeze()
            ctx.health.values["gc_frozen"] = gc.get_freeze_count()
            if ctx.health.message == "starting":
                ctx.health.ok("running")
            if args.ready_file:
                Path(args.ready_file).touch()

            if spin is not None:
                spin(ctx)
            else:
                while not ctx.stop.wait(0.2):
                    pass
            ctx.stop.set()
            ctx.log_summary("stopping")
            with ctx.lock:
                for fn in ctx.at_exit:
                    fn()
            ctx.health.ok("stopped")
            ctx.publish_diagnostics()
    except MesaError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    return 0
