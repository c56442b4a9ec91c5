# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: follow-wall-u-trap
description: >
  Seed 001's U-shaped trap (docs/algorithms.md §3, "Known flaws"): walls (80,60)-(120,60)-(120,140)-(80,140)
  opening towards the start (40, 100.5), the goal (170, 100) behind the bottom. The paper's robot: radius
  5, maximum speed 2 (one paper step s = 2 per iteration: dt = 1 s), sonar range 20, minimum distance 1.
  Classic APF settles inside the cup; follow-wall (robust) follows the wall round an arm and leaves on the
  line from its hit point to the goal (one activation, about 160 steps). The paper's own rules (variant
  paper) never fire here: the cup is wider than 2(R + 20), so at its bottom the side sonars see nothing
  and the robot oscillates in place (docs/algorithms.md §3, flaw (b)); in a cup narrow enough for them to fire
  they cycle without end (follow-wall-narrow-u-trap.yaml). See tests/test_follow_wall.py.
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
  - {type: rectangle, center: [100, 60], size: [42, 2]}
  - {type: rectangle, center: [120, 100], size: [2, 82]}
  - {type: rectangle, center: [100, 140], size: [42, 2]}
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
  follow-wall-paper: {reached: false, status: stuck}  # cup wider than 2(R + 20): (6')/(7) never fire
  boot-point: {reached: true}
  potential-flow: {reached: true}
