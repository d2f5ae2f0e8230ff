"""One-step lookahead action selection (paper eq. 4), batched over all actions and all episodes.

``a* = argmax_a R(s, a) + γ^(Δt·v_pref) · V(s'_a)``

The humans are propagated once at constant velocity (their next positions do not depend on the robot's
action, so the crowd is *not* re-simulated per action); every candidate robot move is priced by the
crowd world's own :func:`~mesa_deploy.crowd.world.transition` and reward, so lookahead and environment agree
on collisions, goal and warning zones. Terminal candidates (collision, goal) are not bootstrapped.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..crowd.reward import reward_terms
from ..crowd.world import CrowdState, WorldConfig, robot_kinematics, transition
from .actions import ActionSpace
from .joint_state import JointState, joint_state, observation

ValueFn = Callable[[JointState], np.ndarray]


class Lookahead(NamedTuple):
    scores: np.ndarray  # (B, A) R + γ̄ V
    reward: np.ndarray  # (B, A) R(s, a)
    value: np.ndarray  # (B, A) V(s'_a) (0 for terminal candidates)
    terminal: np.ndarray  # (B, A) bool
    best: np.ndarray  # (B,) argmax index


def current_joint_state(cfg: WorldConfig, state: CrowdState) -> JointState:
    """The policy's observation of the current state (B, ...)."""
    return joint_state(
        state.robot_pos,
        state.robot_vel,
        state.robot_theta,
        state.robot_goal,
        cfg.robot.radius_m,
        cfg.robot.v_pref_mps,
        state.human_pos,
        state.human_vel,
        state.human_radius,
        state.human_active,
        cfg.robot.kinematics,
    )


def current_observation(
    cfg: WorldConfig, state: CrowdState, n_slots: int, bound: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`current_joint_state` clipped to ±``bound`` with the humans padded to ``n_slots`` rows, as the
    gymnasium adapters observe it: ``(robot (B, R) float32, humans (B, n_slots, 7) float32, mask (B, n_slots)
    int8)``, one numba pass (:func:`~mesa_deploy.policy.joint_state.observation`)."""
    robot, humans, mask, _ = observation(
        state.robot_pos, state.robot_vel, state.robot_theta, state.robot_goal, cfg.robot.radius_m,
        cfg.robot.v_pref_mps, state.human_pos, state.human_vel, state.human_radius, state.human_active,
        cfg.robot.kinematics, n_slots, bound,
    )  # fmt: skip
    return robot, humans, mask


def candidate_next_states(cfg: WorldConfig, space: ActionSpace, state: CrowdState):
    """Robot moves for every action and the humans' constant-velocity prediction.

    Returns (robot_new (B, A, 2), robot_vel (B, A, 2), robot_theta (B, A), human_new (B, N, 2)).
    """
    cand = space.all_to_env(state.robot_pos, state.robot_goal)
    vel, theta = robot_kinematics(cfg, state.robot_theta[:, None], cand)
    r_new = state.robot_pos[:, None] + vel * cfg.dt_s
    h_new = state.human_pos + state.human_vel * cfg.dt_s
    return r_new, vel, theta, h_new


def lookahead(cfg: WorldConfig, space: ActionSpace, state: CrowdState, value_fn: ValueFn) -> Lookahead:
    """Score all ``space.n`` actions of all B episodes; ``value_fn`` maps a flat JointState (B·A, ...) to (B·A,)."""
    B, A = state.batch_size, space.n
    r_new, r_vel, r_theta, h_new = candidate_next_states(cfg, space, state)
    tq = transition(
        cfg,
        robot_pos=state.robot_pos[:, None],
        robot_new=r_new,
        robot_goal=state.robot_goal[:, None],
        human_pos=state.human_pos[:, None],
        human_new=h_new[:, None],
        human_vel=state.human_vel[:, None],
        human_radius=state.human_radius[:, None],
        human_active=state.human_active[:, None],
        walls=state.walls[:, None],
    )
    terms = reward_terms(
        cfg.reward,
        goal_dist_before=tq.goal_dist_before,
        goal_dist_after=tq.goal_dist_after,
        min_gap=tq.min_gap,
        min_wz_gap=tq.min_wz_gap,
        reached=tq.reached,
        collided=tq.collided,
        timed_out=np.zeros((B, A), dtype=bool),
    )
    reward = terms.total
    terminal = tq.collided | tq.reached
    js = joint_state(
        r_new,
        r_vel,
        r_theta,
        state.robot_goal[:, None],
        cfg.robot.radius_m,
        cfg.robot.v_pref_mps,
        h_new[:, None],
        state.human_vel[:, None],
        state.human_radius[:, None],
        state.human_active[:, None],
        cfg.robot.kinematics,
    )
    flat = JointState(
        js.robot.reshape(B * A, -1),
        js.humans.reshape(B * A, *js.humans.shape[2:]),
        js.mask.reshape(B * A, -1),
    )
    value = np.asarray(value_fn(flat), dtype=np.float64).reshape(B, A)
    value = np.where(terminal, 0.0, value)
    scores = reward + cfg.step_discount * value
    return Lookahead(scores, reward, value, terminal, np.argmax(scores, axis=1))
