# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: potential-flow-fig3-vortices
description: >
  Seed 000, Fig. 3 (ALGORITHMS.md §2.10, T3a/T3b): two fixed cylinders (r = 1.2) at (10, ±1), overlapping
  into one wall across the line from the start (0, 0) to the target (20, 0). (a) Classic APF stalls at the
  local minimum A in front of them. (b) The paper's flow with vortices at both centres, Q_e = 1,
  V_rob = 1.2 m/s, θ0 = 0, Γ1 = 1.55 (upper), Γ2 = 1.74 (lower), L = 1.8: both clockwise, so the robot
  is carried round the north side and reaches the target. The paper's obstacle model (ellipses): the two
  touching cylinders are merged into one body, which takes the mean of their vortex strengths (the
  weighted superposition of §2.8 gives two touching bodies about that effective strength).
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
  params: &paper {obstacle_model: ellipses, q_e: 1.0, vortex_length: 1.8, circulations: {0: 1.55, 1: 1.74}}
compare:
  - classic
  - {name: potential-flow, params: *paper}
sim: {max_time: 120, stuck_time: 10}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  potential-flow: {reached: true, min_clearance: 0.5}
