"""The simulator: kinematic limits on every step, targets in order, and each way a run can end."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import ConstantVelocityPlanner, WildPlanner, make_scenario

from apfcli.sim import Run, simulate, wrap_angle

DT = 0.05


def step_velocities(run: Run) -> np.ndarray:
    """Velocity (steps, 2) of each full step, from the recorded positions."""
    return np.diff(run.positions, axis=0) / DT


# ---------------------------------------------------------------------------------------------------------
# Kinematic limits


@pytest.mark.parametrize(
    ("max_accel", "max_turn_rate"),
    [(None, None), (2.0, None), (None, 90.0), (2.0, 90.0), (0.5, 720.0)],
)
def test_every_step_respects_the_robot_limits_whatever_the_planner_asks(
    register_planner, max_accel: float | None, max_turn_rate: float | None
) -> None:
    register_planner("wild", WildPlanner)
    max_speed = 1.5
    scenario = make_scenario(
        # Large enough that 20 s at 1.5 m/s from the centre never reaches a wall.
        workspace={"bounds": [-100.0, -100.0, 100.0, 100.0]},
        robot={
            "start": [0.0, 0.0],
            "heading": 0.0,
            "max_speed": max_speed,
            "max_accel": max_accel,
            "max_turn_rate": max_turn_rate,
        },
        targets=[[90.0, 90.0]],
        planner={"name": "wild", "params": {"seed": 11}},
        sim={"dt": DT, "max_time": 20.0, "stuck_time": None},
    )
    run = simulate(scenario)
    assert run.status == "timeout" and run.steps == 400
    commands = np.array(WildPlanner.last.commands)
    assert len(commands) == run.steps
    assert np.linalg.norm(commands, axis=1).max() > 20 * max_speed  # the planner really does ask too much

    velocity = step_velocities(run)
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    np.testing.assert_allclose(run.speed[1:], speed, rtol=0, atol=1e-9)  # recorded speed is the real one
    assert speed.max() <= max_speed + 1e-9
    assert speed.max() > 0.99 * max_speed  # and the limit is reached, so the bound is not vacuous

    if max_accel is not None:
        # Starting at rest: the first step's change is its whole velocity.
        change = np.diff(np.vstack([[0.0, 0.0], velocity]), axis=0)
        change_size = np.hypot(change[:, 0], change[:, 1])
        assert change_size.max() <= max_accel * DT + 1e-9
        assert change_size.max() > 0.99 * max_accel * DT

    turn = np.abs([wrap_angle(b - a) for a, b in zip(run.heading[:-1], run.heading[1:], strict=True)])
    if max_turn_rate is not None:
        max_turn = math.radians(max_turn_rate) * DT
        assert turn.max() <= max_turn + 1e-9
        assert turn.max() > 0.99 * max_turn

    # The heading is the direction of motion whenever the robot moves (judged where the direction of a
    # position difference is accurate to far better than the tolerance).
    moving = speed > 1e-3
    heading_of_motion = np.arctan2(velocity[moving, 1], velocity[moving, 0])
    mismatch = [wrap_angle(a - b) for a, b in zip(run.heading[1:][moving], heading_of_motion, strict=True)]
    assert np.abs(mismatch).max() < 1e-9

    if max_accel is None and max_turn_rate is None:
        # With only a speed limit the robot does what it is told, scaled down to max_speed.
        command_speed = np.linalg.norm(commands, axis=1, keepdims=True)
        expected = commands * np.minimum(1.0, max_speed / np.maximum(command_speed, 1e-300))
        np.testing.assert_allclose(velocity, expected, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------------------------------------
# Targets


def test_targets_are_followed_in_order_each_within_its_tolerance() -> None:
    # The second target, (5, 5), lies on the straight way to the first: passing it early must not count.
    targets = [[15.0, 5.0], {"position": [5.0, 5.0], "tolerance": 0.3}, [10.0, 8.0]]
    scenario = make_scenario(robot={"start": [2.0, 5.0]}, targets=targets, sim={"max_time": 120.0})
    run = simulate(scenario, "classic")
    assert run.status == "reached"
    assert run.targets_reached == 3
    assert (np.diff(run.target) >= 0).all()  # the active index never goes back
    assert set(run.target.tolist()) == {0, 1, 2}
    positions = [np.array(t if isinstance(t, list) else t["position"]) for t in targets]
    tolerances = [0.2, 0.3, 0.2]  # goal_tolerance by default
    # Step m goes from state m to state m + 1 with target run.target[m] active.
    step_distance = [
        [_segment_distance(p, run.positions[m], run.positions[m + 1]) for m in range(run.steps)]
        for p in positions
    ]
    switches = np.flatnonzero(np.diff(run.target))  # the steps at whose end a target was reached
    assert len(switches) == 2
    last_steps = [*switches.tolist(), run.steps - 1]  # the goal is reached by the final step
    for k, m in enumerate(last_steps):
        assert run.target[m] == k
        # The step that reached target k passed within its tolerance...
        assert step_distance[k][m] <= tolerances[k] + 1e-12
        # ...and no earlier step with k active came that close: it counts the first time it can.
        active_before = [step for step in range(m) if run.target[step] == k]
        assert all(step_distance[k][step] > tolerances[k] for step in active_before)
    # Target 1 was passed on the way out while target 0 was active, and did not count then.
    passed_early = [m for m in range(switches[0]) if step_distance[1][m] <= tolerances[1]]
    assert passed_early
    # The robot went out to x = 15 and came back.
    assert run.x.max() > 14.8


def _segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = 0.0 if not ab.any() else min(max(float((point - a) @ ab) / float(ab @ ab), 0.0), 1.0)
    return float(np.linalg.norm(point - (a + s * ab)))


# ---------------------------------------------------------------------------------------------------------
# Statuses


def test_reached_in_an_open_field() -> None:
    scenario = make_scenario(robot={"start": [2.0, 5.0]}, targets=[[18.0, 5.0]])
    run = simulate(scenario, "classic")
    assert run.status == "reached" and run.reached
    assert run.collision is None
    assert run.targets_reached == 1
    assert math.dist((run.x[-1], run.y[-1]), (18.0, 5.0)) <= 0.2 + 1e-12
    # At most 1 m/s over 16 m less the tolerance: it cannot have been quicker than that.
    assert run.t[-1] >= (16.0 - 0.2) / 1.0 - 1e-9
    assert run.clearance.min() > 0 and run.swept_static.min() > 0


# Each case: obstacles, start, velocity, expected contact position, expected label. A constant-velocity
# planner drives straight at the obstacle; the contact is where the centre is robot radius (0.2) from it.
R = 0.2
COLLISION_CASES = {
    "wall": ([], (5.03, 5.0), (1.0, 0.0), (20.0 - R, 5.0), "wall xmax"),
    "wall at an angle": ([], (5.0, 5.0), (-0.6, -0.8), (5.0 - 0.6 * (5.0 - R) / 0.8, R), "wall ymin"),
    "circle": (
        # A distractor first, so that the label has to use the file index.
        [
            {"type": "rectangle", "center": [15.0, 2.0], "size": [1.0, 1.0]},
            {"type": "circle", "center": [8.0, 5.1], "radius": 0.5},
        ],
        (2.0, 5.0),
        (1.0, 0.0),
        (8.0 - math.sqrt((0.5 + R) ** 2 - 0.1**2), 5.0),
        "obstacles[1] (circle)",
    ),
    "rectangle": (
        [{"type": "rectangle", "center": [12.0, 5.0], "size": [2.0, 4.0]}],
        (2.0, 4.0),
        (0.96, 0.28),  # a unit vector; the centre reaches x = 11 - R at y = 4 + (0.28 / 0.96)(11 - R - 2) < 7
        (11.0 - R, 4.0 + (0.28 / 0.96) * (11.0 - R - 2.0)),
        "obstacles[0] (rectangle)",
    ),
}


@pytest.mark.parametrize("case", list(COLLISION_CASES))
def test_collision_stops_at_the_contact_and_names_the_obstacle(register_planner, case: str) -> None:
    register_planner("constant", ConstantVelocityPlanner)
    obstacles, start, velocity, contact, label = COLLISION_CASES[case]
    scenario = make_scenario(
        robot={"start": list(start), "radius": R},
        targets=[[1.0, 9.0]],
        obstacles=obstacles,
        planner={"name": "constant", "params": {"velocity": list(velocity)}},
    )
    run = simulate(scenario)
    assert run.status == "collision" and not run.reached
    assert run.collision is not None
    assert run.collision.obstacle == label
    assert run.collision.position == pytest.approx(contact, abs=1e-6)
    assert (run.x[-1], run.y[-1]) == pytest.approx(contact, abs=1e-6)
    assert abs(run.clearance[-1]) < 1e-6  # touching, not inside, not short of it
    # Speed 1 m/s from the start: the contact time is the distance travelled.
    assert run.collision.t == pytest.approx(math.dist(start, contact), abs=1e-6)
    assert run.t[-1] == pytest.approx(run.collision.t, abs=1e-12)
    assert run.swept_static[:-1].min() >= 0  # every step before the last was clear
    assert abs(run.swept_static[-1]) < 1e-6


def test_collision_with_a_moving_disc(register_planner) -> None:
    register_planner("constant", ConstantVelocityPlanner)
    # Head-on: robot +x at 1 m/s from x = 2, disc -x at 1 m/s from x = 12.03; they touch when the centres
    # are 0.2 + 0.3 apart: t = (10.03 - 0.5) / 2.
    scenario = make_scenario(
        robot={"start": [2.0, 5.0], "radius": R},
        targets=[[1.0, 9.0]],
        obstacles=[
            {"type": "circle", "center": [3.0, 1.0], "radius": 0.5},
            {"type": "moving_disc", "radius": 0.3, "start": [12.03, 5.0], "velocity": [-1.0, 0.0]},
        ],
        planner={"name": "constant", "params": {"velocity": [1.0, 0.0]}},
    )
    run = simulate(scenario)
    t_contact = (10.03 - 0.5) / 2
    assert run.status == "collision"
    assert run.collision.obstacle == "obstacles[1] (moving_disc)"
    assert run.collision.t == pytest.approx(t_contact, abs=1e-6)
    assert run.collision.position == pytest.approx((2.0 + t_contact, 5.0), abs=1e-6)
    assert abs(run.clearance[-1]) < 1e-6
    assert abs(run.swept_moving[-1]) < 1e-6 and run.swept_moving[:-1].min() > 0


def test_a_grazing_collision_is_reported_at_the_contact(register_planner) -> None:
    """The robot dips 1e-8 m into a circle's reach for a quarter of a millimetre of one step."""
    register_planner("constant", ConstantVelocityPlanner)
    depth = 1e-8
    centre = (7.9763, 5.0 + 0.5 + R - depth)
    scenario = make_scenario(
        robot={"start": [2.0, 5.0], "radius": R},
        targets=[[1.0, 9.0]],
        obstacles=[{"type": "circle", "center": list(centre), "radius": 0.5}],
        planner={"name": "constant", "params": {"velocity": [1.0, 0.0]}},
    )
    run = simulate(scenario)
    contact_x = centre[0] - math.sqrt((0.5 + R) ** 2 - (centre[1] - 5.0) ** 2)
    assert run.status == "collision"
    assert run.collision.obstacle == "obstacles[0] (circle)"
    assert run.x[-1] == pytest.approx(contact_x, abs=1e-6)
    assert abs(run.clearance[-1]) < 1e-6


