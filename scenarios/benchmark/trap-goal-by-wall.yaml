# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: trap-goal-by-wall
description: GNRON with a block right behind the goal; classic repulsion holds the robot off the goal.
workspace: {bounds: [0, 0, 20, 12]}
robot: {start: [2, 6], max_speed: 1.0}
targets: [[15.0, 6]]
obstacles:
  - {type: rectangle, center: [16.9, 6], size: [1.6, 6]}
planner: {name: classic, params: {eta: 4.0, rho0: 2.5}}
sim: {max_time: 90, stuck_time: 10}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  potential-flow: {reached: true, collision_free: true}
