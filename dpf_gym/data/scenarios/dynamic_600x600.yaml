# The paper's experiment 2 (Table II): 600 x 600 cm, start and goal near opposite corners, a
# central block with flanking blocks that leave two short corridors (north-west and south-east
# of the centre) and two longer outer ones, and seven moving bodies of all four motion models,
# two of them crossing. The central block is cut back on its north-west side so that the
# north-west route is the unique shortest (about 814 cm on the 1 cm inflated grid; the paper
# reports 800-840 cm) and the south-east one an alternative 1.4% longer: every optimal planner
# takes the north-west corridor, where the first crossing body sweeps.
name: dynamic_600x600
description: "paper experiment 2: 600x600 cm, 3+ corridors, 7 moving bodies (Table II)"
map:
  size_cm: [600.0, 600.0]
  blocks:
    - {name: centre, rects_cm: [[240.0, 230.0, 370.0, 360.0]]}
    - {name: west, rects_cm: [[60.0, 280.0, 140.0, 440.0]]}
    - {name: south, rects_cm: [[280.0, 60.0, 440.0, 140.0]]}
    - {name: east, rects_cm: [[450.0, 310.0, 530.0, 420.0]]}
    - {name: north, rects_cm: [[310.0, 450.0, 420.0, 530.0]]}
start_cm: [40.0, 40.0]
goal_cm: [560.0, 560.0]
jitter_cm: 5.0
moving:
  # sweeps the north-west corridor between the west and centre blocks
  - {shape: circle, radius_cm: 12.0, motion: crossing, waypoints_cm: [[153.0, 320.0], [227.0, 320.0]], speed_cm_s: [6.0, 9.0]}
  # sweeps the final approach that every route shares
  - {shape: box, size_cm: [20.0, 20.0], motion: crossing, waypoints_cm: [[440.0, 540.0], [540.0, 440.0]], speed_cm_s: [5.0, 8.0]}
  - {shape: circle, radius_cm: 10.0, motion: linear, start_cm: [300.0, 185.0], speed_cm_s: [5.0, 9.0]}
  - {shape: box, size_cm: [24.0, 16.0], motion: linear, start_cm: [520.0, 200.0], speed_cm_s: [4.0, 8.0]}
  - {shape: circle, radius_cm: 10.0, motion: patrol, waypoints_cm: [[280.0, 395.0], [280.0, 590.0]], speed_cm_s: [4.0, 7.0]}
  - {shape: circle, radius_cm: 8.0, motion: random_walk, start_cm: [500.0, 90.0], speed_cm_s: [4.0, 8.0]}
  - {shape: circle, radius_cm: 8.0, motion: random_walk, start_cm: [90.0, 520.0], speed_cm_s: [4.0, 8.0]}
# about 3x the time a robot at 8 cm/s needs on the shortest path (~103 s)
max_episode_steps: 3000
