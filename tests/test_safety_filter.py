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


@pytest.mark.parametrize(
    "robot",
    [{"max_speed": 3.0}, {"max_speed": 3.0, "max_accel": 1.5}, {"max_speed": 2.0, "max_turn_rate": 90.0}],
)
def test_robots_the_filter_is_said_to_leave_alone_are_left_exactly_alone(robot) -> None:
    import numpy as np

    from apfcli.engine.world import World
    from apfcli.planners.flow_guard import SafetyFilter

    scenario = make_scenario(
        robot=robot,
        obstacles=[
            {"type": "circle", "center": [8, 5], "radius": 1.2},
            {"type": "rectangle", "center": [14, 4], "size": [2, 3], "angle": 20},
            {"type": "moving_disc", "radius": 0.4, "start": [11, 8], "velocity": [0.3, -0.4]},
        ],
    )
    world = World(scenario)
    safety = SafetyFilter(world, scenario.robot.radius + 0.1)
    rng = np.random.default_rng(4)
    positions = np.column_stack([rng.uniform(0.5, 19.5, 600), rng.uniform(0.5, 9.5, 600)])
    positions = positions[world.clearance(positions, 0.0) > 0.05]
    desired = rng.normal(0, 1.5, (len(positions), 2))
    velocities = rng.normal(0, 1.0, (len(positions), 2))
    headings = rng.uniform(-np.pi, np.pi, len(positions))
    discs, disc_velocities = world.moving.state(0.0)
    left = safety.unchanged(positions, desired, velocities, discs, disc_velocities)
    assert 0.1 < left.mean() < 1.0  # both kinds occur in this sample
    for k in np.flatnonzero(left):
        filtered = safety(positions[k], desired[k], velocities[k], headings[k], discs, disc_velocities)
        assert np.array_equal(filtered, desired[k]), k
