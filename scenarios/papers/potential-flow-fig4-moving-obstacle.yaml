# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: potential-flow-fig4-moving-obstacle
description: >
  Seed 000, Fig. 4 (ALGORITHMS.md §2.10, T4): one moving obstacle, a disc of radius 1 starting at (7, 4)
  and moving at 0.8 m/s with α = -90°, across the line from the start (0, 0) to the target (20, 0).
  (b) The full method (the paper's ellipses model: a Zhukovsky ellipse elongated along the obstacle's
  velocity, its doublet with the chasing-domain correction M_D) goes round behind the obstacle and
  reaches the target. (a) A plain doublet without the correction (the compare entry labelled
  potential-flow-no-chasing, chasing_domain: false) attracts the robot into the obstacle's wake: it follows the obstacle away from
  the target, down to the south wall, before it turns back (tests/test_potential_flow.py measures it).
workspace:
  bounds: [-2, -10, 22, 8]
robot:
  start: [0, 0]
  heading: 0
  max_speed: 1.0
targets:
  - {position: [20, 0], name: target}
obstacles:
  - {type: moving_disc, radius: 1.0, start: [7, 4], velocity: [0, -0.8]}
planner:
  name: potential-flow
  params: {obstacle_model: ellipses}
compare:
  - classic
  - {name: potential-flow, params: {obstacle_model: ellipses}}
  - {name: potential-flow, label: potential-flow-no-chasing, params: {obstacle_model: ellipses, chasing_domain: false}}
sim: {max_time: 120, stuck_time: 10}
expect:
  all: {collision_free: true}
  potential-flow: {reached: true}
