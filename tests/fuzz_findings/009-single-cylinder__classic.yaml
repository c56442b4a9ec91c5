# A kept finding: sim.max_time 1e308: overflow converting the step count (issue 14). Must exit 2, located, through apf run.
# yaml-language-server: $schema=scenario.schema.json
version: 1
name: single-cylinder
description: >
  One fixed cylinder between the start and the goal, the start slightly off the centre line. The
  gradient of the classic field slides round it.
workspace:
  bounds: [0, 0, 20, 12]
robot:
  start: [1.5, 6.4]
  max_speed: 1.2
targets:
  - [18.0, 6.0]
obstacles:
  - {type: circle, center: [10, 6], radius: 1.5}
planner: {name: classic}
sim: {max_time: 1.0e+308}
expect:
  all: {reached: true, collision_free: true}
  classic: {max_path_length_ratio: 1.15, min_clearance: 0.05}
  potential-flow: {reached: true, collision_free: true}
