# MeSA on grouped-10 with the paper's training schedule (paper §IV-A; mesa_deploy/learn/schedules.py), every
# field written out: `mesa-deploy train --config configs/train/mesa-paper.yaml` builds the same config as
# `mesa-deploy train --policy mesa --scenario grouped-10 --schedule paper --threads 1` (tested).
policy: mesa
scenario:
  name: grouped-10
  n_humans: null
  n_humans_min: null
  human_radius_m: null
  human_speed_mps: null
  time_limit_s: null
  robot_start: null
  robot_goal: null
  robot_radius_m: 0.3
world:
  dt_s: 0.25
  robot:
    radius_m: 0.3
    v_pref_mps: 1.0
    kinematics: holonomic
    w_max_radps: 2.84
    visible: false
  human_model: orca
  orca:
    neighbor_dist_m: 10.0
    max_neighbors: 10
    time_horizon_s: 5.0
    time_horizon_obst_s: 5.0
    radius_margin_m: 0.01
    extra_responsibility: 0.5
  social_force:
    relaxation_time_s: 0.5
    agent_strength_mps2: 25.0
    agent_range_m: 0.08
    wall_strength_mps2: 25.0
    wall_range_m: 0.08
    body_stiffness_kg_per_s2: 120000.0
    friction_kg_per_m_s: 240000.0
    anisotropy_lambda: 0.5
    neighbor_dist_m: 10.0
    mass_kg: 80.0
    extra_responsibility: 1.0
    implicit_iterations: 3
    linear_social_in_overlap: true
  reward:
    goal_reward: 10.0
    collision_penalty: -0.25
    timeout_penalty: -10.0
    route_gain: 0.01
    wz_gain: 0.2
    wz_offset: 1.0
    route_only_outside_wz: true
    discomfort_dist_m: 0.3
    discomfort_gain: 0.25
  warning_zone:
    t_step_s: 0.5
    k_step: 2.0
    min_extent_m: 0.0
    angle_wide_rad: 5.759586531581287
    angle_decay_spm: 1.4
    angle_narrow_rad: 0.5235987755982988
  goal_radius_m: 0.3
  cohesion_gain_hz: 0.5
  gamma: 0.9
seed: 0
il_episodes: 3000
il_epochs: 400
il_lr: 0.01
il_batch_size: 100
rl_episodes: 10000
rl_lr: 0.001
rl_batch_size: 100
rl_warmup_episodes: 1000
updates_per_episode: 10.0
epsilon_start: 0.5
epsilon_end: 0.1
epsilon_decay_episodes: 4000
explore_top_k: 0
rl_n_step: 1
rl_demo_fraction: 0.0
init_checkpoint: null
target_update_episodes: 50
memory_capacity: 100000
optimizer: sgd
policy_head_weight: 1.0
parallel_episodes: 32
collect_chunk_episodes: 16
val_episodes: 100
val_interval_episodes: 1000
keep_validated: false
checkpoint_interval_episodes: 500
il_checkpoint_epochs: 10
threads: 1
