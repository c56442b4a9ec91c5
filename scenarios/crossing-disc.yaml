# yaml-language-server: $schema=scenario.schema.json
version: 1
name: crossing-disc
description: >
  A disc crosses the robot's straight line to the goal from below, timed to meet it midway.
workspace:
  bounds: [0, 0, 20, 12]
robot:
  start: [2, 6]
  max_speed: 1.0
targets:
  - [18, 6]
obstacles:
  - {type: moving_disc, radius: 0.6, start: [10, 0.8], velocity: [0, 0.65]}
planner: {name: classic}
sim: {max_time: 60}
expect:
  all: {reached: true, collision_free: true}
