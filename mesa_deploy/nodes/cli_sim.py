"""``mesa-deploy sim``: the whole deployment pipeline against the pybullet world, supervised, with a summary.

Every node runs as its own process (sim, map, localization, detector, planner, policy, recorder). Per
episode and in total it prints success, collisions, time, path length, localisation error, detection
precision/recall and warning-zone intrusions, measured against the sim's ground-truth topics.

One source of truth for map and world: the scenario names its map (field ``map``), and the nodes are
served exactly that map. ``--scenario FILE`` alone uses its map; ``--map NAME`` (or a map YAML path)
alone picks the shipped scenario ``sim/NAME.yaml``; both together must agree (the same file), else
the run is refused with an ``error:``. A map YAML given as ``--scenario`` (or a scenario as ``--map``)
is refused too.

``--results-json FILE`` appends one JSON object per finished episode (every field of the summary row,
the outcome's ``reason`` where the summary has one, and the ground-truth trajectory) as each ends.

Default (no flags): corridor map and scenario, one episode, headless, deterministic lockstep (as fast
as the pipeline runs), a recording in ``runs/``. ``--realtime-factor X`` paces the sim at X × real time
instead. Exit code: 0 every episode succeeded, 1 some did not, 3 the stack failed (a node crashed more
than ``--max-restarts`` times or never became ready), 130 interrupted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..bus import ZenohSettings
from ..bus.live_view import check_available
from ..config import load_yaml
from ..errors import ConfigError
from ..evaluate.stack_metrics import EpisodeMeter, EpisodeResult, MeterScene, MetricsConfig
from ..outputs import writable_dir, writable_file
from ..physics.scenario import load_sim, resolve_map_arg, resolve_scenario_arg, same_file
from ..resources import scenario_file
from .runtime import add_fault_arguments, fault_argv, fault_config_from_args
from .scoring import scene_for_scenario
from .stack import PIPELINE, StackConfig, StackRun

RUNS = Path("runs")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--map",
        default=None,
        help="map name (maps/NAME.yaml, its scenario sim/NAME.yaml) or map YAML path; with --scenario it must "
        "be the scenario's map (default: the scenario's map, else corridor)",
    )
    p.add_argument(
        "--scenario",
        default=None,
        help="sim scenario file or name; it names its map (default sim/<map>.yaml)",
    )
    p.add_argument(
        "--results-json",
        default=None,
        metavar="FILE",
        help="append one JSON object per finished episode (metrics, reason, trajectory) as each ends",
    )
    p.add_argument("--episodes", type=int, default=1, help="episodes to run (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (episode i uses seed + i)")
    p.add_argument("--gui", action="store_true", help="show the pybullet GUI")
    p.add_argument(
        "--realtime-factor",
        type=float,
        default=None,
        help="pace the sim at X × real time (default: lockstep, as fast as the nodes answer)",
    )
    p.add_argument(
        "--pipelined",
        action="store_true",
        help="deterministic and faster: the sim steps with the answer to the previous scan "
        "(0.1 s actuation delay) while the nodes compute the next",
    )
    p.add_argument("--record", default=None, help="MCAP file (default runs/sim-<map>-<time>.mcap)")
    p.add_argument("--no-record", action="store_true", help="do not record")
    p.add_argument(
        "--checkpoint",
        default=None,
        help="policy checkpoint (default mesa-tb3), or 'straight-line' (no network)",
    )
    p.add_argument("--head", action="store_true", help="MeSA's one-pass policy head instead of the lookahead")
    p.add_argument(
        "--humans-see-robot",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="humans avoid the robot, as people in the paper's real corridor run do (default); "
        "--no-humans-see-robot keeps the scenario file's humans.robot_visible",
    )
    p.add_argument(
        "--distro", choices=("humble", "jazzy"), default="humble", help="ROS 2 message definitions"
    )
    p.add_argument("--max-restarts", type=int, default=3, help="restarts allowed per node")
    p.add_argument("--watchdog", type=float, default=0.3, metavar="S",
                   help="realtime: model the robot-side cmd_vel watchdog (a command older than S sim seconds stops "
                   "the robot; default 0.3 as mesa_cmd_watchdog); 0 = the bare TurtleBot3 firmware, which keeps the last command")  # fmt: skip
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                   help="live view: a Foxglove WebSocket server on 127.0.0.1:PORT (default 8765; needs foxglove-sdk)")  # fmt: skip
    p.add_argument("--run-dir", default=None, help="logs and bookkeeping (default runs/stack-<time>)")  # fmt: skip
    add_fault_arguments(p)  # passed on to every node (docs/reliability.md)


def _kind(path: Path) -> str:
    """``"map"``, ``"scenario"`` or ``"other"`` by the YAML's keys (unreadable files: ``"other"``)."""
    if not path.is_file():
        return "other"
    try:
        doc = load_yaml(path)
    except ConfigError:
        return "other"
    if isinstance(doc, dict) and "image" in doc and "map" not in doc:
        return "map"
    if isinstance(doc, dict) and "map" in doc:
        return "scenario"
    return "other"


