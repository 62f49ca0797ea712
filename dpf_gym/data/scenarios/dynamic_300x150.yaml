# The 300 x 150 cm map of experiment 1 with three moving bodies.
name: dynamic_300x150
description: "the 300x150 cm map with 3 moving bodies (crossing, linear, patrol)"
map:
  size_cm: [300.0, 150.0]
  blocks:
    - name: U-cup
      rects_cm:
        - [190.0, 45.0, 200.0, 115.0]
        - [148.0, 105.0, 200.0, 115.0]
        - [148.0, 45.0, 200.0, 55.0]
    - {name: pillar-nw, rects_cm: [[60.0, 95.0, 85.0, 150.0]]}
    - {name: pillar-se, rects_cm: [[225.0, 0.0, 250.0, 55.0]]}
    - {name: bar-sw, rects_cm: [[95.0, 0.0, 120.0, 25.0]]}
start_cm: [20.0, 20.0]
goal_cm: [280.0, 130.0]
jitter_cm: 4.0
moving:
  # crosses the corridor over the cup, timed to meet the robot there
  - {shape: circle, radius_cm: 8.0, motion: crossing, waypoints_cm: [[212.0, 68.0], [212.0, 140.0]], speed_cm_s: [5.0, 8.0]}
  - {shape: circle, radius_cm: 8.0, motion: linear, start_cm: [120.0, 60.0], speed_cm_s: [4.0, 8.0]}
  - {shape: box, size_cm: [16.0, 16.0], motion: patrol, waypoints_cm: [[110.0, 70.0], [110.0, 140.0]], speed_cm_s: [3.0, 6.0]}
max_episode_steps: 1200
