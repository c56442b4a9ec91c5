"""Checking a run's metrics against `expect` (SCENARIO_FORMAT.md, "Expectations"), on made-up metrics."""

from __future__ import annotations

import pytest

from apfcli.expectations import Failure, check_expectations
from apfcli.scenario import scenario_from_dict

# Metrics of a run that reached its goal without collision; each test changes what it needs.
GOOD_RUN = {
    "status": "reached",
    "reached": True,
    "collision_free": True,
    "time": 12.5,
    "path_length": 14.0,
    "path_length_ratio": 1.25,
    "min_clearance": 0.3,
}


def scenario_expecting(expect: dict):
    return scenario_from_dict(
        {
            "version": 1,
            "name": "expectations",
            "workspace": {"bounds": [0, 0, 10, 10]},
            "robot": {"start": [1, 1], "max_speed": 1.0},
            "targets": [[8, 8]],
            "expect": expect,
        }
    )


def failures(expect: dict, planner: str = "classic", **metrics) -> list[Failure]:
    return check_expectations(scenario_expecting(expect), planner, {**GOOD_RUN, **metrics})


def test_no_expectations_never_fail():
    assert failures({}, status="collision", reached=False, collision_free=False) == []


def test_all_conditions_met():
    expect = {
        "all": {
            "reached": True,
            "collision_free": True,
            "status": "reached",
            "max_time": 12.5,  # limits are inclusive
            "max_path_length": 14.0,
            "max_path_length_ratio": 1.25,
            "min_clearance": 0.3,
        }
    }
    assert failures(expect) == []


@pytest.mark.parametrize(
    ("condition", "expected", "metrics", "measured"),
    [
        ("reached", True, {"reached": False, "status": "stuck"}, False),
        ("collision_free", True, {"collision_free": False}, False),
        ("status", "stuck", {}, "reached"),
        ("max_time", 10, {"time": 12.5}, 12.5),
        ("max_path_length", 13.9, {}, 14.0),
        ("max_path_length_ratio", 1.2, {}, 1.25),
        ("min_clearance", 0.31, {}, 0.3),
    ],
)
def test_each_broken_condition_is_reported_with_the_measured_value(condition, expected, metrics, measured):
    [failure] = failures({"all": {condition: expected}}, **metrics)
    assert (failure.condition, failure.expected, failure.measured) == (condition, expected, measured)
    assert str(failure).startswith(f"{condition}: expected ")
    assert str(failure).endswith(f"measured {measured!r}")


def test_failure_messages_say_which_way_the_limit_goes():
    messages = [str(f) for f in failures({"all": {"max_time": 10, "min_clearance": 0.5, "reached": False}})]
    assert messages == [
        "reached: expected False, measured True",
        "max_time: expected <= 10.0, measured 12.5",
        "min_clearance: expected >= 0.5, measured 0.3",
    ]


def test_measured_values_are_rounded_for_reading():
    [failure] = failures({"all": {"max_time": 10}}, time=12.499999999999986)
    assert failure.measured == 12.5


def test_missing_reference_path_breaks_a_ratio_limit():
    """No shortest path (ratio None) cannot be shown to meet a ratio limit."""
    [failure] = failures({"all": {"max_path_length_ratio": 2}}, path_length_ratio=None)
    assert failure.measured is None


def test_planner_entry_overrides_all_for_that_planner_only():
    expect = {"all": {"reached": True, "collision_free": True}, "classic": {"reached": False}}
    stuck = {"reached": False, "status": "stuck"}
    # classic is expected to fail to reach, and does: nothing broken.
    assert failures(expect, "classic", **stuck) == []
    # Another planner falls under `all`, which wants the goal reached.
    [failure] = failures(expect, "other", **stuck)
    assert (failure.condition, failure.measured) == ("reached", False)
    # `collision_free` from `all` still applies to classic.
    [failure] = failures(expect, "classic", collision_free=False, **stuck)
    assert failure.condition == "collision_free"


def test_several_broken_conditions_are_all_reported():
    broken = failures(
        {"all": {"reached": True, "collision_free": True, "max_time": 5}},
        reached=False,
        collision_free=False,
        status="collision",
    )
    assert [f.condition for f in broken] == ["reached", "collision_free", "max_time"]
