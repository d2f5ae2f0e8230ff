"""Training of the crowd value networks: imitation of ORCA, then value RL (paper §IV-A).

:mod:`.config` is the validated training configuration, :mod:`.collect` runs batched episodes,
:mod:`.memory` is the replay memory, :mod:`.trainer` runs both phases, :mod:`.distill` trains MeSA's policy
head, :mod:`.select` validates saved checkpoints to pick the one to ship and :mod:`.model_card` ships it
into ``mesa_deploy/models/`` with its card (``mesa-deploy train``). See ``docs/learning.md``.
"""

__all__ = [
    "cli",
    "collect",
    "config",
    "curves",
    "distill",
    "memory",
    "model_card",
    "phase_log",
    "select",
    "trainer",
    "wall_budget",
]
