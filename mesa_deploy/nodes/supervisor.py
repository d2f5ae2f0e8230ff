"""Process supervisor: start each node as its own process, watch it, restart it, stop everything cleanly.

* Every child runs in its own session (``start_new_session``) so a terminal's ctrl-C reaches only the
  supervisor, which then stops the children in reverse start order: SIGTERM, ``stop_timeout_s`` grace,
  SIGKILL for what is left, in stages: ``stop_stage`` 0 first, then 1 (the policy: its final stop is
  its last word once no inputs come), then 2 (the recorder: it sees everyone's last words). Nothing
  outlives the supervisor.
* A child that exits (non-zero, or killed by a signal) is restarted (except exit code 2, a
  configuration error, which fails the run at once) after ``restart_delay_s`` (per node:
  ``NodeSpec.restart_delay_s``) unless it
  was restarted ``max_restarts`` times already; then the run has failed. A child marked ``final``
  that exits 0 ends the run (the sim after its last episode).
* Health: :meth:`Supervisor.heartbeat` is called with a node's name whenever its ``diagnostics`` arrive;
  a running child silent for ``health_timeout_s`` (after ``startup_grace_s``) is considered hung, killed
  with SIGKILL and restarted like a crash.
* A child's argv is computed at every (re)start (``NodeSpec.argv`` is a callable), so a restarted node
  can resume (e.g. the sim with the episodes still to run); ``on_restart(name)`` lets the launcher
  re-send what the new process needs (initial pose, goal).

Standard error of every child goes to ``log_dir/NAME.log`` (appended across restarts).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .runtime import SUPERVISOR_ENV

CONFIG_ERROR_EXIT = 2  # run_node's (and argparse's) exit code for a user/config error


@dataclass
class NodeSpec:
    name: str
    argv: Callable[[], list[str]]  # full command line, evaluated at every start
    ready_file: Path | None = None  # the child touches it when subscribed
    final: bool = False  # exit code 0 of this node ends the run
    restart: bool = True
    stop_stage: int = 0  # shutdown order: every node of a stage has exited before the next stage is stopped
    restart_delay_s: float | None = None  # wait before a restart (None: the supervisor's restart_delay_s)


@dataclass
class NodeState:
    spec: NodeSpec
    proc: subprocess.Popen | None = None
    started_at: float = 0.0
    last_heartbeat: float = 0.0
    restarts: int = 0
    exits: list[int] = field(default_factory=list)  # return codes seen (negative: signal)


class Supervisor:
    """See module doc. Use :meth:`start`, then :meth:`poll` in a loop until :attr:`done`, then :meth:`shutdown`."""

    def __init__(self, specs: list[NodeSpec], log_dir: Path, *, max_restarts: int = 3, restart_delay_s: float = 0.5,
                 health_timeout_s: float = 15.0, startup_grace_s: float = 60.0, stop_timeout_s: float = 5.0,
                 env: dict[str, str] | None = None, on_restart: Callable[[str], None] | None = None,
                 log: Callable[[str], None] = print) -> None:  # fmt: skip
        self.nodes = {s.name: NodeState(s) for s in specs}
        if len(self.nodes) != len(specs):
            raise ValueError(f"node names must be unique: {[s.name for s in specs]}")
        self.log_dir = Path(log_dir)
        self.max_restarts = max_restarts
        self.restart_delay_s = restart_delay_s
        self.health_timeout_s = health_timeout_s
        self.startup_grace_s = startup_grace_s
        self.stop_timeout_s = stop_timeout_s
        self.env = {**os.environ, **(env or {}), SUPERVISOR_ENV: str(os.getpid())}
        self.on_restart = on_restart
        self.log = log
        self.finished = False  # a final node exited 0
        self.failed: str = ""  # why the run failed ('' = it did not)

    @property
    def done(self) -> bool:
        return self.finished or bool(self.failed)

    def _spawn(self, st: NodeState) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        if st.spec.ready_file is not None:
            st.spec.ready_file.unlink(missing_ok=True)
        with open(self.log_dir / f"{st.spec.name}.log", "ab") as log:
            st.proc = subprocess.Popen(st.spec.argv(), stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                       env=self.env, start_new_session=True)  # fmt: skip
        now = time.monotonic()
        st.started_at = st.last_heartbeat = now

    def start(self) -> None:
        for st in self.nodes.values():
            self._spawn(st)

    def pid(self, name: str) -> int | None:
        p = self.nodes[name].proc
        return None if p is None else p.pid

    def ready(self, names: list[str] | None = None) -> bool:
        """True when every named node (default: all with a ready file) has touched its ready file."""
        sts = [self.nodes[n] for n in names] if names else list(self.nodes.values())
        return all(st.spec.ready_file is None or st.spec.ready_file.exists() for st in sts)

    def wait_ready(self, timeout_s: float, names: list[str] | None = None) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.poll()
            if self.done:
                return False
            if self.ready(names):
                return True
            time.sleep(0.05)
        return False

    def heartbeat(self, name: str) -> None:
        st = self.nodes.get(name)
        if st is not None:
            st.last_heartbeat = time.monotonic()

    def poll(self) -> None:
        """Check every child once: exits, hangs, restarts."""
        now = time.monotonic()
        for st in self.nodes.values():
            if st.proc is None or self.done:
                continue
            rc = st.proc.poll()
            if rc is None:
                silent = now - st.last_heartbeat
                if now - st.started_at > self.startup_grace_s and silent > self.health_timeout_s:
                    self.log(f"supervisor: {st.spec.name} silent for {silent:.1f} s: killing it")
                    st.proc.kill()
                    st.proc.wait()
                    rc = st.proc.returncode
                else:
                    continue
            st.exits.append(rc)
            if rc == 0 and st.spec.final:
                self.finished = True
                continue
            if rc == 0 and not st.spec.restart:
                st.proc = None
                continue
            if rc == CONFIG_ERROR_EXIT:  # a bad flag or file does not get better by retrying
                self.failed = f"{st.spec.name} exited with a configuration error (code {rc})"
                self.log(f"supervisor: {self.failed}; see {self.log_dir / (st.spec.name + '.log')}")
                continue
            if not st.spec.restart or st.restarts >= self.max_restarts:
                self.failed = f"{st.spec.name} exited with {_describe(rc)} ({st.restarts} restarts used)"
                self.log(f"supervisor: {self.failed}; see {self.log_dir / (st.spec.name + '.log')}")
                continue
            st.restarts += 1
            self.log(
                f"supervisor: {st.spec.name} exited with {_describe(rc)}: restart {st.restarts}/{self.max_restarts}"
            )
            delay = self.restart_delay_s if st.spec.restart_delay_s is None else st.spec.restart_delay_s
            time.sleep(delay)
            self._spawn(st)
            if self.on_restart is not None:
                self.on_restart(st.spec.name)

    def shutdown(self) -> dict[str, int | None]:
        """SIGTERM every running child (by ``stop_stage``, reverse start order within a stage; a stage
        only after the previous one has exited), wait, SIGKILL stragglers; return codes."""
        nodes = list(reversed(list(self.nodes.values())))
        for stage in sorted({st.spec.stop_stage for st in nodes}):
            self._stop([st for st in nodes if st.spec.stop_stage == stage])
        return {n: (st.proc.returncode if st.proc is not None else None) for n, st in self.nodes.items()}

    def _stop(self, states: list[NodeState]) -> None:
        running = [st for st in states if st.proc is not None and st.proc.poll() is None]
        for st in running:
            try:
                st.proc.send_signal(signal.SIGTERM)  # type: ignore[union-attr]
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + self.stop_timeout_s
        for st in running:
            try:
                st.proc.wait(max(0.0, deadline - time.monotonic()))  # type: ignore[union-attr]
            except subprocess.TimeoutExpired:
                self.log(f"supervisor: {st.spec.name} ignored SIGTERM for {self.stop_timeout_s} s: SIGKILL")
                st.proc.kill()  # type: ignore[union-attr]
                st.proc.wait()  # type: ignore[union-attr]


def _describe(rc: int) -> str:
    if rc < 0:
        try:
            return f"signal {signal.Signals(-rc).name}"
        except ValueError:
            return f"signal {-rc}"
    return f"code {rc}"
