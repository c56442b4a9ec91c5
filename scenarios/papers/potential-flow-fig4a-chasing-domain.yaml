# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: potential-flow-fig4a-chasing-domain
description: >
  Hu, Li & Cao 2017, Fig. 4 (a) against (b) (docs/algorithms.md §2.10, T4), in a workspace deep enough
  that nothing reaches its south wall in the 45 s simulated: the Fig. 4 disc (r = 1, from (7, 4), 0.8 m/s,
  α = -90°) across the line from (0, 0) to the target (20, 0). Without the chasing-domain correction M_D
  (potential-flow-paper-no-chasing, the paper's method; potential-flow-no-chasing, apf's) the doublet's
  wake draws the robot after the disc, away from the target: about 30 m south when the time runs out, and
  the target is never reached. With it (potential-flow-paper, potential-flow) the robot passes behind the
  disc and reaches the target in about 21 s. potential-flow-fig4-moving-obstacle.yaml is the same scene in
  the figure's proportions, where the paper's method without M_D runs into the south wall.
workspace:
  bounds: [-2, -60, 22, 8]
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
  - {name: potential-flow, params: {obstacle_model: ellipses}}
  - {name: potential-flow, label: potential-flow-no-chasing, params: {obstacle_model: ellipses, chasing_domain: false}}
  - {name: potential-flow, label: potential-flow-paper, params: {variant: paper}}
  - {name: potential-flow, label: potential-flow-paper-no-chasing, params: {variant: paper, chasing_domain: false}}
sim: {max_time: 45, stuck_time: 10}
expect:
  all: {collision_free: true}
  potential-flow: {reached: true}  # every entry below is a potential-flow: labels override it
  potential-flow-paper: {reached: true, max_time: 30, min_clearance: 1.5}
  # following the disc south until the time runs out (tests/test_potential_flow.py measures how far)
  potential-flow-no-chasing: {reached: false, status: timeout, targets_reached: 0, passes_south_of: -20}
  potential-flow-paper-no-chasing: {reached: false, status: timeout, targets_reached: 0, passes_south_of: -20}
