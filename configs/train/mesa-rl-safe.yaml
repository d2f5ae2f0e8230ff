# MeSA value RL on grouped-10 from the imitation result, as mesa-rl.yaml (16-step TD targets, half of each
# mini-batch from the demonstrations, ε 0.05), but a collision costs -2.5 instead of the paper's -0.25 during
# training (evaluation keeps the paper's reward). The question it answers: does pricing collisions 10x higher
# buy the SR the paper reports, and at what time cost?
world:
  reward:
    collision_penalty: -2.5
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
rl_episodes: 1600
epsilon_start: 0.05
epsilon_end: 0.05
