"""The sonar ring reads exact cone-geometry distances, checked against shapely on random scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, box
from shapely.geometry import Polygon as ShapelyPolygon

from apfcli.scenario import scenario_from_dict
from apfcli.sensors import DEFAULT_BEARINGS_DEG, NO_ECHO, SonarRing, cone_distances
from apfcli.world import World

BOUNDS = (0.0, 0.0, 40.0, 30.0)
ROBOT_RADIUS = 0.5
# Shapely's circles are polygons inscribed in the true circle: distances to them are too long by at most
# r (1 - cos(π / (4 q))) = 2e-5 r for q = 256 segments per quadrant.
CIRCLE_QUAD_SEGMENTS = 256


def scene(circles, polygon, disc_start, disc_velocity) -> dict:
    return {
        "version": 1,
        "name": "sonar-test",
        "workspace": {"bounds": list(BOUNDS)},
        "robot": {"start": [1.0, 1.0], "radius": ROBOT_RADIUS, "max_speed": 1.0},
        "targets": [[39.0, 29.0]],
        "obstacles": [{"type": "circle", "center": list(c), "radius": r} for c, r in circles]
        + [{"type": "polygon", "points": polygon}]
        + [
            {"type": "moving_disc", "radius": 0.8, "start": list(disc_start), "velocity": list(disc_velocity)}
        ],
    }


def reference_readings(ring: SonarRing, data: dict, position, heading: float, t: float) -> np.ndarray:
    """Each cone as a long shapely triangle, intersected with every obstacle: the nearest point's distance."""
    shapes = []
    for obstacle in data["obstacles"]:
        if obstacle["type"] == "circle":
            shapes.append(
                Point(obstacle["center"]).buffer(obstacle["radius"], quad_segs=CIRCLE_QUAD_SEGMENTS)
            )
        elif obstacle["type"] == "polygon":
            shapes.append(ShapelyPolygon(obstacle["points"]))
        else:
            centre = np.array(obstacle["start"]) + t * np.array(obstacle["velocity"])
            shapes.append(Point(centre).buffer(obstacle["radius"], quad_segs=CIRCLE_QUAD_SEGMENTS))
    outside = box(-1e3, -1e3, 1e3, 1e3).difference(box(*BOUNDS))  # the walls: everything beyond the box
    shapes.append(outside)
    far = 4 * ring.max_range
    out = []
    for bearing in ring.bearings:
        direction = heading + bearing
        sensor = np.asarray(position) + ROBOT_RADIUS * np.array([math.cos(direction), math.sin(direction)])
        edges = [direction - ring.half_width, direction + ring.half_width]
        cone = ShapelyPolygon([sensor, *(sensor + far * np.array([math.cos(a), math.sin(a)]) for a in edges)])
        distances = [
            shapely.distance(Point(sensor), cone.intersection(shape))
            for shape in shapes
            if cone.intersects(shape)
        ]
        out.append(min(distances, default=math.inf))
    return np.array(out)


