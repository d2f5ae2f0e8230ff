"""One world step for episodes that all still run, fast at small B (the gymnasium adapter's step).

:func:`step_running` is :func:`~mesa_deploy.crowd.world.step` for a batch in which no episode has ended:
the humans' velocities come from :func:`~mesa_deploy.crowd.world.human_velocities` as in ``world.step``, and
the robot's part (kinematics, transition, time limit, outcome, reward terms, path increment) runs as one
numba pass, :func:`~mesa_deploy.crowd.world_kernels.running_step_kernel`. Only numpy's arctan2 and exp run
beside it, because numba's libm rounds some of their results differently in the last bit; so the state and
reward are the same bit for bit. Ended episodes must go through ``world.step``, which keeps them frozen.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .world import CrowdState, WorldConfig, human_velocities, robot_kinematics
from .world_kernels import running_step_kernel, running_step_params

__all__ = ["RunningStepInfo", "running_step_params", "step_running"]


class RunningStepInfo(NamedTuple):
    """The parts of ``world.StepInfo`` that :func:`step_running` gives (``terms``: (5, B) in ``RewardTerms`` order)."""

    reward: np.ndarray
    terms: np.ndarray  # (5, B)
    min_gap: np.ndarray
    min_wz_gap: np.ndarray
    path_increment: np.ndarray


def step_running(cfg: WorldConfig, params: np.ndarray, state: CrowdState, action: np.ndarray):
    """``world.step`` for episodes that all still run, with the robot's part in one numba pass
    (:func:`~mesa_deploy.crowd.world_kernels.running_step_kernel`) and only numpy's arctan2 / exp beside it:
    the same operations in the same order, so the same state and reward bit for bit
    (tests/policy/test_gym_env_exact.py runs the gymnasium adapter on it against ``world.step``)."""
    dt = cfg.dt_s
    h_vel = human_velocities(cfg, state)
    h_new = state.human_pos + h_vel * dt
    B = state.batch_size
    holonomic = cfg.robot.kinematics == "holonomic"
    if holonomic:
        r_vel, r_theta = np.empty((B, 2)), None
    else:
        r_vel, r_theta = robot_kinematics(cfg, state.robot_theta, action)
    moving, r_new, t_new = np.empty(B, dtype=bool), np.empty((B, 2)), np.empty(B)
    min_gap, min_wz, d_before, d_after = np.empty(B), np.empty(B), np.empty(B), np.empty(B)
    collided, reached = np.empty(B, dtype=bool), np.empty(B, dtype=bool)
    terms, total, path_increment = np.empty((5, B)), np.empty(B), np.empty(B)
    outcome = state.outcome.copy()
    running_step_kernel(
        action, holonomic, state.robot_pos, state.robot_goal, state.human_pos, h_new, h_vel, state.human_radius,
        state.human_active, state.walls, state.t_s, state.time_limit_s, outcome, params, r_vel, moving, r_new,
        t_new, min_gap, min_wz, collided, reached, d_before, d_after, terms, total, path_increment,
    )  # fmt: skip
    if holonomic:  # world.robot_kinematics: the heading follows the velocity, kept when stopped
        r_theta = np.where(moving, np.arctan2(r_vel[..., 1], r_vel[..., 0]), state.robot_theta)
    intruding = min_wz <= 0.0
    if intruding.any():  # reward.reward_terms' warning-zone term (eq. 5) and the total, with numpy's exp
        rw = cfg.reward
        wz_pen = rw.wz_gain * (np.exp(np.minimum(min_wz, 0.0)) - rw.wz_offset)
        terms[0] = np.where(intruding, wz_pen, 0.0)
        total = terms[0] + terms[1] + terms[2] + terms[3] + terms[4]
    new_state = object.__new__(CrowdState)
    new_state.__dict__.update(state.__dict__)
    new_state.__dict__.update(
        t_s=t_new, robot_pos=r_new, robot_vel=r_vel, robot_theta=r_theta, human_pos=h_new, human_vel=h_vel,
        outcome=outcome,
    )  # fmt: skip
    return new_state, RunningStepInfo(total, terms, min_gap, min_wz, path_increment)
