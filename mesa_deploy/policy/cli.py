"""``mesa-deploy crowd ...``: the 2D crowd world from the command line.

``mesa-deploy crowd render --scenario grouped-10 --policy orca --seed 0 --out runs/episode.gif`` runs one
episode with a robot policy and writes a ``.gif`` / ``.mp4`` animation or a ``.png`` summary, then prints
the outcome, the episode time and the robot's path length.

Robot policies come from :data:`POLICIES`, a registry of named factories: the ORCA, social-force and
goal-seeking robots, and ``learned``, any trained value network given by ``--checkpoint`` (``mesa-deploy
crowd render --policy learned --checkpoint mesa_deploy/models/mesa/best.pt``). An unknown name is a
:class:`~mesa_deploy.errors.ConfigError` listing the valid ones. Every user-input problem surfaces as a ConfigError/ScenarioError, which the
top-level CLI prints as ``error: ...`` with exit code 2.

The command lives in :mod:`mesa_deploy.policy` because its registry builds robot policies; the crowd world
(:mod:`mesa_deploy.crowd`) knows nothing of policies.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..crowd.rollout import RobotPolicy, Trajectory, rollout
from ..crowd.scenarios import SCENARIOS, ScenarioConfig, make_episode
from ..crowd.world import OUTCOME_NAMES, RobotConfig, WorldConfig
from ..errors import ConfigError, MesaError
from ..outputs import writable_file

# --------------------------------------------------------------------------------------------------
# Robot policy registry


@dataclass(frozen=True)
class PolicyRequest:
    """What a policy factory gets: the policy name, the world it will drive in, an optional checkpoint."""

    name: str
    world: WorldConfig
    checkpoint: Path | None = None


@dataclass(frozen=True)
class PolicyEntry:
    make: Callable[
        [PolicyRequest], RobotPolicy
    ]  # builds the policy callable ``policy(cfg, state) -> (B, 2)``
    help: str  # one line for ``--help``
    needs_checkpoint: bool = False  # learned policies: ``--checkpoint FILE`` is required


def _orca(req: PolicyRequest) -> RobotPolicy:
    from .baselines import OrcaRobot

    return OrcaRobot()


def _social_force(req: PolicyRequest) -> RobotPolicy:
    from .baselines import SocialForceRobot

    return SocialForceRobot()


def _goal_seeker(req: PolicyRequest) -> RobotPolicy:
    from .baselines import GoalSeeker

    return GoalSeeker()


def _learned(req: PolicyRequest) -> RobotPolicy:
    from ..errors import CheckpointError
    from .checkpoint import load_checkpoint
    from .joint_state import robot_dim
    from .value_policy import ValuePolicy, action_space_for

    network, _ = load_checkpoint(req.checkpoint)
    want = robot_dim(req.world.robot.kinematics)
    got = getattr(network.config, "robot_dim", want)
    if got != want:
        raise CheckpointError(
            f"{req.checkpoint}: network robot_dim {got} does not fit the "
            f"{req.world.robot.kinematics} robot (robot_dim {want}); check --kinematics"
        )
    return ValuePolicy(network, action_space_for(req.world), traced=True)


POLICIES: dict[str, PolicyEntry] = {
    "orca": PolicyEntry(_orca, "the robot as an ORCA agent (CrowdNav's ORCA baseline)"),
    "social_force": PolicyEntry(_social_force, "the robot driven by the social force model"),
    "goal_seeker": PolicyEntry(_goal_seeker, "straight to the goal at full speed, ignoring the humans"),
    "learned": PolicyEntry(
        _learned,
        "a trained value network (--checkpoint, e.g. mesa_deploy/models/mesa/best.pt) "
        "choosing by one-step lookahead (paper eq. 4)",
        needs_checkpoint=True,
    ),
}


def make_policy(name: str, world: WorldConfig, checkpoint: str | Path | None = None) -> RobotPolicy:
    """Build registered policy ``name``; raises :class:`ConfigError` for an unknown name or a checkpoint
    that is missing (learned policy) or superfluous (non-learned policy)."""
    entry = POLICIES.get(name)
    if entry is None:
        raise ConfigError(f"--policy {name!r} is not known; valid policies: {sorted(POLICIES)}")
    ckpt = None if checkpoint is None else Path(checkpoint)
    if entry.needs_checkpoint and ckpt is None:
        raise ConfigError(f"--policy {name!r} needs --checkpoint FILE")
    if not entry.needs_checkpoint and ckpt is not None:
        raise ConfigError(f"--policy {name!r} is not learned and takes no --checkpoint (got {str(ckpt)!r})")
    return entry.make(PolicyRequest(name, world, ckpt))


# --------------------------------------------------------------------------------------------------
# Config from arguments


def _build(what: str, cls: type, **kwargs: Any) -> Any:
    """``cls(**kwargs)``, turning a config dataclass's ValueError/TypeError into a ConfigError."""
    try:
        return cls(**kwargs)
    except MesaError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{what}: {exc}") from exc


