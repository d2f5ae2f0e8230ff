# SARL value RL on CrowdNav's circle-crossing (5 humans, r 0.3, v 1, 25 s), from its imitation result
# (runs/train/sarl-circle-il/best.pt = models/sarl-circle), with the stabilised recipe of configs/train/mesa-rl.yaml.
scenario:
  name: circle-crossing
init_checkpoint: runs/train/sarl-circle-il/best.pt
il_episodes: 3000
il_epochs: 0
optimizer: adam
rl_lr: 0.0001
rl_episodes: 1600
rl_warmup_episodes: 0
updates_per_episode: 5
rl_demo_fraction: 0.5
rl_n_step: 16
epsilon_start: 0.05
epsilon_end: 0.05
val_interval_episodes: 320
checkpoint_interval_episodes: 320
threads: 1
