"""Metrics on hand-made trajectories with known answers, and the shortest reference path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import make_scenario

from apfcli.metrics import (
    ReferencePath,
    compute_metrics,
    escapes,
    oscillations,
    path_length,
    reference_path,
    smoothness,
)
from apfcli.planners.base import ESCAPE_MODES
from apfcli.scenario import Scenario
from apfcli.sim import Run


def make_run(
    scenario: Scenario,
    points: list[tuple[float, float]],
    *,
    modes: list[str] | None = None,
    swept_static: list[float] | None = None,
    swept_moving: list[float] | None = None,
    status: str = "reached",
    dt: float = 0.1,
) -> Run:
    """A Run with the given positions (one state per point), as the simulator would have recorded it."""
    xy = np.array(points, dtype=float)
    n = len(xy)
    steps = np.diff(xy, axis=0)
    headings = np.concatenate([[0.0], np.arctan2(steps[:, 1], steps[:, 0])])
    return Run(
        scenario=scenario,
        planner_name="classic",
        planner_params={},
        status=status,
        t=np.arange(n) * dt,
        x=xy[:, 0],
        y=xy[:, 1],
        heading=headings,
        speed=np.concatenate([[0.0], np.hypot(steps[:, 0], steps[:, 1]) / dt]),
        target=np.zeros(n, dtype=int),
        mode=modes or ["attract"] * n,
        clearance=np.full(n, 1.0),
        swept_static=np.array(swept_static if swept_static is not None else [1.0] * (n - 1)),
        swept_moving=np.array(swept_moving if swept_moving is not None else [math.inf] * (n - 1)),
        targets_reached=1 if status == "reached" else 0,
        collision=None,
        planner_time=0.0,
        sim_time=0.0,
        wall_time=0.0,
        escape_modes=ESCAPE_MODES,
    )


def polyline(corners: list[tuple[float, float]], steps_per_leg: int) -> list[tuple[float, float]]:
    """The corners joined by straight legs, each cut into ``steps_per_leg`` equal steps."""
    points = [corners[0]]
    for a, b in zip(corners[:-1], corners[1:], strict=True):
        for k in range(1, steps_per_leg + 1):
            s = k / steps_per_leg
            points.append((a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])))
    return points


# ---------------------------------------------------------------------------------------------------------
# Run metrics


def test_square_path_length_smoothness_and_no_oscillation() -> None:
    # Round a 2.5 m square back to the start: 10 m, and the heading turns by 90° at the 3 interior corners
    # (the start/end corner is not a turn of the path): 270° / 10 m = 27 deg/m. 90° turns are not
    # reversals (the directions differ by exactly 90°, not more).
    side = 2.5
    points = polyline([(0, 0), (side, 0), (side, side), (0, side), (0, 0)], steps_per_leg=10)
    # Pauses (repeated points) neither add length nor break the heading sequence.
    points = points[:5] + [points[4]] * 3 + points[5:25] + [points[24]] * 2 + points[25:]
    positions = np.array(points, dtype=float)
    assert path_length(positions) == pytest.approx(4 * side, abs=1e-12)
    assert smoothness(positions) == pytest.approx(270.0 / (4 * side), abs=1e-9)
    assert oscillations(positions) == 0


def test_back_and_forth_path_counts_each_reversal() -> None:
    # 0 -> 1 -> 0 -> 1 -> 0 along x, four steps per leg: 3 reversals, 4 m, 3 × 180° / 4 m.
    positions = np.array(polyline([(0, 0), (1, 0), (0, 0), (1, 0), (0, 0)], 4), dtype=float)
    assert path_length(positions) == pytest.approx(4.0, abs=1e-12)
    assert oscillations(positions) == 3
    assert smoothness(positions) == pytest.approx(3 * 180.0 / 4.0, abs=1e-9)


@pytest.mark.parametrize(("turn_deg", "expected"), [(60.0, 0), (89.0, 0), (91.0, 4), (120.0, 4), (170.0, 4)])
def test_oscillations_count_turns_sharper_than_90_degrees(turn_deg: float, expected: int) -> None:
    # A zig-zag of five 1 m legs, turning by turn_deg alternately left and right: four turns.
    heading, point, corners = 0.0, np.zeros(2), [(0.0, 0.0)]
    for k in range(5):
        point = point + np.array([math.cos(heading), math.sin(heading)])
        corners.append(tuple(point))
        heading += math.radians(turn_deg) * (1 if k % 2 == 0 else -1)
    positions = np.array(polyline(corners, 3))
    assert oscillations(positions) == expected
    assert smoothness(positions) == pytest.approx(4 * turn_deg / 5.0, abs=1e-9)


def test_escapes_count_entries_into_escape_modes() -> None:
    modes = [
        "attract",
        "vortex",  # 1: enters
        "vortex",
        "attract",
        "follow_wall",  # 2: enters again
        "boot_point",  # still escaping (one escape mode to another is not a new entry)
        "attract",
        "attract",
        "boot_point",  # 3
    ]
    assert escapes(modes, ESCAPE_MODES) == 3
    assert escapes(["vortex", "attract"], ESCAPE_MODES) == 1  # escaping from the very first state
    assert escapes(["attract"] * 5, ESCAPE_MODES) == 0
    assert escapes(["slide", "attract", "slide"], frozenset({"slide"})) == 2  # a planner's own modes


def test_compute_metrics_of_a_hand_made_run() -> None:
    # Open field: start (1, 5), goal (19, 5), nothing in between: the reference is the 18 m straight line.
    scenario = make_scenario()
    # A detour through (10, 8): two legs of sqrt(9² + 3²).
    points = polyline([(1, 5), (10, 8), (19, 5)], steps_per_leg=6)
    steps = len(points) - 1
    swept_static = [0.8] * steps
    swept_static[4] = 0.35
    swept_moving = [math.inf] * steps
    modes = ["attract"] * 3 + ["vortex"] * 4 + ["attract"] * (len(points) - 7)
    run = make_run(scenario, points, modes=modes, swept_static=swept_static, swept_moving=swept_moving)
    metrics = compute_metrics(run)
    leg = math.hypot(9.0, 3.0)
    assert metrics["status"] == "reached" and metrics["reached"] is True
    assert metrics["collision_free"] is True and metrics["collision"] is None
    # 18 m to the goal point, less its 0.2 m tolerance: no path that gets within tolerance is shorter.
    assert metrics["shortest_path_length"] == pytest.approx(18.0 - 0.2, abs=1e-9)
    assert metrics["path_length"] == pytest.approx(2 * leg, abs=1e-12)
    assert metrics["path_length_ratio"] == pytest.approx(2 * leg / 17.8, abs=1e-9)
    assert metrics["min_clearance"] == pytest.approx(0.35)
    assert metrics["min_clearance_static"] == pytest.approx(0.35)
    assert metrics["min_clearance_moving"] is None  # no moving discs
    # One turn at (10, 8), from +atan(1/3) to -atan(1/3).
    assert metrics["smoothness"] == pytest.approx(math.degrees(2 * math.atan(1 / 3)) / (2 * leg), abs=1e-9)
    assert metrics["oscillations"] == 0
    assert metrics["escapes"] == 1
    assert metrics["steps"] == steps
    assert metrics["time"] == pytest.approx(steps * 0.1)
    # The moving minimum is taken when there are discs.
    swept_moving[7] = 0.12
    run = make_run(scenario, points, swept_static=swept_static, swept_moving=swept_moving)
    metrics = compute_metrics(run, ReferencePath(10.0, np.empty((0, 2))))
    assert metrics["min_clearance_moving"] == pytest.approx(0.12)
    assert metrics["min_clearance"] == pytest.approx(0.12)
    assert metrics["path_length_ratio"] == pytest.approx(2 * leg / 10.0)


# ---------------------------------------------------------------------------------------------------------
# The reference path


def test_reference_without_obstacles_is_the_straight_line() -> None:
    scenario = make_scenario(robot={"start": [1.0, 1.0]}, targets=[[9.0, 4.0]])
    reference = reference_path(scenario)
    assert reference.through_points_length == pytest.approx(math.hypot(8.0, 3.0), abs=1e-9)
    assert reference.length == pytest.approx(math.hypot(8.0, 3.0) - 0.2, abs=1e-9)
    np.testing.assert_allclose(reference.points, [[1.0, 1.0], [9.0, 4.0]], atol=1e-12)


def test_reference_through_several_targets_is_the_sum_of_legs() -> None:
    scenario = make_scenario(robot={"start": [1.0, 1.0]}, targets=[[5.0, 1.0], [5.0, 4.0], [1.0, 4.0]])
    reference = reference_path(scenario)
    assert reference.through_points_length == pytest.approx(4.0 + 3.0 + 4.0, abs=1e-9)
    # Each intermediate target can be cut by twice its tolerance, the goal by once.
    assert reference.length == pytest.approx(11.0 - 2 * 0.2 * (len(scenario.targets) - 1) - 0.2, abs=1e-9)
    np.testing.assert_allclose(reference.points, [[1, 1], [5, 1], [5, 4], [1, 4]], atol=1e-12)


# A wall across x in [9.5, 10.5] with one gap, y in (4, 6). From (2, 8) to (18, 8) the centre of a robot of
# radius r goes down to the gap, round the upper block's inflated corners C1 = (9.5, 6) and C2 = (10.5, 6)
# (circular arcs of radius r), along its bottom face y = 6 - r, and up again; by symmetry:
#   2 (tangent + arc) + 1,  tangent = sqrt(D² - r²) with D = |S - C1| = sqrt(7.5² + 2²),
#   arc = r (asin(r / D) + atan(2 / 7.5)): the heading turns from the tangent's (the direction to C1, turned
#   by asin(r/D) to keep C1 on the left) back to horizontal.
GAP_WALL = [
    {"type": "rectangle", "center": [10.0, 2.0], "size": [1.0, 4.0]},
    {"type": "rectangle", "center": [10.0, 8.0], "size": [1.0, 4.0]},
]


def round_the_gap_length(r: float) -> float:
    distance = math.hypot(7.5, 2.0)
    tangent = math.sqrt(distance**2 - r**2)
    arc = r * (math.asin(r / distance) + math.atan2(2.0, 7.5))
    return 2 * (tangent + arc) + 1.0


# The reference inflates with 8 chords per quarter circle (metrics._QUAD_SEGMENTS): the chords' vertices lie
# on the circle of radius r and the chords stay outside the circle of radius r cos(π/32). The reference is
# therefore at most the exact length with r, and at least the exact length with r cos(π/32).
ROBOT_RADIUS = 0.5
INSCRIBED = ROBOT_RADIUS * math.cos(math.pi / 32)


def test_reference_through_a_gap_bends_round_the_inflated_corners() -> None:
    scenario = make_scenario(
        robot={"start": [2.0, 8.0], "radius": ROBOT_RADIUS}, targets=[[18.0, 8.0]], obstacles=GAP_WALL
    )
    reference = reference_path(scenario)
    exact = round_the_gap_length(ROBOT_RADIUS)
    through = reference.through_points_length
    assert round_the_gap_length(INSCRIBED) - 1e-6 <= through <= exact + 1e-9
    assert exact - through < 2e-3  # the bounds are close, and so is the reference
    assert through > math.dist((2, 8), (18, 8)) + 0.5  # it did go down through the gap
    # The polyline runs from start to goal, below y = 6 - r cos(π/32) only between the blocks' corners.
    assert reference.points[0] == pytest.approx([2.0, 8.0]) and reference.points[-1] == pytest.approx(
        [18.0, 8.0]
    )
    assert reference.points[:, 1].min() >= 6.0 - ROBOT_RADIUS - 1e-9
    lengths = np.hypot(*np.diff(reference.points, axis=0).T)
    assert lengths.sum() == pytest.approx(reference.through_points_length, abs=1e-9)


def test_reference_through_the_gap_and_back_is_two_legs() -> None:
    scenario = make_scenario(
        robot={"start": [2.0, 8.0], "radius": ROBOT_RADIUS},
        targets=[[18.0, 8.0], [2.0, 8.0]],
        obstacles=GAP_WALL,
    )
    reference = reference_path(scenario)
    assert 2 * round_the_gap_length(INSCRIBED) - 1e-6 <= reference.through_points_length
    assert reference.through_points_length <= 2 * round_the_gap_length(ROBOT_RADIUS) + 1e-9


@pytest.mark.parametrize(
    "obstacles",
    [
        # A wall from floor to ceiling.
        [{"type": "rectangle", "center": [10.0, 5.0], "size": [1.0, 12.0]}],
        # A block leaving 0.3 m above the floor wall, less than the robot's 0.4 m diameter (the walls are
        # inflated too).
        [{"type": "rectangle", "center": [10.0, 5.15], "size": [1.0, 9.7]}],
        # A gap of 0.3 m, narrower than the robot's 0.4 m diameter.
        [
            {"type": "rectangle", "center": [10.0, 2.45], "size": [1.0, 4.9]},
            {"type": "rectangle", "center": [10.0, 7.6], "size": [1.0, 4.8]},
        ],
    ],
)
def test_no_reference_when_a_wall_closes_the_workspace(obstacles) -> None:
    scenario = make_scenario(robot={"start": [2.0, 5.0]}, targets=[[18.0, 5.0]], obstacles=obstacles)
    reference = reference_path(scenario)
    assert reference.length is None
    assert len(reference.points) == 0
    run = make_run(scenario, [(2.0, 5.0), (3.0, 5.0)], status="timeout")
    metrics = compute_metrics(run)
    assert metrics["shortest_path_length"] is None and metrics["path_length_ratio"] is None


def test_reference_to_a_target_closer_to_an_obstacle_than_the_robot_radius() -> None:
    # Circle at (10, 5), radius 1; robot radius 0.3; the target (11.2, 5) is 0.2 from the circle, so the
    # centre can get no closer than (11.3, 5), 0.1 away, which is within the target's tolerance 0.2.
    # From (18, 5) the exact answer is 6.7. With chords between radius 1.3 cos(π/32) and 1.3, the end point N
    # is within 0.1 of the target and at least 1.3 cos(π/32) from the centre, which puts it within
    # x in [11.2966, 11.3], |y - 5| <= 0.026: the length is between 6.7 and 6.7034.
    scenario = make_scenario(
        robot={"start": [18.0, 5.0], "radius": 0.3},
        targets=[{"position": [11.2, 5.0], "tolerance": 0.2}],
        obstacles=[{"type": "circle", "center": [10.0, 5.0], "radius": 1.0}],
    )
    reference = reference_path(scenario)
    assert 6.7 - 1e-9 <= reference.through_points_length <= 6.7035
    # The waypoint used is about 0.1 from the target: what is left of its 0.2 tolerance can still be saved.
    used = math.dist(reference.points[-1], (11.2, 5.0))
    assert used == pytest.approx(0.1, abs=1e-3)
    assert reference.length == pytest.approx(reference.through_points_length - (0.2 - used), abs=1e-9)
    end = reference.points[-1]
    assert math.dist(end, (11.2, 5.0)) <= 0.1 + 1e-9
    assert math.dist(end, (10.0, 5.0)) >= 1.3 * math.cos(math.pi / 32) - 1e-9


def test_no_reference_when_the_target_is_too_deep_for_its_tolerance() -> None:
    # The target (11.05, 5) is 0.05 from the circle; the nearest centre position is at least
    # 1.3 cos(π/32) - 1.05 ≈ 0.247 away, more than the tolerance 0.1.
    scenario = make_scenario(
        robot={"start": [18.0, 5.0], "radius": 0.3},
        targets=[{"position": [11.05, 5.0], "tolerance": 0.1}],
        obstacles=[{"type": "circle", "center": [10.0, 5.0], "radius": 1.0}],
    )
    assert reference_path(scenario).length is None
