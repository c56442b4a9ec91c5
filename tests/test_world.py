"""World geometry: signed distances against shapely, swept steps, moving discs and their closest approach."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from conftest import make_scenario, star_polygon
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, box
from shapely.geometry import Polygon as ShapelyPolygon

from apfcli.world import WALL_NAMES, World

BOUNDS = [-10.0, -10.0, 10.0, 10.0]
GEOMETRY_SETTINGS = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much]
)


def world_of(obstacles: list[dict], radius: float = 0.2, bounds: list[float] | None = None) -> World:
    """A World over ``obstacles``; start and target sit in the corners, away from every generated shape."""
    bounds = bounds or BOUNDS
    xmin, ymin, xmax, ymax = bounds
    return World(
        make_scenario(
            workspace={"bounds": bounds},
            robot={"start": [xmin + 0.5, ymin + 0.5], "radius": radius},
            targets=[[xmax - 0.5, ymax - 0.5]],
            obstacles=obstacles,
        )
    )


# ---------------------------------------------------------------------------------------------------------
# Strategies

centre_coordinate = st.floats(-2.0, 2.0, allow_nan=False)


@st.composite
def centred_star_polygons(draw: st.DrawFn) -> tuple[list[list[float]], np.ndarray]:
    """A random star-shaped polygon (non-convex unless the radii happen to agree) and its centre."""
    n = draw(st.integers(4, 12))
    center = (draw(centre_coordinate), draw(centre_coordinate))
    radii = draw(st.lists(st.floats(0.2, 2.0), min_size=n, max_size=n))
    jitter = draw(st.lists(st.floats(0.0, 0.8), min_size=n, max_size=n))
    return star_polygon(center, radii, jitter), np.array(center)


def star_polygons() -> st.SearchStrategy[list[list[float]]]:
    return centred_star_polygons().map(lambda generated: generated[0])


circles = st.lists(
    st.tuples(centre_coordinate, centre_coordinate, st.floats(0.05, 2.0)), min_size=1, max_size=4
)
query_points = st.lists(st.tuples(st.floats(-6.0, 6.0), st.floats(-6.0, 6.0)), min_size=1, max_size=30).map(
    lambda pts: np.array(pts, dtype=float)
)


def circle_dicts(specs: list[tuple[float, float, float]]) -> list[dict]:
    return [{"type": "circle", "center": [x, y], "radius": r} for x, y, r in specs]


def shapely_signed_distance(polygon: ShapelyPolygon, point: Point) -> float:
    """Distance to the polygon outside, minus the distance to its boundary inside."""
    if polygon.contains(point):
        return -polygon.exterior.distance(point)
    return polygon.distance(point)


def wall_distances(points: np.ndarray, bounds: list[float]) -> np.ndarray:
    xmin, ymin, xmax, ymax = bounds
    x, y = points[:, 0], points[:, 1]
    return np.stack([x - xmin, xmax - x, y - ymin, ymax - y], axis=1)


# ---------------------------------------------------------------------------------------------------------
# Signed distances and clearance


@GEOMETRY_SETTINGS
@given(specs=circles, points=query_points)
def test_circle_distance_is_shapely_centre_distance_minus_radius(specs, points) -> None:
    world = world_of(circle_dicts(specs), radius=0.3)
    distance, _ = world.distances(points, 0.0)
    expected = np.array(
        [[Point(x, y).distance(Point(p)) - r for x, y, r in specs] for p in points]
    )  # (N, circles)
    np.testing.assert_allclose(distance[:, : len(specs)], expected, rtol=0, atol=1e-9)
    # Clearance: the nearest surface (walls included) minus the robot radius; negative inside a circle.
    nearest = np.minimum(expected.min(axis=1), wall_distances(points, BOUNDS).min(axis=1))
    np.testing.assert_allclose(world.clearance(points, 0.0), nearest - 0.3, rtol=0, atol=1e-9)


@GEOMETRY_SETTINGS
@given(vertices=star_polygons(), points=query_points)
def test_polygon_signed_distance_matches_shapely(vertices, points) -> None:
    polygon = ShapelyPolygon(vertices)
    assume(polygon.is_valid and polygon.area > 1e-3)
    world = world_of([{"type": "polygon", "points": vertices}], radius=0.25)
    distance, _ = world.distances(points, 0.0)
    expected = np.array([shapely_signed_distance(polygon, Point(p)) for p in points])
    np.testing.assert_allclose(distance[:, 0], expected, rtol=0, atol=1e-9)
    nearest = np.minimum(expected, wall_distances(points, BOUNDS).min(axis=1))
    np.testing.assert_allclose(world.clearance(points, 0.0), nearest - 0.25, rtol=0, atol=1e-9)


@GEOMETRY_SETTINGS
@given(
    generated=centred_star_polygons(),
    edge_fraction=st.floats(0.0, 1.0),
    depth=st.floats(0.05, 0.95),
    data=st.data(),
)
def test_inside_a_polygon_the_signed_distance_is_negative(generated, edge_fraction, depth, data) -> None:
    vertices, centre = generated
    polygon = ShapelyPolygon(vertices)
    assume(polygon.is_valid)
    # The polygon is star-shaped about its generating centre, so every point strictly between that centre
    # and a boundary point is inside.
    k = data.draw(st.integers(0, len(vertices) - 1))
    a, b = np.array(vertices[k]), np.array(vertices[(k + 1) % len(vertices)])
    inside = centre + depth * (a + edge_fraction * (b - a) - centre)
    depth_inside = polygon.exterior.distance(Point(inside))
    assume(depth_inside > 1e-6)
    world = world_of([{"type": "polygon", "points": vertices}])
    distance, _ = world.distances(inside[None], 0.0)
    assert distance[0, 0] < 0
    assert distance[0, 0] == pytest.approx(-depth_inside, abs=1e-9)
    # And the robot there is in collision, deeper than its own radius.
    assert world.clearance(inside[None], 0.0)[0] == pytest.approx(
        -depth_inside - world.robot_radius, abs=1e-9
    )
    # Inside too, the gradient is that of the signed distance: towards the nearest way out.
    assume(depth_inside > 1e-3)
    _check_gradient(world, inside, column=0)


def test_mixed_obstacles_columns_labels_and_clearance() -> None:
    """Columns are circles, then polygons (rectangles included), then the walls, each labelled by its index."""
    obstacles = [
        {"type": "polygon", "points": [[2, 2], [4, 2], [4, 4], [3, 3], [2, 4]]},  # non-convex
        {"type": "circle", "center": [-3.0, 0.0], "radius": 1.0},
        {"type": "rectangle", "center": [0.0, -4.0], "size": [2.0, 1.0], "angle": 30.0},
        {"type": "circle", "center": [5.0, -5.0], "radius": 0.5},
    ]
    world = world_of(obstacles, radius=0.3)
    labels = [world.column_label(k) for k in range(world.n_static)]
    assert labels == [
        "obstacles[1] (circle)",
        "obstacles[3] (circle)",
        "obstacles[0] (polygon)",
        "obstacles[2] (rectangle)",
        *WALL_NAMES,
    ]
    # The rotated rectangle as shapely sees it, built here from its definition: centre (0, -4), half-sizes
    # (1, 0.5), turned 30° counter-clockwise.
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    rectangle = ShapelyPolygon(
        [
            (0.0 + dx * c - dy * s, -4.0 + dx * s + dy * c)
            for dx, dy in [(-1, -0.5), (1, -0.5), (1, 0.5), (-1, 0.5)]
        ]
    )
    polygon = ShapelyPolygon(obstacles[0]["points"])
    rng = np.random.default_rng(7)
    points = rng.uniform(-9.5, 9.5, size=(400, 2))
    distance, _ = world.distances(points, 0.0)
    expected = np.column_stack(
        [
            [Point(-3, 0).distance(Point(p)) - 1.0 for p in points],
            [Point(5, -5).distance(Point(p)) - 0.5 for p in points],
            [shapely_signed_distance(polygon, Point(p)) for p in points],
            [shapely_signed_distance(rectangle, Point(p)) for p in points],
            wall_distances(points, BOUNDS),
        ]
    )
    np.testing.assert_allclose(distance, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(world.clearance(points, 0.0), expected.min(axis=1) - 0.3, rtol=0, atol=1e-9)


@GEOMETRY_SETTINGS
@given(
    bounds=st.tuples(st.floats(-50, 0), st.floats(-50, 0), st.floats(2, 50), st.floats(2, 50)).map(list),
    fractions=st.lists(st.tuples(st.floats(0.01, 0.99), st.floats(0.01, 0.99)), min_size=1, max_size=10),
)
def test_wall_distances_and_normals(bounds, fractions) -> None:
    xmin, ymin, xmax, ymax = bounds
    points = np.array([[xmin + fx * (xmax - xmin), ymin + fy * (ymax - ymin)] for fx, fy in fractions])
    world = World(
        make_scenario(
            workspace={"bounds": bounds},
            robot={"start": [0.5 * (xmin + xmax), 0.5 * (ymin + ymax)], "radius": 0.1},
            targets=[[0.5 * (xmin + xmax) + 0.5, 0.5 * (ymin + ymax)]],
        )
    )
    distance, gradient = world.distances(points, 0.0)
    assert distance.shape == (len(points), 4)
    np.testing.assert_allclose(
        distance,
        np.column_stack([points[:, 0] - xmin, xmax - points[:, 0], points[:, 1] - ymin, ymax - points[:, 1]]),
        rtol=0,
        atol=1e-9,
    )
    # Each wall's gradient is its inward normal: moving that way increases the distance to it.
    normals = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    np.testing.assert_array_equal(gradient, np.broadcast_to(normals, gradient.shape))
    np.testing.assert_allclose(world.clearance(points, 0.0), distance.min(axis=1) - 0.1, rtol=0, atol=1e-9)


def _one_sided_differences(f: Callable[[np.ndarray], float], p: np.ndarray, h: float):
    """Forward and backward differences along x and y, and the central-difference gradient."""
    forward, backward, central = [], [], []
    f0 = f(p)
    for axis in range(2):
        step = np.zeros(2)
        step[axis] = h
        fp, fm = f(p + step), f(p - step)
        forward.append((fp - f0) / h)
        backward.append((f0 - fm) / h)
        central.append((fp - fm) / (2 * h))
    return np.array(forward), np.array(backward), np.array(central)


def _check_gradient(world: World, p: np.ndarray, column: int, h: float = 1e-6) -> bool:
    """Compare the gradient of one distance column with central differences; False if p is on a kink."""
    distance, gradient = world.distances(p[None], 0.0)

    def signed(q: np.ndarray) -> float:
        return float(world.distances(q[None], 0.0)[0][0, column])

    forward, backward, central = _one_sided_differences(signed, p, h)
    # Within h of a medial axis (a kink of the distance) the one-sided slopes disagree: nothing to compare.
    if np.abs(forward - backward).max() > 1e-3:
        return False
    g = gradient[0, column]
    assert np.linalg.norm(g) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(g, central, rtol=0, atol=1e-5)
    # Stepping along the gradient moves away from the obstacle: the signed distance grows by the step.
    assert signed(p + 1e-4 * g) - distance[0, column] == pytest.approx(1e-4, rel=1e-3)
    return True


@GEOMETRY_SETTINGS
@given(
    vertices=star_polygons(),
    specs=circles,
    point=st.tuples(st.floats(-6.0, 6.0), st.floats(-6.0, 6.0)),
)
def test_distance_gradient_is_the_finite_difference_gradient_and_points_away(vertices, specs, point) -> None:
    assume(ShapelyPolygon(vertices).is_valid)
    world = world_of([{"type": "polygon", "points": vertices}, *circle_dicts(specs)])
    p = np.array(point)
    distance, _ = world.distances(p[None], 0.0)
    # Away from the surfaces, where a finite difference would straddle one.
    assume(np.abs(distance[0, : world.n_static]).min() > 1e-3)
    checked = [_check_gradient(world, p, column) for column in range(world.n_static)]
    assert any(checked)  # the walls, at least, are smooth here


# ---------------------------------------------------------------------------------------------------------
# Swept steps against static geometry


@pytest.mark.parametrize(
    ("obstacle", "p0", "p1", "expected_distance"),
    [
        # 1 mm wide rectangle crossed in the middle: the segment touches it, distance 0.
        ({"type": "rectangle", "center": [0.0, 0.0], "size": [0.001, 3.0]}, (-0.2, 0.1), (0.2, -0.1), 0.0),
        # The same, rotated by 60°, crossed across.
        (
            {"type": "rectangle", "center": [0.0, 0.0], "size": [0.001, 3.0], "angle": 60.0},
            (-0.1, -0.2),
            (0.15, 0.25),
            0.0,
        ),
        # A 1 cm circle 4 mm off the segment: centre distance 0.004, surface distance 0.004 - 0.01.
        ({"type": "circle", "center": [0.0, 0.0], "radius": 0.01}, (-0.3, 0.004), (0.3, 0.004), -0.006),
        # Exactly through a triangle's apex (the degenerate crossing: every orientation test is 0).
        ({"type": "polygon", "points": [[0, 0], [1, 0], [0.5, 1]]}, (0.3, 1.2), (0.7, 0.8), 0.0),
    ],
)
def test_a_step_across_a_thin_obstacle_collides_though_both_ends_are_clear(
    obstacle, p0, p1, expected_distance
) -> None:
    radius = 0.01
    world = world_of([obstacle], radius=radius)
    p0, p1 = np.array(p0), np.array(p1)
    assert (world.clearance(np.stack([p0, p1]), 0.0) > 0).all()  # both end points are clear
    sweep = world.sweep(p0, p1, 0.0, 0.05)
    assert sweep.static_clearance < 0
    assert sweep.clearance == pytest.approx(expected_distance - radius, abs=1e-12)
    assert world.column_label(sweep.static_column) == f"obstacles[0] ({obstacle['type']})"


SQUARE = {"type": "polygon", "points": [[-1, -1], [1, -1], [1, 1], [-1, 1]]}


@pytest.mark.parametrize(
    ("obstacle", "p0", "p1", "expected_distance", "label"),
    [
        # Parallel to a circle, 0.9 from its centre.
        (
            {"type": "circle", "center": [0, 0], "radius": 0.5},
            (-1, 0.9),
            (1, 0.9),
            0.4,
            "obstacles[0] (circle)",
        ),
        # The line x + y = 2.6 passes the corner (1, 1) at 0.6/√2, inside the segment.
        (SQUARE, (-0.4, 3.0), (3.0, -0.4), 0.6 / math.sqrt(2), "obstacles[0] (polygon)"),
        # Approaching the top edge: closest at the segment's end point, above the edge's interior.
        (SQUARE, (0.3, 3.0), (0.2, 1.7), 0.7, "obstacles[0] (polygon)"),
        # Parallel to the top edge.
        (SQUARE, (-0.5, 1.3), (0.5, 1.3), 0.3, "obstacles[0] (polygon)"),
        # Nearest to the xmax wall (x = 10) at the end point x = 9.5.
        (SQUARE, (8.0, 5.0), (9.5, 6.0), 0.5, "wall xmax"),
    ],
)
def test_a_step_passing_near_gives_the_exact_minimum_distance(
    obstacle, p0, p1, expected_distance, label
) -> None:
    world = world_of([obstacle], radius=0.2)
    sweep = world.sweep(np.array(p0, dtype=float), np.array(p1, dtype=float), 0.0, 0.05)
    assert sweep.static_clearance == pytest.approx(expected_distance - 0.2, abs=1e-12)
    assert world.column_label(sweep.static_column) == label
    assert sweep.moving_clearance == math.inf and sweep.moving_index == -1


@GEOMETRY_SETTINGS
@given(
    vertices=star_polygons(),
    specs=circles,
    ends=st.lists(st.tuples(st.floats(-6.0, 6.0), st.floats(-6.0, 6.0)), min_size=2, max_size=2),
)
def test_sweep_equals_shapely_segment_distance(vertices, specs, ends) -> None:
    polygon = ShapelyPolygon(vertices)
    assume(polygon.is_valid)
    world = world_of([{"type": "polygon", "points": vertices}, *circle_dicts(specs)], radius=0.15)
    p0, p1 = np.array(ends[0]), np.array(ends[1])
    assume(np.linalg.norm(p1 - p0) > 1e-6)
    # The simulator only sweeps from a clear position.
    assume(world.clearance(p0[None], 0.0)[0] > 0)
    segment = LineString([p0, p1])
    expected = min(
        polygon.distance(segment),  # 0 when the step enters the polygon
        *(segment.distance(Point(x, y)) - r for x, y, r in specs),
        box(*BOUNDS).exterior.distance(segment),
    )
    sweep = world.sweep(p0, p1, 0.0, 0.05)
    assert sweep.static_clearance == pytest.approx(expected - 0.15, abs=1e-9)


def test_first_contact_finds_a_grazing_touch_between_samples() -> None:
    """A step that dips 1e-8 m into a circle's reach for a fraction of a millimetre: the contact is found
    where it is, not at the end of the step."""
    radius, circle_radius, depth = 0.2, 0.5, 1e-8
    centre = np.array([0.3763, circle_radius + radius - depth])
    world = world_of([{"type": "circle", "center": centre.tolist(), "radius": circle_radius}], radius=radius)
    p0, p1 = np.array([0.35, 0.0]), np.array([0.40, 0.0])
    assert world.sweep(p0, p1, 0.0, 0.05).clearance == pytest.approx(-depth, abs=1e-12)
    # First contact: centre distance radius + circle_radius, on the near side of the circle.
    contact_x = centre[0] - math.sqrt((radius + circle_radius) ** 2 - centre[1] ** 2)
    s = world.first_contact(p0, p1, 0.0, 0.05)
    assert p0[0] + s * (p1[0] - p0[0]) == pytest.approx(contact_x, abs=1e-9)


# ---------------------------------------------------------------------------------------------------------
# Moving discs


def disc_world(discs: list[dict], radius: float = 0.2, bounds: list[float] | None = None) -> World:
    bounds = bounds or [0.0, 0.0, 10.0, 10.0]
    return World(
        make_scenario(
            workspace={"bounds": bounds},
            robot={"start": [0.5, 9.5], "radius": radius},
            targets=[[1.5, 9.5]],
            obstacles=[{"type": "moving_disc", **d} for d in discs],
        )
    )


def test_constant_velocity_disc_positions() -> None:
    world = disc_world([{"radius": 0.3, "start": [2.0, 3.0], "velocity": [0.5, -0.25]}])
    for t in (0.0, 1.3, 7.0):
        positions, velocities = world.moving.state(t)
        np.testing.assert_allclose(positions[0], [2.0 + 0.5 * t, 3.0 - 0.25 * t], atol=1e-12)
        np.testing.assert_allclose(velocities[0], [0.5, -0.25], atol=1e-12)


def test_waypoint_disc_holds_first_then_interpolates_then_holds_last() -> None:
    waypoints = [[1.0, 2.0, 2.0], [3.0, 6.0, 2.0], [4.0, 6.0, 5.0]]
    world = disc_world(
        [{"radius": 0.3, "waypoints": waypoints}, {"radius": 0.2, "waypoints": [[2.0, 8.0, 8.0]]}]
    )
    cases = {
        0.0: ([2.0, 2.0], [0.0, 0.0]),  # before the first waypoint: holds it, at rest
        0.999: ([2.0, 2.0], [0.0, 0.0]),
        1.0: ([2.0, 2.0], [2.0, 0.0]),
        2.0: ([4.0, 2.0], [2.0, 0.0]),  # halfway along the first leg, 4 m in 2 s
        3.5: ([6.0, 3.5], [0.0, 3.0]),  # halfway along the second, 3 m in 1 s
        4.0: ([6.0, 5.0], [0.0, 0.0]),
        10.0: ([6.0, 5.0], [0.0, 0.0]),  # after the last: holds it
    }
    for t, (position, velocity) in cases.items():
        positions, velocities = world.moving.state(t)
        np.testing.assert_allclose(positions[0], position, atol=1e-12, err_msg=f"t = {t}")
        np.testing.assert_allclose(velocities[0], velocity, atol=1e-12, err_msg=f"t = {t}")
        np.testing.assert_allclose(positions[1], [8.0, 8.0], atol=1e-12)  # a single waypoint never moves
        np.testing.assert_allclose(velocities[1], [0.0, 0.0], atol=1e-12)
    # The closest-approach check splits a step at the waypoint times (extra splits, such as the lone
    # waypoint's time, are harmless).
    kinks = world.moving.kinks(0.5, 3.5)
    assert {1.0, 3.0} <= set(kinks.tolist()) and all(0.5 < k < 3.5 for k in kinks)
    assert not {1.0, 3.0} & set(world.moving.kinks(1.0, 3.0).tolist())  # an open interval


def reference_bounce(start, velocity, radius, bounds, t) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """Event-driven reference: fly straight to the next wall, flip that velocity component, repeat."""
    low = np.array([bounds[0] + radius, bounds[1] + radius])
    high = np.array([bounds[2] - radius, bounds[3] - radius])
    position, v = np.array(start, dtype=float), np.array(velocity, dtype=float)
    now, hits = 0.0, []
    while True:
        to_wall = np.full(2, np.inf)
        with np.errstate(over="ignore"):  # a subnormal velocity component: never reaches the wall
            for axis in range(2):
                if v[axis] > 0:
                    to_wall[axis] = (high[axis] - position[axis]) / v[axis]
                elif v[axis] < 0:
                    to_wall[axis] = (low[axis] - position[axis]) / v[axis]
        step = to_wall.min()
        if now + step >= t:
            return position + v * (t - now), v, hits
        position = position + v * step
        now += step
        for axis in range(2):
            if to_wall[axis] <= step + 1e-15:
                v[axis] = -v[axis]
                position[axis] = high[axis] if v[axis] < 0 else low[axis]
        hits.append(now)  # (a disc starting on a wall, moving into it, bounces at t = 0)


@settings(max_examples=80, deadline=None)
@given(
    radius=st.floats(0.1, 1.5),
    fractions=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)),
    velocity=st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),
    t=st.floats(0.0, 20.0),
)
def test_bouncing_disc_reflects_elastically_inside_the_shrunk_box(radius, fractions, velocity, t) -> None:
    bounds = [0.0, 0.0, 8.0, 5.0]
    start = [
        min(max(radius + fractions[0] * (8.0 - 2 * radius), radius), 8.0 - radius),  # edges included, exactly
        min(max(radius + fractions[1] * (5.0 - 2 * radius), radius), 5.0 - radius),
    ]
    # The robot waits in the corner farthest from the disc's start (the format wants it clear at t = 0).
    corner = max([[0.1, 0.1], [7.9, 0.1], [0.1, 4.9], [7.9, 4.9]], key=lambda c: math.dist(c, start))
    world = World(
        make_scenario(
            workspace={"bounds": bounds},
            robot={"start": corner, "radius": 0.05},
            targets=[[4.0 + 0.5 * (corner[0] - 4.0), 2.5]],
            obstacles=[
                {
                    "type": "moving_disc",
                    "radius": radius,
                    "start": start,
                    "velocity": list(velocity),
                    "bounce": True,
                }
            ],
        )
    )
    positions, velocities = world.moving.state(t)
    expected_position, expected_velocity, hits = reference_bounce(start, velocity, radius, bounds, t)
    # The centre stays in the bounds shrunk by the radius: the disc's edge never crosses a wall.
    assert radius - 1e-9 <= positions[0, 0] <= 8.0 - radius + 1e-9
    assert radius - 1e-9 <= positions[0, 1] <= 5.0 - radius + 1e-9
    np.testing.assert_allclose(positions[0], expected_position, rtol=0, atol=1e-9)
    # Elastic: each component keeps its size (so the speed is preserved); only signs flip.
    np.testing.assert_allclose(np.abs(velocities[0]), np.abs(velocity), rtol=0, atol=1e-12)
    # The direction, except at the very instant of a bounce (on a wall), where either side's is right.
    on_wall = np.minimum(
        np.abs(expected_position - [radius, radius]), np.abs(expected_position - [8.0 - radius, 5.0 - radius])
    ).min()
    if on_wall > 1e-9:
        np.testing.assert_allclose(velocities[0], expected_velocity, rtol=0, atol=1e-12)
    # The wall hits are the kinks the closest-approach check splits a step at.
    kinks = world.moving.kinks(0.0, t)
    interior_hits = [hit for hit in hits if 1e-9 < hit < t - 1e-9]
    assert len(kinks) >= len(interior_hits)
    for hit in interior_hits:
        assert np.abs(kinks - hit).min() < 1e-9


def test_bounce_flips_the_normal_component_at_the_wall() -> None:
    # Centre reaches x = 10 - 0.5 at t = (9.5 - 8.7) / 2 = 0.4; y reaches 0.5 at t = (5 - 0.5) / 2 = 2.25.
    world = disc_world(
        [
            {"radius": 0.5, "start": [8.7, 5.0], "velocity": [2.0, 0.5], "bounce": True},
            {"radius": 0.5, "start": [5.0, 5.0], "velocity": [0.5, -2.0], "bounce": True},
        ]
    )
    before, after = world.moving.state(0.39)[1].copy(), world.moving.state(0.41)[1].copy()
    np.testing.assert_allclose(before[0], [2.0, 0.5])
    np.testing.assert_allclose(after[0], [-2.0, 0.5])  # normal (x) component flipped, tangential kept
    np.testing.assert_allclose(
        world.moving.positions(0.41)[0], [9.5 - 2.0 * 0.01, 5.0 + 0.5 * 0.41], atol=1e-12
    )
    np.testing.assert_allclose(world.moving.state(2.24)[1][1], [0.5, -2.0])
    np.testing.assert_allclose(world.moving.state(2.26)[1][1], [0.5, 2.0])
    np.testing.assert_allclose(
        world.moving.positions(2.26)[1], [5.0 + 0.5 * 2.26, 0.5 + 2.0 * 0.01], atol=1e-12
    )
    np.testing.assert_allclose(world.moving.kinks(0.0, 3.0), [0.4, 2.25], atol=1e-12)


def sampled_min_gap(
    p0: np.ndarray,
    p1: np.ndarray,
    t0: float,
    t1: float,
    disc: Callable[[np.ndarray], np.ndarray],
    n: int = 20_000,
) -> float:
    """Least centre distance between the robot (straight p0 -> p1 over [t0, t1]) and a disc, by sampling."""
    ts = np.linspace(t0, t1, n + 1)
    robot = p0 + np.outer((ts - t0) / (t1 - t0), p1 - p0)
    gap = robot - disc(ts)
    return float(np.hypot(gap[:, 0], gap[:, 1]).min())


def piecewise_linear(knots: list[list[float]]) -> Callable[[np.ndarray], np.ndarray]:
    k = np.array(knots, dtype=float)
    return lambda ts: np.column_stack([np.interp(ts, k[:, 0], k[:, 1]), np.interp(ts, k[:, 0], k[:, 2])])


def bounce_off_xmax(start, velocity, x_wall: float) -> Callable[[np.ndarray], np.ndarray]:
    """A disc centre that reflects once off the line x = x_wall (hand-written reflection)."""
    start, velocity = np.array(start), np.array(velocity)

    def position(ts: np.ndarray) -> np.ndarray:
        free = start + np.outer(ts, velocity)
        free[:, 0] = np.where(free[:, 0] > x_wall, 2 * x_wall - free[:, 0], free[:, 0])
        return free

    return position


CLOSEST_APPROACH_CASES = {
    # Crossing paths at constant velocity; the least gap is inside the step.
    "constant": (
        {"radius": 0.4, "start": [5.0, 2.0], "velocity": [0.5, 2.0]},
        lambda ts: np.column_stack([5.0 + 0.5 * ts, 2.0 + 2.0 * ts]),
        (3.0, 5.0),
        (7.0, 4.5),
        (0.5, 2.5),
    ),
    # The disc rushes up to (5.1, 4.5) at t = 1.5 and back: the least gap, exactly 1.0, is at the kink, and
    # ignoring it (the disc is at the same place at both ends of the step) would give about 2.2.
    "waypoint kink": (
        {"radius": 0.3, "waypoints": [[0.0, 5.0, 1.0], [1.5, 5.1, 4.5], [3.0, 5.0, 1.0]]},
        piecewise_linear([[0.0, 5.0, 1.0], [1.5, 5.1, 4.5], [3.0, 5.0, 1.0]]),
        (5.0, 5.5),
        (5.2, 5.5),
        (1.0, 2.0),
    ),
    # The disc hits the xmax wall (centre at x = 9.5) at t = 0.4 and comes back: the robot waits beside the
    # wall, beyond the disc's turning point, so the least gap is at the bounce, sqrt(0.2² + 1.24²).
    "bounce": (
        {"radius": 0.5, "start": [8.7, 5.0], "velocity": [2.0, 0.0], "bounce": True},
        bounce_off_xmax([8.7, 5.0], [2.0, 0.0], 9.5),
        (9.7, 6.2),
        (9.7, 6.3),
        (0.0, 1.0),
    ),
}


@pytest.mark.parametrize("case", list(CLOSEST_APPROACH_CASES))
def test_closest_approach_to_a_moving_disc_matches_fine_resampling(case: str) -> None:
    disc, path, p0, p1, (t0, t1) = CLOSEST_APPROACH_CASES[case]
    robot_radius = 0.2
    world = disc_world([disc], radius=robot_radius)
    p0, p1 = np.array(p0, dtype=float), np.array(p1, dtype=float)
    # The hand-written motion is the disc's motion.
    ts = np.linspace(t0, t1, 7)
    np.testing.assert_allclose(np.array([world.moving.positions(t)[0] for t in ts]), path(ts), atol=1e-12)
    expected = sampled_min_gap(p0, p1, t0, t1, path) - disc["radius"] - robot_radius
    sweep = world.sweep(p0, p1, t0, t1)
    assert sweep.moving_index == 0
    assert sweep.moving_clearance == pytest.approx(expected, abs=1e-6)
    if case == "waypoint kink":
        assert sweep.moving_clearance == pytest.approx(1.0 - 0.3 - robot_radius, abs=1e-12)
    if case == "bounce":
        assert sweep.moving_clearance == pytest.approx(math.hypot(0.2, 1.24) - 0.5 - robot_radius, abs=1e-12)
    # The case is sensitive to the kink: a straight line between the disc's end positions is far off.
    if case != "constant":
        start, finish = path(np.array([t0]))[0], path(np.array([t1]))[0]

        def straight(ts: np.ndarray) -> np.ndarray:
            return start + np.outer((ts - t0) / (t1 - t0), finish - start)

        naive = sampled_min_gap(p0, p1, t0, t1, straight) - disc["radius"] - robot_radius
        assert abs(naive - expected) > 0.05


def test_closest_approach_names_the_nearest_of_several_discs_and_sees_overlap() -> None:
    discs = [
        {"radius": 0.3, "start": [1.0, 1.0], "velocity": [0.0, 0.0]},
        # Head-on: the robot drives +x from (3, 5), this disc drives -x from (7, 5): centres meet at t = 1.
        {"radius": 0.4, "start": [7.0, 5.0], "velocity": [-2.0, 0.0]},
    ]
    world = disc_world(discs, radius=0.2)
    sweep = world.sweep(np.array([3.0, 5.0]), np.array([5.0, 5.0]), 0.0, 1.0)
    assert sweep.moving_index == 1
    assert sweep.moving_clearance == pytest.approx(0.0 - 0.4 - 0.2, abs=1e-12)
    assert world.column_label(world.n_static + sweep.moving_index) == "obstacles[1] (moving_disc)"
    # Clearance and distance columns see the discs at the asked instant.
    np.testing.assert_allclose(
        world.clearance(np.array([[6.0, 5.0]]), 0.25), [math.dist((6.0, 5.0), (6.5, 5.0)) - 0.4 - 0.2]
    )
    distance, gradient = world.distances(np.array([[6.0, 5.0]]), 0.25)
    assert distance[0, -1] == pytest.approx(0.5 - 0.4)
    np.testing.assert_allclose(gradient[0, -1], [-1.0, 0.0])  # away from the disc centre at (6.5, 5)
