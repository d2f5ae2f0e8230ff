# MeSA value RL on grouped-10, started from the imitation result (runs/train/mesa-paper/best.pt, whose value
# models/mesa ships). Stabilised value RL (models/mesa/README.md): 16-step TD targets (4 s) instead of TD(0), half
# of every mini-batch from the ORCA demonstrations with their Monte-Carlo returns, small constant exploration.
init_checkpoint: runs/train/mesa-paper/best.pt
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
threads: 1
rl_episodes: 3200
epsilon_start: 0.05
epsilon_end: 0.05