def test_a_collision_names_the_obstacle_touched_first(register_planner) -> None:
    """One long step (1 m) grazes a circle early and would end deep in the wall: the circle is what it hit."""
    register_planner("constant", ConstantVelocityPlanner)
    centre = (9.3, 5.0 + 0.5 + R - 0.01)
    scenario = make_scenario(
        workspace={"bounds": [0.0, 0.0, 10.1, 10.0]},
        robot={"start": [2.0, 5.0], "radius": R, "max_speed": 20.0},
        targets=[[1.0, 9.0]],
        obstacles=[{"type": "circle", "center": list(centre), "radius": 0.5}],
        planner={"name": "constant", "params": {"velocity": [20.0, 0.0]}},
    )
    run = simulate(scenario)
    contact_x = centre[0] - math.sqrt((0.5 + R) ** 2 - (centre[1] - 5.0) ** 2)
    assert run.status == "collision"
    assert run.collision.obstacle == "obstacles[0] (circle)"
    assert run.collision.position == pytest.approx((contact_x, 5.0), abs=1e-6)


def test_timeout_at_max_time() -> None:
    scenario = make_scenario(robot={"start": [2.0, 5.0]}, targets=[[18.0, 5.0]], sim={"max_time": 2.0})
    run = simulate(scenario, "classic")
    assert run.status == "timeout"
    assert run.steps == 40  # 2 s / 0.05 s
    assert run.t[-1] == pytest.approx(2.0, abs=1e-9)
    assert run.targets_reached == 0 and run.collision is None
    assert 1.9 < run.x[-1] - 2.0 <= 2.0 + 1e-9  # full speed most of the way, never faster


