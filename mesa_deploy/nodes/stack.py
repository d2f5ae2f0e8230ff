"""Launch and supervise the deployment stack: ``sim`` (every node + pybullet) or ``robot`` (every node
minus sim, against a TurtleBot3's zenoh-bridge-ros2dds).

The launcher's own bus session is the hub: a zenoh router (``hub_settings``) on a free loopback port;
every node is a zenoh client of it (``node_settings``), so no gossip or multicast is needed (docs/bus.md). Through it the launcher listens to
``diagnostics`` (node health → :meth:`Supervisor.heartbeat`; the sim's episode events) and, in sim
mode, to the ground-truth and estimate topics that :mod:`.metrics` scores.

Start-up barrier: every node touches a ready file once subscribed; when all are ready (and after a
settle time for the client links), the launcher creates the sim's start file. Restarts:
localization gets the last ``amcl_pose`` back as ``initialpose``, the planner the last ``goal_pose``,
the sim resumes with the episodes still to run, a recorder writes a new ``.partN.mcap`` file (the
killed one stays as it was; ``mesa-deploy recover`` completes it).
"""

from __future__ import annotations

import shutil
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..bus import Bus, ZenohSettings, free_loopback_port, hub_settings, node_settings, settings_to_argv
from ..bus.messages import DiagnosticArray, PoseStamped, PoseWithCovarianceStamped, TrackedHumans
from ..bus.run_auth import AUTH_DIR, RunCredentials
from ..evaluate.stack_metrics import (
    HEADER,
    EpisodeMeter,
    EpisodeResult,
    MetricsConfig,
    format_row,
    format_total,
)
from .convert import humans_arrays, pose_cov_record, pose_to_xy_yaw
from .robot_watch import RobotWatch, cmd_topic_of
from .scoring import scene_for_scenario
from .supervisor import NodeSpec, Supervisor

NS_PER_S = 1_000_000_000
PIPELINE = ("map", "localization", "detector", "planner", "policy")
EXIT_OK, EXIT_EPISODE_FAILED, EXIT_STACK_FAILED, EXIT_INTERRUPTED = 0, 1, 3, 130


@dataclass(frozen=True)
class StackConfig:
    """Everything ``mesa-deploy sim`` / ``robot`` decide before starting processes."""

    map: str = "corridor"  # maps/NAME.yaml or a path
    scenario: str | None = "corridor"  # sim/NAME.yaml or a path; None = robot mode (no sim)
    episodes: int = 1
    seed: int = 0
    mode: str = "lockstep"  # lockstep | pipelined | realtime (see mesa_deploy.nodes.sim)
    realtime_factor: float = 1.0
    gui: bool = False
    record: Path | None = None  # MCAP file (None: no recorder)
    checkpoint: str | None = None  # policy checkpoint, 'straight-line', None = mesa-tb3
    head: bool = False
    run_dir: Path = Path("runs/stack")  # logs, ready files
    zenoh: ZenohSettings = field(
        default_factory=ZenohSettings
    )  # base settings (distro, namespace, robot connect)
    start_pose: tuple[float, float, float] | None = None  # robot mode: initial pose in the map
    goal: tuple[float, float] | None = None  # robot mode: goal in the map
    max_restarts: int = 3
    ready_timeout_s: float = 180.0
    settle_s: float = 1.0
    score_wait_s: float = 2.0  # longest wait for an ended episode's last estimates before it is scored [s wall]
    extra_args: dict[str, list[str]] = field(default_factory=dict)  # per-node extra flags (tests, tuning)
    foxglove_port: int | None = None  # live view: Foxglove WebSocket server on 127.0.0.1:PORT (None: off)
    robot: str = "burger"  # TurtleBot3 model, every node's --robot (mesa_deploy.robot_description); sim: the scenario's


def remove_run_markers(run_dir: Path, ready_dir: Path) -> None:
    """Remove the run's start file and the nodes' ready files (and the ready folder once empty): they
    mean "running" only while the run is."""
    (run_dir / "start").unlink(missing_ok=True)
    if ready_dir.is_dir():
        for f in ready_dir.iterdir():
            if f.is_file():
                f.unlink(missing_ok=True)
        try:
            ready_dir.rmdir()
        except OSError:
            pass  # something else was put there


