# A kept finding: a bouncing disc at 1e7 m/s: every wall hit of a step materialized, 19.6 GiB (issue 14). Must exit 2, located, through apf run.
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
  - {type: moving_disc, radius: 0.5, start: [10, 3], velocity: [1.0e+7, 0], bounce: true}
planner: {name: classic}
sim: {max_time: 60}
expect:
  all: {reached: true, collision_free: true}
  classic: {max_path_length_ratio: 1.15, min_clearance: 0.05}
  potential-flow: {reached: true, collision_free: true}