coordinate = st.floats(8.0, 32.0)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    circles=st.lists(
        st.tuples(st.tuples(st.floats(5, 35), st.floats(5, 25)), st.floats(0.3, 3.0)), min_size=1, max_size=4
    ),
    polygon_centre=st.tuples(coordinate, st.floats(8, 22)),
    polygon_radii=st.lists(st.floats(0.5, 3.0), min_size=3, max_size=7),
    disc_start=st.tuples(st.floats(5, 35), st.floats(5, 25)),
    disc_velocity=st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
    position=st.tuples(st.floats(2, 38), st.floats(2, 28)),
    heading=st.floats(-math.pi, math.pi),
    t=st.floats(0, 5),
    max_range=st.floats(2.0, 25.0),
)
def test_readings_equal_the_exact_cone_distances(
    circles, polygon_centre, polygon_radii, disc_start, disc_velocity, position, heading, t, max_range
) -> None:
    # A star-shaped polygon (vertices at increasing angles round its centre): simple, often non-convex.
    count = len(polygon_radii)
    angles = 2 * math.pi * np.arange(count) / count
    polygon = [
        [polygon_centre[0] + r * math.cos(a), polygon_centre[1] + r * math.sin(a)]
        for r, a in zip(polygon_radii, angles, strict=True)
    ]
    data = scene(circles, polygon, disc_start, disc_velocity)
    world = World(scenario_from_dict(data))
    # The robot must not overlap anything (its sensors sit on its perimeter, outside every obstacle).
    assume(world.clearance(np.array([position]), t)[0] > 0.05)
    ring = SonarRing(world, ROBOT_RADIUS, max_range=max_range)
    scan = ring.scan(np.array(position), heading, t)
    expected = reference_readings(ring, data, position, heading, t)
    # Keep away from the range cut-off, where a 1e-5 difference flips a reading to -1.
    assume(np.all(np.abs(expected - max_range) > 1e-3))
    in_range = expected <= max_range
    assert np.array_equal(scan.readings < 0, ~in_range)
    assert np.all(scan.readings[~in_range] == NO_ECHO)
    np.testing.assert_allclose(scan.readings[in_range], expected[in_range], rtol=0, atol=1e-4)
    # Each echo's point lies at the reading's distance from its sonar, inside its cone.
    echo = scan.echo
    offsets = scan.hits[echo] - scan.origins[echo]
    np.testing.assert_allclose(np.hypot(offsets[:, 0], offsets[:, 1]), scan.readings[echo], atol=1e-9)
    off_axis = (np.arctan2(offsets[:, 1], offsets[:, 0]) - scan.directions[echo] + math.pi) % (
        2 * math.pi
    ) - math.pi
    assert np.all(np.abs(off_axis) <= ring.half_width + 1e-9)
    assert np.all(np.isnan(scan.hits[~echo]))


def test_a_wall_ahead_reads_its_perpendicular_distance_from_the_perimeter() -> None:
    data = scene([((30.0, 25.0), 1.0)], [[30, 3], [32, 3], [31, 5]], (35.0, 25.0), (0.0, 0.0))
    ring = SonarRing(World(scenario_from_dict(data)), ROBOT_RADIUS, max_range=20.0)
    # Facing +x at x = 20: the wall x = 40 lies 20 - 0.5 = 19.5 ahead of the front sensors' cone axes.
    scan = ring.scan(np.array([20.0, 15.0]), 0.0, 0.0)
    front = [4, 5]  # bearings -10 and +10: their cones reach the wall first at their inner edges (0°)
    sensor_x = 20.0 + ROBOT_RADIUS * math.cos(math.radians(10.0))
    np.testing.assert_allclose(scan.readings[front], 40.0 - sensor_x, atol=1e-12)
    # The side sonars look along ±y: the walls y = 0 and y = 30 are 15 - 0.5 = 14.5 away.
    np.testing.assert_allclose(scan.readings[[0, 9]], 14.5, atol=1e-12)


def test_a_thin_pole_between_sample_rays_is_seen_and_beyond_range_reads_minus_one() -> None:
    """A pole of radius 5 cm at 10 m, 5° off the beam axis: a fan of 5 rays 5° apart would miss it."""
    pole = np.array([[10.0 * math.cos(math.radians(2.5)), 10.0 * math.sin(math.radians(2.5))]])
    distance, hit = cone_distances(
        np.zeros((1, 2)),
        np.array([0.0]),
        math.radians(10.0),
        pole,
        np.array([0.05]),
        np.empty((0, 2)),
        np.empty((0, 2)),
    )
    assert distance[0] == pytest.approx(10.0 - 0.05, abs=1e-12)
    np.testing.assert_allclose(hit[0], pole[0] * (1 - 0.05 / 10.0), atol=1e-12)
    # The same pole 12° off the axis is outside a 10° half-width cone.
    outside = np.array([[10.0 * math.cos(math.radians(12.0)), 10.0 * math.sin(math.radians(12.0))]])
    distance, hit = cone_distances(
        np.zeros((1, 2)),
        np.array([0.0]),
        math.radians(10.0),
        outside,
        np.array([0.05]),
        np.empty((0, 2)),
        np.empty((0, 2)),
    )
    assert distance[0] == math.inf and np.all(np.isnan(hit))
    # A 2-m sonar range turns the 9.95-m echo into "no echo".
    data = scene([((30.0, 25.0), 1.0)], [[30, 3], [32, 3], [31, 5]], (35.0, 25.0), (0.0, 0.0))
    ring = SonarRing(World(scenario_from_dict(data)), ROBOT_RADIUS, max_range=2.0)
    scan = ring.scan(np.array([20.0, 15.0]), 0.0, 0.0)
    assert np.all(scan.readings == NO_ECHO)


