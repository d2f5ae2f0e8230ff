# Value RL for the TurtleBot3 model (use with --preset tb3), from its imitation result, with the stabilised recipe
# of mesa-rl-safe.yaml (docs/learning.md): 16-step TD targets, half of each mini-batch from the ORCA
# demonstrations, constant ε 0.05, Adam 1e-4, 5 updates per episode; a collision costs -2.5 during training.
# Every validated state is kept (val_<episode>.pt) for a pick on 500 validation episodes.
world:
  reward:
    collision_penalty: -2.5
init_checkpoint: runs/train/mesa-tb3/best.pt
il_episodes: 1000
il_epochs: 0
il_batch_size: 128
optimizer: adam
rl_lr: 0.0001
rl_episodes: 1280
rl_warmup_episodes: 0
updates_per_episode: 5
rl_demo_fraction: 0.5
rl_n_step: 16
epsilon_start: 0.05
epsilon_end: 0.05
parallel_episodes: 32
val_interval_episodes: 256
checkpoint_interval_episodes: 256
keep_validated: true
threads: 1
