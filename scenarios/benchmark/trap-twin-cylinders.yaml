# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: trap-twin-cylinders
description: Two overlapping cylinders across the centre line form one wall; classic stalls in front.
workspace: {bounds: [0, 0, 24, 16]}
robot: {start: [1.5, 8.0], heading: 0, max_speed: 1.2}
targets: [[21.5, 8]]
obstacles:
  - {type: circle, center: [11, 9.0], radius: 1.2}
  - {type: circle, center: [11, 7.0], radius: 1.2}
sim: {max_time: 120, stuck_time: 10}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  potential-flow: {reached: true, collision_free: true}