def test_a_moving_disc_is_read_where_it_is_now() -> None:
    data = scene([((35.0, 25.0), 1.0)], [[30, 3], [32, 3], [31, 5]], (25.0, 15.0), (-1.0, 0.0))
    ring = SonarRing(World(scenario_from_dict(data)), ROBOT_RADIUS, bearings_deg=[0.0], max_range=20.0)
    position = np.array([10.0, 15.0])
    for t in (0.0, 5.0, 10.0):
        # Disc centre at x = 25 - t, radius 0.8; the sensor at x = 10.5.
        expected = (25.0 - t) - 0.8 - 10.5
        assert ring.scan(position, 0.0, t).readings[0] == pytest.approx(expected, abs=1e-12)


def test_the_default_ring_is_the_papers() -> None:
    assert DEFAULT_BEARINGS_DEG == (-90.0, -70.0, -50.0, -30.0, -10.0, 10.0, 30.0, 50.0, 70.0, 90.0)
    data = scene([((35.0, 25.0), 1.0)], [[30, 3], [32, 3], [31, 5]], (25.0, 15.0), (0.0, 0.0))
    ring = SonarRing(World(scenario_from_dict(data)), ROBOT_RADIUS)
    assert ring.names == tuple(f"sonar{i}" for i in range(1, 11))
    with pytest.raises(ValueError, match="half-width"):
        cone_distances(
            np.zeros((1, 2)),
            np.zeros(1),
            math.pi / 2,
            np.empty((0, 2)),
            np.empty(0),
            np.empty((0, 2)),
            np.empty((0, 2)),
        )


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 100_000),
    disc_velocity=st.sampled_from([(0.0, 0.0), (0.7, -0.4)]),
    t=st.floats(0, 8),
    block=st.sampled_from([None, 50, 700]),
)
def test_scan_many_is_scan_row_by_row(seed: int, disc_velocity, t: float, block) -> None:
    """Many robots at once read exactly what each reads alone, static and moving discs, in any block size
    (a small block splits the robots into several blocks, each with its own pieces within reach)."""
    from unittest import mock

    import apfcli.sensors as sensors

    rng = np.random.default_rng(seed)
    circles = [
        ((float(rng.uniform(3, 37)), float(rng.uniform(3, 27))), float(rng.uniform(0.3, 2.0)))
        for _ in range(6)
    ]
    polygon = [[12.0, 10.0], [16.0, 9.0], [15.0, 14.0], [13.5, 11.5]]
    data = scene(circles, polygon, (20.0, 15.0), disc_velocity)
    ring = SonarRing(World(scenario_from_dict(data)), ROBOT_RADIUS, max_range=float(rng.uniform(2.0, 15.0)))
    count = 40
    positions = np.column_stack([rng.uniform(0.5, 39.5, count), rng.uniform(0.5, 29.5, count)])
    headings = rng.uniform(-math.pi, math.pi, count)
    with mock.patch.object(sensors, "_BLOCK_ELEMENTS", block or sensors._BLOCK_ELEMENTS):
        many = ring.scan_many(positions, headings, t)
    assert many.readings.shape == (count, len(ring)) and many.hits.shape == (count, len(ring), 2)
    for i in range(count):
        alone = ring.scan(positions[i], float(headings[i]), t)
        np.testing.assert_array_equal(many.readings[i], alone.readings)
        np.testing.assert_array_equal(many.hits[i], alone.hits)
        np.testing.assert_array_equal(many.origins[i], alone.origins)
        np.testing.assert_array_equal(many.directions[i], alone.directions)
        np.testing.assert_array_equal(many.row(i).origins, alone.origins)
    assert many.echo.any() and (~many.echo).any()  # the scene has echoes and silent sonars both
