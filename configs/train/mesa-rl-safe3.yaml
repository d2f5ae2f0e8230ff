# Continuation of mesa-rl-safe2.yaml from its shipped state (episode 960): 3200 more RL episodes, run seed 2
# (new training episodes), collision -5 during training (20x the paper's -0.25), every validated state kept.
# The shipped model is its state after 640 episodes (picked on 500 validation episodes, docs/learning.md).
world:
  reward:
    collision_penalty: -5.0
init_checkpoint: runs/train/mesa-rl-safe2/val_00960.pt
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
