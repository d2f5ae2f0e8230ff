# Imitation only: 3000 ORCA demonstrations, 3 epochs of Adam.
# The paper's RL phase on top of it is configs/train/mesa-paper.yaml; see the model cards.
il_episodes: 3000
il_epochs: 3
il_batch_size: 128
optimizer: adam
il_lr: 0.001
rl_episodes: 0
threads: 1