def _range(flag: str, values: list[float] | None) -> tuple[float, float] | None:
    if values is None:
        return None
    if len(values) not in (1, 2):
        raise ConfigError(f"{flag} takes one value or two (low high), got {values!r}")
    lo, hi = (values[0], values[0]) if len(values) == 1 else (values[0], values[1])
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
        raise ConfigError(f"{flag} must satisfy 0 < low <= high, got {values!r}")
    return float(lo), float(hi)


def scenario_from_args(args: argparse.Namespace) -> ScenarioConfig:
    """ScenarioConfig from ``--scenario --n-humans --human-radius --human-speed --time-limit --robot-radius``."""
    return _build(
        "scenario",
        ScenarioConfig,
        name=args.scenario,
        n_humans=args.n_humans,
        human_radius_m=_range("--human-radius", args.human_radius),
        human_speed_mps=_range("--human-speed", args.human_speed),
        time_limit_s=args.time_limit,
        robot_radius_m=args.robot_radius,
    )


def world_from_args(args: argparse.Namespace) -> WorldConfig:
    """WorldConfig from ``--human-model --robot-visible --kinematics --v-pref --w-max --robot-radius``."""
    robot_kw: dict[str, Any] = {
        "radius_m": args.robot_radius,
        "kinematics": args.kinematics,
        "visible": args.robot_visible,
    }
    if args.v_pref is not None:
        robot_kw["v_pref_mps"] = args.v_pref
    if args.w_max is not None:
        robot_kw["w_max_radps"] = args.w_max
    robot = _build("robot config (--v-pref, --w-max, --robot-radius)", RobotConfig, **robot_kw)
    return _build("world config", WorldConfig, robot=robot, human_model=args.human_model)


