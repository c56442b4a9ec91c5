"""Cost per robot-step of the lockstep engine against a minimal numpy yardstick, measured in the same run.

    python benchmarks/engine_batch.py [--circles 10,100,1000] [--robots 1,100,10000] [--steps 200]
                                      [--planners classic] [--repeats 3] [--adapter] [--params JSON]

Scenes: N random circles (radius 0.3-1 m) on a 100 m square, start (3, 50), goal (97, 50): the same 94 m
route at every N. Robots start on a jittered column of starts near x = 3. Each configuration runs a fixed
number of steps (no stuck or timeout before it) with the outcome recorder; the figure is planner +
simulator time per robot-step (median over repeats). The yardstick is the least a vectorized classic
step can do: attraction, repulsion from every circle within rho0, and the swept segment-versus-circles
check, for the same robots, circles and steps. Figures are for reading and comparing within one run,
never for asserting in tests. Peak memory (ru_maxrss) is printed at the end.

``--adapter`` also times the per-robot adapter (:class:`apfcli.planners.base.PerRobotPlanners`, one planner
per robot) for planners with a vectorized batch path; ``--params`` gives the planner's parameters as JSON
(e.g. ``'{"shooting_directions": 0}'`` for potential-flow at 10 000 robots, whose per-robot shooting at each
leg's start is set-up, not step cost: about 0.06 s per robot on the 10-circle scene, 1 820 panels; its
first legs' back-substitutions and tree expansions are set-up too). Set-up (``for_batch``) is not in the
per-step figure; it is printed as ``setup s``.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import time

import numpy as np

from apfcli.planners import load_planner_class
from apfcli.planners.base import PerRobotPlanners
from apfcli.scenario import PlannerSpec, scenario_from_dict
from apfcli.sim import simulate_many


def circles_scene(count: int, seed: int = 0, steps: int = 200, dt: float = 0.05) -> dict:
    rng = np.random.default_rng(seed)
    obstacles = []
    while len(obstacles) < count:
        centre = rng.uniform(5.0, 95.0, size=2)
        if abs(centre[1] - 50.0) < 6.0 and centre[0] < 12.0:
            continue  # keep the column of starts clear
        obstacles.append(
            {"type": "circle", "center": centre.tolist(), "radius": float(rng.uniform(0.3, 1.0))}
        )
    return {
        "version": 1,
        "name": f"circles-{count}",
        "workspace": {"bounds": [0, 0, 100, 100]},
        "robot": {"start": [3.0, 50.0], "max_speed": 1.0, "radius": 0.2},
        "targets": [[97.0, 50.0]],
        "obstacles": obstacles,
        "planner": {"name": "classic"},
        "sim": {"dt": dt, "max_time": steps * dt, "stuck_time": None},
    }


def starts_for(count: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(2.0, 4.0, count), rng.uniform(45.0, 55.0, count)])


def yardstick_us(scene: dict, starts: np.ndarray, steps: int) -> float:
    """µs per robot-step of the minimal numpy classic step (module docstring)."""
    centres = np.array([o["center"] for o in scene["obstacles"]], dtype=float)
    radii = np.array([o["radius"] for o in scene["obstacles"]], dtype=float) + 0.2 + 0.1
    goal = np.array(scene["targets"][0], dtype=float)
    position = starts.copy()
    dt, k, eta, rho0, max_speed = 0.05, 1.0, 1.0, 2.0, 1.0
    clock = time.perf_counter()
    for _ in range(steps):
        dx = position[:, 0:1] - centres[:, 0]
        dy = position[:, 1:2] - centres[:, 1]
        norm = np.hypot(dx, dy)
        rho = np.maximum(norm - radii, 1e-3)
        magnitude = np.where(rho <= rho0, eta * (1 / rho - 1 / rho0) / rho**2, 0.0) / norm
        force = -k * (position - goal) + np.column_stack([(magnitude * dx).sum(1), (magnitude * dy).sum(1)])
        speed = np.hypot(force[:, 0], force[:, 1])
        velocity = force * np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))[:, None]
        new = position + velocity * dt
        step = new - position
        length2 = np.maximum((step * step).sum(1), 1e-12)[:, None]
        s = np.clip(((centres[None] - position[:, None]) * step[:, None]).sum(2) / length2, 0, 1)
        closest = position[:, None] + s[..., None] * step[:, None]
        gap = np.hypot(closest[..., 0] - centres[:, 0], closest[..., 1] - centres[:, 1]) - radii + 0.1
        _ = gap.min(axis=1) < 0
        position = new
    return (time.perf_counter() - clock) / (steps * len(starts)) * 1e6


def apf_us(
    scene: dict, starts: np.ndarray, planner: str, params: dict | None = None, adapter: bool = False
) -> tuple[float, float]:
    """(µs per robot-step of planner + simulator, set-up seconds outside the steps)."""
    scenario = scenario_from_dict(scene)
    spec = PlannerSpec(name=planner, params=params or {})
    cls = load_planner_class(planner)
    original = cls.__dict__.get("for_batch")
    if adapter:
        cls.for_batch = classmethod(lambda c, *a: PerRobotPlanners(c, *a))
    try:
        outcomes = simulate_many(scenario, starts, spec)
    finally:
        if adapter:
            if original is None:
                del cls.for_batch
            else:
                cls.for_batch = original
    steps = outcomes.planner_time + outcomes.sim_time
    cost = steps / max(outcomes.robot_steps, 1) * 1e6
    return cost, outcomes.wall_time - steps


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--circles", default="10,100,1000")
    parser.add_argument("--robots", default="1,100,10000")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--planners", default="classic")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--adapter", action="store_true", help="also time the per-robot adapter")
    parser.add_argument("--params", default="{}", help="planner parameters as JSON")
    args = parser.parse_args()
    params = json.loads(args.params)
    print(f"µs per robot-step (planner + simulator), {args.steps} steps, median of {args.repeats}")
    header = f"{'planner':>15} {'circles':>8} {'robots':>7} {'apf':>9} {'yardstick':>10} {'ratio':>7} {'setup s':>8}"
    print(header + (f" {'adapter':>9} {'setup s':>8}" if args.adapter else ""))
    for planner in args.planners.split(","):
        for n_circles in (int(v) for v in args.circles.split(",")):
            scene = circles_scene(n_circles, steps=args.steps)
            for n_robots in (int(v) for v in args.robots.split(",")):
                starts = starts_for(n_robots)
                runs = [apf_us(scene, starts, planner, params) for _ in range(args.repeats)]
                apf, setup = statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)
                yard = statistics.median(yardstick_us(scene, starts, args.steps) for _ in range(args.repeats))
                line = f"{planner:>15} {n_circles:>8} {n_robots:>7} {apf:9.2f} {yard:10.2f} {apf / yard:7.2f} {setup:8.1f}"
                if args.adapter:
                    runs = [apf_us(scene, starts, planner, params, adapter=True) for _ in range(args.repeats)]
                    line += f" {statistics.median(r[0] for r in runs):9.2f} {statistics.median(r[1] for r in runs):8.1f}"
                print(line, flush=True)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory of this process: {peak:.0f} MB")


if __name__ == "__main__":
    main()
