"""The policy node's logic without the bus: joint state from the deployment topics → (v, ω) → safety filter.

Per control step (paper Algorithm 1, deployment form) the node holds the localised robot pose
(``amcl_pose``), its velocity (``odom`` twist, body frame), the tracked humans (``humans``) and the
planner's sub-goal (``subgoal``). :func:`crowd_state` packs them into a one-episode
:class:`~mesa_deploy.crowd.world.CrowdState` (goal = sub-goal, no walls: the planner's sub-goal is in
line of sight with clearance, :mod:`mesa_deploy.nav.subgoal`), the value policy picks an action index
(one-step lookahead, paper eq. 4, or MeSA's policy head), the unicycle action ``(v, Δθ)`` becomes
``(v, ω = Δθ / Δt)``, and :class:`~mesa_deploy.nav.safety.SafetyFilter` applies the limits, the
stale-input stop and the swept-footprint collision check. The behaviour layer (recoveries) runs on
top of this in the node (:mod:`mesa_deploy.nodes.behavior_node`).

Policies: ``mesa-tb3`` (a checkpoint, :func:`~mesa_deploy.policy.checkpoint.load_checkpoint`) or
``straight-line``: the lookahead with the closed-form value of an empty world,
``V(s) = R_goal · γ̄^(d_g / (v_pref Δt))`` (the discounted goal reward of driving straight to the goal
at full speed), so collisions and warning zones are still priced by the lookahead's one-step reward.
It needs no training and is what the tests and a first hardware check use.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..crowd.presets import tb3_world
from ..crowd.world import CrowdState, WorldConfig
from ..errors import CheckpointError
from ..nav.safety import SafetyConfig, SafetyFilter
from ..nav.scan import ScanData
from ..resources import models_dir, runs_dir
from .joint_state import JointState
from .value_policy import ValuePolicy, action_space_for

MODELS_DIR = models_dir()
RUNS_DIR = runs_dir() / "train"


def default_checkpoint(name: str = "mesa-tb3") -> Path | None:
    """The shipped model ``mesa_deploy/models/NAME/best.pt``, else ``runs/train/NAME/best.pt``, else None."""
    for cand in (MODELS_DIR / name / "best.pt", RUNS_DIR / name / "best.pt", RUNS_DIR / name / "last.pt"):
        if cand.is_file():
            return cand
    return None


class StraightLineValue(torch.nn.Module):
    """``V = R_goal · γ̄^(d_g / (v_pref Δt))`` from the joint state's robot features (d_g is feature 0)."""

    def __init__(self, cfg: WorldConfig) -> None:
        super().__init__()
        self.goal_reward = cfg.reward.goal_reward
        self.discount = cfg.step_discount
        self.step_m = cfg.robot.v_pref_mps * cfg.dt_s

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.goal_reward * self.discount ** (robot[..., 0].double() / self.step_m)


def crowd_state(
    robot_xy_yaw: np.ndarray,
    robot_v_mps: float,
    goal_xy: np.ndarray,
    human_pos: np.ndarray,
    human_vel: np.ndarray,
    human_radius: np.ndarray,
) -> CrowdState:
    """One-episode CrowdState (B = 1, N = max(1, humans), W = 0) in the map frame.

    Args:
        robot_xy_yaw: (3,) robot pose [m, rad]; robot_v_mps: forward speed [m/s] (body frame).
        Non-finite values are passed through (no warning); :meth:`PolicyCore.decide` refuses them.
        goal_xy: (2,) goal (the sub-goal) [m].
        human_pos / human_vel: (N, 2) [m, m/s]; human_radius: (N,) [m]. N may be 0 (one padded slot).
    """
    x, y, yaw = (float(v) for v in robot_xy_yaw)
    n = len(human_radius)
    with np.errstate(invalid="ignore", over="ignore"):
        robot_vel = robot_v_mps * np.array([[np.cos(yaw), np.sin(yaw)]])
    m = max(1, n)
    hp = np.full((1, m, 2), 1e6)
    hv = np.zeros((1, m, 2))
    hr = np.full((1, m), 0.3)
    act = np.zeros((1, m), bool)
    hp[0, :n], hv[0, :n], hr[0, :n], act[0, :n] = human_pos, human_vel, human_radius, True
    goal = np.asarray(goal_xy, dtype=np.float64).reshape(1, 2)
    return CrowdState(
        t_s=np.zeros(1), robot_pos=np.array([[x, y]]), robot_vel=robot_vel,
        robot_theta=np.array([yaw]), robot_goal=goal, robot_start=np.array([[x, y]]), human_pos=hp, human_vel=hv,
        human_goal=hp.copy(), human_radius=hr, human_v_pref=np.zeros((1, m)), human_active=act,
        human_group=np.where(act, np.arange(m)[None], -1), human_offset=np.zeros((1, m, 2)),
        walls=np.zeros((1, 0, 4)), time_limit_s=np.array([1e9]), outcome=np.zeros(1, np.int8), seed=np.zeros(1, np.int64),
    )  # fmt: skip


@dataclass(frozen=True)
class Decision:
    """One control decision: raw policy output and what the safety filter let through."""

    action_index: int
    v_raw_mps: float
    w_raw_radps: float
    v_mps: float
    w_radps: float
    reason: str  # SafetyFilter reason ('ok', 'clamped', 'obstacle', 'stale_input', ...) or 'invalid_input'
    detail: str = ""  # for 'invalid_input': which input was implausible


