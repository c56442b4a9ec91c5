# yaml-language-server: $schema=https://apf.invalid/scenario.schema.json
# The bundled showcase: `apf run` with no argument runs this scene.
version: 1
name: showcase
description: >
  Three sub-targets through a field of fixed obstacles, with a disc crossing the robot's way and another
  patrolling on timed waypoints.
workspace:
  bounds: [0, 0, 20, 12]
robot:
  start: [1.5, 2.0]
  radius: 0.25
  max_speed: 1.2
  max_accel: 2.0
targets:
  - {position: [7.5, 9.5], name: T1}
  - {position: [13.5, 2.5], name: T2}
  - {position: [18.5, 9.0], name: goal}
obstacles:
  - {type: circle, center: [4.5, 5.0], radius: 1.0}
  - {type: rectangle, center: [10.5, 6.5], size: [1.0, 4.0], angle: 20}
  - {type: polygon, points: [[15.5, 4.5], [17.5, 5.0], [16.0, 7.0]]}
  - {type: circle, center: [14.0, 9.5], radius: 0.8}
  - {type: moving_disc, radius: 0.4, start: [9.0, 0.8], velocity: [0.0, 0.35], bounce: true}
  - {type: moving_disc, radius: 0.4, waypoints: [[0, 17.0, 11.0], [12, 17.0, 7.8], [24, 12.5, 7.8]]}
planner:
  name: potential-flow
compare: [classic, potential-flow, follow-wall, boot-point]
sim:
  dt: 0.05
  max_time: 120
expect:
  all: {collision_free: true}
  potential-flow: {reached: true}
  classic: {reached: true}
  boot-point: {reached: true}
  follow-wall: {reached: true, targets_reached: 3}  # its hit memory keeps static echoes only
