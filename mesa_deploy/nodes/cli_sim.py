"""``mesa-deploy sim``: the whole deployment pipeline against the pybullet world, supervised, with a summary.

Every node runs as its own process (sim, map, localization, detector, planner, policy, recorder). Per
episode and in total it prints success, collisions, time, path length, localisation error, detection
precision/recall and warning-zone intrusions, measured against the sim's ground-truth topics.

Default (no flags): corridor map and scenario, one episode, headless, deterministic lockstep (as fast
as the pipeline runs), a recording in ``runs/``. ``--realtime-factor X`` paces the sim at X × real time
instead. Exit code: 0 every episode succeeded, 1 some did not, 3 the stack failed (a node crashed more
than ``--max-restarts`` times or never became ready), 130 interrupted.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..bus import ZenohSettings
from ..bus.live_view import check_available
from ..errors import ConfigError
from ..physics.scenario import load_sim
from .runtime import add_fault_arguments, fault_argv, fault_config_from_args
from .stack import PIPELINE, StackConfig, StackRun

RUNS = Path("runs")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--map", default="corridor", help="map name (maps/NAME.yaml) or YAML path (default corridor)"
    )
    p.add_argument("--scenario", default=None, help="sim scenario file (default sim/<map>.yaml)")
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
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                   help="live view: a Foxglove WebSocket server on 127.0.0.1:PORT (default 8765; needs foxglove-sdk)")  # fmt: skip
    p.add_argument("--run-dir", default=None, help="logs and bookkeeping (default runs/stack-<time>)")  # fmt: skip
    add_fault_arguments(p)  # passed on to every node (docs/reliability.md)


def config_from_args(args: argparse.Namespace) -> StackConfig:
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    if args.realtime_factor is not None and args.pipelined:
        raise ConfigError("--pipelined and --realtime-factor exclude each other")
    if args.realtime_factor is not None and not args.realtime_factor > 0:
        raise ConfigError(f"--realtime-factor must be > 0, got {args.realtime_factor}")
    scenario = args.scenario or args.map
    load_sim(scenario)  # validate before starting any process (ConfigError names file and field)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    record = None if args.no_record else Path(args.record or RUNS / f"sim-{Path(args.map).stem}-{stamp}.mcap")
    if record is not None:
        record.parent.mkdir(parents=True, exist_ok=True)
    faults = fault_config_from_args(args)  # ConfigError for a bad probability or delay
    extra: dict[str, list[str]] = {n: fault_argv(faults) for n in (*PIPELINE, "sim")} if faults else {}
    if args.humans_see_robot:
        extra["sim"] = extra.get("sim", []) + ["--humans-see-robot"]
    if args.foxglove is not None:
        check_available(args.foxglove)
    return StackConfig(
        map=args.map, scenario=scenario, episodes=args.episodes, seed=args.seed,
        mode=("pipelined" if args.pipelined else "lockstep") if args.realtime_factor is None else "realtime", realtime_factor=args.realtime_factor or 1.0,
        gui=args.gui, record=record, checkpoint=args.checkpoint, head=args.head,
        run_dir=Path(args.run_dir or RUNS / f"stack-{stamp}"), zenoh=ZenohSettings(distro=args.distro),
        max_restarts=args.max_restarts, extra_args=extra,
        foxglove_port=args.foxglove,
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    stack = StackRun(cfg)
    code = stack.run()
    for path in stack.recordings:
        print(f"recording: {path}")
    print(
        f"logs: {cfg.run_dir / 'logs'}; start-up {stack.startup_s:.1f} s, run {stack.run_wall_s:.1f} s wall"
    )
    return code
