# A wall with a gap, one body driving up the map at a fixed velocity, one patrolling box.
# gym.make("dpf_gym/Scenario-v0", scenario="examples/scenarios/corridor.yaml")
name: corridor
description: "300x150 cm, a wall with a gap, a linear body and a patrolling box"
map:
  size_cm: [300, 150]
  blocks: [[140, 0, 160, 50], [140, 120, 160, 150]]   # axis-aligned boxes, cm
robot: {radius_cm: 9, max_speed_cm_s: 8}
start_cm: [20, 75]
goal_cm: [280, 75]
jitter_cm: 5
moving:
  - {shape: circle, radius_cm: 10, motion: linear, start_cm: [100, 20], velocity_cm_s: [0, 6]}
  - {shape: box, size_cm: [16, 16], motion: patrol, waypoints_cm: [[100, 100], [200, 100]], speed_cm_s: [4, 9]}
max_episode_steps: 1200
