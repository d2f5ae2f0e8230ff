# Continuation of mesa-rl-safe.yaml: 3200 more RL episodes from its 1600-episode result, run seed 1 (new
# training episodes), every validated state kept (val_<episode>.pt) so the shipped one can be picked on 500
# validation episodes (python -m mesa_deploy.learn.select). Collision -2.5 during training, as mesa-rl-safe.
world:
  reward:
    collision_penalty: -2.5
init_checkpoint: runs/train/mesa-rl-safe/last.pt
il_episodes: 3000
il_epochs: 0
optimizer: adam
rl_lr: 0.0001
rl_warmup_episodes: 0
updates_per_episode: 5
rl_demo_fraction: 0.5
rl_n_step: 16
val_interval_episodes: 320
checkpoint_interval_episodes: 320
keep_validated: true
threads: 1
rl_episodes: 3200
epsilon_start: 0.05
epsilon_end: 0.05
