"""Learned robot policies: a value network used through the one-step lookahead, or MeSA's policy head.

``ValuePolicy(network, space)`` is a robot policy (``policy(cfg, state) -> action (B, 2)``) for the crowd
world. ``mode="lookahead"`` picks ``argmax_a R + γ̄ V(s'_a)`` (paper eq. 4); ``mode="head"`` runs MeSA's
softmax policy head once on the current joint state (the cheap one-pass mode). ``traced=True`` runs the
lookahead's value batches through frozen TorchScript traces (:mod:`.traced`: same numbers, less overhead;
for evaluation and deployment, where the weights stay fixed). The head mode is always traced.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from ..crowd.world import CrowdState, WorldConfig
from .actions import ActionSpace
from .joint_state import JointState
from .lookahead import Lookahead, current_joint_state, lookahead
from .traced import TracedCall


def to_tensors(js: JointState) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return (
        torch.from_numpy(np.ascontiguousarray(js.robot)),
        torch.from_numpy(np.ascontiguousarray(js.humans)),
        torch.from_numpy(np.ascontiguousarray(js.mask)),
    )


def action_space_for(cfg: WorldConfig) -> ActionSpace:
    return ActionSpace(cfg.robot.kinematics, cfg.robot.v_pref_mps, cfg.robot.w_max_radps, cfg.dt_s)


@dataclass
class ValuePolicy:
    network: torch.nn.Module
    space: ActionSpace
    mode: str = "lookahead"  # "lookahead" | "head"
    epsilon: float = 0.0  # probability of a random action (training exploration)
    explore_top_k: int = (
        0  # 0: the random action is uniform over all; k > 0: uniform over the k best by R + γ̄V
    )
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    name: str = "value"
    traced: bool = False  # value batches through frozen traces (fixed weights: evaluation, deployment)
    last: Lookahead | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("lookahead", "head"):
            raise ValueError(f"mode must be 'lookahead' or 'head', got {self.mode!r}")
        if self.mode == "head" and not hasattr(self.network, "policy_logits"):
            raise ValueError(f"{type(self.network).__name__} has no policy head")
        # head mode: the logits alone (no value to compute), traced
        self._head = TracedCall(self.network, "policy_logits") if self.mode == "head" else None
        self._value = TracedCall(self.network, "forward") if self.traced else self.network

    def warm(self, robot_dim: int, n_humans: range) -> None:
        """Build the traces a one-episode decision with ``n`` humans, ``n`` in ``n_humans``, will use."""
        if self.mode == "head":
            self._head.warm(robot_dim, 1, n_humans)
        elif isinstance(self._value, TracedCall):
            self._value.warm(robot_dim, self.space.n, n_humans)

    def value_fn(self, js: JointState) -> np.ndarray:
        with torch.inference_mode():
            return self._value(*to_tensors(js)).double().numpy()

    def select(self, cfg: WorldConfig, state: CrowdState) -> np.ndarray:
        """Action indices (B,)."""
        if self.mode == "head":
            js = current_joint_state(cfg, state)
            with torch.inference_mode():
                logits = self._head(*to_tensors(js))
            idx = logits.argmax(dim=-1).numpy()
        else:
            self.last = lookahead(cfg, self.space, state, self.value_fn)
            idx = self.last.best
        if self.epsilon > 0:
            explore = self.rng.random(idx.shape[0]) < self.epsilon
            if self.explore_top_k > 0 and self.last is not None and self.mode == "lookahead":
                k = min(self.explore_top_k, self.space.n)
                top = np.argsort(-self.last.scores, axis=1, kind="stable")[:, :k]  # (B, k) best first
                rand = top[np.arange(idx.shape[0]), self.rng.integers(0, k, idx.shape[0])]
            else:
                rand = self.rng.integers(0, self.space.n, idx.shape[0])
            idx = np.where(explore, rand, idx)
        return idx

    def __call__(self, cfg: WorldConfig, state: CrowdState) -> np.ndarray:
        return self.space.to_env(self.select(cfg, state), state.robot_pos, state.robot_goal)
