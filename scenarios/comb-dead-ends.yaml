# yaml-language-server: $schema=scenario.schema.json
version: 1
name: comb-dead-ends
description: >
  A comb: a back wall with six teeth towards the robot, making five dead-end slots; the goal lies behind the
  back wall. The robot is drawn into the slot in line with the goal; to escape it has to leave that slot and
  every one beside it on its way round the end of the comb.
workspace:
  bounds: [0, 0, 30, 24]
robot:
  start: [3, 12]
  max_speed: 1.0
targets:
  - [26, 12]
obstacles:
  - {type: rectangle, center: [16, 12], size: [0.3, 18.3]}   # the back, x = 16, y 2.85 to 21.15
  # Teeth 4 m long, every 3.6 m.
  - {type: rectangle, center: [14, 3], size: [4, 0.3]}
  - {type: rectangle, center: [14, 6.6], size: [4, 0.3]}
  - {type: rectangle, center: [14, 10.2], size: [4, 0.3]}
  - {type: rectangle, center: [14, 13.8], size: [4, 0.3]}
  - {type: rectangle, center: [14, 17.4], size: [4, 0.3]}
  - {type: rectangle, center: [14, 21], size: [4, 0.3]}
planner: {name: follow-wall}
compare: [classic, potential-flow, follow-wall, boot-point]
sim: {max_time: 200, stuck_time: 10}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  follow-wall: {reached: true, min_clearance: 0.1}
  boot-point: {reached: true}
  potential-flow: {reached: true, collision_free: true}
