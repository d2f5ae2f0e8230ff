# 3 s corridor episode (30 control steps) for the lockstep pairing test: the robot drives whatever
# the test answers; the goal is out of reach in that time.
map: ../../maps/corridor.yaml
time_limit_s: 3.0
robot:
  model: burger
  start: [4.0, 0.0, 0.0]
  goal: [6.0, 0.0]
  goal_tolerance_m: 0.25
humans:
  max_humans: 2
  robot_visible: false
  crowd_dt_s: 0.1
  flows:
    - name: westbound
      spawn: [8.0, 0.7, 8.5, 1.0]
      goal: [0.5, 0.7, 1.5, 1.0]
      groups_per_min: 0.0
      group_size: [1, 1]
      speed_mps: [0.4, 0.4]
      radius_m: [0.25, 0.25]
      initial_groups: 1
physics:
  physics_hz: 240.0
  control_period_s: 0.1
  lidar: hokuyo
