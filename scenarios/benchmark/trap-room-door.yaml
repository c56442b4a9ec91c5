# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: trap-room-door
description: The robot starts in a room whose only door faces away from the goal.
workspace: {bounds: [0, 0, 26, 16]}
robot: {start: [7, 8], max_speed: 1.0}
targets: [[22, 8]]
obstacles:
  # Room walls (0.3 m thick) around [3, 11] x [3, 13]; the door is a 2.4 m gap in the west wall.
  - {type: rectangle, center: [7, 3], size: [8.3, 0.3]}
  - {type: rectangle, center: [7, 13], size: [8.3, 0.3]}
  - {type: rectangle, center: [11, 8], size: [0.3, 10.3]}
  - {type: rectangle, center: [3, 4.6], size: [0.3, 3.5]}
  - {type: rectangle, center: [3, 11.4], size: [0.3, 3.5]}
sim: {max_time: 240, stuck_time: 10}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  potential-flow: {reached: true, collision_free: true}
