"""Named training schedules: sets of :class:`~.config.TrainConfig` fields applied before a ``--config`` file.

``paper`` is the schedule of the MeSA-DRL paper, §IV-A, with its numbers unchanged:

* 3000 ORCA demonstration episodes, 400 imitation epochs of gradient descent at lr 0.01;
* 10 000 RL episodes at lr 0.001;
* discount γ = 0.9, applied per step as γ^(Δt·v_pref) (paper eqs. 2-4, ``WorldConfig.step_discount``);
* ε-greedy exploration 0.5 → 0.1, linear over the first 4000 episodes, constant after;
* mini-batches of 100 samples after the first 1000 RL episodes;
* a target network (paper Alg. 1) and TD(0) targets (eq. 3), the paper's reward (collision −0.25).

Where the paper gives no number, the schedule takes CrowdNav's (the code base the paper's SARL baseline
and training loop come from): SGD with momentum 0.9, target network copied every 50 episodes, a replay
memory of 100 000 rows, and imitation mini-batches of 100. The number of mini-batch updates per RL episode
is not stated in the paper; CrowdNav's ``train_batches`` is 100, this schedule keeps the project's 10
(``updates_per_episode``) so the RL phase's updates cost about what its collection costs.
"""

from __future__ import annotations

from typing import Any

__all__ = ["SCHEDULES", "schedule"]

PAPER: dict[str, Any] = {
    # imitation learning (paper §IV-A: "3,000 demonstration episodes utilizing ORCA ... 400 epochs through the
    # gradient descent method (learning rate: 0.01)")
    "il_episodes": 3000,
    "il_epochs": 400,
    "il_lr": 0.01,
    "il_batch_size": 100,
    "optimizer": "sgd",  # "gradient descent"; momentum 0.9 as CrowdNav's trainer
    # reinforcement learning (§IV-A: "10,000 episodes with a learning rate of 0.001")
    "rl_episodes": 10_000,
    "rl_lr": 0.001,
    # "exploration rate ... reduces linearly from 0.5 to 0.1 in the first 4,000 episodes"
    "epsilon_start": 0.5,
    "epsilon_end": 0.1,
    "epsilon_decay_episodes": 4000,
    "explore_top_k": 0,  # uniform random action with probability ε
    # "Subsequent to the initial 1,000 episodes, mini-batches, each consisting of 100 samples"
    "rl_warmup_episodes": 1000,
    "rl_batch_size": 100,
    "rl_n_step": 1,  # TD(0), eq. 3
    "rl_demo_fraction": 0.0,  # RL batches from the RL replay memory only
    "init_checkpoint": None,  # starts from a fresh network: imitation first
    "target_update_episodes": 50,  # CrowdNav target_update_interval
    "memory_capacity": 100_000,  # CrowdNav capacity
    "updates_per_episode": 10.0,  # paper silent (CrowdNav train_batches 100)
    "world": {"gamma": 0.9, "reward": {"collision_penalty": -0.25}},  # "a discount factor γ of 0.9"; eq. 8
}

SCHEDULES: dict[str, dict[str, Any]] = {"paper": PAPER}


def schedule(name: str) -> dict[str, Any]:
    """The fields of schedule ``name`` (a fresh nested copy)."""
    import copy

    if name not in SCHEDULES:
        from ..errors import ConfigError

        raise ConfigError(f"--schedule: unknown schedule {name!r}; known: {sorted(SCHEDULES)}")
    return copy.deepcopy(SCHEDULES[name])
