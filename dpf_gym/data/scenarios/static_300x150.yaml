# The paper's experiment 1 (Table I): a 300 x 150 cm static map.
# The straight start-goal line is blocked by a U-shaped block whose opening faces the start,
# so a plain potential field drifts into the cup and stalls in its local minimum, while the
# shortest collision-free path (over the cup) is about 8% longer than the straight line.
name: static_300x150
description: "paper experiment 1: 300x150 cm static map with a U-shaped trap (Table I)"
map:
  size_cm: [300.0, 150.0]
  blocks:
    # the cup: opening toward the start (left), centred on the straight start-goal line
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
# about 3x the time a robot at 8 cm/s needs on the shortest path (~38 s)
max_episode_steps: 1200
