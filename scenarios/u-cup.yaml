# yaml-language-server: $schema=scenario.schema.json
version: 1
name: u-cup
description: >
  A U-shaped cup opening towards the robot with the goal behind its bottom: the classic field has a local
  minimum inside the cup, where attraction and repulsion cancel (Koren & Borenstein's trap).
workspace:
  bounds: [0, 0, 24, 14]
robot:
  start: [3, 7]
  max_speed: 1.0
targets:
  - [20, 7]
obstacles:
  # The cup: two arms and a bottom, one non-convex polygon, opening towards -x.
  - type: polygon
    points: [[9, 3], [14, 3], [14, 11], [9, 11], [9, 10], [13, 10], [13, 4], [9, 4]]
planner: {name: classic}
sim: {max_time: 120, stuck_time: 10}
expect:
  classic: {reached: false, collision_free: true, status: stuck}
  potential-flow: {reached: true, collision_free: true}
