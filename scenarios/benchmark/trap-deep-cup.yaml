# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: trap-deep-cup
description: A deep cup facing the robot, the goal straight behind it (classic local minimum).
workspace: {bounds: [0, 0, 24, 16]}
robot: {start: [2.5, 8.2], max_speed: 1.0}
targets: [[21, 8]]
obstacles:
  - type: polygon
    points: [[8, 3], [15, 3], [15, 13], [8, 13], [8, 12], [14, 12], [14, 4], [8, 4]]
sim: {max_time: 200, stuck_time: 10}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  potential-flow: {reached: true, collision_free: true}