class PolicyCore:
    """Value policy + action conversion + safety filter (see module doc).

    Args:
        network: a crowd value network (unicycle robot state, 6 features) or :class:`StraightLineValue`.
        world: the world config the network was trained in (TurtleBot3: :func:`~mesa_deploy.crowd.presets.tb3_world`).
        mode: ``"lookahead"`` or ``"head"`` (MeSA's one-pass policy head).
    Raises:
        CheckpointError: the world is not unicycle (the deployment robot is a differential drive).
    """

    def __init__(self, network: torch.nn.Module, world: WorldConfig | None = None, mode: str = "lookahead",
                 safety: SafetyConfig | None = None, traced: bool = True) -> None:  # fmt: skip
        self.world = world or tb3_world()
        if self.world.robot.kinematics != "unicycle":
            raise CheckpointError(
                f"policy world must be unicycle for a TurtleBot3, got {self.world.robot.kinematics!r}"
            )
        self.space = action_space_for(self.world)
        self.policy = ValuePolicy(network, self.space, mode=mode, traced=traced)
        self.safety = SafetyFilter(
            safety
            or SafetyConfig(
                max_linear_mps=self.world.robot.v_pref_mps, max_angular_radps=self.world.robot.w_max_radps
            )
        )

    def warm(self, n_humans: range) -> None:
        """Trace the network now for every crowd size in ``n_humans`` (20-120 ms each, :mod:`mesa_deploy.policy.traced`),
        so that no decision pays for a first trace."""
        self.policy.warm(6, n_humans)  # unicycle robot state: 6 features

    def act(self, state: CrowdState) -> tuple[int, float, float]:
        """(action index, v [m/s], ω [rad/s]) before the safety filter."""
        idx = int(self.policy.select(self.world, state)[0])
        v, dtheta = (float(a) for a in self.space.table[idx])
        return idx, v, dtheta / self.world.dt_s

    def decide(self, state: CrowdState, scan: ScanData | None, now_ns: int, input_ns: int) -> Decision:
        """One command for ``state``; an implausible state (:func:`implausible_input`) is not shown to
        the policy: the decision is a stop with reason ``invalid_input`` and ``action_index`` -1."""
        why = implausible_input(state)
        if why:
            return Decision(-1, 0.0, 0.0, 0.0, 0.0, "invalid_input", why)
        idx, v, w = self.act(state)
        fv, fw, reason = self.safety.filter(v, w, scan, now_ns, input_ns)
        return Decision(idx, v, w, fv, fw, reason)


# Plausibility bounds of the policy's inputs (SB3's VecCheckNan idea, STYLE §9): beyond them a
# value can only come from a bug or a corrupted message, and the network's features would overflow.
MAX_ABS_POSITION_M = 1e5  # robot, goal and human positions [m] (the padding slots sit at 1e6 m, inactive)
MAX_ABS_SPEED_MPS = 100.0  # robot and human speeds [m/s]
MAX_RADIUS_M = 100.0  # human radius [m]


def implausible_input(state: CrowdState) -> str:
    """``""`` when every value the policy reads is finite and within the bounds above, else what is not."""
    act = np.asarray(state.human_active, bool)
    checks = (
        ("robot position", state.robot_pos, MAX_ABS_POSITION_M),
        ("robot goal", state.robot_goal, MAX_ABS_POSITION_M),
        ("robot velocity", state.robot_vel, MAX_ABS_SPEED_MPS),
        ("robot heading", state.robot_theta, 1e3),
        ("human position", np.asarray(state.human_pos)[act], MAX_ABS_POSITION_M),
        ("human velocity", np.asarray(state.human_vel)[act], MAX_ABS_SPEED_MPS),
        ("human radius", np.asarray(state.human_radius)[act], MAX_RADIUS_M),
    )
    for name, values, bound in checks:
        a = np.asarray(values, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            if not (np.isfinite(a).all() and (np.abs(a) <= bound).all()):
                return f"{name} not finite or beyond ±{bound:g}: {a.ravel()[:6].tolist()}"
    if (np.asarray(state.human_radius)[act] < 0).any():
        return "negative human radius"
    return ""


def load_policy_network(checkpoint: str | None) -> tuple[torch.nn.Module, str]:
    """``"straight-line"`` → :class:`StraightLineValue`; a path → the checkpoint's network; None → the
    default ``mesa-tb3`` checkpoint (:func:`default_checkpoint`). Returns (network, description).

    Raises:
        CheckpointError: missing/invalid file, or a network not built for the unicycle robot state.
    """
    if checkpoint == "straight-line":
        return StraightLineValue(tb3_world()), "straight-line"
    path = Path(checkpoint) if checkpoint else default_checkpoint()
    if path is None:
        raise CheckpointError(
            "no mesa-tb3 checkpoint found (mesa_deploy/models/mesa-tb3/best.pt or runs/train/mesa-tb3/best.pt); "
            "pass --checkpoint PATH or --checkpoint straight-line"
        )
    from .checkpoint import load_checkpoint

    net, meta = load_checkpoint(path)
    rd = getattr(getattr(net, "config", None), "robot_dim", None)
    if rd is not None and rd != 6:
        raise CheckpointError(f"{path}: network robot_dim is {rd}, the TurtleBot3 (unicycle) policy needs 6")
    return net, f"{meta.policy_name} ({path}, sha256 {meta.weights_sha256[:12]})"


__all__ = ["Decision", "JointState", "PolicyCore", "StraightLineValue", "crowd_state", "default_checkpoint",
           "implausible_input", "load_policy_network"]  # fmt: skip
