"""Training configuration: one frozen dataclass, loadable from YAML (unknown keys / wrong types rejected).

Episode seeds come from the disjoint streams of :mod:`mesa_deploy.crowd.presets`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from ..crowd.presets import TRAIN_SEED_BASE
from ..crowd.scenarios import ScenarioConfig
from ..crowd.world import WorldConfig

__all__ = ["TrainConfig"]


@dataclass(frozen=True)
class TrainConfig:
    policy: str = "mesa"  # network name: mesa, sarl, lstm_rl, cadrl, cam_rl
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    seed: int = 0  # run seed: network init, exploration, episode seeds
    # imitation learning (paper §IV-A: 3000 ORCA demonstrations, 400 epochs, lr 0.01)
    il_episodes: int = 3000
    il_epochs: int = 400
    il_lr: float = 0.01
    il_batch_size: int = 100
    # reinforcement learning (paper: 10 000 episodes, lr 0.001, ε 0.5 → 0.1 over 4000, batches of 100 after 1000)
    rl_episodes: int = 10_000
    rl_lr: float = 0.001
    rl_batch_size: int = 100
    rl_warmup_episodes: int = 1000  # no value updates before this many RL episodes
    updates_per_episode: float = 10.0  # mini-batch updates per collected episode (CrowdNav: 100)
    epsilon_start: float = 0.5
    epsilon_end: float = 0.1
    epsilon_decay_episodes: int = 4000
    explore_top_k: int = (
        0  # 0: ε picks uniformly among all actions (paper); k > 0: among the k best lookahead scores
    )
    rl_n_step: int = 1  # TD target over n steps: Σ γ̄^k r + γ̄^n V_target(s_{t+n}); 1 = TD(0) (paper eq. 3)
    rl_demo_fraction: float = (
        0.0  # share of each RL mini-batch drawn from the IL demonstrations (their MC returns)
    )
    init_checkpoint: str | None = (
        None  # start from these weights (e.g. an IL result) instead of a fresh network
    )
    target_update_episodes: int = 50  # copy the value network to the target network every … episodes
    memory_capacity: int = 100_000  # RL replay rows (CrowdNav: 100 000)
    optimizer: Literal["sgd", "adam"] = "sgd"  # CrowdNav: SGD with momentum 0.9
    policy_head_weight: float = 1.0  # weight of MeSA's cross-entropy (policy head imitates the lookahead)
    parallel_episodes: int = 32  # episodes per RL round (collected with the same weights, then updates)
    # episodes per batched collection call; a round's chunks run on the workers (learn/parallel.py). Part of the
    # results (a chunk is one batch); where the chunks run (--backend, --workers) is not.
    collect_chunk_episodes: int = 16
    val_episodes: int = 100
    val_interval_episodes: int = 1000
    keep_validated: bool = False  # also save every validated RL state as val_<episode>.pt (for a later pick)
    checkpoint_interval_episodes: int = 500  # full resumable state (incl. replay memory)
    il_checkpoint_epochs: int = 10  # resumable state every … imitation epochs
    threads: int = (
        1  # torch intra-op threads (2 threads ran a batch-100 update 18x slower at load 6: learning.md)
    )

    def __post_init__(self) -> None:
        ints = ("il_episodes", "il_epochs", "rl_episodes", "val_episodes")
        for name in ints:
            if getattr(self, name) < 0:
                raise ValueError(f"train.{name} must be >= 0, got {getattr(self, name)!r}")
        for name in (
            "il_batch_size",
            "rl_batch_size",
            "parallel_episodes",
            "memory_capacity",
            "threads",
            "val_interval_episodes",
            "checkpoint_interval_episodes",
            "target_update_episodes",
            "collect_chunk_episodes",
            "il_checkpoint_epochs",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"train.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("il_lr", "rl_lr"):  # a NaN or negative rate trains to garbage or fails inside torch
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"train.{name} must be a finite number > 0, got {v!r}")
        for name in ("updates_per_episode", "policy_head_weight", "epsilon_start", "epsilon_end"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"train.{name} must be a finite number >= 0, got {v!r}")
        if not 0 <= self.rl_demo_fraction <= 1:
            raise ValueError(f"train.rl_demo_fraction must be in [0, 1], got {self.rl_demo_fraction!r}")
        if self.rl_n_step < 1:
            raise ValueError(f"train.rl_n_step must be >= 1, got {self.rl_n_step!r}")
        if self.explore_top_k < 0:
            raise ValueError(f"train.explore_top_k must be >= 0, got {self.explore_top_k!r}")
        if not (0 <= self.epsilon_end <= 1 and 0 <= self.epsilon_start <= 1):
            raise ValueError(
                f"epsilon_start/epsilon_end must be in [0, 1], got {self.epsilon_start}, {self.epsilon_end}"
            )

    def epsilon(self, episode: int) -> float:
        """Linear decay over the first ``epsilon_decay_episodes`` RL episodes, then constant."""
        if episode >= self.epsilon_decay_episodes:
            return self.epsilon_end
        f = episode / max(self.epsilon_decay_episodes, 1)
        return self.epsilon_start + f * (self.epsilon_end - self.epsilon_start)

    def il_seed(self, i: int) -> int:
        return TRAIN_SEED_BASE * (self.seed + 1) + i

    def rl_seed(self, i: int) -> int:
        return TRAIN_SEED_BASE * (self.seed + 1) + 500_000 + i
