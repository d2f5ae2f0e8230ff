"""Launch and supervise the deployment stack: ``sim`` (every node + pybullet) or ``robot`` (every node
minus sim, against a TurtleBot3's zenoh-bridge-ros2dds).

:class:`StackRun` puts three parts together around the :class:`~.supervisor.Supervisor`:

* the launcher (:mod:`.launch`): the configuration and every node's command line;
* restart-restore (:mod:`.restore`): a restarted localization gets the last ``amcl_pose`` back as
  ``initialpose``, a restarted planner the last ``goal_pose``;
* scoring (:mod:`.scoring`): the sim's episodes scored against its ground truth
  (:mod:`mesa_deploy.evaluate.stack_metrics`).

The launcher's own bus session is the hub: a zenoh router (``hub_settings``) on a free loopback port; every
node is a zenoh client of it (``node_settings``), so no gossip or multicast is needed (docs/bus.md). Through
it the launcher listens to ``diagnostics`` (node health → :meth:`Supervisor.heartbeat`; the sim's episode
events) and, in sim mode, to the ground-truth and estimate topics that the scorer scores.

Start-up barrier: every node touches a ready file once subscribed; when all are ready (and after a settle
time for the client links), the launcher creates the sim's start file. Restarts: see :mod:`.restore`; the
sim resumes with the episodes still to run, a recorder writes a new ``.partN.mcap`` file (the killed one
stays as it was; ``mesa-deploy recover`` completes it).
"""

from __future__ import annotations

import shutil
import signal
import threading
import time
from pathlib import Path
from typing import Any

from ..bus import Bus, ZenohSettings, free_loopback_port, hub_settings, node_settings
from ..bus.messages import DiagnosticArray
from ..bus.run_auth import AUTH_DIR, RunCredentials
from ..evaluate.stack_metrics import HEADER, EpisodeMeter, EpisodeResult, format_row, format_total
from .launch import (
    EXIT_EPISODE_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_STACK_FAILED,
    PIPELINE,
    Launcher,
    StackConfig,
    remove_run_markers,
)
from .restore import RestartRestore
from .robot_watch import RobotWatch, cmd_topic_of
from .scoring import EpisodeScorer
from .supervisor import Supervisor

__all__ = ["EXIT_EPISODE_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_STACK_FAILED", "PIPELINE", "StackConfig",
           "StackRun", "remove_run_markers"]  # fmt: skip


class StackRun:
    """One supervised run; :meth:`run` returns the exit code, :attr:`results` the finished episodes."""

    def __init__(self, cfg: StackConfig, log: Any = print, meter: EpisodeMeter | None = None) -> None:
        self.cfg = cfg
        self.log = log
        self.stop = threading.Event()
        self.scoring = EpisodeScorer(meter, cfg.scenario, cfg.score_wait_s)
        self.startup_s = self.run_wall_s = 0.0
        self.node_status: dict[str, str] = {}
        self.port = free_loopback_port()
        # the hub takes only sessions with this run's generated credentials, one per role (bus/run_auth.py)
        self.credentials: RunCredentials | None = RunCredentials.generate()
        self.launcher = Launcher(cfg, self.port, self._zenoh_base, self.scoring.progress)
        self.ready_dir = self.launcher.ready_dir
        self.restore = RestartRestore(self.ready_dir, cfg.ready_timeout_s, cfg.settle_s, self.stop)

    @property
    def results(self) -> list[EpisodeResult]:
        return self.scoring.results

    @property
    def recordings(self) -> list[Path]:
        """The MCAP files written, in start order (a standby recorder's file exists once it took over)."""
        return [p for p in self.launcher.recordings if p.exists()]

    @property
    def episode_events(self) -> list[dict[str, str]]:
        """The sim's raw ``sim/episode`` status values."""
        return self.scoring.episode_events

    @property
    def _last_stamp(self) -> int:
        """Newest ground-truth stamp heard [ns] (tests wait on the sim's progress with it)."""
        return self.scoring.last_stamp

    def _zenoh_base(self, role: str) -> ZenohSettings:
        """The zenoh settings the hub (``role="hub"``) or a node starts from: with the run's credential in sim mode."""
        if self.credentials is None:
            return self.cfg.zenoh
        if role == "hub":
            return self.credentials.hub_base(self.cfg.zenoh, self.cfg.run_dir)
        return self.credentials.node_base(self.cfg.zenoh, self.cfg.run_dir, role)  # policy, sim: their own

    def client_settings(self) -> ZenohSettings:
        """Settings for another client of this run's hub (tests, tools): with the run's credential."""
        return node_settings(self.port, self._zenoh_base("node"))

    # ------------------------------------------------------------------ bus callbacks (zenoh threads)
    def _on_diag(self, d: DiagnosticArray) -> None:
        for st in d.statuses:
            if st.name == "sim/episode":
                self.scoring.episode_event(dict(st.values), d.stamp_ns)
                self.sup.heartbeat("sim")
            elif st.name == "policy/behavior":  # a behaviour transition (nodes/behavior_node.py)
                self.scoring.behavior_event(int(dict(st.values).get("stamp_ns", "0") or 0), st.message)
            else:
                self.sup.heartbeat(st.name)
                self.node_status[st.name] = st.message
                if self.watch is not None:
                    self.watch.on_status(st.name, st.message)

    def _on_amcl(self, p: Any) -> None:
        self.restore.on_amcl(p)
        self.scoring.on_amcl(p)

    def _on_restart(self, name: str) -> None:
        if name == "sim" and self.scoring.sim_restarted():
            self.log("supervisor: the sim's episode in progress is lost; it is run again")
        self.restore.restarted(name)

    def _score_pending(self, flush: bool = False) -> None:
        for res in self.scoring.score_pending(flush):
            self.log(format_row(res))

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
            self.credentials.write(cfg.run_dir, cfg.zenoh, cmd_topic_of(cfg.extra_args.get("policy", [])))
        self.sup = Supervisor(self.launcher.specs(), cfg.run_dir / "logs", max_restarts=cfg.max_restarts, env=env,
                              on_restart=self._on_restart, log=self.log)  # fmt: skip
        previous = {s: signal.signal(s, lambda *_: self.stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
        code = EXIT_STACK_FAILED
        self.watch: RobotWatch | None = None
        try:
            hub = hub_settings(self.port, self._zenoh_base("hub"))
            with Bus(hub.replace(connect=cfg.zenoh.connect, allow_non_loopback=True)) as bus:
                self.restore.attach(bus)
                bus.subscribe("diagnostics", self._on_diag)
                bus.subscribe("amcl_pose", self._on_amcl)
                if (
                    cfg.scenario is None
                ):  # robot mode: console progress and set-up checks (nodes/robot_watch.py)
                    self.watch = RobotWatch(
                        bus,
                        endpoints=cfg.zenoh.connect,
                        robot=cfg.robot,
                        log=self.log,
                        cmd_topic=cmd_topic_of(cfg.extra_args.get("policy", [])),
                    ).start()
                if cfg.scenario is not None:
                    bus.subscribe("ground_truth/pose", self.scoring.on_truth_pose)
                    bus.subscribe("ground_truth/humans", self.scoring.on_truth_humans)
                    bus.subscribe("humans", self.scoring.on_humans)
                try:
                    code = self._supervise()
                finally:  # the nodes stop while the hub still carries their last words (the recorder hears them)
                    self.sup.shutdown()
        finally:
            self.sup.shutdown()  # (already done unless the hub failed to open)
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
        while self.scoring.pending and time.monotonic() < deadline and not self.stop.is_set():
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
