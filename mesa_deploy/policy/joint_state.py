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

import numba
import numpy as np

from ..se2 import TWO_PI, wrap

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


@numba.njit(cache=True)
def _observation_kernel(
    d, rot, c, s, robot_vel, robot_theta, robot_radius, v_pref, robot_pos, human_pos, human_vel, human_radius,
    human_active, unicycle, bound, out_robot, out_humans, out_mask,
):  # pragma: no cover - numba  # fmt: skip
    """:func:`joint_state` of (B,) robots against (B, N) humans, padded to ``out_humans.shape[1]`` rows and
    clipped to ±``bound``, into the outputs. The goal frame's angle and its cosine and sine (``rot``, ``c``,
    ``s``) come from numpy, whose SIMD transcendental functions round differently from libm's."""
    n_batch, n = human_pos.shape[0], human_pos.shape[1]
    n_out = out_humans.shape[1]
    feats = np.empty((n, HUMAN_DIM))
    key = np.empty(n)
    order = np.empty(n, np.int64)
    for b in range(n_batch):
        cb = c[b]
        sb = s[b]
        rob = out_robot[b]
        rob[0] = np.float32(math.hypot(d[b, 0], d[b, 1]))
        rob[1] = np.float32(robot_vel[b, 0] * cb + robot_vel[b, 1] * sb)
        rob[2] = np.float32(-robot_vel[b, 0] * sb + robot_vel[b, 1] * cb)
        rob[3] = np.float32(robot_radius)
        rob[4] = np.float32(v_pref)
        if unicycle:
            x = robot_theta[b] - rot[b]
            rob[5] = np.float32(x - TWO_PI * np.rint(x / TWO_PI))
        for k in range(rob.shape[0]):
            v = rob[k]
            if v > bound:
                rob[k] = bound
            elif v < -bound:
                rob[k] = -bound
        for i in range(n):
            ex = human_pos[b, i, 0] - robot_pos[b, 0]
            ey = human_pos[b, i, 1] - robot_pos[b, 1]
            px = ex * cb + ey * sb
            py = -ex * sb + ey * cb
            vx = human_vel[b, i, 0]
            vy = human_vel[b, i, 1]
            di = math.hypot(px, py)
            feats[i, 0] = px
            feats[i, 1] = py
            feats[i, 2] = vx * cb + vy * sb
            feats[i, 3] = -vx * sb + vy * cb
            feats[i, 4] = human_radius[b, i]
            feats[i, 5] = di
            feats[i, 6] = human_radius[b, i] + robot_radius
            key[i] = -di if human_active[b, i] else math.inf
            # stable insertion sort on the key, NaN last (np.argsort(kind="stable")'s order)
            j = i
            while j > 0:
                prev = key[order[j - 1]]
                cur = key[i]
                if cur < prev or (math.isnan(prev) and not math.isnan(cur)):
                    order[j] = order[j - 1]
                    j -= 1
                else:
                    break
            order[j] = i
        for k in range(n_out):
            row = out_humans[b, k]
            if k < n and human_active[b, order[k]]:
                src = order[k]
                out_mask[b, k] = 1
                for f in range(HUMAN_DIM):
                    v = np.float32(feats[src, f])
                    if v > bound:
                        v = np.float32(bound)
                    elif v < -bound:
                        v = np.float32(-bound)
                    row[f] = v
            else:
                out_mask[b, k] = 0
                for f in range(HUMAN_DIM):
                    row[f] = 0.0


def observation(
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
    kinematics: str,
    n_slots: int,
    bound: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The gymnasium observation of B states: :func:`joint_state` clipped to ±``bound``, humans padded.

    Shapes as :func:`joint_state` with one leading dim B (no broadcasting), ``n_slots`` >= N. Returns
    ``(robot (B, R) float32, humans (B, n_slots, 7) float32, mask (B, n_slots) int8, rot (B,))`` with
    ``rot`` the goal direction [rad]. Bit-for-bit the numbers of ``np.clip(joint_state(...), -bound, bound)``
    (one numba pass; tests/policy/test_observation_kernel.py).
    """
    B = robot_pos.shape[0]
    if human_pos.shape[1] > n_slots:
        raise ValueError(f"n_slots {n_slots} < {human_pos.shape[1]} humans")
    d = robot_goal - robot_pos
    rot = np.arctan2(d[..., 1], d[..., 0])
    c, s = np.cos(rot), np.sin(rot)
    robot = np.empty((B, robot_dim(kinematics)), np.float32)
    humans = np.empty((B, n_slots, HUMAN_DIM), np.float32)
    mask = np.empty((B, n_slots), np.int8)
    _observation_kernel(
        d, rot, c, s, robot_vel, robot_theta, float(robot_radius), float(v_pref), robot_pos, human_pos,
        human_vel, human_radius, human_active, kinematics == "unicycle", float(bound), robot, humans, mask,
    )  # fmt: skip
    return robot, humans, mask, rot
