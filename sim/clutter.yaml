# Cluttered store room (SLAM-made look: ragged walls, furniture seen only from outside, grey cells,
# speckles): shelves, tables, boxes and bins, doors to corridors on the west and east. The robot
# goes from the west door to the north-east corner (10.1 m straight line; >= 46.0 s at 0.22 m/s)
# while people walk corridor to corridor through the room and along the aisles, across its route.
# Human routes are waypoints around the furniture. Schema: mesa_deploy/physics/scenario.py (SimConfig).
map: ../maps/clutter.yaml
time_limit_s: 180.0
robot:
  model: burger
  start: [0.8, 4.0, 0.0]
  goal: [10.6, 6.5]
humans:
  max_humans: 10
  flows:
    - name: west_to_east
      spawn: [-1.5, 2.5, -0.6, 6.3]
      waypoints: [[-0.4, 4.0], [0.6, 4.0], [2.6, 2.6], [4.3, 2.5], [6.6, 2.5], [8.5, 2.6], [10.6, 1.6], [12.6, 1.55]]
      goal: [12.6, 2.6, 13.5, 6.9]
      groups_per_min: 2.5
      group_size: [1, 2]
      initial_groups: 1
    - name: east_to_west
      spawn: [12.6, 2.6, 13.5, 6.9]
      waypoints: [[12.6, 1.55], [10.6, 1.6], [8.5, 2.6], [6.6, 2.5], [4.3, 2.5], [2.6, 2.6], [0.6, 4.0], [-0.4, 4.0]]
      goal: [-1.5, 2.5, -0.6, 6.3]
      groups_per_min: 2.5
      group_size: [1, 2]
      initial_groups: 1
    - name: west_aisle
      spawn: [3.6, 6.4, 4.3, 7.2]
      waypoints: [[4.0, 4.5]]
      goal: [3.5, 0.3, 4.0, 0.8]
      groups_per_min: 1.5
      group_size: [1, 1]
    - name: middle_aisle
      spawn: [7.2, 6.2, 8.0, 7.2]
      waypoints: [[7.4, 4.4]]
      goal: [7.9, 2.5, 8.6, 3.0]
      groups_per_min: 1.5
      group_size: [1, 1]
