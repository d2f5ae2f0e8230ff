# cam_rl in one run from a fresh network: imitation (3000 ORCA demonstrations, 3 Adam epochs), then value RL
# with the project's stabilised recipe (docs/learning.md). Self-contained: no init_checkpoint. The shipped
# weights of models/cam_rl are this config's run (the model card names the command and this file's sha256).
policy: cam_rl
il_episodes: 3000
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
val_interval_episodes: 320
checkpoint_interval_episodes: 320
threads: 1
rl_episodes: 960
keep_validated: true
