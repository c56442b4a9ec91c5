"""Statistics of repeated runs and dynamic-obstacle metrics, against values known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import ConstantVelocityPlanner, make_scenario

from apfcli.metrics import dynamic_metrics, time_to_collision
from apfcli.sim import simulate
from apfcli.statistics import aggregate, bootstrap_interval, median_iqr, wilson_interval


@pytest.mark.parametrize(
    ("successes", "n", "low", "high"),
    [
        (8, 10, 0.4901625, 0.9433178),  # Wilson 1927; e.g. Newcombe 1998, table I
        (0, 10, 0.0, 0.2775328),
        (10, 10, 0.7224672, 1.0),
        (50, 100, 0.4038315, 0.5961685),
    ],
)
def test_wilson_interval_matches_the_closed_form(successes, n, low, high) -> None:
    got = wilson_interval(successes, n)
    assert got[0] == pytest.approx(low, abs=1e-6)
    assert got[1] == pytest.approx(high, abs=1e-6)


def test_bootstrap_interval_of_the_median_is_deterministic_and_has_the_asymptotic_width() -> None:
    rng = np.random.default_rng(0)
    data = rng.normal(10.0, 2.0, 400)
    low, high = bootstrap_interval(data, seed=1)
    assert bootstrap_interval(data, seed=1) == (low, high)
    assert low < float(np.median(data)) < high
    # the median's standard error is sqrt(pi/2) sigma / sqrt(n): a 95 % interval about 3.92 of them wide
    expected = 2 * 1.96 * math.sqrt(math.pi / 2) * 2.0 / math.sqrt(400)
    assert high - low == pytest.approx(expected, rel=0.3)
    assert bootstrap_interval([3.0, 3.0, 3.0]) == (3.0, 3.0)
    assert bootstrap_interval([]) == (None, None)


def test_median_and_iqr() -> None:
    assert median_iqr([1, 2, 3, 4, 5]) == (3.0, 2.0)
    assert median_iqr([]) == (None, None)


def test_aggregate_counts_statuses_and_summarizes_reached_runs_only() -> None:
    rows = [
        {
            "scenario": "s",
            "planner": "p",
            "status": "reached",
            "path_length_ratio": 1.1,
            "time": 10.0,
            "min_clearance": 0.5,
        },
        {
            "scenario": "s",
            "planner": "p",
            "status": "reached",
            "path_length_ratio": 1.3,
            "time": 12.0,
            "min_clearance": 0.3,
        },
        {
            "scenario": "s",
            "planner": "p",
            "status": "stuck",
            "path_length_ratio": None,
            "time": 30.0,
            "min_clearance": 0.4,
        },
        {
            "scenario": "s",
            "planner": "p",
            "status": "collision",
            "path_length_ratio": None,
            "time": 3.0,
            "min_clearance": -0.01,
        },
    ]
    (result,) = aggregate(rows)
    assert result.n == 4 and result.success_rate == 0.5
    assert (result.success_low, result.success_high) == pytest.approx(wilson_interval(2, 4))
    assert result.collision_rate == 0.25 and result.stuck_rate == 0.25 and result.timeout_rate == 0.0
    assert result.time.n == 2 and result.time.median == 11.0
    assert result.path_length_ratio.median == pytest.approx(1.2)
    assert result.min_clearance.n == 4 and result.min_clearance.median == pytest.approx(0.35)


def test_time_to_collision_head_on_is_gap_over_closing_speed() -> None:
    # robot at the origin, disc 5 m ahead, contact at 1 m (radii 0.4 + 0.6), closing at 2 m/s
    ttc = time_to_collision(np.array([-5.0, 0.0]), np.array([2.0, 0.0]), np.array(1.0))
    assert float(ttc) == pytest.approx((5.0 - 1.0) / 2.0)
    # moving apart, parallel, or missing by more than the contact distance: never
    assert float(time_to_collision(np.array([-5.0, 0.0]), np.array([-2.0, 0.0]), np.array(1.0))) == math.inf
    assert float(time_to_collision(np.array([-5.0, 3.0]), np.array([2.0, 0.0]), np.array(1.0))) == math.inf
    assert float(time_to_collision(np.array([-0.5, 0.0]), np.array([0.0, 0.0]), np.array(1.0))) == 0.0


def test_danger_time_of_a_crossing_with_known_geometry(register_planner) -> None:
    # The robot (radius 0.2) drives +x at 1 m/s along y = 5; a disc of radius 0.5 holds still at (10, 6.2):
    # the clearance to it is |p - c| - 0.7, below the danger distance 1.0 while |p - c| < 1.7, i.e. while
    # |x - 10| < sqrt(1.7^2 - 1.2^2) = 1.2042: for 2.408 s, entered once.
    register_planner("constant", ConstantVelocityPlanner)
    scenario = make_scenario(
        obstacles=[{"type": "moving_disc", "radius": 0.5, "waypoints": [[0, 10, 6.2], [1, 10, 6.2]]}],
        targets=[[18, 5]],
        robot={"start": [1.0, 5.0], "radius": 0.2},
        sim={"dt": 0.01},
    )
    run = simulate(scenario, "constant")
    metrics = dynamic_metrics(run, danger_distance=1.0)
    half = math.sqrt(1.7**2 - 1.2**2)
    assert metrics["time_in_danger"] == pytest.approx(2 * half, abs=0.02)
    assert metrics["near_misses"] == 1
    (closest,) = metrics["min_separation"]
    assert closest["separation"] == pytest.approx(1.2 - 0.7, abs=1e-3)
    assert closest["x"] == pytest.approx(10.0, abs=0.01)
    assert metrics["arrival_times"] == [pytest.approx(17.0 - 0.2, abs=1e-9)]


def test_acceleration_and_jerk_of_a_known_trajectory(register_planner) -> None:
    # From rest to 1 m/s under max_accel 2 m/s^2: acceleration 2 for 0.5 s, then 0; the jerk is the step
    # from 2 to 0 within one 0.05 s step.
    register_planner("constant", ConstantVelocityPlanner)
    scenario = make_scenario(robot={"max_accel": 2.0}, targets=[[10, 5]])
    run = simulate(scenario, "constant")
    metrics = dynamic_metrics(run)
    assert metrics["max_acceleration"] == pytest.approx(2.0, abs=1e-9)
    assert metrics["max_jerk"] == pytest.approx(2.0 / 0.05, abs=1e-6)