def test_classic_is_stuck_in_a_cup_facing_the_goal() -> None:
    # A U open towards the robot (-x) with the goal behind its bottom; symmetric about y = 10, so the
    # robot drives straight in and stops where attraction and the bottom's repulsion balance.
    cup = [[9, 6], [15, 6], [15, 14], [9, 14], [9, 13], [14, 13], [14, 7], [9, 7]]
    stuck_time, max_time = 5.0, 100.0
    scenario = make_scenario(
        workspace={"bounds": [0.0, 0.0, 30.0, 20.0]},
        robot={"start": [3.0, 10.0]},
        targets=[[25.0, 10.0]],
        obstacles=[{"type": "polygon", "points": cup}],
        sim={"max_time": max_time, "stuck_time": stuck_time},
    )
    run = simulate(scenario, "classic")
    assert run.status == "stuck"  # not collision, not timeout
    assert run.collision is None and run.targets_reached == 0
    assert run.swept_static.min() > 0
    x, y = run.x[-1], run.y[-1]
    assert 9.0 < x < 14.0 - R and 7.0 < y < 13.0  # between the arms, in front of the bottom
    # It ends about stuck_time after it stopped making progress (arrived within 0.1 m of where it ended,
    # where it may jitter in place), well before max_time.
    far = np.hypot(run.x - x, run.y - y) > 0.1
    arrived = run.t[np.flatnonzero(far)[-1] + 1]
    assert stuck_time - 0.5 <= run.t[-1] - arrived <= stuck_time + 0.5
    assert run.t[-1] < 0.5 * max_time