def resolve_map_and_scenario(map_arg: str | None, scenario_arg: str | None) -> tuple[str, str]:
    """The (map, scenario) pair a run uses, from ``--map`` / ``--scenario`` (see the module doc).

    Returns the values passed to the map and sim nodes: the user's bare names where they were given
    and agree, else paths. Raises ConfigError (naming both files) for a mismatch or a swapped kind.
    """
    if scenario_arg is not None:
        scen = resolve_scenario_arg(scenario_arg)
        if _kind(scen) == "map":
            raise ConfigError(
                f"--scenario {scenario_arg}: {scen} is a map_server map YAML, not a sim scenario; pass it as "
                f"--map {scenario_arg} (its scenario is sim/NAME.yaml) or give a scenario that names it"
            )
        sim = load_sim(scen)  # ConfigError names file and field (map, start, goal, flows)
        scen_map = sim.map_path()
        if map_arg is None:
            return str(scen_map.resolve()), scenario_arg
        given = resolve_map_arg(map_arg)
        if not same_file(given, scen_map):
            raise ConfigError(
                f"--map {map_arg} ({given}) is not the map of --scenario {scenario_arg}: {sim.source} field 'map' "
                f"= {sim.map!r} ({scen_map}); drop --map (the scenario names its map) or pass a scenario for it"
            )
        return map_arg, scenario_arg
    map_arg = map_arg or "corridor"
    given = resolve_map_arg(map_arg)
    kind = _kind(given)
    if kind == "scenario":
        raise ConfigError(
            f"--map {map_arg}: {given} is a sim scenario, not a map_server map YAML; pass it as --scenario {map_arg}"
        )
    if not given.is_file():
        raise ConfigError(f"--map {map_arg}: map file {given} not found")
    scen = scenario_file(given.stem)
    if not scen.is_file():
        raise ConfigError(
            f"--map {map_arg}: no scenario sim/{given.stem}.yaml for this map; pass --scenario FILE (a scenario "
            f"names its map in field 'map', robot start/goal and human flows: see sim/corridor.yaml)"
        )
    sim = load_sim(scen)
    if not same_file(given, sim.map_path()):
        raise ConfigError(
            f"--map {map_arg} ({given}) is not the map of its scenario {scen} (field 'map' = {sim.map!r}, "
            f"{sim.map_path()}); pass --scenario FILE for this map"
        )
    if Path(map_arg).suffix == "" and not Path(map_arg).exists():
        return map_arg, map_arg  # shipped names: the nodes resolve them the same way
    return str(given.resolve()), str(scen)


