# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: potential-flow-fig5-complex
description: >
  Hu, Li & Cao 2017, Fig. 5 (docs/algorithms.md §2.10, T5): a complex scene with six fixed cylinders and
  three moving obstacles (one patrolling back and forth across the middle, one bouncing up and down the
  east side, one shuttling along the south side; their paths keep clear of the fixed ones, as the paper
  assumes), and sub-targets visited in order. The paper's text says eight sub-targets, its figure keeps
  the labels T1-T7: these are the seven. θ0 = 255°, V = 0.8 m/s (with a 120°/s turn-rate limit, so that the
  initial heading matters). The paper's method (potential-flow-paper, the flow's own speed scaled so that
  the initial speed is V) and apf's on its ellipses model both visit every sub-target in order without
  contact. The paper gives no coordinates: these follow the figure's arrangement.
workspace:
  bounds: [0, 0, 20, 16]
robot:
  start: [2, 14]
  heading: 255
  max_speed: 0.8
  max_turn_rate: 120
targets:
  - {position: [3.5, 8.5], name: T1}
  - {position: [8.5, 13.5], name: T2}
  - {position: [13.5, 14.0], name: T3}
  - {position: [17.5, 9.5], name: T4}
  - {position: [12.5, 8.0], name: T5}
  - {position: [6.0, 3.5], name: T6}
  - {position: [17.5, 2.5], name: T7}
obstacles:
  - {type: circle, center: [5.5, 11.5], radius: 0.9}
  - {type: circle, center: [11.0, 11.5], radius: 1.1}
  - {type: circle, center: [15.5, 12.0], radius: 0.8}
  - {type: circle, center: [9.0, 5.5], radius: 1.0}
  - {type: circle, center: [14.5, 4.5], radius: 0.9}
  - {type: circle, center: [3.0, 5.0], radius: 0.7}
  - type: moving_disc
    radius: 0.6
    waypoints: [[0, 15, 8.8], [12, 7, 8.8], [24, 15, 8.8], [36, 7, 8.8], [48, 15, 8.8], [60, 7, 8.8], [72, 15, 8.8], [84, 7, 8.8], [96, 15, 8.8]]
  - {type: moving_disc, radius: 0.5, start: [19.0, 4.0], velocity: [0, 0.5], bounce: true}
  - type: moving_disc
    radius: 0.5
    waypoints: [[0, 8, 1.0], [15, 8, 1.0], [30, 16, 1.0], [45, 8, 1.0], [60, 16, 1.0], [75, 8, 1.0], [90, 16, 1.0]]
planner:
  name: potential-flow
  params: &apf {obstacle_model: ellipses}
compare:
  - classic
  - {name: potential-flow, params: *apf}
  - {name: potential-flow, label: potential-flow-paper, params: {variant: paper, initial_speed: 0.8}}
sim: {max_time: 180, stuck_time: 15}
expect:
  all: {collision_free: true}
  potential-flow: {reached: true, min_clearance: 0.05, targets_reached: 7}  # every sub-target, in order
  potential-flow-paper: {reached: true, min_clearance: 0.05, targets_reached: 7, min_clearance_moving: 0.5, max_escapes: 0}
