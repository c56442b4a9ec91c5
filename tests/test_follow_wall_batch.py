"""The batch follow-wall planner is the scalar planner for every robot: same trajectories, modes and sonar
readings as the per-robot adapter (one FollowWallPlanner per robot), for both variants, moving discs, the
hit memory's ring buffer wrapping, failure round an enclosure, and the safety filter."""

from __future__ import annotations

from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from apfcli.engine.world import World
from apfcli.planners.base import PerRobotPlanners
from apfcli.planners.follow_wall import FollowWallParams, FollowWallPlanner
from apfcli.planners.follow_wall_batch import FollowWallBatch
from apfcli.scenario import PlannerSpec, load_scenario, scenario_from_dict
from apfcli.sim import simulate_many

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
SHOWCASE = ROOT / "apfcli" / "data" / "showcase.yaml"


def free_starts(scenario, count: int, seed: int, margin: float = 0.4) -> np.ndarray:
    """``count`` random starts whose robot disc clears every obstacle (moving discs at t = 0) by ``margin``."""
    rng = np.random.default_rng(seed)
    world = World(scenario)
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    found: list[np.ndarray] = []
    while len(found) < count:
        points = np.column_stack([rng.uniform(xmin, xmax, 64), rng.uniform(ymin, ymax, 64)])
        found.extend(points[world.clearance(points, 0.0) > margin])
    return np.array(found[:count])


def capped(scenario, max_time: float):
    sim = scenario.sim.model_copy(update={"max_time": min(scenario.sim.max_time, max_time)})
    return scenario.model_copy(update={"sim": sim})


def per_robot(cls, world, scenario, params, starts, headings):
    return PerRobotPlanners(cls, world, scenario, params, starts, headings)


def assert_batch_equals_adapter(scenario, starts: np.ndarray, spec: PlannerSpec) -> tuple:
    """Both paths on the same starts, full trajectories: equal to the last bit."""
    batch = simulate_many(scenario, starts, spec, record="full")
    with mock.patch.object(FollowWallPlanner, "for_batch", classmethod(per_robot)):
        alone = simulate_many(scenario, starts, spec, record="full")
    for i in range(len(starts)):
        b, a = batch[i], alone[i]
        assert b.status == a.status, (i, starts[i])
        assert b.steps == a.steps
        assert b.mode == a.mode
        np.testing.assert_array_equal(b.positions, a.positions)
        np.testing.assert_array_equal(b.readings, a.readings)
    return batch, alone


SCENES = [
    ("u-cup.yaml", {}),
    ("room-door-away.yaml", {}),
    ("comb-dead-ends.yaml", {}),
    ("crossing-disc.yaml", {}),
    ("papers/follow-wall-narrow-u-trap.yaml", {"variant": "paper"}),
    ("papers/follow-wall-u-trap.yaml", {}),
    ("benchmark/traffic-s1-001.yaml", {}),
]


@pytest.mark.parametrize(("name", "params"), SCENES)
def test_every_robot_of_the_batch_moves_as_its_own_scalar_planner(name: str, params: dict) -> None:
    scenario = capped(load_scenario(SCENARIOS / name), 40.0)
    base = scenario.planner_spec_for("follow-wall")
    spec = PlannerSpec(name="follow-wall", params={**base.params, **params})
    starts = np.concatenate([[scenario.robot.start], free_starts(scenario, 4, seed=len(name))])
    batch, _ = assert_batch_equals_adapter(scenario, starts, spec)
    modes = {m for i in range(len(starts)) for m in batch[i].mode}
    assert "attract" in modes


def test_the_showcase_with_moving_discs_and_three_targets() -> None:
    scenario = capped(load_scenario(SHOWCASE), 40.0)
    starts = np.concatenate([[scenario.robot.start], free_starts(scenario, 3, seed=3)])
    batch, _ = assert_batch_equals_adapter(scenario, starts, scenario.planner_spec_for("follow-wall"))
    assert batch[0].status == "reached"  # the file's own start reaches all three targets
    assert any("follow_wall" in batch[i].mode for i in range(len(starts)))


