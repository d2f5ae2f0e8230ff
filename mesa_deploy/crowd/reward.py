"""The paper's multi-term reward (MeSA-DRL eqs. 5–9), batched.

``R = R_wz + R_nav + R_disc + R_time`` with

* eq. 5  ``R_wz = wz_gain · (exp(k_wz) − wz_offset)`` when the robot intrudes a warning zone (k_wz ≤ 0,
  the most intruded zone counts), otherwise ``R_route``;
* eq. 6  ``R_route = route_gain · (d_g[t−1] − d_g[t])``;
* eq. 7  ``R_disc = discomfort_gain · (gap − discomfort_dist)`` when the surface gap to the nearest human is
  below ``discomfort_dist`` (gap clipped at 0 so a collision step is priced by ``collision_penalty``);
* eq. 8  ``R_nav = goal_reward`` on reaching the goal, ``collision_penalty`` on collision;
* ``R_time = timeout_penalty`` when the episode times out.

The paper's eq. 5 with offset 0.3 *rewards* shallow intrusions (+0.14 at the zone boundary); we read it as a
penalty and default ``wz_offset = 1`` so the term is ≤ 0 and continuous at the boundary. Set
``wz_offset: 0.3`` for the literal equation. All choices are written down in docs/reward.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True)
class RewardConfig:
    goal_reward: float = 10.0  # eq. 8, reaching the goal [-]
    collision_penalty: float = -0.25  # eq. 8, collision with a human or wall [-]
    timeout_penalty: float = -10.0  # R_time, episode longer than the time limit [-]
    route_gain: float = 0.01  # eq. 6, per metre of progress towards the goal [1/m]
    wz_gain: float = 0.2  # eq. 5 gain [-]
    wz_offset: float = 1.0  # eq. 5 offset; the paper prints 0.3 (see module docstring) [-]
    route_only_outside_wz: bool = True  # eq. 5 "otherwise R_route": no progress reward while intruding
    discomfort_dist_m: float = 0.3  # eq. 7 threshold on the surface gap [m]
    discomfort_gain: float = 0.25  # eq. 7 gain [1/m]


class RewardTerms(NamedTuple):
    """Per-episode reward terms of one step, each (B,)."""

    warning_zone: np.ndarray
    route: np.ndarray
    discomfort: np.ndarray
    navigation: np.ndarray
    timeout: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.warning_zone + self.route + self.discomfort + self.navigation + self.timeout


def reward_terms(
    cfg: RewardConfig,
    *,
    goal_dist_before: np.ndarray,
    goal_dist_after: np.ndarray,
    min_gap: np.ndarray,
    min_wz_gap: np.ndarray,
    reached: np.ndarray,
    collided: np.ndarray,
    timed_out: np.ndarray,
) -> RewardTerms:
    """Reward terms for one step of B episodes.

    Args:
        goal_dist_before, goal_dist_after: d_g[t−1], d_g[t] (B,) [m].
        min_gap: closest surface gap to a human along the step (B,) [m] (CrowdNav convention); +inf with no humans.
        min_wz_gap: smallest warning-zone gap k_wz over humans (B,) [m]; ≤ 0 when intruding, +inf if none.
        reached, collided, timed_out: (B,) bool outcomes of this step (mutually exclusive by the caller).
    """
    route = cfg.route_gain * (goal_dist_before - goal_dist_after)
    intruding = min_wz_gap <= 0.0
    wz_pen = cfg.wz_gain * (np.exp(np.minimum(min_wz_gap, 0.0)) - cfg.wz_offset)
    warning = np.where(intruding, wz_pen, 0.0)
    if cfg.route_only_outside_wz:
        route = np.where(intruding, 0.0, route)
    gap = np.maximum(min_gap, 0.0)
    discomfort = np.where(
        min_gap < cfg.discomfort_dist_m, cfg.discomfort_gain * (gap - cfg.discomfort_dist_m), 0.0
    )
    navigation = np.where(reached, cfg.goal_reward, 0.0) + np.where(collided, cfg.collision_penalty, 0.0)
    timeout = np.where(timed_out, cfg.timeout_penalty, 0.0)
    return RewardTerms(warning, route, discomfort, navigation, timeout)
