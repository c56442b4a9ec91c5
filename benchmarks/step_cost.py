"""Median cost of one simulation step against the number of obstacles.

    python benchmarks/step_cost.py [--planner classic] [--model panels] [--repeats 7] [--steps 100]

For each combination of static obstacles (1, 10, 100, 1000; circles and polygons mixed) and moving discs
(0, 5, 50), a random scene (fixed seed) is simulated for a fixed number of steps, several times; the
median over repeats of the mean planner + simulator time per step is printed, with its ratio to the
smallest scene. Figures are for reading and comparing in one run, never for asserting in tests.
``--model`` sets potential-flow's ``obstacle_model`` (``panels`` or ``ellipses``).
"""

from __future__ import annotations

import argparse
import math
import statistics

import numpy as np

from apfcli.scenario import PlannerSpec, scenario_from_dict
from apfcli.sim import simulate


def random_scene(n_static: int, n_moving: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    side = max(20.0, 3.0 * math.sqrt(n_static + n_moving))  # keeps the density roughly constant
    start, goal = np.array([1.0, side / 2]), np.array([side - 1.0, side / 2])
    obstacles: list[dict] = []
    while len(obstacles) < n_static:
        centre = rng.uniform(2.0, side - 2.0, size=2)
        if min(np.linalg.norm(centre - start), np.linalg.norm(centre - goal)) < 2.0:
            continue
        if len(obstacles) % 2 == 0:
            obstacles.append(
                {"type": "circle", "center": centre.tolist(), "radius": float(rng.uniform(0.2, 0.6))}
            )
        else:  # a random star-shaped (often non-convex) polygon
            k = int(rng.integers(3, 8))
            # Jittered but ordered angles, gaps below π: the polygon is star-shaped about its centre.
            angles = (np.arange(k) + rng.uniform(0.0, 0.5, size=k)) * (2 * np.pi / k)
            radii = rng.uniform(0.2, 0.7, size=k)
            points = centre + np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
            obstacles.append({"type": "polygon", "points": points.tolist()})
    for _ in range(n_moving):
        while True:
            centre = rng.uniform(1.0, side - 1.0, size=2)
            if np.linalg.norm(centre - start) > 2.0:
                break
        velocity = rng.uniform(-0.5, 0.5, size=2)
        obstacles.append(
            {
                "type": "moving_disc",
                "radius": 0.3,
                "start": centre.tolist(),
                "velocity": velocity.tolist(),
                "bounce": True,
            }
        )
    return {
        "version": 1,
        "name": f"bench-{n_static}-{n_moving}",
        "workspace": {"bounds": [0, 0, side, side]},
        "robot": {"start": start.tolist(), "max_speed": 1.0, "radius": 0.1},
        "targets": [goal.tolist()],
        "obstacles": obstacles,
        "sim": {"dt": 0.05, "max_time": 1.0, "stuck_time": None},
    }


def step_cost_us(data: dict, planner: str | PlannerSpec, steps: int, repeats: int) -> float:
    data = {**data, "sim": {**data["sim"], "max_time": steps * data["sim"]["dt"]}}
    scenario = scenario_from_dict(data)
    costs = []
    for _ in range(repeats):
        run = simulate(scenario, planner)
        costs.append((run.planner_time + run.sim_time) / max(run.steps, 1) * 1e6)
    return statistics.median(costs)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--planner", default="classic")
    parser.add_argument("--model", default=None, help="potential-flow: obstacle_model (panels or ellipses)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--static", default="1,10,100,1000")
    parser.add_argument("--moving", default="0,5,50")
    args = parser.parse_args()
    static_counts = [int(v) for v in args.static.split(",")]
    moving_counts = [int(v) for v in args.moving.split(",")]
    planner: str | PlannerSpec = args.planner
    if args.model is not None:
        planner = PlannerSpec(name=args.planner, params={"obstacle_model": args.model})
    print(
        f"planner {args.planner}{f' ({args.model})' if args.model else ''}: median µs per step (planner + simulator), {args.steps} steps × {args.repeats}"
    )
    print(f"{'static':>7} " + " ".join(f"{f'{m} moving':>14}" for m in moving_counts))
    baseline = None
    for n_static in static_counts:
        cells = []
        for n_moving in moving_counts:
            cost = step_cost_us(random_scene(n_static, n_moving), planner, args.steps, args.repeats)
            baseline = baseline or cost
            cells.append(f"{cost:8.0f} ({cost / baseline:4.1f}×)")
        print(f"{n_static:>7} " + " ".join(f"{c:>14}" for c in cells))


if __name__ == "__main__":
    main()
