# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: follow-wall-narrow-u-trap
description: >
  Seed 001's U-trap narrowed to 40 (walls (80,80)-(120,80)-(120,120)-(80,120)), with the paper's robot
  (radius 5, speed 2, sonar range 20, minimum distance 1). At the bottom of this cup the side sonars see
  the arms (they reach R + 20 = 25 from the centre, and the arms are 20 away), so the paper's activation
  rules fire; its exit rule (8) then fires at the tip of an arm, the APF pulls the robot back into the cup
  and the cycle repeats without end (docs/algorithms.md §3, flaw (a)): tests/test_follow_wall.py counts the
  activations. In the 80-wide original the same rules never fire at all (flaw (b)). The robust variant
  escapes both with one activation.
workspace:
  bounds: [0, 0, 200, 200]
robot:
  start: [40, 100.5]
  radius: 5
  max_speed: 2
targets:
  - {position: [170, 100], tolerance: 2, name: goal}
obstacles:
  # The three walls, 2 thick, centred on the paper's lines; they overlap at the corners.
  - {type: rectangle, center: [100, 80], size: [42, 2]}
  - {type: rectangle, center: [120, 100], size: [2, 42]}
  - {type: rectangle, center: [100, 120], size: [42, 2]}
planner:
  name: follow-wall
  params: &follow_wall {k: 0.1, eta: 1000, rho0: 20, safety_margin: 0.5, min_distance: 1, sonar_range: 20}
compare:
  - {name: classic, params: {k: 0.1, eta: 1000, rho0: 20, safety_margin: 0.5}}
  - potential-flow
  - {name: follow-wall, params: *follow_wall}
  - {name: follow-wall, label: follow-wall-paper, params: {<<: *follow_wall, variant: paper}}
  - {name: boot-point, params: {k: 0.1, eta: 1000, rho0: 20, safety_margin: 0.5}}
sim: {dt: 1.0, max_time: 1000, stuck_time: 60}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  follow-wall: {reached: true, min_clearance: 1.0}
  follow-wall-paper: {reached: false, status: timeout}  # the paper's exit rule (8): cycling, never out
  boot-point: {reached: true}
  potential-flow: {reached: true}