def test_reaching_the_goal_before_hitting_something_in_the_same_step_is_reached(register_planner) -> None:
    """A long step (dt = 0.5 s at 1 m/s) enters the goal's tolerance at x = 9.5, then would touch the wall at
    x = 9.8: the run ends reached, at the tolerance boundary, not as a collision."""
    register_planner("constant", ConstantVelocityPlanner)
    scenario = make_scenario(
        workspace={"bounds": [0.0, 0.0, 10.0, 10.0]},
        robot={"start": [9.2, 5.0], "radius": 0.2},
        targets=[{"position": [9.6, 5.0], "tolerance": 0.1}],
        planner={"name": "constant", "params": {"velocity": [1.0, 0.0]}},
        sim={"dt": 0.5},
    )
    run = simulate(scenario)
    assert run.status == "reached" and run.collision is None
    assert run.x[-1] == pytest.approx(9.5, abs=1e-9)
    assert run.t[-1] == pytest.approx(0.3, abs=1e-9)


def test_two_targets_passed_in_one_step_both_count(register_planner) -> None:
    register_planner("constant", ConstantVelocityPlanner)
    scenario = make_scenario(
        robot={"start": [2.0, 5.0]},
        targets=[[2.3, 5.0], [2.6, 5.0], [18.0, 5.0]],
        planner={"name": "constant", "params": {"velocity": [1.0, 0.0]}},
        sim={"dt": 1.0, "max_time": 3.0},
    )
    run = simulate(scenario)
    assert run.targets_reached == 2
    assert list(run.target[:2]) == [0, 2]  # after the first step the third target is active


class TwoPointsPlanner(ConstantVelocityPlanner):
    """Rests at the start, drives 0.45 m at t = 13.5 s, then rests again."""

    def command(self, obs):
        from apfcli.planners.base import Command

        if 13.5 <= obs.t < 13.95 - 1e-9:
            return Command(np.array([1.0, 0.0]))
        return Command(np.zeros(2))


def test_a_robot_resting_at_two_close_points_is_stuck(register_planner) -> None:
    """13.5 s at A, then 1.5 s at B, 0.45 m away: all within a circle of radius 0.225 < stuck_radius."""
    register_planner("two-points", TwoPointsPlanner)
    scenario = make_scenario(planner={"name": "two-points"}, sim={"stuck_time": 15.0, "stuck_radius": 0.25})
    run = simulate(scenario)
    assert run.status == "stuck"
    assert run.t[-1] <= 15.3  # declared as soon as the 15 s window fits, not later


def test_stuck_time_shorter_than_crossing_the_stuck_circle_is_refused() -> None:
    from apfcli.scenario import ScenarioError

    with pytest.raises(ScenarioError, match="stuck_time"):
        make_scenario(sim={"stuck_time": 0.02})
