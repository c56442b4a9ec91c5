# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: potential-flow-fig3-vortices
description: >
  Hu, Li & Cao 2017, Fig. 3 (docs/algorithms.md §2.10, T3a/T3b): two fixed cylinders (r = 1.2) at (10, ±1),
  overlapping into one wall across the line from the start (0, 0) to the target (20, 0). (a) Classic APF
  stalls at the local minimum A in front of them. (b) The paper's method (potential-flow-paper: variant
  paper) with vortices at both centres, Q_e = 1, V = 1.2 m/s, θ0 = 0, Γ1 = 1.55 (upper), Γ2 = 1.74
  (lower), L = 1.8, each cylinder its own body with its own vortex: both clockwise, so the robot is
  carried round the north side (about 6 m north of the line) and reaches the target. apf's entry
  (potential-flow) runs the same vortices on apf's ellipses model, where the touching cylinders are merged
  into one body that takes the mean Γ/L, plus apf's guard and wall barrier.
workspace:
  bounds: [-2, -9, 24, 9]
robot:
  start: [0, 0]
  heading: 0
  max_speed: 1.2
targets:
  - {position: [20, 0], name: target}
obstacles:
  - {type: circle, center: [10, 1.0], radius: 1.2}    # upper cylinder, Γ1
  - {type: circle, center: [10, -1.0], radius: 1.2}   # lower cylinder, Γ2
planner:
  name: potential-flow
  params: &apf {obstacle_model: ellipses, q_e: 1.0, vortex_length: 1.8, circulations: {0: 1.55, 1: 1.74}}
compare:
  - classic
  - {name: potential-flow, params: *apf}
  - name: potential-flow
    label: potential-flow-paper
    params: {variant: paper, q_e: 1.0, initial_speed: 1.2, vortex_length: 1.8, circulations: {0: 1.55, 1: 1.74}}
sim: {max_time: 120, stuck_time: 10}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  potential-flow: {reached: true, min_clearance: 0.5, passes_north_of: 4.0}  # round the open (north) side
  # the detour round the north side is bounded: about 6 m up and 6 m down again beside the 20 m line
  potential-flow-paper: {reached: true, min_clearance: 0.5, max_path_length: 32, max_escapes: 0, passes_north_of: 4.0}