def _add_episode_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("episode")
    g.add_argument(
        "--scenario", default="grouped-10", help=f"one of {sorted(SCENARIOS)} (default grouped-10)"
    )
    g.add_argument("--seed", type=int, default=0, help="scenario seed, >= 0 (default 0)")
    g.add_argument("--n-humans", type=int, default=None, help="number of humans (default: the scenario's)")
    g.add_argument(
        "--human-radius",
        type=float,
        nargs="+",
        default=None,
        metavar="M",
        help="human radius [m]: one value, or LOW HIGH of a uniform range (default: the scenario's)",
    )
    g.add_argument(
        "--human-speed",
        type=float,
        nargs="+",
        default=None,
        metavar="MPS",
        help="human preferred speed [m/s]: one value or LOW HIGH (default: the scenario's)",
    )
    g.add_argument(
        "--time-limit", type=float, default=None, help="episode time limit [s] (default: the scenario's)"
    )
    g.add_argument(
        "--human-model", choices=("orca", "social_force"), default="orca", help="crowd model (default orca)"
    )
    g = p.add_argument_group("robot")
    g.add_argument(
        "--policy",
        default="orca",
        help="robot policy: " + "; ".join(f"{k}: {v.help}" for k, v in POLICIES.items()) + " (default orca)",
    )
    g.add_argument("--checkpoint", default=None, help="checkpoint file of a learned policy")
    g.add_argument(
        "--kinematics",
        choices=("holonomic", "unicycle"),
        default="holonomic",
        help="robot kinematics (default holonomic, as in the paper's simulation)",
    )
    g.add_argument(
        "--v-pref", type=float, default=None, help="robot preferred = max speed [m/s] (default 1.0)"
    )
    g.add_argument(
        "--w-max", type=float, default=None, help="unicycle turn-rate limit [rad/s] (default 2.84)"
    )
    g.add_argument("--robot-radius", type=float, default=0.3, help="robot radius [m] (default 0.3)")
    g.add_argument(
        "--robot-visible", action="store_true", help="humans see and avoid the robot (default: invisible)"
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``crowd`` sub-subcommands (``render``) to ``parser``."""
    sub = parser.add_subparsers(dest="crowd_command", required=True, metavar="CROWD_COMMAND")
    p = sub.add_parser(
        "render",
        help="run one episode and draw it (.gif, .mp4 or .png summary)",
        description="Run one crowd episode with a robot policy and draw it.",
    )
    _add_episode_arguments(p)
    g = p.add_argument_group("output")
    g.add_argument(
        "--out", default="runs/episode.gif", help="output file: .gif, .mp4 or .png (default runs/episode.gif)"
    )
    g.add_argument("--fps", type=float, default=None, help="frames per second (default 1/dt: real time)")
    g.add_argument("--size", type=int, default=640, help="image width = height [px] (default 640)")
    g.add_argument("--no-zones", action="store_true", help="do not draw the warning zones")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(_crowd_run=_run_render)


def run(args: argparse.Namespace) -> int:
    return int(args._crowd_run(args))


# --------------------------------------------------------------------------------------------------
# render


def episode_summary(traj: Trajectory, b: int = 0) -> dict[str, Any]:
    """Outcome, time [s], path length [m], closest surface gap [m] and discounted return of episode ``b``."""
    alive = traj.alive[:, b]
    gaps = traj.min_gap[alive, b]
    return {
        "outcome": OUTCOME_NAMES[int(traj.outcome[b])],
        "time_s": float(traj.time_s[b]),
        "path_length_m": float(traj.path_length[b]),
        "min_gap_m": float(gaps.min()) if gaps.size else float("inf"),
        "return": float(traj.discounted_return[b]),
    }


def _run_render(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..crowd.render import RenderConfig, check_out_path, render_episode, scene_from_trajectory

    out = writable_file(check_out_path(args.out), "--out")  # fail before simulating
    world = world_from_args(args)
    scenario = scenario_from_args(args)
    render_cfg = _build("render", RenderConfig, size_px=args.size, show_zones=not args.no_zones)
    fps = 1.0 / world.dt_s if args.fps is None else args.fps
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigError(f"--fps must be a number > 0, got {args.fps!r}")
    policy = make_policy(args.policy, world, args.checkpoint)
    episode = make_episode(scenario, args.seed)
    traj = rollout(world, [episode], policy)
    summary = episode_summary(traj)
    label = (
        f"{scenario.name} seed {args.seed}, {episode.n_humans} humans ({world.human_model}"
        f"{', robot visible' if world.robot.visible else ''}), robot: {args.policy} {world.robot.kinematics}"
    )
    scene, frames = scene_from_trajectory(traj, 0, world.robot.radius_m, world.warning_zone, label)
    with tqdm(
        total=len(frames), desc=f"render {out.name}", unit="frame", disable=args.no_progress, leave=False
    ) as bar:
        render_episode(
            scene,
            frames,
            out,
            fps=fps,
            path_length_m=summary["path_length_m"],
            cfg=render_cfg,
            progress=bar.update,
        )
    print(f"outcome: {summary['outcome']}")
    print(f"time: {summary['time_s']:.2f} s")
    print(f"path length: {summary['path_length_m']:.2f} m")
    print(f"closest gap to a human: {summary['min_gap_m']:.3f} m")
    print(f"discounted return: {summary['return']:.3f}")
    print(f"wrote {out}")
    return 0
