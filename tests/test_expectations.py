"""Checking a run's metrics against `expect` (docs/scenario-format.md, "Expectations"), on made-up metrics."""

from __future__ import annotations

import pytest

from apfcli.expectations import Failure, check_expectations
from apfcli.scenario import scenario_from_dict
from apfcli.scenario.errors import yaml_repr

# Metrics of a run that reached its goal without collision; each test changes what it needs.
GOOD_RUN = {
    "status": "reached",
    "reached": True,
    "collision_free": True,
    "time": 12.5,
    "path_length": 14.0,
    "path_length_ratio": 1.25,
    "min_clearance": 0.3,
    "min_clearance_static": 0.3,
    "min_clearance_moving": 0.8,
    "escapes": 2,
    "targets_reached": 1,
    "collision": None,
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
    assert str(failure).endswith(f"measured {yaml_repr(measured)}")


def test_failure_messages_say_which_way_the_limit_goes():
    messages = [str(f) for f in failures({"all": {"max_time": 10, "min_clearance": 0.5, "reached": False}})]
    assert messages == [
        "reached: expected false, measured true",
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


def test_messages_speak_yaml():
    [failure] = failures({"all": {"max_path_length_ratio": 2}}, path_length_ratio=None, reached=False)
    assert str(failure) == "max_path_length_ratio: expected <= 2.0, measured null (goal not reached)"
    [failure] = failures({"all": {"collision_free": True}}, collision_free=False, status="collision")
    assert str(failure) == "collision_free: expected true, measured false"


@pytest.mark.parametrize(
    ("condition", "expected", "metrics", "measured"),
    [
        ("min_clearance_moving", 1.0, {}, 0.8),
        ("min_clearance_static", 0.5, {}, 0.3),
        ("min_escapes", 3, {}, 2),
        ("max_escapes", 1, {}, 2),
        ("targets_reached", 2, {}, 1),
        ("targets_reached", 0, {}, 1),  # exact, not a minimum
    ],
)
def test_paper_claim_conditions_fail_with_the_measured_value(condition, expected, metrics, measured):
    [failure] = failures({"all": {condition: expected}}, **metrics)
    assert (failure.condition, failure.expected, failure.measured) == (condition, expected, measured)


def test_paper_claim_conditions_met():
    expect = {
        "all": {
            "min_clearance_moving": 0.8,  # inclusive
            "min_clearance_static": 0.3,
            "min_escapes": 2,
            "max_escapes": 2,
            "targets_reached": 1,
        }
    }
    assert failures(expect) == []


def test_moving_clearance_is_met_without_moving_discs():
    assert failures({"all": {"min_clearance_moving": 0.5}}, min_clearance_moving=None) == []


def test_escape_counts_do_not_need_the_goal():
    assert failures({"all": {"max_escapes": 3}}, reached=False, status="stuck") == []


COLLIDED = {"status": "collision", "reached": False, "collision_free": False}


def test_a_collision_fails_min_clearance_even_when_the_clearance_rounds_to_zero():
    # 13 of 538 collisions in the runs recorded a swept minimum of up to +2.3e-15.
    hit = {"obstacle": "obstacles[1] (circle)", "t": 3.0, "x": 1.0, "y": 1.0}
    [failure] = failures({"all": {"min_clearance": 0}}, **COLLIDED, min_clearance=2.3e-15, collision=hit)
    assert (failure.condition, failure.measured) == ("min_clearance", 0.0)
    assert (
        str(failure) == "min_clearance: expected >= 0.0, measured 0.0 (collision with obstacles[1] (circle))"
    )


def test_a_collision_fails_the_clearance_condition_of_its_kind_only():
    static_hit = {"obstacle": "wall xmax", "t": 3.0, "x": 1.0, "y": 1.0}
    moving_hit = {"obstacle": "obstacles[2] (moving_disc)", "t": 3.0, "x": 1.0, "y": 1.0}
    expect = {"all": {"min_clearance_static": 0, "min_clearance_moving": 0}}
    [failure] = failures(expect, **COLLIDED, min_clearance_static=1e-16, collision=static_hit)
    assert failure.condition == "min_clearance_static"
    [failure] = failures(expect, **COLLIDED, min_clearance_moving=1e-16, collision=moving_hit)
    assert failure.condition == "min_clearance_moving"


def test_new_conditions_are_refused_with_the_wrong_type():
    from apfcli.scenario import ScenarioError

    with pytest.raises(ScenarioError, match="min_escapes"):
        scenario_expecting({"all": {"min_escapes": 1.5}})
    with pytest.raises(ScenarioError, match="targets_reached"):
        scenario_expecting({"all": {"targets_reached": -1}})


def test_added_conditions_stay_out_of_the_dump_until_given():
    # The scenario hash (apf batch --resume) is computed from the dump: an older file's must not change.
    old = scenario_expecting({"all": {"reached": True}})
    assert set(old.model_dump()["expect"]["all"]) == {
        "reached",
        "collision_free",
        "status",
        "max_time",
        "max_path_length",
        "max_path_length_ratio",
        "min_clearance",
    }
    new = scenario_expecting({"all": {"min_escapes": 1}})
    assert new.model_dump()["expect"]["all"]["min_escapes"] == 1
    assert scenario_from_dict(new.model_dump()) == new


def test_the_side_conditions_check_the_paths_extent() -> None:
    from conftest import make_scenario

    from apfcli.expectations import check_expectations

    scenario = make_scenario(
        expect={"all": {"passes_north_of": 3.0, "passes_west_of": 1.0}, "classic": {"passes_south_of": -1.0}}
    )
    metrics = {
        "path_max_y": 6.1,
        "path_min_y": 0.0,
        "path_min_x": 0.5,
        "path_max_x": 20.0,
        "status": "reached",
    }
    failures = check_expectations(scenario, "classic", metrics)
    assert [f.condition for f in failures] == ["passes_south_of"]
    assert str(failures[0]) == "passes_south_of: expected <= -1.0, measured 0.0"
    assert check_expectations(scenario, "boot-point", metrics) == []
    metrics["path_max_y"] = 2.9
    assert [f.condition for f in check_expectations(scenario, "boot-point", metrics)] == ["passes_north_of"]


def test_the_straightening_condition_needs_a_straightened_path() -> None:
    from conftest import make_scenario

    from apfcli.expectations import check_expectations

    scenario = make_scenario(expect={"all": {"max_straightening_ratio": 0.97}})
    assert check_expectations(scenario, "boot-point", {"straightening_ratio": 0.94}) == []
    (failure,) = check_expectations(scenario, "boot-point", {"straightening_ratio": 0.99})
    assert str(failure) == "max_straightening_ratio: expected <= 0.97, measured 0.99"
    (failure,) = check_expectations(scenario, "classic", {})
    assert failure.note == "the path was not straightened"