def _module(name: str) -> list[str]:
    return [sys.executable, "-m", f"mesa_deploy.nodes.{name}"]


class StackRun:
    """One supervised run; :meth:`run` returns the exit code, :attr:`results` the finished episodes."""

    def __init__(self, cfg: StackConfig, log: Any = print, meter: EpisodeMeter | None = None) -> None:
        self.cfg = cfg
        self.log = log
        self.results: list[EpisodeResult] = []
        self.recordings: list[Path] = []
        self.stop = threading.Event()
        self._lock = threading.Lock()
        # every truth/estimate sample by stamp (the meter scores in any arrival order); an episode is
        # the stamp window from its 'start' to its 'end' status, scored once its last estimates are in
        self._meter = meter if meter is not None else EpisodeMeter(
            MetricsConfig(), scene=scene_for_scenario(cfg.scenario) if cfg.scenario is not None else None)
        self._episode_start_ns: int | None = None
        self._pending: list[tuple[dict[str, str], int, int, float]] = []  # (end status, first, last ns, deadline)
        self._episodes_done = 0
        self._behavior: list[tuple[int, str]] = []  # (stamp, message) of the behaviour's transitions
        self._time_offset_ns = 0
        self._last_pose: PoseWithCovarianceStamped | None = None
        self._last_goal: PoseStamped | None = None
        self._last_stamp = 0
        self.episode_events: list[dict[str, str]] = []  # the sim's raw 'sim/episode' status values
        self.startup_s = self.run_wall_s = 0.0
        self.node_status: dict[str, str] = {}
        self.port = free_loopback_port()
        # sim mode: the hub takes only sessions with this run's generated credential (bus/run_auth.py)
        self.credentials = RunCredentials.generate() if cfg.scenario is not None and not cfg.zenoh.config_file else None
        self.ready_dir = cfg.run_dir / "ready"

    def _zenoh_base(self, role: str) -> ZenohSettings:
        """The zenoh settings the hub (``role="hub"``) or a node starts from: with the run's credential in sim mode."""
        if self.credentials is None:
            return self.cfg.zenoh
        make = self.credentials.hub_base if role == "hub" else self.credentials.node_base
        return make(self.cfg.zenoh, self.cfg.run_dir)

    def client_settings(self) -> ZenohSettings:
        """Settings for another client of this run's hub (tests, tools): with the run's credential."""
        return node_settings(self.port, self._zenoh_base("node"))

    # ------------------------------------------------------------------ node command lines
    def _specs(self) -> list[NodeSpec]:
        cfg = self.cfg
        node = node_settings(self.port, self._zenoh_base("node"))  # a client of the hub (robot mode: the bridge endpoint is a fallback)
        bus_argv = settings_to_argv(
            node.replace(connect=node.connect + cfg.zenoh.connect, allow_non_loopback=True)
        ) + ["--robot", cfg.robot]
        lock = ["--lockstep"] if cfg.scenario is not None and cfg.mode in ("lockstep", "pipelined") else []
        args: dict[str, list[str]] = {
            "map": ["--map", cfg.map] + (["--republish-period", "0"] if lock else []),
            "localization": ["--seed", str(cfg.seed)] + (["--initial-pose", *map(str, cfg.start_pose)] if cfg.start_pose else []),
            "detector": [],
            "planner": ["--goal", *map(str, cfg.goal)] if cfg.goal else [],
            "policy": (["--checkpoint", cfg.checkpoint] if cfg.checkpoint else []) + (["--head"] if cfg.head else []),
        }  # fmt: skip
        specs = []
        self.ready_dir.mkdir(parents=True, exist_ok=True)

        def spec(name: str, argv_fn: Any, final: bool = False) -> NodeSpec:
            # the policy stops after its inputs (no decision can follow its final stop), the recorder last
            stage = {"policy": 1, "recorder": 2, "live_view": 2}.get(name, 0)
            # the recorder restarts at once: while it is down nothing is recorded (docs/reliability.md)
            delay = 0.0 if name == "recorder" else None
            return NodeSpec(name, argv_fn, self.ready_dir / name, final=final, stop_stage=stage, restart_delay_s=delay)

        if cfg.record is not None:
            names = list(PIPELINE) + (["sim"] if cfg.scenario is not None else [])
            expect = [a for n in names for a in ("--expect", n)]
            specs.append(spec("recorder", lambda: _module("recorder") + ["--out", str(self._next_recording())]
                              + expect + ["--ready-file", str(self.ready_dir / "recorder")] + bus_argv))  # fmt: skip
        if cfg.foxglove_port is not None:
            specs.append(spec("live_view", lambda: _module("live_view") + ["--port", str(cfg.foxglove_port),
                              "--ready-file", str(self.ready_dir / "live_view")] + bus_argv))  # fmt: skip
        for name in PIPELINE:
            argv = _module(name) + args[name] + lock + cfg.extra_args.get(name, [])
            specs.append(
                spec(
                    name,
                    lambda argv=argv, name=name: (
                        argv + ["--ready-file", str(self.ready_dir / name)] + bus_argv
                    ),
                )
            )
        if cfg.scenario is not None:
            specs.append(spec("sim", self._sim_argv(bus_argv), final=True))
        return specs

    def _sim_argv(self, bus_argv: list[str]) -> Any:
        cfg = self.cfg

        def argv() -> list[str]:
            with self._lock:
                left, first = cfg.episodes - self._episodes_done, cfg.seed + self._episodes_done
                # after the newest stamp seen: a restarted sim must not go back in time (nodes ignore old stamps)
                offset = max(self._time_offset_ns, self._last_stamp + 2 * NS_PER_S if self._last_stamp else 0)
            return _module("sim") + [
                "--scenario", str(cfg.scenario), "--episodes", str(max(left, 1)), "--seed", str(first),
                "--sim-mode", cfg.mode, "--realtime-factor", str(cfg.realtime_factor), "--time-offset-ns", str(offset),
                "--start-file", str(self.cfg.run_dir / "start"), "--ready-file", str(self.ready_dir / "sim"),
            ] + (["--gui"] if cfg.gui else []) + cfg.extra_args.get("sim", []) + bus_argv  # fmt: skip

        return argv

    def _next_recording(self) -> Path:
        base = Path(self.cfg.record)  # type: ignore[arg-type]
        path = (
            base
            if not self.recordings
            else base.with_name(f"{base.stem}.part{len(self.recordings) + 1}{base.suffix}")
        )
        self.recordings.append(path)
        return path

    # ------------------------------------------------------------------ bus callbacks (zenoh threads)
    def _on_diag(self, d: DiagnosticArray) -> None:
        for st in d.statuses:
            if st.name == "sim/episode":
                self._episode_event(dict(st.values), d.stamp_ns)
                self.sup.heartbeat("sim")
            elif st.name == "policy/behavior":  # a behaviour transition (nodes/behavior_node.py)
                with self._lock:
                    self._behavior.append((int(dict(st.values).get("stamp_ns", "0") or 0), st.message))
            else:
                self.sup.heartbeat(st.name)
                self.node_status[st.name] = st.message
                if self.watch is not None:
                    self.watch.on_status(st.name, st.message)

    def _episode_event(self, v: dict[str, str], stamp_ns: int) -> None:
        with self._lock:
            self.episode_events.append(v)
            if v["event"] == "start":
                self._episode_start_ns = stamp_ns
                return
            if self._episode_start_ns is not None:  # else its start was lost with a restarted sim
                deadline = time.monotonic() + self.cfg.score_wait_s
                self._pending.append((v, self._episode_start_ns, stamp_ns, deadline))
            self._episode_start_ns = None
            self._episodes_done += 1
            self._time_offset_ns = self._last_stamp + 2 * NS_PER_S

    def _score_pending(self, flush: bool = False) -> None:
        """Score ended episodes whose last scan's estimates have arrived (or whose wait ran out).

        In lockstep the sim ends an episode only after the answer to its last scan, which needs that scan's
        pose estimate and tracks, so they are on their way; scoring waits for them (at most
        ``score_wait_s``) instead of racing them, and a run always prints the same numbers.
        """
        while True:
            with self._lock:
                if not self._pending:
                    return
                v, first, last, deadline = self._pending[0]
                last_scan = int(v.get("last_scan_ns", "0"))
                if not (flush or self._meter.has_estimates(last_scan) or time.monotonic() > deadline):
                    return
                self._pending.pop(0)
                res = self._meter.finish(len(self.results), int(v["seed"]), v["outcome"], float(v["time_s"]),
                                         int(v["collisions"]), int(v["wall_contact_steps"]), window=(first, last))  # fmt: skip
                res.reason = self._failure_reason(v, res.outcome, first, last)
                self._meter.discard_through(last)
                self.results.append(res)
            self.log(format_row(res))

    def _failure_reason(self, v: dict[str, str], outcome: str, first: int, last: int) -> str:
        """Why an episode failed: the behaviour's give-up (the sim's ``reason``), at a timeout what the
        behaviour was doing (its last transition in the episode), a contact. '' for a success."""
        seen = [m for s, m in self._behavior if first <= s <= last]
        self._behavior = [(s, m) for s, m in self._behavior if s > last]
        if outcome == "success":
            return ""
        if v.get("reason"):
            return f"gave up: {v['reason']}"
        doing = f"last behaviour transition {seen[-1]}" if seen else "following the path, no recovery triggered"
        if outcome == "timeout":
            return f"timeout after {float(v['time_s']):.0f} s; {doing}"
        if outcome == "collision":
            return f"reached the goal after contact with {v['collisions']} human(s)"
        return f"{outcome}; {doing}"

    def _with_meter(self, fn: Any) -> None:
        if self.cfg.scenario is None:  # robot mode: no truth, nothing to score
            return
        with self._lock:
            fn(self._meter)

    def _on_truth_pose(self, o: Any) -> None:
        self._last_stamp = max(self._last_stamp, o.stamp_ns)
        self._with_meter(lambda m: m.truth_pose(o.stamp_ns, pose_to_xy_yaw(o.pose)))

    def _on_truth_humans(self, h: TrackedHumans) -> None:
        _, pos, vel, rad = humans_arrays(h)
        self._with_meter(lambda m: m.truth_humans(h.stamp_ns, pos, vel, rad))

    def _on_amcl(self, p: PoseWithCovarianceStamped) -> None:
        self._last_pose = p
        self._with_meter(lambda m: m.estimate_pose(p.stamp_ns, pose_to_xy_yaw(p.pose)))

    def _on_humans(self, h: TrackedHumans) -> None:
        _, pos, _, _ = humans_arrays(h)
        self._with_meter(lambda m: m.tracked_humans(h.stamp_ns, pos))

    def _on_goal(self, g: PoseStamped) -> None:
        self._last_goal = g

    # ------------------------------------------------------------------ restarts
    def _on_restart(self, name: str) -> None:
        if name == "sim":
            with self._lock:
                aborted = self._episode_start_ns is not None
                self._episode_start_ns = None
            if aborted:
                self.log("supervisor: the sim's episode in progress is lost; it is run again")
        if name in ("localization", "planner"):
            threading.Thread(target=self._restore, args=(name,), daemon=True).start()

    def _restore(self, name: str) -> None:
        ready = self.ready_dir / name
        deadline = time.monotonic() + self.cfg.ready_timeout_s
        while not ready.exists() and time.monotonic() < deadline and not self.stop.is_set():
            time.sleep(0.05)
        time.sleep(self.cfg.settle_s)
        if name == "localization" and self._last_pose is not None:
            p = self._last_pose
            self._pub_initialpose.publish(
                pose_cov_record(p.stamp_ns, pose_to_xy_yaw(p.pose), np.diag([0.05**2] * 3))
            )
        if name == "planner" and self._last_goal is not None:
            self._pub_goal.publish(self._last_goal)

    # ------------------------------------------------------------------ main loop
    def run(self) -> int:
        cfg = self.cfg
        (cfg.run_dir / "start").unlink(missing_ok=True)
        env = {
            "OMP_NUM_THREADS": "1",
            "OPENBLAS_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1",
            "PYTHONUNBUFFERED": "1",
        }
        if self.credentials is not None:
            self.credentials.write(cfg.run_dir)
        self.sup = Supervisor(self._specs(), cfg.run_dir / "logs", max_restarts=cfg.max_restarts, env=env,
                              on_restart=self._on_restart, log=self.log)  # fmt: skip
        previous = {s: signal.signal(s, lambda *_: self.stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
        code = EXIT_STACK_FAILED
        self.watch: RobotWatch | None = None
        try:
            hub = hub_settings(self.port, self._zenoh_base("hub"))
            with Bus(hub.replace(connect=cfg.zenoh.connect, allow_non_loopback=True)) as bus:
                self._pub_initialpose = bus.publisher("initialpose")
                self._pub_goal = bus.publisher("goal_pose")
                bus.subscribe("diagnostics", self._on_diag)
                bus.subscribe("amcl_pose", self._on_amcl)
                bus.subscribe("goal_pose", self._on_goal)
                if cfg.scenario is None:  # robot mode: console progress and set-up checks (nodes/robot_watch.py)
                    self.watch = RobotWatch(bus, endpoints=cfg.zenoh.connect, robot=cfg.robot, log=self.log,
                                            cmd_topic=cmd_topic_of(cfg.extra_args.get("policy", []))).start()
                if cfg.scenario is not None:
                    bus.subscribe("ground_truth/pose", self._on_truth_pose)
                    bus.subscribe("ground_truth/humans", self._on_truth_humans)
                    bus.subscribe("humans", self._on_humans)
                code = self._supervise()
        finally:
            self.sup.shutdown()
            remove_run_markers(cfg.run_dir, self.ready_dir)
            if self.credentials is not None:  # the run's password means nothing once its hub is gone
                shutil.rmtree(cfg.run_dir / AUTH_DIR, ignore_errors=True)
            for s, h in previous.items():
                signal.signal(s, h)
        return code

    def _watch_failed(self) -> bool:
        """Robot mode: print the watch's progress; True (after printing the error) on a set-up error."""
        if self.watch is None:
            return False
        self.watch.poll()
        if self.watch.fatal:
            self.log(f"error: {self.watch.fatal}")
            return True
        return False

    def _supervise(self) -> int:
        cfg, sup = self.cfg, self.sup
        t0 = time.monotonic()
        sup.start()
        while not self.stop.is_set() and not sup.ready():
            sup.poll()
            if self._watch_failed():
                return EXIT_STACK_FAILED
            if sup.done:
                return EXIT_STACK_FAILED
            if time.monotonic() - t0 > cfg.ready_timeout_s:
                missing = [
                    n for n, st in sup.nodes.items() if st.spec.ready_file and not st.spec.ready_file.exists()
                ]
                self.log(f"supervisor: nodes not ready after {cfg.ready_timeout_s:.0f} s: {missing}")
                return EXIT_STACK_FAILED
            time.sleep(0.05)
        if self.stop.is_set():
            return EXIT_INTERRUPTED
        self.startup_s = time.monotonic() - t0
        self.stop.wait(cfg.settle_s)
        if cfg.scenario is not None:
            self.log(HEADER)
        (cfg.run_dir / "start").touch()
        self.t_run0 = time.monotonic()
        while not self.stop.is_set() and not sup.done:
            sup.poll()
            if self._watch_failed():
                return EXIT_STACK_FAILED
            self._score_pending()
            self.stop.wait(0.05)
        self.run_wall_s = time.monotonic() - self.t_run0
        deadline = time.monotonic() + self.cfg.score_wait_s
        while self._pending and time.monotonic() < deadline and not self.stop.is_set():
            self._score_pending()
            time.sleep(0.02)
        self._score_pending(flush=True)
        if self.stop.is_set() and not sup.done:
            return EXIT_INTERRUPTED
        if sup.failed:
            return EXIT_STACK_FAILED
        if cfg.scenario is not None:
            self.log(format_total(self.results))
            ok = len(self.results) == cfg.episodes and all(r.success for r in self.results)
            return EXIT_OK if ok else EXIT_EPISODE_FAILED
        return EXIT_OK
