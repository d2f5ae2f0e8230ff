"""The launcher's part of a stack run: the configuration and every node's command line.

:class:`StackConfig` is everything ``mesa-deploy sim`` / ``robot`` decide before starting processes;
:class:`Launcher` turns it into the supervisor's :class:`~.supervisor.NodeSpec` list: the pipeline nodes
(``map``, ``localization``, ``detector``, ``planner``, ``policy``), the recorder (a new ``.partN.mcap`` file
after each restart), the live view and, in sim mode, the sim (resuming after a restart with the episodes
still to run, stamps after the newest seen). Every node is a zenoh client of the run's hub, with its
role's credential. :class:`~.stack.StackRun` runs them.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..bus import ZenohSettings, node_settings, settings_to_argv
from .supervisor import NodeSpec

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
    score_wait_s: float = (
        2.0  # longest wait for an ended episode's last estimates before it is scored [s wall]
    )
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


class Launcher:
    """The node command lines of one run (module doc). ``zenoh_base(role)``: the settings a node of that
    role starts from (its credential); ``progress()``: the sim's resume point (episodes done, the stamp
    offset its next start must not go below [ns])."""

    def __init__(self, cfg: StackConfig, port: int, zenoh_base: Callable[[str], ZenohSettings],
                 progress: Callable[[], tuple[int, int]]) -> None:  # fmt: skip
        self.cfg = cfg
        self.port = port
        self._zenoh_base = zenoh_base
        self.progress = progress
        self.recordings: list[Path] = []
        self.ready_dir = cfg.run_dir / "ready"

    # ------------------------------------------------------------------ node command lines
    def specs(self) -> list[NodeSpec]:
        cfg = self.cfg

        def bus_argv_of(name: str) -> list[str]:  # a client of the hub with its role's credential
            node = node_settings(
                self.port, self._zenoh_base(name)
            )  # (robot mode: the bridge endpoint is a fallback)
            return settings_to_argv(
                node.replace(connect=node.connect + cfg.zenoh.connect, allow_non_loopback=True)
            ) + ["--robot", cfg.robot]

        bus_argv = bus_argv_of("node")
        lock = ["--lockstep"] if cfg.scenario is not None and cfg.mode in ("lockstep", "pipelined") else []
        if cfg.scenario is not None and cfg.mode == "realtime" and cfg.realtime_factor == 1.0:
            lock = ["--stamp-clock", "wall"]  # the realtime sim stamps with the wall clock (nodes/sim.py)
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
            stage = {"policy": 1, "recorder": 2, "recorder_standby": 2, "live_view": 2}.get(name, 0)
            # the recorders restart at once: the restarted one is the next standby (docs/reliability.md)
            delay = 0.0 if name.startswith("recorder") else None
            return NodeSpec(
                name, argv_fn, self.ready_dir / name, final=final, stop_stage=stage, restart_delay_s=delay
            )

        if cfg.record is not None:
            names = list(PIPELINE) + (["sim"] if cfg.scenario is not None else [])
            expect = [a for n in names for a in ("--expect", n)]
            starts = [0]

            def recorder_argv() -> list[str]:  # from its second start on, a restart: it joins as a standby
                starts[0] += 1
                again = ["--restarted"] if starts[0] > 1 else []
                return (_module("recorder") + ["--out", str(self.next_recording())] + expect + again
                        + ["--ready-file", str(self.ready_dir / "recorder")] + bus_argv)  # fmt: skip

            specs.append(spec("recorder", recorder_argv))
            # a warm standby beside it: takes over (from its held samples) when the active one dies;
            # its file exists only once it has taken over (nodes/recorder.py)
            specs.append(spec("recorder_standby", lambda: _module("recorder") + ["--standby", "--out",
                              str(self.next_recording())] + expect
                              + ["--ready-file", str(self.ready_dir / "recorder_standby")] + bus_argv))  # fmt: skip
        if cfg.foxglove_port is not None:
            specs.append(spec("live_view", lambda: _module("live_view") + ["--port", str(cfg.foxglove_port),
                              "--ready-file", str(self.ready_dir / "live_view")] + bus_argv))  # fmt: skip
        for name in PIPELINE:
            argv = _module(name) + args[name] + lock + cfg.extra_args.get(name, [])
            specs.append(
                spec(
                    name,
                    lambda argv=argv, name=name: (
                        argv + ["--ready-file", str(self.ready_dir / name)] + bus_argv_of(name)
                    ),
                )
            )
        if cfg.scenario is not None:
            specs.append(spec("sim", self.sim_argv(bus_argv_of("sim")), final=True))
        return specs

    def sim_argv(self, bus_argv: list[str]) -> Any:
        cfg = self.cfg

        def argv() -> list[str]:
            done, offset = self.progress()  # after the newest stamp seen: nodes ignore old stamps
            left, first = cfg.episodes - done, cfg.seed + done
            return _module("sim") + [
                "--scenario", str(cfg.scenario), "--episodes", str(max(left, 1)), "--seed", str(first),
                "--sim-mode", cfg.mode, "--realtime-factor", str(cfg.realtime_factor), "--time-offset-ns", str(offset),
                "--start-file", str(self.cfg.run_dir / "start"), "--ready-file", str(self.ready_dir / "sim"),
            ] + (["--gui"] if cfg.gui else []) + cfg.extra_args.get("sim", []) + bus_argv  # fmt: skip

        return argv

    def next_recording(self) -> Path:
        base = Path(self.cfg.record)  # type: ignore[arg-type]
        path = (
            base
            if not self.recordings
            else base.with_name(f"{base.stem}.part{len(self.recordings) + 1}{base.suffix}")
        )
        self.recordings.append(path)
        return path
