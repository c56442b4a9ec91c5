"""Robustness of `potential-flow` on random scenes (ALGORITHMS §6.3, §6.9): success, path quality, collisions.

    python benchmarks/potential_flow_robustness.py [--static 200] [--moving 100] [--model panels,ellipses]
                                                   [--seed 0] [--jobs -1]

Static scenes: a box of 20-28 x 12-18 m with 4-12 obstacles drawn from circles, star-shaped (mostly
non-convex) polygons, rotated rectangles, U-shaped cups facing any way and thin walls (some fused with the
box), a start on the left, a goal on the right and sometimes a sub-target between; only scenes whose
targets the shortest reference path (``apfcli.metrics.reference_path``) can reach are kept.  Moving
scenes: 0-5 fixed obstacles and 3-7 discs crossing the box (bouncing straight lines or timed waypoints,
0.2-0.8 m/s).  Everything is seeded: the same arguments give the same scenes and, the simulation being
deterministic, the same figures.

Printed per model and family: success rate (reached), median path-length ratio over the successful runs,
static collisions (obstacles and walls: must be 0, the planner's guard makes them impossible) and
collisions with moving discs (reported, not promised: a disc faster than the robot can corner it).
`tests/test_potential_flow.py` runs a seeded subset of the same scenes and asserts zero static collisions.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from typing import Any

import numpy as np

ROBOT_RADIUS = 0.2
CLEAR = 0.8  # start and targets keep this far from every obstacle's surface


def _base(rng: np.random.Generator, name: str, width: float, height: float) -> dict[str, Any]:
    start = [round(float(rng.uniform(1.0, 2.5)), 2), round(float(rng.uniform(1.5, height - 1.5)), 2)]
    goal = [
        round(float(rng.uniform(width - 2.5, width - 1.0)), 2),
        round(float(rng.uniform(1.5, height - 1.5)), 2),
    ]
    targets = [goal]
    if rng.random() < 0.3:
        targets.insert(
            0,
            [round(float(rng.uniform(0.4, 0.6) * width), 2), round(float(rng.uniform(1.5, height - 1.5)), 2)],
        )
    return {
        "version": 1,
        "name": name,
        "workspace": {"bounds": [0, 0, width, height]},
        "robot": {"start": start, "radius": ROBOT_RADIUS, "max_speed": 1.0},
        "targets": targets,
        "obstacles": [],
        "sim": {"dt": 0.05, "max_time": 200, "stuck_time": 15},
    }


def _rotate(points: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return points @ np.array([[c, s], [-s, c]])


STATIC_KINDS = {"circle": 0.35, "star": 0.25, "rectangle": 0.2, "cup": 0.1, "wall": 0.1}


def _random_static(
    rng: np.random.Generator,
    centre: np.ndarray,
    bounds: tuple[float, float],
    kinds: tuple[str, ...] = tuple(STATIC_KINDS),
) -> dict[str, Any]:
    weights = np.array([STATIC_KINDS[k] for k in kinds])
    kind = kinds[int(rng.choice(len(kinds), p=weights / weights.sum()))]
    width, height = bounds
    if kind == "circle":
        return {
            "type": "circle",
            "center": centre.round(2).tolist(),
            "radius": round(float(rng.uniform(0.3, 1.4)), 2),
        }
    if kind == "star":
        k = int(rng.integers(4, 10))
        size = float(rng.uniform(0.6, 2.0))
        angles = (np.arange(k) + rng.uniform(0.0, 0.5, size=k)) * (2 * math.pi / k)
        radii = size * rng.uniform(0.35, 1.0, size=k)
        points = centre + np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
        return {"type": "polygon", "points": points.round(2).tolist()}
    if kind == "rectangle":
        size = [round(float(rng.uniform(0.5, 4.0)), 2), round(float(rng.uniform(0.3, 2.0)), 2)]
        return {
            "type": "rectangle",
            "center": centre.round(2).tolist(),
            "size": size,
            "angle": round(float(rng.uniform(0, 180)), 1),
        }
    if kind == "cup":
        depth, mouth, wall = (
            float(rng.uniform(1.5, 4.0)),
            float(rng.uniform(1.2, 3.0)),
            float(rng.uniform(0.2, 0.5)),
        )
        half = mouth / 2 + wall
        outline = np.array(
            [
                [0, -half],
                [depth, -half],
                [depth, half],
                [0, half],
                [0, half - wall],
                [depth - wall, half - wall],
                [depth - wall, -half + wall],
                [0, -half + wall],
            ]
        )
        points = centre + _rotate(outline - [depth / 2, 0], float(rng.uniform(0, 2 * math.pi)))
        return {"type": "polygon", "points": points.round(2).tolist()}
    # a thin wall, often reaching a side of the box (fused with the wall: §6.9 "Domain")
    length = float(rng.uniform(2.0, 0.6 * min(width, height)))
    vertical = rng.random() < 0.6
    if rng.random() < 0.5:
        if vertical:
            y = length / 2 if rng.random() < 0.5 else height - length / 2
            centre = np.array([centre[0], y])
        else:
            x = length / 2 if rng.random() < 0.5 else width - length / 2
            centre = np.array([x, centre[1]])
    size = [0.3, round(length, 2)] if vertical else [round(length, 2), 0.3]
    return {"type": "rectangle", "center": centre.round(2).tolist(), "size": size}


def _keeps_clear(data: dict[str, Any], obstacle: dict[str, Any]) -> bool:
    from shapely.geometry import Point
    from shapely.geometry import Polygon as ShapelyPolygon

    from apfcli.scenario import Rectangle

    if obstacle["type"] == "circle":
        shape = Point(obstacle["center"]).buffer(obstacle["radius"])
    elif obstacle["type"] == "rectangle":
        shape = ShapelyPolygon(Rectangle.model_validate(obstacle).vertices())
    else:
        shape = ShapelyPolygon(obstacle["points"])
        if not shape.is_valid:
            return False
    keep = [data["robot"]["start"]] + data["targets"]
    return all(shape.distance(Point(p)) >= CLEAR for p in keep)


def static_scene(seed: int, index: int) -> dict[str, Any]:
    """A solvable random static scene (redrawn until the reference path exists)."""
    from apfcli.metrics import reference_path
    from apfcli.scenario import ScenarioError, scenario_from_dict

    for attempt in range(100):
        rng = np.random.default_rng([seed, index, attempt, 1])
        width, height = float(rng.uniform(20, 28)), float(rng.uniform(12, 18))
        data = _base(rng, f"static-{seed}-{index:03d}", round(width, 1), round(height, 1))
        width, height = data["workspace"]["bounds"][2:]
        count = int(rng.integers(4, 13))
        tries = 0
        while len(data["obstacles"]) < count and tries < 200:
            tries += 1
            centre = rng.uniform([3.0, 1.0], [width - 3.0, height - 1.0])
            obstacle = _random_static(rng, centre, (width, height))
            if _keeps_clear(data, obstacle):
                data["obstacles"].append(obstacle)
        try:
            scenario = scenario_from_dict(data)
        except ScenarioError:
            continue
        if reference_path(scenario).length is not None:
            return data
    raise RuntimeError(f"no solvable static scene for seed {seed}, index {index}")


def moving_scene(seed: int, index: int) -> dict[str, Any]:
    """A random scene with 3-7 moving discs among 0-5 fixed obstacles (static part solvable)."""
    from apfcli.metrics import reference_path
    from apfcli.scenario import ScenarioError, scenario_from_dict

    for attempt in range(100):
        rng = np.random.default_rng([seed, index, attempt, 2])
        data = _base(rng, f"moving-{seed}-{index:03d}", 24.0, 14.0)
        width, height = 24.0, 14.0
        count = int(rng.integers(0, 6))
        tries = 0
        while len(data["obstacles"]) < count and tries < 100:
            tries += 1
            centre = rng.uniform([4.0, 1.5], [width - 4.0, height - 1.5])
            obstacle = _random_static(rng, centre, (width, height), ("circle", "star", "rectangle"))
            if not _keeps_clear(data, obstacle):
                continue
            data["obstacles"].append(obstacle)
        start = np.array(data["robot"]["start"])
        for _ in range(int(rng.integers(3, 8))):
            radius = round(float(rng.uniform(0.3, 0.7)), 2)
            while True:
                centre = rng.uniform([4.0, radius + 0.5], [width - 3.0, height - radius - 0.5])
                if np.linalg.norm(centre - start) > 3.0:
                    break
            speed = float(rng.uniform(0.2, 0.8))
            heading = float(rng.uniform(0, 2 * math.pi))
            velocity = [round(speed * math.cos(heading), 2), round(speed * math.sin(heading), 2)]
            if rng.random() < 0.6:
                data["obstacles"].append(
                    {
                        "type": "moving_disc",
                        "radius": radius,
                        "start": centre.round(2).tolist(),
                        "velocity": velocity,
                        "bounce": True,
                    }
                )
            else:  # back and forth between two points
                other = np.clip(
                    centre + rng.uniform(-6, 6, size=2),
                    [radius + 0.5] * 2,
                    [width - radius - 0.5, height - radius - 0.5],
                )
                leg = max(float(np.linalg.norm(other - centre)) / speed, 1.0)
                waypoints = [
                    [round(k * leg, 2), *((centre if k % 2 == 0 else other).round(2).tolist())]
                    for k in range(12)
                ]
                data["obstacles"].append({"type": "moving_disc", "radius": radius, "waypoints": waypoints})
        try:
            scenario = scenario_from_dict(data)
        except ScenarioError:
            continue
        if reference_path(scenario).length is not None:
            return data
    raise RuntimeError(f"no moving scene for seed {seed}, index {index}")


def run_scene(data: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
    """Simulate one scene with potential-flow; outcome as plain data (for worker processes)."""
    from apfcli.metrics import compute_metrics
    from apfcli.scenario import PlannerSpec, scenario_from_dict
    from apfcli.sim import simulate

    scenario = scenario_from_dict(data)
    clock = time.perf_counter()
    run = simulate(scenario, PlannerSpec(name="potential-flow", params=params))
    metrics = compute_metrics(run)
    label = run.collision.obstacle if run.collision is not None else ""
    return {
        "name": data["name"],
        "status": run.status,
        "ratio": metrics["path_length_ratio"],
        "static_collision": bool(label) and "moving_disc" not in label,
        "moving_collision": "moving_disc" in label,
        "min_clearance_static": metrics["min_clearance_static"],
        "seconds": time.perf_counter() - clock,
    }


def summary(results: list[dict[str, Any]]) -> dict[str, Any]:
    reached = [r for r in results if r["status"] == "reached"]
    ratios = [r["ratio"] for r in reached if r["ratio"] is not None]
    return {
        "scenes": len(results),
        "success": len(reached) / max(len(results), 1),
        "median_ratio": statistics.median(ratios) if ratios else math.nan,
        "static_collisions": sum(r["static_collision"] for r in results),
        "moving_collisions": sum(r["moving_collision"] for r in results),
        "statuses": {
            s: sum(r["status"] == s for r in results) for s in ("reached", "collision", "timeout", "stuck")
        },
        "seconds": sum(r["seconds"] for r in results),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--static", type=int, default=200, help="number of random static scenes")
    parser.add_argument("--moving", type=int, default=100, help="number of random scenes with moving discs")
    parser.add_argument("--model", default="panels,ellipses", help="obstacle models, comma-separated")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=-1, help="worker processes (joblib; -1 = all cores)")
    parser.add_argument("--failures", action="store_true", help="list the scenes that did not reach")
    args = parser.parse_args()
    from joblib import Parallel, delayed

    scenes = {
        "static": [static_scene(args.seed, i) for i in range(args.static)],
        "moving": [moving_scene(args.seed, i) for i in range(args.moving)],
    }
    print(f"potential-flow robustness, seed {args.seed}: {args.static} static + {args.moving} moving scenes")
    header = f"{'model':9s} {'family':7s} {'scenes':>6s} {'success':>8s} {'median ratio':>12s} {'static coll.':>12s} {'moving coll.':>12s}  statuses"
    print(header)
    for model in [m.strip() for m in args.model.split(",") if m.strip()]:
        for family, datas in scenes.items():
            if not datas:
                continue
            results = Parallel(n_jobs=args.jobs)(
                delayed(run_scene)(d, {"obstacle_model": model}) for d in datas
            )
            s = summary(results)
            statuses = " ".join(f"{k}={v}" for k, v in s["statuses"].items() if v)
            print(
                f"{model:9s} {family:7s} {s['scenes']:6d} {100 * s['success']:7.1f}% {s['median_ratio']:12.3f} "
                f"{s['static_collisions']:12d} {s['moving_collisions']:12d}  {statuses}  ({s['seconds']:.0f} s cpu)",
                flush=True,
            )
            if args.failures:
                for r in results:
                    if r["status"] != "reached":
                        print(f"    {r['name']}: {r['status']}")


if __name__ == "__main__":
    main()
