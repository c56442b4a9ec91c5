"""The classic Khatib planner where the literature says it works and where it says it fails."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from apfcli.metrics import compute_metrics
from apfcli.scenario import load_scenario, scenario_from_dict
from apfcli.sim import simulate

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def run_classic(name: str):
    scenario = load_scenario(SCENARIOS / f"{name}.yaml")
    run = simulate(scenario, "classic")
    return scenario, run, compute_metrics(run)


@pytest.mark.parametrize("name", ["open-field", "single-cylinder"])
def test_classic_reaches_open_scenes_without_collision(name: str) -> None:
    scenario, run, metrics = run_classic(name)
    assert run.status == "reached"
    assert metrics["targets_reached"] == len(scenario.targets)
    assert metrics["min_clearance"] > 0.0
    # Gradient descent in an open scene stays close to the shortest path.
    assert 0.95 < metrics["path_length_ratio"] < 1.15


def test_classic_is_stuck_inside_the_u_cup() -> None:
    scenario, run, metrics = run_classic("u-cup")
    assert run.status == "stuck"  # not collision, not a timeout after a long wait
    assert run.t[-1] < 0.5 * scenario.sim.max_time
    assert metrics["min_clearance"] > 0.0
    # It stopped inside the cup, between the arms, in front of the bottom wall (x from 9 to 13, y 4 to 10).
    x, y = run.x[-1], run.y[-1]
    assert 9.0 < x < 13.0 and 4.0 < y < 10.0
    # ...which is a local minimum: the distance to the goal is far larger than the tolerance.
    assert math.dist((x, y), scenario.targets[-1].position) > 7.0


def test_classic_settles_short_of_a_goal_near_an_obstacle_where_forces_balance() -> None:
    """GNRON: on the line through the obstacle centre and the goal, the robot stops where
    k·δ = η(1/ρ − 1/ρ0)/ρ² (attraction back to the goal equals repulsion), δ the overshoot above the goal."""
    scenario, run, metrics = run_classic("goal-near-obstacle")
    params = scenario.planner.params
    k, eta, rho0 = params["k"], params["eta"], params["rho0"]
    inflation = scenario.robot.radius + 0.1  # the default safety margin
    centre_y, obstacle_r = 5.0, 1.0
    goal_y = scenario.targets[0].position[1]
    rho_goal = goal_y - centre_y - obstacle_r - inflation

    def balance(delta: float) -> float:
        rho = rho_goal + delta
        return k * delta - eta * (1 / rho - 1 / rho0) / rho**2

    delta = brentq(balance, 1e-6, rho0 - rho_goal)
    assert run.status == "stuck"
    assert run.x[-1] == pytest.approx(10.0, abs=1e-6)  # symmetric: it stays on the line
    assert run.y[-1] - goal_y == pytest.approx(delta, abs=0.02)
    assert metrics["min_clearance"] > 0.0


def test_classic_stalls_in_front_of_a_cylinder_on_the_centre_line() -> None:
    """Exactly on the axis the repulsion has no sideways part: the robot stops in front of the cylinder."""
    data = {
        "version": 1,
        "name": "on-axis",
        "workspace": {"bounds": [0, 0, 20, 12]},
        "robot": {"start": [1.0, 6.0], "max_speed": 1.2},
        "targets": [[18.0, 6.0]],
        "obstacles": [{"type": "circle", "center": [10.0, 6.0], "radius": 1.5}],
        "planner": {"name": "classic"},
        "sim": {"max_time": 60, "stuck_time": 8},
    }
    run = simulate(scenario_from_dict(data))
    assert run.status == "stuck"
    assert run.y[-1] == pytest.approx(6.0, abs=1e-9)
    # In front of the cylinder, outside its inflated radius, within the influence distance.
    gap = 10.0 - 1.5 - run.x[-1]
    assert 0.3 < gap < 0.3 + 2.0


def test_classic_field_is_the_negative_gradient_of_khatibs_potential() -> None:
    """The vectorized field equals −∇(U_a + Σ U_i) by central finite differences of the potential."""
    from apfcli.planners.classic import ClassicPlanner
    from apfcli.world import World

    data = {
        "version": 1,
        "name": "field",
        "workspace": {"bounds": [0, 0, 20, 12]},
        "robot": {"start": [1.0, 1.0], "max_speed": 1.0},
        "targets": [[18.0, 6.0]],
        "obstacles": [
            {"type": "circle", "center": [8.0, 6.0], "radius": 1.0},
            {"type": "polygon", "points": [[12, 2], [15, 2], [15, 5], [13, 5], [13, 3], [12, 3]]},
        ],
    }
    scenario = scenario_from_dict(data)
    world = World(scenario)
    planner = ClassicPlanner.from_spec(world, scenario, {"eta": 2.0, "rho0": 2.5})
    inflation = planner.inflation

    def potential(points: np.ndarray) -> np.ndarray:
        attraction = 0.5 * 1.0 * np.sum((points - np.array([18.0, 6.0])) ** 2, axis=1)
        distance, _ = world.distances(points, 0.0)
        rho = distance - inflation
        repulsion = np.where(rho <= 2.5, 0.5 * 2.0 * (1 / rho - 1 / 2.5) ** 2, 0.0)
        return attraction + repulsion.sum(axis=1)

    rng = np.random.default_rng(3)
    points = np.column_stack([rng.uniform(3, 17, 300), rng.uniform(1, 11, 300)])
    clear = world.static.min_distance(points) - inflation > 0.2
    points = points[clear]
    h = 1e-6
    gradient = np.column_stack(
        [
            (potential(points + [h, 0]) - potential(points - [h, 0])) / (2 * h),
            (potential(points + [0, h]) - potential(points - [0, h])) / (2 * h),
        ]
    )
    field = planner.field(points, 0.0)
    np.testing.assert_allclose(field, -gradient, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("eta", [1.0, 0.37, 250.0])
def test_the_repulsions_magnitude_is_khatibs_where_to_the_bit(eta: float) -> None:
    # ClassicPlanner._repulsion takes max(closeness, 0) / (rho * rho) for the textbook
    # where(rho <= rho0, closeness / rho**2, 0): the same bits for every clearance, at rho0 and its
    # neighbours, at the floor and for an unseen obstacle (+inf) included
    from conftest import make_scenario

    from apfcli.engine.world import World
    from apfcli.planners.classic import _RHO_FLOOR, ClassicParams, ClassicPlanner

    scenario = make_scenario()
    rho0 = 2.0
    planner = ClassicPlanner(World(scenario), scenario, ClassicParams(rho0=rho0, eta=eta))
    rng = np.random.default_rng(5)
    rho = np.concatenate(
        [
            rng.uniform(_RHO_FLOOR, 3 * rho0, 20_000),
            np.exp(rng.uniform(-7, 3, 5_000)),
            [_RHO_FLOOR, rho0, np.nextafter(rho0, 0), np.nextafter(rho0, 9), 1e7, np.inf],
        ]
    ).reshape(-1, 2)
    distance = rho + planner.inflation  # _repulsion subtracts the inflation again (rounding: any rho will do)
    gradient = rng.normal(size=(*distance.shape, 2))
    got = planner._repulsion(distance, gradient)
    rho = np.maximum(distance - planner.inflation, _RHO_FLOOR)
    closeness = eta * (1.0 / rho - 1.0 / rho0)
    textbook = np.where(rho <= rho0, closeness / rho**2, 0.0)
    assert got.tobytes() == np.einsum("nk,nkj->nj", textbook, gradient).tobytes()
