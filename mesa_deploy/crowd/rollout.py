"""Run robot policies in the batched crowd world and keep per-step records for the metrics.

``rollout(cfg, episodes, policy)`` steps all episodes until each has finished and returns a
:class:`Trajectory` holding, per step, the positions and velocities of everyone plus the quantities the
benchmark's metrics need (reward terms, closest surface gap along the step, warning-zone gap, path
increments). A robot policy is any callable ``policy(cfg, state) -> action (B, 2)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .scenarios import Episode
from .world import CrowdState, WorldConfig, reset, step

RobotPolicy = Callable[[WorldConfig, CrowdState], np.ndarray]


@dataclass
class Trajectory:
    """Records of B episodes over T steps (T = the longest episode); rows after an episode ended repeat
    its final state and have ``alive`` False."""

    dt_s: float
    robot_pos: np.ndarray  # (T+1, B, 2)
    robot_vel: np.ndarray  # (T+1, B, 2)
    robot_theta: np.ndarray  # (T+1, B)
    human_pos: np.ndarray  # (T+1, B, N, 2)
    human_vel: np.ndarray  # (T+1, B, N, 2)
    human_radius: np.ndarray  # (B, N)
    human_active: np.ndarray  # (B, N)
    human_group: np.ndarray  # (B, N)
    robot_start: np.ndarray  # (B, 2)
    robot_goal: np.ndarray  # (B, 2)
    walls: np.ndarray  # (B, W, 4)
    alive: np.ndarray  # (T, B) bool: the episode was running when step t began
    reward: np.ndarray  # (T, B)
    min_gap: np.ndarray  # (T, B) closest surface gap to a human along step t [m]
    min_wz_gap: np.ndarray  # (T, B) warning-zone gap after step t [m] (≤ 0: intrusion)
    path_increment: np.ndarray  # (T, B) [m]
    outcome: np.ndarray  # (B,) SUCCESS / COLLISION / TIMEOUT
    time_s: np.ndarray  # (B,) episode duration [s]
    seeds: np.ndarray  # (B,)
    step_discount: float  # γ^(Δt·v_pref)

    @property
    def steps(self) -> np.ndarray:
        return self.alive.sum(axis=0)

    @property
    def discounted_return(self) -> np.ndarray:
        """Σ_t γ̄^t r_t per episode (paper eq. 3 with γ̄ = γ^(Δt·v_pref))."""
        disc = self.step_discount ** np.arange(self.reward.shape[0])
        return (disc[:, None] * self.reward).sum(axis=0)

    @property
    def path_length(self) -> np.ndarray:
        return self.path_increment.sum(axis=0)


def rollout(
    cfg: WorldConfig, episodes: list[Episode], policy: RobotPolicy, *, max_steps: int | None = None
) -> Trajectory:
    """Run ``policy`` on ``episodes`` (batched) until every episode has ended (or ``max_steps``)."""
    state = reset(cfg, episodes)
    if max_steps is None:
        max_steps = int(np.ceil(state.time_limit_s.max() / cfg.dt_s)) + 1
    rp, rv, rt, hp, hv = (
        [state.robot_pos],
        [state.robot_vel],
        [state.robot_theta],
        [state.human_pos],
        [state.human_vel],
    )
    alive, rew, gap, wz, inc = [], [], [], [], []
    for _ in range(max_steps):
        if state.done.all():
            break
        live = ~state.done
        alive.append(live)
        idx = np.nonzero(live)[0]
        action = np.zeros((state.batch_size, 2))  # finished episodes are frozen: only running ones decide
        action[idx] = policy(cfg, state if idx.size == state.batch_size else state.take(idx))
        state, info = step(cfg, state, action)
        rp.append(state.robot_pos), rv.append(state.robot_vel), rt.append(state.robot_theta)
        hp.append(state.human_pos), hv.append(state.human_vel)
        (
            rew.append(info.reward),
            gap.append(info.min_gap),
            wz.append(info.min_wz_gap),
            inc.append(info.path_increment),
        )
    B = state.batch_size

    def stack(xs: list, empty_shape: tuple) -> np.ndarray:
        return np.stack(xs) if xs else np.zeros(empty_shape)

    return Trajectory(
        dt_s=cfg.dt_s,
        robot_pos=np.stack(rp),
        robot_vel=np.stack(rv),
        robot_theta=np.stack(rt),
        human_pos=np.stack(hp),
        human_vel=np.stack(hv),
        human_radius=state.human_radius,
        human_active=state.human_active,
        human_group=state.human_group,
        robot_start=state.robot_start,
        robot_goal=state.robot_goal,
        walls=state.walls,
        alive=stack(alive, (0, B)).astype(bool),
        reward=stack(rew, (0, B)),
        min_gap=stack(gap, (0, B)),
        min_wz_gap=stack(wz, (0, B)),
        path_increment=stack(inc, (0, B)),
        outcome=state.outcome.copy(),
        time_s=state.t_s.copy(),
        seeds=state.seed.copy(),
        step_discount=cfg.step_discount,
    )