def config_from_args(args: argparse.Namespace) -> StackConfig:
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    if args.realtime_factor is not None and args.pipelined:
        raise ConfigError("--pipelined and --realtime-factor exclude each other")
    if args.realtime_factor is not None and not args.realtime_factor > 0:
        raise ConfigError(f"--realtime-factor must be > 0, got {args.realtime_factor}")
    map_value, scenario = resolve_map_and_scenario(args.map, args.scenario)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    record = (
        None
        if args.no_record
        else Path(args.record or RUNS / f"sim-{resolve_map_arg(map_value).stem}-{stamp}.mcap")
    )
    if record is not None:
        writable_file(record, "--record")  # error: before any node starts
    run_dir = writable_dir(Path(args.run_dir or RUNS / f"stack-{stamp}"), "--run-dir")
    faults = fault_config_from_args(args)  # ConfigError for a bad probability or delay
    extra: dict[str, list[str]] = {n: fault_argv(faults) for n in (*PIPELINE, "sim")} if faults else {}
    if args.humans_see_robot:
        extra["sim"] = extra.get("sim", []) + ["--humans-see-robot"]
    if not (math.isfinite(args.watchdog) and args.watchdog >= 0):
        raise ConfigError(f"--watchdog must be a number of seconds >= 0, got {args.watchdog}")
    if args.watchdog != 0.3:  # else the sim node's own default (mesa_deploy.nodes.sim.WATCHDOG_TIMEOUT_S)
        extra["sim"] = extra.get("sim", []) + ["--watchdog", str(args.watchdog)]
    if args.foxglove is not None:
        check_available(args.foxglove)
    return StackConfig(
        map=map_value, scenario=scenario, episodes=args.episodes, seed=args.seed,
        mode=("pipelined" if args.pipelined else "lockstep") if args.realtime_factor is None else "realtime", realtime_factor=args.realtime_factor or 1.0,
        gui=args.gui, record=record, checkpoint=args.checkpoint, head=args.head,
        run_dir=run_dir, zenoh=ZenohSettings(distro=args.distro),
        max_restarts=args.max_restarts, extra_args=extra,
        foxglove_port=args.foxglove,
    )  # fmt: skip


class TrajectoryMeter(EpisodeMeter):
    """The summary's meter, also keeping each scored episode's ground-truth trajectory (x, y per stamp)."""

    def __init__(self, config: MetricsConfig | None = None, scene: MeterScene | None = None) -> None:
        super().__init__(config, scene)
        self._xy: dict[int, tuple[float, float]] = {}
        self.trajectories: dict[int, list[list[float]]] = {}

    def truth_pose(self, stamp_ns: int, xy_yaw: np.ndarray) -> None:
        super().truth_pose(stamp_ns, xy_yaw)
        self._xy[int(stamp_ns)] = (float(xy_yaw[0]), float(xy_yaw[1]))

    def finish(
        self, episode: int, *args: Any, window: tuple[int, int] | None = None, **kw: Any
    ) -> EpisodeResult:
        lo, hi = window if window is not None else (-math.inf, math.inf)
        stamps = sorted(s for s in self._xy if lo <= s <= hi)
        self.trajectories[episode] = [[round(self._xy[s][0], 3), round(self._xy[s][1], 3)] for s in stamps]
        for s in [s for s in self._xy if s <= hi]:
            del self._xy[s]
        return super().finish(episode, *args, window=window, **kw)


def result_record(r: EpisodeResult, trajectory: list[list[float]] | None) -> dict[str, Any]:
    """One episode as a JSON-ready dict: every dataclass field, success / precision / recall, the trajectory."""
    rec: dict[str, Any] = {}
    for f in dataclasses.fields(r):
        v = getattr(r, f.name)
        rec[f.name] = v if not isinstance(v, float) or math.isfinite(v) else None
    for name in ("success", "precision", "recall", "recall_all"):
        v = getattr(r, name)
        rec[name] = v if not isinstance(v, float) or math.isfinite(v) else None
    rec.setdefault("reason", "")
    rec["trajectory"] = trajectory or []
    return rec


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    results_path = Path(args.results_json) if args.results_json else None
    if results_path is not None:
        try:
            results_path.parent.mkdir(parents=True, exist_ok=True)
            results_path.open("a").close()
        except OSError as exc:
            raise ConfigError(f"--results-json {results_path}: cannot write ({exc.strerror or exc})") from exc
    meter = TrajectoryMeter(
        MetricsConfig(), scene_for_scenario(cfg.scenario) if cfg.scenario is not None else None
    )
    written = 0
    stack: StackRun | None = None

    def log(line: str) -> None:
        print(line, flush=True)
        write_results()

    def write_results() -> None:
        nonlocal written
        if results_path is None or stack is None:
            return
        with results_path.open("a") as fh:
            while written < len(stack.results):
                r = stack.results[written]
                common = {"map": cfg.map, "scenario": str(cfg.scenario)}
                fh.write(
                    json.dumps({**common, **result_record(r, meter.trajectories.pop(r.episode, None))}) + "\n"
                )
                written += 1

    stack = StackRun(cfg, log=log, meter=meter)
    code = stack.run()
    write_results()  # any result not yet written
    for path in stack.recordings:
        print(f"recording: {path}")
    print(
        f"logs: {cfg.run_dir / 'logs'}; start-up {stack.startup_s:.1f} s, run {stack.run_wall_s:.1f} s wall"
    )
    return code
