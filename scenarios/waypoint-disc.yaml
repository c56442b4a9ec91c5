# yaml-language-server: $schema=scenario.schema.json
version: 1
name: waypoint-disc
description: >
  A disc patrols on timed waypoints across the robot's route: it waits, crosses, pauses and comes back.
workspace:
  bounds: [0, 0, 20, 12]
robot:
  start: [2, 3]
  max_speed: 1.0
targets:
  - [10, 9]
  - [18, 3]
obstacles:
  - {type: moving_disc, radius: 0.5, waypoints: [[0, 6, 10], [4, 6, 10], [10, 6, 2], [14, 6, 2], [20, 12, 8], [30, 12, 8]]}
  - {type: circle, center: [14, 6], radius: 1.0}
planner: {name: classic}
sim: {max_time: 60}
expect:
  all: {reached: true, collision_free: true}
