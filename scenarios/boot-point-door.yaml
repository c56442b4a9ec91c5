# yaml-language-server: $schema=scenario.schema.json
version: 1
name: boot-point-door
description: >
  A straight wall crosses the whole workspace between the start and the goal; its one door (1.2 m wide,
  y 16 to 17.2) lies 10 m off the start-goal line. Every gradient method is pinned against the wall
  facing the goal. The tangent points of the wall seen from the trap lie in the door's jambs or beyond
  the workspace; boot-point (robust) finds the door among the gaps of the blocking wall, checks by a
  rollout of its own field that the robot gets through, and leaves by the door's middle and far end.
  The paper variant (tangents only, no rollout) takes a chain that leads diagonally through the door
  and stays trapped.
workspace:
  bounds: [0, 0, 30, 20]
robot:
  start: [3, 6]
  max_speed: 1.0
targets:
  - {position: [27, 6], name: goal}
obstacles:
  - {type: rectangle, center: [15, 8], size: [0.3, 16]}    # the wall below the door, y 0 to 16
  - {type: rectangle, center: [15, 18.6], size: [0.3, 2.8]} # the wall above the door, y 17.2 to 20
planner: {name: boot-point}
compare:
  - classic
  - potential-flow
  - follow-wall
  - boot-point
  - {name: boot-point, label: boot-point-paper, params: {variant: paper}}
sim: {max_time: 200, stuck_time: 80}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  boot-point: {reached: true}
  boot-point-paper: {reached: false, status: timeout}  # its trap rule fires twice, the diagonal chain fails
