"""The reference shortest path that scales: the same edges, and so the same length, as testing every pair of
nodes (the implementation it replaced, kept below as the oracle), on random small scenes and on every
bundled scenario; and a 1 000-circle scene, which testing every pair could not hold in memory."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import make_scenario, star_polygon

from apfcli import metrics
from apfcli.generate import KINDS, generate, stress
from apfcli.scenario import Scenario, ScenarioError, load_scenario, scenario_from_dict

SCENARIOS = sorted((Path(__file__).parent.parent / "scenarios").glob("**/*.yaml"))


# ---------------------------------------------------------------------------------------------------------
# The oracle: the reference path as it was computed before, every pair of nodes at once (copied unchanged
# but for the names; it shares only `_reflex_corners`, which did not change).


def dense_free_space(scenario: Scenario):
    import shapely
    from shapely.geometry import Point, box
    from shapely.geometry import Polygon as ShapelyPolygon

    radius = scenario.robot.radius
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    inner = box(xmin + radius, ymin + radius, xmax - radius, ymax - radius)
    inflated = [
        Point(circle.center).buffer(circle.radius + radius, quad_segs=8)
        for _, circle in scenario.static_circles()
    ]
    inflated += [
        ShapelyPolygon(points).buffer(radius, quad_segs=8) for _, points in scenario.static_polygons()
    ]
    if not inflated:
        return inner
    return inner.difference(shapely.union_all(inflated))


def dense_tangent_at(nodes, neighbours, at, to, n_fixed):
    result = np.ones(len(at), dtype=bool)
    corner = at >= n_fixed
    if not corner.any():
        return result
    k = at[corner] - n_fixed
    direction = nodes[to[corner]] - nodes[at[corner]]
    cross = metrics._cross2
    side_prev = cross(direction, neighbours[k, 0] - nodes[at[corner]])
    side_next = cross(direction, neighbours[k, 1] - nodes[at[corner]])
    result[corner] = side_prev * side_next >= -1e-12
    return result


def dense_graph(scenario: Scenario):
    """(nodes, n_fixed, i, j, slack) of the old implementation, or None when a target is out of reach."""
    import shapely
    from shapely.geometry import Point
    from shapely.ops import nearest_points

    free = dense_free_space(scenario)
    waypoints = [np.array(scenario.robot.start, dtype=float)]
    slack = []
    for index, target in enumerate(scenario.targets):
        point = Point(target.position)
        tolerance = scenario.target_tolerance(index)
        if free.covers(point):
            waypoints.append(np.array(target.position, dtype=float))
            slack.append(tolerance)
            continue
        _, nearest = nearest_points(point, free)
        if point.distance(nearest) > tolerance:
            return None
        waypoints.append(np.array([nearest.x, nearest.y]))
        slack.append(tolerance - point.distance(nearest))

    corners, neighbours = metrics._reflex_corners(free)
    nodes = np.concatenate([np.array(waypoints), corners]) if len(corners) else np.array(waypoints)
    n_fixed = len(waypoints)
    i, j = np.triu_indices(len(nodes), k=1)
    keep = dense_tangent_at(nodes, neighbours, i, j, n_fixed) & dense_tangent_at(
        nodes, neighbours, j, i, n_fixed
    )
    i, j = i[keep], j[keep]
    lines = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
    region = free.buffer(1e-7)
    shapely.prepare(region)
    visible = shapely.covers(region, lines)
    return nodes, n_fixed, i[visible], j[visible], slack


def dense_reference_path(scenario: Scenario) -> metrics.ReferencePath:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    graph_parts = dense_graph(scenario)
    if graph_parts is None:
        return metrics.ReferencePath(None, np.empty((0, 2)))
    nodes, n_fixed, i, j, slack = graph_parts
    lengths = np.linalg.norm(nodes[i] - nodes[j], axis=1)
    graph = coo_matrix((lengths, (i, j)), shape=(len(nodes), len(nodes))).tocsr()
    distances, predecessors = dijkstra(
        graph, directed=False, indices=np.arange(n_fixed - 1), return_predecessors=True
    )
    total = 0.0
    polyline = [nodes[0]]
    for leg in range(n_fixed - 1):
        length = distances[leg, leg + 1]
        if not np.isfinite(length):
            return metrics.ReferencePath(None, np.empty((0, 2)))
        total += float(length)
        chain = [leg + 1]
        while chain[-1] != leg:
            chain.append(int(predecessors[leg, chain[-1]]))
        polyline.extend(nodes[k] for k in reversed(chain[:-1]))
    bound = max(total - 2.0 * sum(slack[:-1]) - slack[-1], 0.0)
    return metrics.ReferencePath(bound, np.array(polyline), total)


# ---------------------------------------------------------------------------------------------------------
# Random small scenes


def random_scene(seed: int) -> Scenario:
    """Circles, star polygons and rotated rectangles on a 20 x 10 m field, one to three targets, some of
    them next to (or within the robot radius of) an obstacle, a robot radius from 0.1 to 0.5 m."""
    rng = np.random.default_rng([9, seed])
    radius = float(rng.uniform(0.1, 0.5))
    obstacles: list[dict] = []
    for _ in range(int(rng.integers(3, 14))):
        centre = rng.uniform([3.0, 0.5], [17.0, 9.5])
        kind = rng.random()
        if kind < 0.5:
            obstacles.append(
                {"type": "circle", "center": centre.tolist(), "radius": float(rng.uniform(0.2, 1.5))}
            )
        elif kind < 0.8:
            count = int(rng.integers(4, 9))
            points = star_polygon(
                tuple(centre), list(rng.uniform(0.4, 1.6, count)), list(rng.uniform(0.0, 0.8, count))
            )
            obstacles.append({"type": "polygon", "points": points})
        else:
            obstacles.append(
                {
                    "type": "rectangle",
                    "center": centre.tolist(),
                    "size": rng.uniform([0.3, 0.3], [4.0, 2.0]).tolist(),
                    "angle": float(rng.uniform(0, 180)),
                }
            )
    circles = [obstacle for obstacle in obstacles if obstacle["type"] == "circle"]
    targets: list = []
    for _ in range(int(rng.integers(1, 4))):
        if circles and rng.random() < 0.5:
            # Just outside a circle, often within the robot radius of it.
            circle = circles[int(rng.integers(len(circles)))]
            angle = rng.uniform(0, 2 * math.pi)
            distance = circle["radius"] + float(rng.uniform(0.02, 2 * radius))
            where = np.array(circle["center"]) + distance * np.array([math.cos(angle), math.sin(angle)])
            targets.append({"position": where.clip([0.6, 0.6], [19.4, 9.4]).tolist(), "tolerance": 0.3})
        else:
            targets.append(rng.uniform([12.0, 0.6], [19.4, 9.4]).tolist())
    robot = {"start": [1.0, float(rng.uniform(1.0, 9.0))], "radius": radius}
    # Obstacles over the start or a target make the file invalid: keep only those that do not.
    kept = []
    for obstacle in obstacles:
        try:
            make_scenario(robot=robot, targets=targets, obstacles=[obstacle])
        except ScenarioError:
            continue
        kept.append(obstacle)
    return make_scenario(robot=robot, targets=targets, obstacles=kept)


def test_random_scenes_are_varied() -> None:
    """The random scenes cover what they should: circles and polygons, several targets, unreachable ones."""
    scenes = [random_scene(seed) for seed in range(60)]
    kinds = {type(o).__name__ for scene in scenes for o in scene.obstacles}
    assert {"Circle", "Polygon", "Rectangle"} <= kinds
    assert sum(len(scene.targets) > 1 for scene in scenes) >= 20
    # Targets within the robot radius of an obstacle (the reference uses the nearest free point there).
    from shapely.geometry import Point

    near = sum(
        not dense_free_space(scene).covers(Point(target.position))
        for scene in scenes
        for target in scene.targets
    )
    assert near >= 5


@pytest.mark.parametrize("seed", range(60))
def test_pruned_edges_and_length_equal_every_pair(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    scenario = random_scene(seed)
    expected = dense_reference_path(scenario)
    for every_pair_up_to in (metrics._EVERY_PAIR_UP_TO, 0):  # as shipped, and pruning even these few nodes
        monkeypatch.setattr(metrics, "_EVERY_PAIR_UP_TO", every_pair_up_to)
        got = metrics._compute_reference_path(scenario)
        if expected.length is None:
            assert got.length is None and len(got.points) == 0
            continue
        assert got.length == pytest.approx(expected.length, abs=1e-9)
        assert got.through_points_length == pytest.approx(expected.through_points_length, abs=1e-9)
        np.testing.assert_allclose(got.points, expected.points, atol=1e-9)

    # The graphs themselves are the same, edge for edge.
    parts = dense_graph(scenario)
    if parts is None:
        return
    nodes, n_fixed, i, j, _ = parts
    free = metrics.free_space(scenario)
    corners, neighbours = metrics._reflex_corners(free)
    np.testing.assert_array_equal(nodes[n_fixed:], corners)
    monkeypatch.setattr(metrics, "_EVERY_PAIR_UP_TO", 0)
    got_i, got_j = metrics._visibility_edges(
        free, nodes, neighbours, n_fixed, metrics._obstacle_cores(scenario)
    )
    order = np.lexsort((j, i))
    np.testing.assert_array_equal(got_i, i[order])
    np.testing.assert_array_equal(got_j, j[order])


def test_free_space_is_the_same_geometry() -> None:
    """The circles are buffered in one call now: the same polygons, hence the same free space."""
    for seed in range(10):
        scenario = random_scene(seed)
        assert metrics.free_space(scenario).equals_exact(dense_free_space(scenario), tolerance=0.0)


# ---------------------------------------------------------------------------------------------------------
# Bundled scenarios


@pytest.mark.parametrize("path", SCENARIOS, ids=[str(p.relative_to(p.parents[1])) for p in SCENARIOS])
def test_bundled_scenarios_keep_their_shortest_path_length(path: Path) -> None:
    scenario = load_scenario(path)
    expected = dense_reference_path(scenario)
    got = metrics._compute_reference_path(scenario)
    # Exactly: metrics.json must stay byte-identical.
    assert got.length == expected.length
    assert got.through_points_length == expected.through_points_length
    np.testing.assert_array_equal(got.points, expected.points)


# ---------------------------------------------------------------------------------------------------------
# Large scenes


def stress_scene(circles: int, seed: int = 0) -> Scenario:
    return scenario_from_dict(stress(np.random.default_rng([seed, 0, 0]), f"stress-{circles}", circles))


def test_a_thousand_circles_complete_with_a_plausible_length() -> None:
    scenario = stress_scene(1000)
    reference = metrics._compute_reference_path(scenario)
    start, goal = np.array(scenario.robot.start), np.array(scenario.targets[0].position)
    straight = float(np.linalg.norm(goal - start))
    assert reference.length is not None
    # Longer than the straight line (minus the goal's tolerance), and a forest at 0.1 circles per m² does
    # not force a detour of more than a few per cent.
    assert straight - 0.2 <= reference.length <= 1.1 * straight
    lengths = np.hypot(*np.diff(reference.points, axis=0).T)
    assert lengths.sum() == pytest.approx(reference.through_points_length, abs=1e-9)
    # Every leg of the polyline is in the free space (within the visibility test's tolerance).
    import shapely

    region = metrics.free_space(scenario).buffer(1e-7)
    legs = shapely.linestrings(np.stack([reference.points[:-1], reference.points[1:]], axis=1))
    assert shapely.covers(region, legs).all()


def test_pruning_matches_every_pair_on_a_forest_of_150_circles(monkeypatch: pytest.MonkeyPatch) -> None:
    """A scene large enough for the cones' blocking distances to matter, still small enough for the oracle."""
    scenario = stress_scene(150, seed=3)
    expected = dense_reference_path(scenario)
    monkeypatch.setattr(metrics, "_EVERY_PAIR_UP_TO", 0)
    got = metrics._compute_reference_path(scenario)
    assert got.length == expected.length
    np.testing.assert_array_equal(got.points, expected.points)


