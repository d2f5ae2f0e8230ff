"""Joint state in the robot-centric frame (paper eq. 1–2).

The frame has its origin at the robot and its x-axis pointing from the robot to its goal.

* robot ``S_r = [d_g, v_x, v_y, r_r, v_max]`` (5); for the unicycle robot a 6th feature, the heading
  relative to the goal direction [rad], because a non-holonomic robot's options depend on it.
* human ``S_ih = [p_x, p_y, v_x, v_y, r_i, d_i, r_i + r_r]`` (7), with ``d_i`` the centre distance.

Humans are ordered by decreasing distance (farthest first, nearest last: the nearest human is the last
input the recurrent encoders read, CrowdNav LSTM-RL's convention); padded slots come after the real humans
and are masked out.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..se2 import wrap

ROBOT_DIM_HOLONOMIC = 5
ROBOT_DIM_UNICYCLE = 6
HUMAN_DIM = 7


class JointState(NamedTuple):
    robot: np.ndarray  # (..., R) float32
    humans: np.ndarray  # (..., N, 7) float32, sorted farthest → nearest, padding last
    mask: np.ndarray  # (..., N) bool, True for real humans


def robot_dim(kinematics: str) -> int:
    return ROBOT_DIM_UNICYCLE if kinematics == "unicycle" else ROBOT_DIM_HOLONOMIC


def joint_state(
    robot_pos: np.ndarray,
    robot_vel: np.ndarray,
    robot_theta: np.ndarray,
    robot_goal: np.ndarray,
    robot_radius: float,
    v_pref: float,
    human_pos: np.ndarray,
    human_vel: np.ndarray,
    human_radius: np.ndarray,
    human_active: np.ndarray,
    kinematics: str = "holonomic",
) -> JointState:
    """Build the robot-centric joint state.

    Shapes: robot_pos/vel/goal (..., 2), robot_theta (...), human_pos/vel (..., N, 2),
    human_radius/active (..., N); leading dims broadcast (e.g. (B, A) candidate robot states against (B, 1)
    humans). Returns float32 arrays.
    """
    d = robot_goal - robot_pos
    dg = np.hypot(d[..., 0], d[..., 1])
    rot = np.arctan2(d[..., 1], d[..., 0])
    c, s = np.cos(rot), np.sin(rot)

    def to_frame(v: np.ndarray, c: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return v[..., 0] * c + v[..., 1] * s, -v[..., 0] * s + v[..., 1] * c

    # Filled column by column and gathered once (one fancy index) rather than np.stack + take_along_axis:
    # the same numbers, ~20 % less time at the head's batch of one and the lookahead's 81 x 15
    unicycle = kinematics == "unicycle"
    robot = np.empty((*dg.shape, ROBOT_DIM_UNICYCLE if unicycle else ROBOT_DIM_HOLONOMIC), np.float32)
    robot[..., 0] = dg
    robot[..., 1], robot[..., 2] = to_frame(robot_vel, c, s)
    robot[..., 3] = robot_radius
    robot[..., 4] = v_pref
    if unicycle:
        robot[..., 5] = wrap(robot_theta - rot)

    rel = human_pos - robot_pos[..., None, :]
    cn, sn = c[..., None], s[..., None]
    px, py = to_frame(rel, cn, sn)
    hvx, hvy = to_frame(human_vel, cn, sn)
    di = np.hypot(px, py)
    shape = di.shape
    # float32 from the start: storing a float64 result in a float32 array rounds as astype would
    feats = np.empty((*shape, HUMAN_DIM), np.float32)
    feats[..., 0], feats[..., 1], feats[..., 2], feats[..., 3], feats[..., 5] = px, py, hvx, hvy, di
    feats[..., 4] = human_radius  # broadcast over the leading dims
    feats[..., 6] = human_radius + robot_radius
    mask = np.broadcast_to(human_active, shape)
    # farthest first, padding last
    order = np.argsort(np.where(mask, -di, np.inf), axis=-1, kind="stable")
    lead, n = math.prod(shape[:-1]), shape[-1]
    rows = np.arange(lead)[:, None]
    flat_order = order.reshape(lead, n)
    mask = mask.reshape(lead, n)[rows, flat_order]
    humans = np.where(mask[..., None], feats.reshape(lead, n, HUMAN_DIM)[rows, flat_order], np.float32(0.0))
    return JointState(robot, humans.reshape(*shape, HUMAN_DIM), mask.reshape(shape))
