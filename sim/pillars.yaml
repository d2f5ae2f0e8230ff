# Open atrium with twelve round pillars (SLAM-made look: ragged walls, unknown pillar insides and
# outside, a few speckles). The robot crosses it diagonally (13.8 m straight line; at the burger's
# 0.22 m/s limit >= 62.5 s) through four flows that cross its route: two diagonal, two north-south.
# Schema: mesa_deploy/physics/scenario.py (SimConfig). Coordinates in the map frame [m, rad].
map: ../maps/pillars.yaml
time_limit_s: 180.0
robot:
  model: burger
  start: [1.2, 1.2, 0.568]
  goal: [12.8, 8.6]
humans:
  max_humans: 14
  flows:
    - {name: northwest_to_southeast, spawn: [0.3, 6.5, 1.0, 9.6], goal: [13.0, 0.4, 13.7, 3.5], groups_per_min: 3.0, initial_groups: 2}
    - {name: southeast_to_northwest, spawn: [13.0, 0.4, 13.7, 3.5], goal: [0.3, 6.5, 1.0, 9.6], groups_per_min: 3.0, initial_groups: 2}
    - {name: north, spawn: [6.2, 0.3, 10.0, 0.8], goal: [3.8, 9.2, 7.6, 9.7], groups_per_min: 2.0, initial_groups: 1}
    - {name: south_from_niche, spawn: [14.3, 4.1, 15.0, 5.4], waypoints: [[12.5, 6.3]], goal: [4.0, 9.2, 6.0, 9.7], groups_per_min: 2.0, group_size: [1, 2]}