def test_a_small_hit_memory_wraps_round_its_ring_buffer_alike() -> None:
    """Two scans of memory (20 points): the ring buffer overwrites its oldest points within seconds. The
    (robots x hit points) tables are cut into blocks of a robot or two."""
    import apfcli.planners.follow_wall_batch as batch_module

    scenario = capped(load_scenario(SCENARIOS / "u-cup.yaml"), 40.0)
    spec = PlannerSpec(name="follow-wall", params={"memory_scans": 2})
    starts = np.concatenate([[scenario.robot.start], free_starts(scenario, 3, seed=5)])
    with mock.patch.object(batch_module, "_BLOCK_ELEMENTS", 40):
        batch, _ = assert_batch_equals_adapter(scenario, starts, spec)
    world = World(scenario)
    params = FollowWallParams(memory_scans=2)
    planner = FollowWallPlanner.for_batch(world, scenario, params, starts, np.zeros(len(starts)))
    assert isinstance(planner, FollowWallBatch) and planner.capacity == 20


def test_failure_round_an_enclosure_and_turning_in_place_alike() -> None:
    walls = [
        {"type": "rectangle", "center": [14, 4], "size": [6.3, 0.3]},
        {"type": "rectangle", "center": [14, 10], "size": [6.3, 0.3]},
        {"type": "rectangle", "center": [11, 7], "size": [0.3, 6.3]},
        {"type": "rectangle", "center": [17, 7], "size": [0.3, 6.3]},
    ]
    scenario = scenario_from_dict(
        {
            "version": 1,
            "name": "enclosed-goal",
            "workspace": {"bounds": [0, 0, 24, 14]},
            "robot": {"start": [3, 7], "max_speed": 1.0},
            "targets": [[14, 7]],
            "obstacles": walls,
            "planner": {"name": "follow-wall"},
            "sim": {"max_time": 120, "stuck_time": 5},
        }
    )
    starts = np.array([[3.0, 7.0], [21.0, 2.0], [14.0, 12.5], [3.0, 12.0]])
    batch, _ = assert_batch_equals_adapter(scenario, starts, PlannerSpec(name="follow-wall"))
    assert sum("failed" in batch[i].mode for i in range(len(starts))) >= 2
    assert all(batch[i].status == "stuck" for i in range(len(starts)))


def test_the_safety_filter_is_applied_to_every_robot_alike() -> None:
    scenario = capped(load_scenario(SCENARIOS / "crossing-disc.yaml"), 20.0)
    spec = PlannerSpec(name="follow-wall", params={"safety_filter": True})
    starts = np.concatenate([[scenario.robot.start], free_starts(scenario, 3, seed=11)])
    assert_batch_equals_adapter(scenario, starts, spec)


def test_outcomes_of_many_robots_equal_the_adapters() -> None:
    """The outcome recorder: status, targets, steps and path length, 20 robots in a trap scene."""
    scenario = capped(load_scenario(SCENARIOS / "room-door-away.yaml"), 20.0)
    spec = scenario.planner_spec_for("follow-wall")
    starts = free_starts(scenario, 20, seed=2)
    batch = simulate_many(scenario, starts, spec)
    with mock.patch.object(FollowWallPlanner, "for_batch", classmethod(per_robot)):
        alone = simulate_many(scenario, starts, spec)
    np.testing.assert_array_equal(batch.status, alone.status)
    np.testing.assert_array_equal(batch.targets_reached, alone.targets_reached)
    np.testing.assert_array_equal(batch.steps, alone.steps)
    np.testing.assert_allclose(batch.path_length, alone.path_length, rtol=0, atol=1e-9)
    assert (batch.path_length > 1.0).all()  # every robot moved


def test_a_subclass_with_its_own_command_gets_the_per_robot_adapter() -> None:
    class Custom(FollowWallPlanner):
        def command(self, obs):
            return super().command(obs)

    scenario = load_scenario(SCENARIOS / "u-cup.yaml")
    world = World(scenario)
    starts = np.array([scenario.robot.start])
    planner = Custom.for_batch(world, scenario, FollowWallParams(), starts, np.zeros(1))
    assert isinstance(planner, PerRobotPlanners)
    planner = FollowWallPlanner.for_batch(world, scenario, FollowWallParams(), starts, np.zeros(1))
    assert isinstance(planner, FollowWallBatch)
