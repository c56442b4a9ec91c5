"""Random scenario families for statistics: valid by construction and solvable (checked with the shortest
reference path), reproducible from a seed.

Kinds:
  forest    circles scattered between a start on the left and a goal on the right, one sub-target
  polygons  random star-shaped (often non-convex) polygons and rotated rectangles
  traffic   discs bouncing across the robot's way, plus a few fixed circles out of their lanes
  maze      a perfect maze (randomised depth-first search) of thin walls, start and goal in far corners
  stress    a large world: 1 000 circles on a 100 m square, a route across; ``generate(..., circles=N)``
            keeps the density on a larger square (9 000 circles: 300 m)
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from apfcli.scenario import ScenarioError, scenario_from_dict

KINDS = ("forest", "polygons", "traffic", "maze", "stress")
_MAX_ATTEMPTS = 50


def _base(
    name: str, bounds: list[float], start: list[float], targets: list, description: str
) -> dict[str, Any]:
    return {
        "version": 1,
        "name": name,
        "description": description,
        "workspace": {"bounds": bounds},
        "robot": {"start": start, "radius": 0.2, "max_speed": 1.0},
        "targets": targets,
        "obstacles": [],
        "sim": {"dt": 0.05, "max_time": 150},
        "expect": {"all": {"collision_free": True}},
    }


def _clear_of(point: np.ndarray, keep_out: list[np.ndarray], distance: float) -> bool:
    return all(np.linalg.norm(point - other) >= distance for other in keep_out)


def forest(rng: np.random.Generator, name: str) -> dict[str, Any]:
    width, height = 24.0, 14.0
    start, goal = (
        np.array([1.5, rng.uniform(2, height - 2)]),
        np.array([width - 1.5, rng.uniform(2, height - 2)]),
    )
    middle = np.array([width / 2, rng.uniform(2, height - 2)])
    data = _base(
        name,
        [0, 0, width, height],
        start.round(2).tolist(),
        [middle.round(2).tolist(), goal.round(2).tolist()],
        "A forest of circles with one sub-target (generated).",
    )
    keep_out = [start, goal, middle]
    count = int(rng.integers(10, 22))
    while len(data["obstacles"]) < count:
        centre = rng.uniform([3, 0.5], [width - 3, height - 0.5])
        radius = float(rng.uniform(0.3, 1.1))
        if _clear_of(centre, keep_out, radius + 0.8):
            data["obstacles"].append(
                {"type": "circle", "center": centre.round(2).tolist(), "radius": round(radius, 2)}
            )
    return data


def polygons(rng: np.random.Generator, name: str) -> dict[str, Any]:
    width, height = 24.0, 14.0
    start, goal = (
        np.array([1.5, rng.uniform(2, height - 2)]),
        np.array([width - 1.5, rng.uniform(2, height - 2)]),
    )
    data = _base(
        name,
        [0, 0, width, height],
        start.round(2).tolist(),
        [goal.round(2).tolist()],
        "Random star-shaped polygons and rotated rectangles (generated).",
    )
    count = int(rng.integers(6, 13))
    while len(data["obstacles"]) < count:
        centre = rng.uniform([3.5, 1.0], [width - 3.5, height - 1.0])
        size = float(rng.uniform(0.6, 1.8))
        if not _clear_of(centre, [start, goal], size + 1.0):
            continue
        if rng.random() < 0.35:
            data["obstacles"].append(
                {
                    "type": "rectangle",
                    "center": centre.round(2).tolist(),
                    "size": [round(size * 1.6, 2), round(size * 0.5, 2)],
                    "angle": round(float(rng.uniform(0, 180)), 1),
                }
            )
            continue
        k = int(rng.integers(4, 9))
        # Ordered angles with gaps below π about the centre: a simple (star-shaped) polygon.
        angles = (np.arange(k) + rng.uniform(0.0, 0.5, size=k)) * (2 * math.pi / k)
        radii = size * rng.uniform(0.45, 1.0, size=k)
        points = centre + np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
        data["obstacles"].append({"type": "polygon", "points": points.round(2).tolist()})
    return data


def traffic(rng: np.random.Generator, name: str) -> dict[str, Any]:
    width, height = 24.0, 14.0
    start, goal = (
        np.array([1.5, height / 2 + rng.uniform(-3, 3)]),
        np.array([width - 1.5, height / 2 + rng.uniform(-3, 3)]),
    )
    data = _base(
        name,
        [0, 0, width, height],
        start.round(2).tolist(),
        [goal.round(2).tolist()],
        "Discs bouncing across the robot's way (generated).",
    )
    lanes = np.linspace(5.0, width - 5.0, int(rng.integers(3, 6)))
    for x in lanes:  # vertical lanes the robot must cross
        radius = float(rng.uniform(0.35, 0.7))
        y = float(rng.uniform(radius + 0.5, height - radius - 0.5))
        speed = float(rng.uniform(0.3, 0.8)) * (1 if rng.random() < 0.5 else -1)
        data["obstacles"].append(
            {
                "type": "moving_disc",
                "radius": round(radius, 2),
                "start": [round(float(x), 2), round(y, 2)],
                "velocity": [0.0, round(speed, 2)],
                "bounce": True,
            }
        )
    for _ in range(int(rng.integers(0, 3))):  # fixed circles between the lanes, out of the discs' way
        gap = int(rng.integers(0, len(lanes) - 1))
        x = float((lanes[gap] + lanes[gap + 1]) / 2)
        centre = np.array([x, float(rng.uniform(2, height - 2))])
        if _clear_of(centre, [start, goal], 2.0):
            data["obstacles"].append({"type": "circle", "center": centre.round(2).tolist(), "radius": 0.6})
    # A disc faster than the robot can corner any reactive planner: traffic measures rates, it promises nothing.
    data.pop("expect")
    return data


def maze(rng: np.random.Generator, name: str) -> dict[str, Any]:
    columns, rows, cell, wall = int(rng.integers(3, 6)), int(rng.integers(2, 4)), 4.0, 0.3
    width, height = columns * cell, rows * cell
    start = [cell / 2, cell / 2]
    goal = [width - cell / 2, height - cell / 2]
    data = _base(name, [0, 0, width, height], start, [goal], "A perfect maze of thin walls (generated).")
    # Randomised depth-first search carves passages; every wall not carved stays.
    visited = np.zeros((columns, rows), dtype=bool)
    open_walls: set[tuple[int, int, int, int]] = set()
    stack = [(0, 0)]
    visited[0, 0] = True
    while stack:
        cx, cy = stack[-1]
        neighbours = [
            (cx + dx, cy + dy)
            for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= cx + dx < columns and 0 <= cy + dy < rows and not visited[cx + dx, cy + dy]
        ]
        if not neighbours:
            stack.pop()
            continue
        nx, ny = neighbours[int(rng.integers(len(neighbours)))]
        open_walls.add((min(cx, nx), min(cy, ny), max(cx, nx), max(cy, ny)))
        visited[nx, ny] = True
        stack.append((nx, ny))
    for cx in range(columns):
        for cy in range(rows):
            if (
                cx + 1 < columns and (cx, cy, cx + 1, cy) not in open_walls
            ):  # wall between (cx,cy) and (cx+1,cy)
                data["obstacles"].append(
                    {
                        "type": "rectangle",
                        "center": [(cx + 1) * cell, (cy + 0.5) * cell],
                        "size": [wall, cell + wall],
                    }
                )
            if cy + 1 < rows and (cx, cy, cx, cy + 1) not in open_walls:
                data["obstacles"].append(
                    {
                        "type": "rectangle",
                        "center": [(cx + 0.5) * cell, (cy + 1) * cell],
                        "size": [cell + wall, wall],
                    }
                )
    data["sim"]["max_time"] = 300
    return data


# The stress kind's default size, and its density: 1 000 circles per 100 m x 100 m.
STRESS_CIRCLES = 1000
_STRESS_DENSITY = 1000 / 100.0**2  # circles per m²


def stress(rng: np.random.Generator, name: str, circles: int | None = None) -> dict[str, Any]:
    """``circles`` (default STRESS_CIRCLES) circles, radii 0.3 to 1 m, overlaps allowed, scattered uniformly
    on a square sized for 0.1 circles per m²; the start near the middle of the left wall, the goal near the
    right one."""
    circles = STRESS_CIRCLES if circles is None else circles
    side = round(math.sqrt(circles / _STRESS_DENSITY), 1)
    start = np.array([2.0, side / 2 + rng.uniform(-0.25, 0.25) * side])
    goal = np.array([side - 2.0, side / 2 + rng.uniform(-0.25, 0.25) * side])
    data = _base(
        name,
        [0, 0, side, side],
        start.round(2).tolist(),
        [goal.round(2).tolist()],
        f"A large world: {circles} circles on a {side:g} m square (generated).",
    )
    # Drawn in bulk (a Python loop per circle would dominate at 9 000); circles too close to the start or the
    # goal are dropped and drawn again.
    centres = np.empty((0, 2))
    radii = np.empty(0)
    while len(centres) < circles:
        more = circles - len(centres)
        new_centres = rng.uniform(0.5, side - 0.5, size=(more, 2))
        new_radii = rng.uniform(0.3, 1.0, size=more)
        clear = np.ones(more, dtype=bool)
        for point in (start, goal):
            clear &= np.linalg.norm(new_centres - point, axis=1) >= new_radii + 0.8
        centres = np.concatenate([centres, new_centres[clear]])
        radii = np.concatenate([radii, new_radii[clear]])
    data["obstacles"] = [
        {"type": "circle", "center": centre, "radius": radius}
        for centre, radius in zip(centres.round(2).tolist(), radii.round(2).tolist(), strict=True)
    ]
    # Time to drive the route at the robot's 1 m/s twice over, whatever the detours.
    data["sim"]["max_time"] = float(math.ceil(2.5 * side))
    return data


GENERATORS: dict[str, Callable[[np.random.Generator, str], dict[str, Any]]] = {
    "forest": forest,
    "polygons": polygons,
    "traffic": traffic,
    "maze": maze,
    "stress": stress,
}


def generate(kind: str, seed: int, count: int, circles: int | None = None) -> list[dict[str, Any]]:
    """``count`` valid, solvable scenarios of ``kind``; the same seed gives the same scenarios. ``circles``
    sizes the stress kind (default STRESS_CIRCLES)."""
    from apfcli.metrics import reference_path

    if kind not in GENERATORS:
        raise ValueError(f"unknown kind {kind!r}; kinds: {', '.join(KINDS)}")
    if circles is not None and kind != "stress":
        raise ValueError(f"circles sizes the stress kind only, not {kind!r}")
    if circles is not None and circles < 1:
        raise ValueError("circles must be at least 1")
    make = GENERATORS[kind] if circles is None else functools.partial(stress, circles=circles)
    out = []
    for index in range(count):
        name = f"{kind}-s{seed}-{index:03d}"
        for attempt in range(_MAX_ATTEMPTS):
            rng = np.random.default_rng([seed, index, attempt])
            data = make(rng, name)
            try:
                scenario = scenario_from_dict(data)
            except ScenarioError:
                continue  # e.g. a disc touching the start at t = 0: draw again
            if reference_path(scenario).length is not None:
                out.append(data)
                break
        else:  # pragma: no cover - generators are tuned to succeed quickly
            raise RuntimeError(
                f"could not generate a solvable {kind} scenario for seed {seed}, index {index}"
            )
    return out


def to_yaml(data: dict[str, Any]) -> str:
    import yaml

    header = "# yaml-language-server: $schema=../scenario.schema.json\n# Generated by `apf generate`.\n"
    return header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110)


def write_scenarios(scenarios: list[dict[str, Any]], folder: Path) -> list[Path]:
    from apfcli.outputs import write_text

    paths = []
    for data in scenarios:
        path = folder / f"{data['name']}.yaml"
        write_text(path, to_yaml(data))
        paths.append(path)
    return paths
