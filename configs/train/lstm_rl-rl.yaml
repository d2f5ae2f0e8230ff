# lstm_rl value RL on grouped-10 from its shipped imitation model, with the recipe of configs/train/mesa-rl.yaml
# (16-step TD targets, half of each mini-batch from the demonstrations, ε 0.05); shorter: 960 episodes.
init_checkpoint: mesa_deploy/models/lstm_rl/best.pt
il_episodes: 3000
il_epochs: 0
optimizer: adam
rl_lr: 0.0001
rl_episodes: 960
rl_warmup_episodes: 0
updates_per_episode: 5
rl_demo_fraction: 0.5
rl_n_step: 16
epsilon_start: 0.05
epsilon_end: 0.05
val_interval_episodes: 320
checkpoint_interval_episodes: 320
threads: 1
