"""``mesa-deploy robot``: the deployment nodes minus sim, driving a TurtleBot3 through zenoh-bridge-ros2dds.

The robot runs ROS 2 (TurtleBot3 bring-up: ``scan``, ``odom``, ``cmd_vel``) and ``zenoh-bridge-ros2dds``
listening on ``tcp/HOST:7447``; see docs/hardware.md. Every node connects to the bridge (and to the
launcher's loopback hub). ``--start X Y YAW`` initialises localisation (otherwise set the pose with
RViz's "2D Pose Estimate", or ``--global-localisation``); ``--goal X Y`` sets the goal (or RViz's
"2D Goal Pose" through the bridge). Runs until ctrl-C; the policy's watchdog stops the robot when its
inputs go stale, and stopping the stack sends a final stop. The command goes on ``--cmd-topic``
(``mesa/cmd_vel``), which the robot-side watchdog (``robot_side/mesa_cmd_watchdog``) relays to
``cmd_vel``, clamped, and replaces by a stop after 0.3 s of silence (link loss, a dead stack).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from ..bus import ZenohSettings
from ..bus.config import add_robot_ros_arguments
from ..bus.live_view import check_available
from ..errors import ConfigError
from ..robot_description import ROBOT_NAMES
from .stack import StackConfig, StackRun


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--connect",
        required=True,
        action="append",
        metavar="ENDPOINT",
        help="the robot's zenoh-bridge-ros2dds endpoint, e.g. tcp/192.168.1.20:7447",
    )
    p.add_argument("--namespace", default="", help="ROS namespace of the robot's topics (bridge side)")
    p.add_argument("--cmd-topic", default="mesa/cmd_vel",
                   help="topic the command goes on: the robot-side watchdog's input (default mesa/cmd_vel; "
                   "'cmd_vel' drives the robot directly, without the watchdog's stop on link loss)")  # fmt: skip
    p.add_argument(
        "--robot",
        choices=ROBOT_NAMES,
        default="burger",
        help="TurtleBot3 model: LiDAR pose and firmware speed limits from its URDF (default burger)",
    )
    add_robot_ros_arguments(p, "--ros-distro")
    p.add_argument(
        "--zenoh-config", default=None, help="zenoh JSON5 config (TLS, user/password, access control)"
    )
    p.add_argument("--map", required=True, help="map of the robot's surroundings (maps/NAME.yaml or a path)")
    p.add_argument(
        "--start", type=float, nargs=3, default=None, metavar=("X", "Y", "YAW"), help="initial pose"
    )
    p.add_argument("--goal", type=float, nargs=2, default=None, metavar=("X", "Y"), help="goal in the map")
    p.add_argument(
        "--checkpoint", default=None, help="policy checkpoint (default mesa-tb3) or 'straight-line'"
    )
    p.add_argument("--head", action="store_true", help="MeSA's one-pass policy head (cheaper)")
    p.add_argument("--record", default=None, help="also record every topic to this MCAP file")
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                   help="live view: a Foxglove WebSocket server on 127.0.0.1:PORT (default 8765; needs foxglove-sdk)")  # fmt: skip
    p.add_argument("--run-dir", default=None, help="logs and bookkeeping (default runs/robot-<time>)")  # fmt: skip


def config_from_args(args: argparse.Namespace) -> StackConfig:
    settings = ZenohSettings(connect=tuple(args.connect), namespace=args.namespace, distro=args.distro,
                             config_file=args.zenoh_config, allow_non_loopback=True, rmw=args.rmw,
                             domain_id=args.domain_id)  # fmt: skip
    if args.record:
        Path(args.record).parent.mkdir(parents=True, exist_ok=True)
    if args.start is None and args.goal is not None:
        raise ConfigError("--goal given without --start: localisation needs an initial pose first")
    check_start_goal(args.map, args.start, args.goal)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    if args.foxglove is not None:
        check_available(args.foxglove)
    return StackConfig(
        map=args.map, scenario=None, mode="realtime", record=Path(args.record) if args.record else None,
        checkpoint=args.checkpoint, head=args.head, run_dir=Path(args.run_dir or f"runs/robot-{stamp}"),
        zenoh=settings, start_pose=tuple(args.start) if args.start else None,
        goal=tuple(args.goal) if args.goal else None,
        foxglove_port=args.foxglove, robot=args.robot, extra_args={"policy": ["--cmd-topic", args.cmd_topic]},
    )  # fmt: skip


# The goal keeps Nav2's TB3 footprint radius from walls and unknown cells; the start is where the robot
# stands, so it must only lie in a free cell (a map a few cm off must not refuse a real robot).
GOAL_CLEARANCE_M = 0.105  # Nav2 turtlebot3 robot_radius [m]


def check_start_goal(map_arg: str, start: list[float] | None, goal: list[float] | None) -> None:
    """ConfigError (file, field, value) before anything starts: ``--start`` finite, on the map and in a
    free cell; ``--goal`` finite, free for the footprint and reachable from the start on the inflated map."""
    if start is None and goal is None:
        return
    from ..nav.map_file import load_map
    from ..physics.placement import FreeSpace, check_pose, reachable
    from .map import resolve_map

    space = FreeSpace.of(load_map(resolve_map(map_arg)))  # MapError names file and field
    if start is not None:
        check_pose(space, start[:2], 0.0, f"--start {list(start)}")
        if not math.isfinite(float(start[2])):
            raise ConfigError(f"--start yaw must be a finite number, got {start[2]}")
    if goal is not None:
        check_pose(space, goal, GOAL_CLEARANCE_M, f"--goal {list(goal)}")
        # a start closer to a wall than the footprint is left to the planner's start escape
        clear_start = start is not None and space.point_clearance(start[:2]) >= GOAL_CLEARANCE_M
        if clear_start and not reachable(space, start[:2], goal, GOAL_CLEARANCE_M):
            raise ConfigError(
                f"--goal {list(goal)} is not reachable from --start {list(start[:2])} on map "
                f"{space.occ_map.source} for a footprint radius of {GOAL_CLEARANCE_M} m"
            )


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    stack = StackRun(cfg)
    code = stack.run()
    print(f"logs: {cfg.run_dir / 'logs'}; node status: {stack.node_status}")
    return code
