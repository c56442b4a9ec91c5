# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: boot-point-straightening
description: >
  Seed 002, Figs. 3 and 4: the APF path from A (the start) to the goal G curves round two large obstacles
  on opposite sides of the straight line and wavers between them (E to F, where both repel). The
  "line theory" post-process (apf run --straighten) replaces it by line-of-sight chords that keep robot
  radius + margin from every obstacle: three straight parts AB, BC and CG joined at two folds. Both
  boot-point variants reach G without a trap (they differ only at traps, so their paths are the same);
  straightened, the path is 6 % shorter than the APF path (32.5 m to 30.5 m; tests/test_straighten.py,
  tests/test_boot_point.py).
workspace:
  bounds: [0, 0, 30, 20]
robot:
  start: [2, 3]           # A
  max_speed: 1.0
targets:
  - {position: [28, 17], name: G}
obstacles:
  # Each cuts the straight line A-G, one from below, one from above: the path weaves between them.
  - {type: circle, center: [10.5, 6], radius: 2.5}
  - {type: circle, center: [19.5, 13.5], radius: 2.5}
planner: {name: boot-point}
compare:
  - classic
  - potential-flow
  - boot-point
  - {name: boot-point, label: boot-point-paper, params: {variant: paper}}
  - follow-wall
sim: {max_time: 120, stuck_time: 10}
expect:
  all: {reached: true, collision_free: true}
  classic: {}
  follow-wall: {}
  potential-flow: {reached: true}
  # line theory: the straightened route is shorter than the APF path (about 6 %), for the paper's
  # method too (labels inherit boot-point's entry)
  boot-point: {max_straightening_ratio: 0.97}
