# Use with --preset tb3 (TurtleBot3 burger: unicycle 0.22 m/s, walking-speed groups, 8 m crossing).
# `mesa-tb3` in one run from a fresh network: imitation (1000 ORCA demonstrations, 3 Adam epochs), then value
# RL with the project's stabilised recipe (docs/learning.md), a collision priced at -2.5 during training only.
# Self-contained: no init_checkpoint. The shipped weights of models/mesa-tb3 are this config's run (the model
# card names the command, this file's sha256 and the head distillation after it).
policy: mesa
world:
  reward:
    collision_penalty: -2.5
il_episodes: 1000
il_epochs: 3
il_batch_size: 128
optimizer: adam
il_lr: 0.001
rl_lr: 0.0001
rl_warmup_episodes: 0
updates_per_episode: 5
rl_demo_fraction: 0.5
rl_n_step: 16
epsilon_start: 0.05
epsilon_end: 0.05
val_interval_episodes: 256
checkpoint_interval_episodes: 256
threads: 1
rl_episodes: 1280
keep_validated: true
