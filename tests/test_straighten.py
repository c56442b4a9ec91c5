"""Line-of-sight straightening: collision-free (shapely), never longer, same ends, folds on the input path."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, box
from shapely.geometry import Polygon as ShapelyPolygon

from apfcli.scenario import Scenario, load_scenario, scenario_from_dict
from apfcli.sim import simulate
from apfcli.straighten import (
    STRAIGHTENED_FILE,
    StraightenedPath,
    segments_clearance,
    straighten_path,
    straighten_run,
)
from apfcli.world import StaticGeometry, segment_segment_distance

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
MARGIN = 0.1


def obstacles_shape(scenario: Scenario):
    """Every static obstacle and the walls (the outside of the box) as one shapely geometry."""
    shapes = [Point(c.center).buffer(c.radius, quad_segs=128) for _, c in scenario.static_circles()]
    shapes += [ShapelyPolygon(points) for _, points in scenario.static_polygons()]
    shapes.append(box(-1e4, -1e4, 1e4, 1e4).difference(box(*scenario.workspace.bounds)))
    return shapely.union_all(shapes)


def check_straightened(result: StraightenedPath, path: np.ndarray, scenario: Scenario, needed: float) -> None:
    assert np.array_equal(result.points[0], path[0]) and np.array_equal(result.points[-1], path[-1])
    assert result.length <= result.input_length + 1e-9
    # Fold points are input vertices, in order.
    assert np.array_equal(result.folds, path[result.fold_indices])
    assert np.all(np.diff(result.fold_indices) > 0)
    # Cut points lie on the fold segments: the polyline has the folds' length.
    polyline_length = float(np.hypot(*np.diff(result.points, axis=0).T).sum())
    assert polyline_length == pytest.approx(result.length, abs=1e-9)
    assert LineString(result.folds).hausdorff_distance(LineString(result.points)) < 1e-9
    # Collision-free against the obstacles inflated by radius + margin (shapely, independent of apf).
    blocked = obstacles_shape(scenario)
    for a, b in zip(result.folds[:-1], result.folds[1:], strict=False):
        assert LineString([a, b]).distance(blocked) >= needed - 1e-6


@pytest.mark.parametrize(
    ("name", "planner", "shorter"),
    [
        ("papers/boot-point-straightening", "boot-point", 0.95),
        ("u-cup", "follow-wall", 0.7),  # the wall-following detour round the cup is cut
        ("room-door-away", "boot-point", 0.85),
        ("comb-dead-ends", "boot-point", 0.8),
    ],
)
def test_straightened_runs_are_clear_shorter_and_start_and_end_with_the_run(
    name: str, planner: str, shorter: float
) -> None:
    scenario = load_scenario(SCENARIOS / f"{name}.yaml")
    run = simulate(scenario, planner)
    assert run.status == "reached"
    needed = scenario.robot.radius + MARGIN
    assert run.swept_static.min() >= MARGIN  # the input keeps the margin, so every shortcut can
    result = straighten_run(run)
    check_straightened(result, run.positions, scenario, needed)
    assert result.length < shorter * result.input_length
    # Long segments are cut for tracking: at most 5 robot radii each.
    assert np.hypot(*np.diff(result.points, axis=0).T).max() <= 5 * scenario.robot.radius + 1e-9


def test_the_papers_example_becomes_three_parts_ab_bc_cg() -> None:
    scenario = load_scenario(SCENARIOS / "papers" / "boot-point-straightening.yaml")
    run = simulate(scenario, "boot-point")
    assert run.status == "reached"
    result = straighten_run(run, max_segment_length=math.inf)
    assert len(result.folds) == 4  # A, B, C, G
    assert len(result.points) == 4
    # The raw path wavers between the obstacles; the straightened one is within 2 % of the shortest path.
    from apfcli.metrics import compute_metrics

    metrics = compute_metrics(run)
    assert metrics["oscillations"] > 10
    assert result.length <= 1.02 * metrics["shortest_path_length"]


def test_where_the_input_is_closer_than_the_margin_its_own_steps_are_kept() -> None:
    """A path that grazes a disc at 0.05 (less than the margin 0.1): no chord past it, but the ends do."""
    scenario = scenario_from_dict(
        {
            "version": 1,
            "name": "graze",
            "workspace": {"bounds": [0, 0, 20, 10]},
            "robot": {"start": [1, 5], "radius": 0.2, "max_speed": 1.0},
            "targets": [[19, 5]],
            "obstacles": [{"type": "circle", "center": [10, 3.75], "radius": 1.0}],
        }
    )
    x = np.linspace(1, 19, 181)
    path = np.stack([x, np.full_like(x, 5.0)], axis=1)  # passes the disc at clearance 1.25 - 1 - 0.2 = 0.05
    result = straighten_path(path, scenario, margin=MARGIN, max_segment_length=math.inf)
    assert result.length == pytest.approx(18.0, abs=1e-9)  # still collinear, so no longer
    assert len(result.folds) > 2  # but it could not jump over the grazing stretch in one chord
    static = StaticGeometry(scenario)
    clearance = segments_clearance(result.folds[:-1], result.folds[1:], static) - scenario.robot.radius
    input_clearance = segments_clearance(path[:-1], path[1:], static).min() - scenario.robot.radius
    # Every chord keeps the margin, or is one of the input's own steps (never below the input's clearance).
    own_step = np.diff(result.fold_indices) == 1
    assert np.all((clearance >= MARGIN - 1e-9) | own_step)
    assert clearance.min() >= input_clearance - 1e-12


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_random_wandering_paths(seed: int) -> None:
    """Random walks among random discs and a triangle (rejection-sampled to stay clear by the margin)."""
    rng = np.random.default_rng(seed)
    circles = [
        {"type": "circle", "center": rng.uniform(3, 17, 2).tolist(), "radius": float(rng.uniform(0.3, 1.5))}
        for _ in range(4)
    ]
    triangle = (rng.uniform(4, 16, 2) + rng.uniform(-1.5, 1.5, (3, 2))).tolist()
    data = {
        "version": 1,
        "name": "random",
        "workspace": {"bounds": [0, 0, 20, 20]},
        "robot": {"start": [0.5, 0.5], "radius": 0.2, "max_speed": 1.0},
        "targets": [[19.5, 19.5]],
        "obstacles": [*circles, {"type": "polygon", "points": triangle}],
    }
    if not ShapelyPolygon(triangle).is_valid or ShapelyPolygon(triangle).area < 0.05:
        return
    scenario = scenario_from_dict(data)
    static = StaticGeometry(scenario)
    needed = 0.2 + MARGIN
    points = [np.array([0.5, 0.5])]
    while len(points) < 150:
        step = points[-1] + rng.normal(0.0, 0.6, 2) + 0.12  # drifts towards the far corner
        if segments_clearance(points[-1][None], step[None], static)[0] >= needed:
            points.append(step)
    path = np.array(points)
    result = straighten_path(path, scenario, margin=MARGIN, max_segment_length=1.0)
    check_straightened(result, path, scenario, needed)


def test_the_batched_segment_distance_matches_the_worlds_single_segment_primitive() -> None:
    rng = np.random.default_rng(7)
    polygon_data = {
        "version": 1,
        "name": "edges",
        "workspace": {"bounds": [-5, -5, 15, 15]},
        "robot": {"start": [-4, -4], "radius": 0.1, "max_speed": 1.0},
        "targets": [[14, 14]],
        "obstacles": [{"type": "polygon", "points": [[2, 2], [6, 2.5], [5, 6], [3, 4]]}],
    }
    static = StaticGeometry(scenario_from_dict(polygon_data))
    robot_a, robot_b = rng.uniform(-1, 11, (40, 2)), rng.uniform(-1, 11, (40, 2))
    batched = segments_clearance(robot_a, robot_b, static)
    for k in range(40):
        single = segment_segment_distance(robot_a[k], robot_b[k], static.edge_start, static.edge_end).min()
        x0, y0, x1, y1 = static.bounds
        walls = min(robot_a[k, 0] - x0, robot_b[k, 0] - x0, x1 - robot_a[k, 0], x1 - robot_b[k, 0])
        walls = min(walls, robot_a[k, 1] - y0, robot_b[k, 1] - y0, y1 - robot_a[k, 1], y1 - robot_b[k, 1])
        assert batched[k] == pytest.approx(min(single, walls), abs=1e-12)


def test_straighten_run_returns_both_lengths_and_the_csv_has_the_points(tmp_path: Path) -> None:
    from apfcli.outputs import write_polyline_csv

    scenario = load_scenario(SCENARIOS / "u-cup.yaml")
    run = simulate(scenario, "boot-point")
    result = straighten_run(run)
    write_polyline_csv(tmp_path / STRAIGHTENED_FILE, result.points)
    lines = (tmp_path / STRAIGHTENED_FILE).read_text().splitlines()
    assert lines[0] == "x,y"
    assert len(lines) == len(result.points) + 1
    first = [float(v) for v in lines[1].split(",")]
    assert first == pytest.approx(list(scenario.robot.start), abs=1e-6)
    from apfcli.metrics import path_length

    assert result.input_length == pytest.approx(path_length(run.positions), rel=1e-12)
    assert result.length < result.input_length


def test_the_straightened_path_still_visits_every_target_in_order() -> None:
    # In an open field the line of sight from the start to the goal is clear; a shortcut there would skip
    # the sub-target the robot went round by.
    from conftest import make_scenario

    from apfcli.sim import simulate

    scenario = make_scenario(targets=[[10, 7.5], [17, 5]], planner={"name": "classic"})
    run = simulate(scenario, "classic")
    assert run.reached
    result = straighten_run(run, max_segment_length=math.inf)
    distances = [np.hypot(*(result.points - np.array(t.position)).T) for t in scenario.targets]
    # the polyline's own points come within each target's tolerance, the first before the second
    first = int(np.flatnonzero(distances[0] <= scenario.target_tolerance(0) + 1e-9)[0])
    second = int(np.flatnonzero(distances[1] <= scenario.target_tolerance(1) + 1e-9)[0])
    assert first < second
    assert result.length <= result.input_length + 1e-9
