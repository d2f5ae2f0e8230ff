"""Replay memory of joint-state transitions for value learning (CrowdNav-style, one tested module).

Each row stores the joint state ``s`` (robot features, padded humans, mask), the reward ``r`` of the step
taken from it, the next joint state ``s'``, whether ``s'`` is terminal, and the greedy action label (for
MeSA's policy head). The value target is formed at training time,

    y = r + γ̄ · V_target(s') · (1 − terminal)          (TD(0), paper eq. 3)

so imitation rows (Monte-Carlo returns, paper §III-A "Monte Carlo value estimation") are stored with
``r = return`` and ``terminal = True``: one mechanism for both phases.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..policy.joint_state import JointState


class Batch(NamedTuple):
    state: JointState
    reward: np.ndarray  # (K,)
    next_state: JointState
    terminal: np.ndarray  # (K,) bool
    action: np.ndarray  # (K,) int, -1 = no label


def concat_batches(a: Batch, b: Batch) -> Batch:
    """Rows of ``a`` then ``b`` (same human padding)."""
    js = lambda x, y: JointState(
        *(np.concatenate([getattr(x, f), getattr(y, f)]) for f in JointState._fields)
    )
    return Batch(
        js(a.state, b.state),
        np.concatenate([a.reward, b.reward]),
        js(a.next_state, b.next_state),
        np.concatenate([a.terminal, b.terminal]),
        np.concatenate([a.action, b.action]),
    )


class ReplayMemory:
    """Ring buffer with a fixed capacity; ``overwrites`` counts rows lost to wrap-around (never silent)."""

    def __init__(self, capacity: int, robot_dim: int, n_humans: int, human_dim: int = 7):
        if capacity <= 0:
            raise ValueError(f"capacity must be > 0, got {capacity}")
        self.capacity = capacity
        self.n_humans = n_humans
        f32 = np.float32
        self.robot = np.zeros((capacity, robot_dim), f32)
        self.humans = np.zeros((capacity, n_humans, human_dim), f32)
        self.mask = np.zeros((capacity, n_humans), bool)
        self.next_robot = np.zeros_like(self.robot)
        self.next_humans = np.zeros_like(self.humans)
        self.next_mask = np.zeros_like(self.mask)
        self.reward = np.zeros(capacity, f32)
        self.terminal = np.zeros(capacity, bool)
        self.action = np.full(capacity, -1, np.int64)
        self.size = 0
        self.head = 0
        self.overwrites = 0

    def __len__(self) -> int:
        return self.size

    def push(
        self,
        state: JointState,
        reward: np.ndarray,
        next_state: JointState,
        terminal: np.ndarray,
        action: np.ndarray | None = None,
    ) -> None:
        """Append K rows (state arrays with leading dim K; fewer humans than capacity are zero-padded)."""
        k = state.robot.shape[0]
        if k == 0:
            return
        if k > self.capacity:
            raise ValueError(f"pushing {k} rows into a memory of capacity {self.capacity}")
        idx = (self.head + np.arange(k)) % self.capacity
        self.overwrites += max(0, self.size + k - self.capacity)
        n = state.humans.shape[1]
        if n > self.n_humans:
            raise ValueError(f"state has {n} humans, memory holds {self.n_humans}")
        for dst, src in ((self.robot, state.robot), (self.next_robot, next_state.robot)):
            dst[idx] = src
        for dst_h, dst_m, src in (
            (self.humans, self.mask, state),
            (self.next_humans, self.next_mask, next_state),
        ):
            dst_h[idx] = 0.0
            dst_m[idx] = False
            dst_h[idx, : src.humans.shape[1]] = src.humans
            dst_m[idx, : src.mask.shape[1]] = src.mask
        self.reward[idx] = reward
        self.terminal[idx] = terminal
        self.action[idx] = -1 if action is None else action
        self.head = int((self.head + k) % self.capacity)
        self.size = min(self.capacity, self.size + k)

    def batch(self, idx: np.ndarray) -> Batch:
        return Batch(
            JointState(self.robot[idx], self.humans[idx], self.mask[idx]),
            self.reward[idx],
            JointState(self.next_robot[idx], self.next_humans[idx], self.next_mask[idx]),
            self.terminal[idx],
            self.action[idx],
        )

    def sample(self, rng: np.random.Generator, batch_size: int) -> Batch:
        return self.batch(rng.integers(0, self.size, size=batch_size))

    def state_dict(self) -> dict[str, np.ndarray]:
        names = (
            "robot",
            "humans",
            "mask",
            "next_robot",
            "next_humans",
            "next_mask",
            "reward",
            "terminal",
            "action",
        )
        d = {n: getattr(self, n)[: self.capacity] for n in names}
        d["meta"] = np.array([self.size, self.head, self.overwrites, self.capacity], np.int64)
        return d

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        size, head, overwrites, capacity = (int(x) for x in d["meta"])
        if capacity != self.capacity or d["humans"].shape[1:] != self.humans.shape[1:]:
            raise ValueError("memory shape mismatch on resume")
        for n in (
            "robot",
            "humans",
            "mask",
            "next_robot",
            "next_humans",
            "next_mask",
            "reward",
            "terminal",
            "action",
        ):
            getattr(self, n)[:] = d[n]
        self.size, self.head, self.overwrites = size, head, overwrites
