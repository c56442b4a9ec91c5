# yaml-language-server: $schema=scenario.schema.json
version: 1
name: open-field
description: An open field with three sub-targets and two small obstacles well off the way; every planner should arrive.
workspace:
  bounds: [0, 0, 20, 12]
robot:
  start: [2, 2]
  max_speed: 1.0
targets:
  - [8, 9]
  - [14, 3]
  - {position: [18, 10], name: goal}
obstacles:
  - {type: circle, center: [4, 8], radius: 0.6}
  - {type: rectangle, center: [16, 6], size: [1.0, 1.0], angle: 45}
planner: {name: classic}
sim: {max_time: 90}
expect:
  all: {reached: true, collision_free: true, max_path_length_ratio: 1.2}
