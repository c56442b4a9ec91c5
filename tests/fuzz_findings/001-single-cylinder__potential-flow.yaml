# A kept finding: potential-flow panel_length 3 m on a 0.3 m inflation: chords whose sag ate the free space, ValueError (exit 3) in the planner; found by sweeping every parameter to its range's ends. Must exit 2, located, through apf run.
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
planner: {name: potential-flow, params: {panel_length: 3.0}}
sim: {max_time: 60}
expect:
  all: {reached: true, collision_free: true}
  classic: {max_path_length_ratio: 1.15, min_clearance: 0.05}
  potential-flow: {reached: true, collision_free: true}
