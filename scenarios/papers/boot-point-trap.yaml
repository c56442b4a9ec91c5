# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: boot-point-trap
description: >
  Seed 002, Fig. 2: the car at A (the start) drives towards the goal G and enters the trap zone at F, the
  mouth of a cup-shaped obstacle facing it, where the attractive and repulsive forces balance. After the
  trap rule fires, the car is guided out through the boot points M and N, then on to G. The paper gives no
  coordinates: these are chosen to match the figure's arrangement. F = (13, 10); M = (9.5, 15.5);
  N = (20.5, 17.5). Which rule detects the trap: boot-point (robust) by its stagnation test, about 11 s
  after the car has entered the cup (t = 22 s); boot-point-paper by the paper's rule alone, after more
  than three times the straight-line iterations (3 x 502 calls of 0.05 s: t = 75.3 s). The stuck timer
  (80 s) is long enough for that rule to fire first; classic, with no trap rule, ends stuck.
workspace:
  bounds: [0, 0, 30, 20]
robot:
  start: [2, 9]          # A
  max_speed: 1.0
targets:
  - {position: [27, 11], name: G}
obstacles:
  # The trap: a cup 6 x 10 with 1 m walls, its mouth (F) towards A.
  - type: polygon
    points: [[13, 5], [19, 5], [19, 15], [13, 15], [13, 14], [18, 14], [18, 6], [13, 6]]
  - {type: circle, center: [6, 15.5], radius: 1.2}
  - {type: circle, center: [23, 4.5], radius: 1.5}
  - {type: circle, center: [24.5, 16.5], radius: 1.0}
planner:
  name: boot-point
  params: &manual {boot_points: [[9.5, 15.5], [20.5, 17.5]], auto_boot: false}
compare:
  - classic
  - potential-flow
  - {name: boot-point, params: *manual}
  - {name: boot-point, label: boot-point-paper, params: {<<: *manual, variant: paper}}
  - follow-wall
sim: {max_time: 150, stuck_time: 80}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  boot-point: {reached: true, max_time: 70}  # out by M and N after the stagnation test (reached ~62 s)
  boot-point-paper: {reached: true, max_time: 130}  # out by M and N after the 3 N_line rule (~116 s)
  follow-wall: {reached: true}
  potential-flow: {reached: true}
