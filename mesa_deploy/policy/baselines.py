"""Non-learned robot policies: the robot driven by ORCA or by social force (CrowdNav's ORCA baseline).

A robot policy is any callable ``policy(cfg, state) -> action (B, 2)`` in the crowd world's action
convention (holonomic: world velocity; unicycle: (v, Δθ)). These two treat the robot as one more agent of
the crowd model, heading straight for its goal, with the humans as uncontrolled neighbours. ORCA assumes
the humans take their reciprocal half (``extra_responsibility``), exactly as CrowdNav's ORCA robot does,
which is why it collides when the humans cannot see it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..crowd.orca import OrcaConfig, orca_velocities
from ..crowd.social_force import SocialForceConfig, social_force_velocities
from ..crowd.world import CrowdState, WorldConfig
from ..se2 import wrap


def velocity_to_unicycle(cfg: WorldConfig, theta: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Desired world velocity (B, 2) → unicycle action (v, Δθ): turn towards it, drive its projection."""
    speed = np.hypot(vel[:, 0], vel[:, 1])
    want = np.where(speed > 1e-9, np.arctan2(vel[:, 1], vel[:, 0]), theta)
    err = wrap(want - theta)
    dmax = cfg.robot.w_max_radps * cfg.dt_s
    turn = np.clip(err, -dmax, dmax)
    v = np.maximum(speed * np.cos(err - turn), 0.0)
    return np.stack([v, turn], axis=-1)


def _robot_as_agent(cfg: WorldConfig, state: CrowdState):
    B = state.batch_size
    to_goal = state.robot_goal - state.robot_pos
    dist = np.hypot(to_goal[:, 0], to_goal[:, 1])
    speed = np.minimum(cfg.robot.v_pref_mps, dist / cfg.dt_s)
    pref = to_goal / np.maximum(dist, 1e-9)[:, None] * speed[:, None]
    return {
        "pos": state.robot_pos[:, None],
        "vel": state.robot_vel[:, None],
        "pref_vel": pref[:, None],
        "radius": np.full((B, 1), cfg.robot.radius_m),
        "max_speed": np.full((B, 1), cfg.robot.v_pref_mps),
        "active": ~state.done[:, None],
    }


def _finish(cfg: WorldConfig, state: CrowdState, vel: np.ndarray) -> np.ndarray:
    if cfg.robot.kinematics == "unicycle":
        return velocity_to_unicycle(cfg, state.robot_theta, vel)
    return vel


def _crowd_model_action(cfg: WorldConfig, state: CrowdState, velocities, model_cfg) -> np.ndarray:
    """Run a crowd model (ORCA / social force signature) with the robot as its only agent, humans as extras."""
    a = _robot_as_agent(cfg, state)
    walls = state.walls if state.walls.shape[1] else None
    v = velocities(
        a["pos"],
        a["vel"],
        a["pref_vel"],
        a["radius"],
        a["max_speed"],
        a["active"],
        cfg.dt_s,
        model_cfg,
        walls=walls,
        extra_pos=state.human_pos,
        extra_vel=state.human_vel,
        extra_radius=state.human_radius,
        extra_active=state.human_active,
    )[:, 0]
    return _finish(cfg, state, v)


@dataclass(frozen=True)
class OrcaRobot:
    """The robot as an ORCA agent (CrowdNav parameters; robot radius margin as for humans)."""

    orca: OrcaConfig = field(default_factory=OrcaConfig)
    name: str = "orca"

    def __call__(self, cfg: WorldConfig, state: CrowdState) -> np.ndarray:
        return _crowd_model_action(cfg, state, orca_velocities, self.orca)


@dataclass(frozen=True)
class SocialForceRobot:
    """The robot driven by the social force model (Helbing), humans as repulsive neighbours."""

    social_force: SocialForceConfig = field(default_factory=SocialForceConfig)
    name: str = "social_force"

    def __call__(self, cfg: WorldConfig, state: CrowdState) -> np.ndarray:
        return _crowd_model_action(cfg, state, social_force_velocities, self.social_force)


@dataclass(frozen=True)
class GoalSeeker:
    """Straight to the goal at full speed, ignoring everyone (a lower bound; used in tests)."""

    name: str = "goal_seeker"

    def __call__(self, cfg: WorldConfig, state: CrowdState) -> np.ndarray:
        a = _robot_as_agent(cfg, state)
        return _finish(cfg, state, a["pref_vel"][:, 0])