# ---------------------------------------------------------------------------------------------------------
# The stress generator


def test_stress_kind_is_listed_and_sized() -> None:
    assert "stress" in KINDS
    data = stress(np.random.default_rng(0), "s", circles=400)
    scenario = scenario_from_dict(data)  # valid
    circles = scenario.static_circles()
    assert len(circles) == 400
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    assert (xmax - xmin) * (ymax - ymin) == pytest.approx(400 / 0.1, rel=0.01)  # 0.1 circles per m²
    radii = np.array([c.radius for _, c in circles])
    assert radii.min() >= 0.3 and radii.max() <= 1.0
    # The route goes across: start near the left wall, goal near the right one.
    assert scenario.robot.start[0] < 0.05 * xmax and scenario.targets[0].position[0] > 0.95 * xmax
    assert metrics.reference_path(scenario).length is not None


def test_stress_generation_is_reproducible_and_sized(monkeypatch: pytest.MonkeyPatch) -> None:
    import apfcli.generate as generate_module

    monkeypatch.setattr(generate_module, "STRESS_CIRCLES", 200)  # the default size, 1 000, takes longer
    first, again = generate("stress", 5, 2), generate("stress", 5, 2)
    assert first == again
    assert len(first[0]["obstacles"]) == 200
    assert first[0]["obstacles"] != first[1]["obstacles"]
    [sized] = generate("stress", 5, 1, circles=300)
    assert len(sized["obstacles"]) == 300
    assert sized["workspace"]["bounds"][2] == pytest.approx(math.sqrt(300 / 0.1), abs=0.05)
    with pytest.raises(ValueError, match="stress kind only"):
        generate("forest", 5, 1, circles=300)
