# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: potential-flow-fig4-moving-obstacle
description: >
  Hu, Li & Cao 2017, Fig. 4 (docs/algorithms.md §2.10, T4): one moving obstacle, a disc of radius 1
  starting at (7, 4) and moving at 0.8 m/s with α = -90°, across the line from the start (0, 0) to the
  target (20, 0). (b) The paper's method (potential-flow-paper: a Zhukovsky ellipse elongated along the
  obstacle's velocity, its doublet with the chasing-domain correction M_D) passes behind the obstacle and
  reaches the target; apf's (potential-flow, on its ellipses model) does the same. (a) Without the
  correction (potential-flow-no-chasing, apf's) the doublet's wake draws the robot along after the
  obstacle, away from the target, down to the south wall, where apf's wall barrier stops it and it turns
  back (tests/test_potential_flow.py measures the following). The paper's method without M_D has no wall
  treatment and runs into that wall here: potential-flow-fig4a-chasing-domain.yaml shows it in a deeper
  workspace.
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
  - {name: potential-flow, label: potential-flow-paper, params: {variant: paper}}
sim: {max_time: 120, stuck_time: 10}
expect:
  all: {collision_free: true}
  potential-flow: {reached: true}
  # passes behind the disc without a detour; the nearest thing is the west wall behind the start (1.8 m),
  # the disc stays about 3 m away (tests/test_potential_flow.py)
  potential-flow-paper: {reached: true, min_clearance: 1.5, max_path_length_ratio: 1.2, min_clearance_moving: 3.0}
