"""The safety filter: any planner's command, filtered, keeps a robot that cannot stop at once off the
static obstacles it would otherwise hit."""

from __future__ import annotations

import pytest
from conftest import ConstantVelocityPlanner, make_scenario

from apfcli.scenario import PlannerSpec
from apfcli.sim import simulate


@pytest.mark.parametrize(
    "robot",
    [
        {"max_speed": 3.0},
        {"max_speed": 3.0, "max_accel": 1.5},
        {"max_speed": 3.0, "max_accel": 1.5, "max_turn_rate": 90.0},
    ],
)
def test_a_robot_driven_at_a_wall_stops_short_of_it_with_the_filter(register_planner, robot) -> None:
    register_planner("constant", ConstantVelocityPlanner)
    scenario = make_scenario(
        robot=robot,
        obstacles=[{"type": "rectangle", "center": [12, 5], "size": [1, 8]}],
        targets=[[19, 5]],
        sim={"max_time": 20.0, "stuck_time": None},
    )
    params = {"velocity": (3.0, 0.0), "safety_margin": 0.0}
    unfiltered = simulate(scenario, PlannerSpec(name="constant", params={**params, "safety_filter": False}))
    assert unfiltered.status == "collision"
    filtered = simulate(scenario, PlannerSpec(name="constant", params={**params, "safety_filter": True}))
    assert filtered.status == "timeout"
    assert filtered.swept_static.min() > 0
    assert filtered.x.max() < 11.5 - 0.2  # stopped before the rectangle's face at x = 11.5


def test_classic_is_unfiltered_unless_asked() -> None:
    # Khatib's field drives a robot that brakes at 1.5 m/s² into the circle it faces (the baseline's known
    # failure); asked for, the filter keeps it clear (it then settles in the local minimum: stuck)
    scenario = make_scenario(
        robot={"max_speed": 3.0, "max_accel": 1.5},
        obstacles=[{"type": "circle", "center": [10, 5], "radius": 1.5}],
    )
    plain = simulate(scenario, PlannerSpec(name="classic", params={"safety_margin": 0.0}))
    asked = simulate(
        scenario, PlannerSpec(name="classic", params={"safety_margin": 0.0, "safety_filter": True})
    )
    assert plain.planner_params["safety_filter"] is None
    assert plain.status == "collision"
    assert asked.status != "collision"
    assert asked.swept_static.min() > 0.1
