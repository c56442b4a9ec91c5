# yaml-language-server: $schema=../scenario.schema.json
version: 1
name: boot-point-gnron
description: >
  Seed 002, §2.1: the goal is non-reachable with an obstacle nearby (GNRON, Ge & Cui 2000). docs/algorithms.md
  §4's test case shifted by (0, 5): a disc at (10, 5) with radius 1, the goal at (10, 7.5), ρ0 = 3, k = 1,
  η = 20. Khatib's repulsion is still strong at the goal, so classic settles short of it; Ge & Cui's
  repulsion (n = 2, η scaled by 1/2.5²) vanishes at the goal, which becomes the potential's minimum: both
  boot-point variants reach it with the field alone (robust and the paper's are the same until a trap).
workspace:
  bounds: [0, 0, 20, 12]
robot:
  start: [4, 11]
  max_speed: 1.0
targets:
  - {position: [10, 7.5], tolerance: 0.1, name: goal}
obstacles:
  - {type: circle, center: [10, 5], radius: 1.0}
planner:
  name: boot-point
  params: &ge_cui {k: 1.0, eta: 20.0, rho0: 3.0, n: 2, rho_ref: 2.5}
compare:
  - {name: classic, params: {k: 1.0, eta: 20.0, rho0: 3.0}}
  - potential-flow
  - {name: boot-point, params: *ge_cui}
  - {name: boot-point, label: boot-point-paper, params: {<<: *ge_cui, variant: paper}}
sim: {max_time: 60, stuck_time: 10}
expect:
  all: {collision_free: true}
  classic: {reached: false, status: stuck}
  boot-point: {reached: true, max_time: 20}  # also boot-point-paper: the field alone, no trap
  potential-flow: {reached: true}
