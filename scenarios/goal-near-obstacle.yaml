# yaml-language-server: $schema=scenario.schema.json
version: 1
name: goal-near-obstacle
description: >
  GNRON (Ge & Cui 2000): the goal lies within the obstacle's influence distance, so classic repulsion is
  still strong at the goal and the robot settles short of it.
workspace:
  bounds: [0, 0, 20, 12]
robot:
  start: [10, 11]
  max_speed: 1.0
targets:
  - [10, 7.5]
obstacles:
  - {type: circle, center: [10, 5], radius: 1.0}
planner:
  name: classic
  params: {k: 1.0, eta: 20.0, rho0: 3.0}
sim: {max_time: 60, stuck_time: 10}
expect:
  classic: {reached: false, collision_free: true, status: stuck}
  potential-flow: {reached: true, collision_free: true}
