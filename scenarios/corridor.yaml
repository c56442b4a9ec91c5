# yaml-language-server: $schema=scenario.schema.json
version: 1
name: corridor
description: >
  A two-metre corridor between two large blocks. The goal beyond it pulls hard enough that the classic
  field squeezes through despite repulsion from both sides.
workspace:
  bounds: [0, 0, 30, 14]
robot:
  start: [2, 7]
  max_speed: 1.0
targets:
  - [28, 7]
obstacles:
  - {type: rectangle, center: [15, 3], size: [10, 6]}
  - {type: rectangle, center: [15, 11], size: [10, 6]}
planner: {name: classic}
sim: {max_time: 90}
expect:
  all: {reached: true, collision_free: true}
  potential-flow: {reached: true, collision_free: true}
