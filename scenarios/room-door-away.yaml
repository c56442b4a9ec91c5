# yaml-language-server: $schema=scenario.schema.json
version: 1
name: room-door-away
description: >
  The robot starts in a closed room whose only door (1.6 m, in the west wall) faces away from the goal.
  Attraction pins every gradient method against the east wall; a wall follower must go round the inside,
  out through the door and round the outside.
workspace:
  bounds: [0, 0, 30, 20]
robot:
  start: [10, 10]
  max_speed: 1.0
targets:
  - [26, 10]
obstacles:
  - {type: rectangle, center: [11, 5], size: [10.3, 0.3]}      # south wall
  - {type: rectangle, center: [11, 15], size: [10.3, 0.3]}     # north wall
  - {type: rectangle, center: [16, 10], size: [0.3, 10.3]}     # east wall, between the robot and the goal
  - {type: rectangle, center: [6, 7.025], size: [0.3, 4.35]}   # west wall, below the door
  - {type: rectangle, center: [6, 12.975], size: [0.3, 4.35]}  # west wall, above the door (y 9.2 to 10.8)
planner: {name: follow-wall}
compare: [classic, potential-flow, follow-wall, boot-point]
sim: {max_time: 200, stuck_time: 10}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  follow-wall: {reached: true, min_clearance: 0.1}
  boot-point: {reached: true}
  potential-flow: {reached: true, collision_free: true}
