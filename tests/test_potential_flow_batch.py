"""The batch potential-flow planner is the scalar planner for every robot: the same trajectories and modes as
the per-robot adapter (one PotentialFlowPlanner per robot, each the planner of a run alone), to the last bit,
on bundled scenes with moving discs, polygons, waypoints, stagnation escapes and kinematic limits, for both
variants (`apf` with panels, `paper`)."""

from __future__ import annotations

from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from apfcli.planners.base import PerRobotPlanners, robot_scenario
from apfcli.planners.potential_flow import PotentialFlowPlanner
from apfcli.planners.potential_flow.batch import PotentialFlowBatch
from apfcli.scenario import PlannerSpec, load_scenario
from apfcli.sim import simulate, simulate_many
from tests.test_follow_wall_batch import capped, free_starts

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def per_robot(cls, world, scenario, params, starts, headings):
    return PerRobotPlanners(cls, world, scenario, params, starts, headings)


def assert_batch_equals_adapter(scenario, starts: np.ndarray, spec: PlannerSpec) -> list:
    batch = simulate_many(scenario, starts, spec, record="full")
    with mock.patch.object(PotentialFlowPlanner, "for_batch", classmethod(per_robot)):
        alone = simulate_many(scenario, starts, spec, record="full")
    for i in range(len(starts)):
        b, a = batch[i], alone[i]
        assert b.status == a.status, (i, starts[i])
        assert b.steps == a.steps, (i, starts[i])
        assert list(b.mode) == list(a.mode), (i, starts[i])
        np.testing.assert_array_equal(b.positions, a.positions)
        np.testing.assert_array_equal(b.commanded, a.commanded)
        np.testing.assert_array_equal(b.heading, a.heading)
    return batch


@pytest.mark.parametrize(
    ("name", "count", "max_time"),
    [
        ("single-cylinder", 5, 25.0),
        ("u-cup", 6, 30.0),
        ("crossing-disc", 5, 25.0),  # a moving disc: doublets and the guard's disc constraints
        ("waypoint-disc", 5, 30.0),  # sub-targets (new legs mid-run) and a disc on waypoints
        ("room-door-away", 4, 30.0),
        ("benchmark/polygons-s1-000", 4, 25.0),
    ],
)
def test_batch_equals_per_robot_planners(name, count, max_time):
    scenario = capped(load_scenario(SCENARIOS / f"{name}.yaml"), max_time)
    starts = free_starts(scenario, count, seed=3)
    batch = assert_batch_equals_adapter(scenario, starts, PlannerSpec(name="potential-flow"))
    assert any(run.status == "reached" for run in batch)


def test_the_vectorized_path_is_taken_and_escapes_are_covered():
    """waypoint-disc from these starts has a stagnation escape (the `vortex` mode) in the batch; the batch
    object is the vectorized one, not the adapter."""
    scenario = capped(load_scenario(SCENARIOS / "waypoint-disc.yaml"), 30.0)
    starts = free_starts(scenario, 5, seed=3)
    batch = assert_batch_equals_adapter(scenario, starts, PlannerSpec(name="potential-flow"))
    assert sum(int(np.sum(np.asarray(run.mode) == "vortex")) for run in batch) > 0
    from apfcli.engine.world import World

    params = PotentialFlowPlanner.Params()
    planner = PotentialFlowPlanner.for_batch(World(scenario), scenario, params, starts, np.zeros(len(starts)))
    assert isinstance(planner, PotentialFlowBatch)
    assert len(planner.templates) == 1  # one panel model for every start


def test_vortices_switched_on_are_stepped_like_the_scalar_planner():
    """`vortex: always` puts a vortex on every body: every robot takes the scalar route, the winding
    counter included; explicit circulations likewise."""
    scenario = capped(load_scenario(SCENARIOS / "single-cylinder.yaml"), 15.0)
    starts = free_starts(scenario, 3, seed=5)
    assert_batch_equals_adapter(
        scenario, starts, PlannerSpec(name="potential-flow", params={"vortex": "always"})
    )


def test_kinematic_limits_and_relaunches():
    """Acceleration and turn-rate limits: the guard's kinematics check (by the scalar code) on top of the
    masked projections."""
    scenario = capped(load_scenario(SCENARIOS / "u-cup.yaml"), 25.0)
    robot = scenario.robot.model_copy(update={"max_accel": 1.5, "max_turn_rate": 90.0})
    scenario = scenario.model_copy(update={"robot": robot})
    starts = free_starts(scenario, 4, seed=7)
    assert_batch_equals_adapter(scenario, starts, PlannerSpec(name="potential-flow"))


def test_robot_of_a_batch_equals_its_run_alone():
    """The issue's bar against `simulate` of the robot's own scenario (the scalar planner): status, targets,
    time and path length to 1e-9 (here they are equal)."""
    scenario = capped(load_scenario(SCENARIOS / "crossing-disc.yaml"), 25.0)
    starts = free_starts(scenario, 3, seed=11)
    outcomes = simulate_many(scenario, starts, "potential-flow")
    headings = np.arctan2(*(scenario.targets[0].position - starts).T[::-1])
    for i, start in enumerate(starts):
        run = simulate(robot_scenario(scenario, start, float(headings[i])), "potential-flow")
        assert outcomes.status[i] == run.status
        assert outcomes.targets_reached[i] == run.targets_reached
        assert abs(outcomes.time[i] - run.t[-1]) <= 1e-9
        assert abs(outcomes.path_length[i] - float(np.hypot(*np.diff(run.positions, axis=0).T).sum())) <= 1e-9


def test_other_variants_and_a_batch_of_one_use_the_adapter():
    from apfcli.engine.world import World

    scenario = load_scenario(SCENARIOS / "single-cylinder.yaml")
    world = World(scenario)
    two = np.array([scenario.robot.start, [1.0, 1.0]], dtype=float)
    for params in (
        {"obstacle_model": "ellipses"},
        {"variant": "paper", "safety_filter": True},
        {"safety_filter": True},
    ):
        validated = PotentialFlowPlanner.Params.model_validate(params)
        planner = PotentialFlowPlanner.for_batch(world, scenario, validated, two, np.zeros(2))
        assert isinstance(planner, PerRobotPlanners), params
    one = PotentialFlowPlanner.for_batch(world, scenario, PotentialFlowPlanner.Params(), two[:1], np.zeros(1))
    assert isinstance(one, PerRobotPlanners)  # `apf run` is the scalar planner itself


def test_starts_that_change_the_panel_model_get_their_own():
    """A start in a corner of the box that the corner rounding would cut off makes the planner round that
    corner less (PanelField): those robots get a model of their own, the one their run alone builds."""
    from apfcli.engine.world import World

    scenario = capped(load_scenario(SCENARIOS / "single-cylinder.yaml"), 12.0)
    starts = np.array([[1.5, 6.4], [0.33, 0.33], [19.66, 11.66], [5.0, 5.0]])
    world = World(scenario)
    assert (world.clearance(starts, 0.0) > 0).all()
    batch = PotentialFlowPlanner.for_batch(
        world, scenario, PotentialFlowPlanner.Params(), starts, np.zeros(4)
    )
    assert len(batch.templates) == 2
    assert batch.group.tolist() == [0, 1, 1, 0]
    for r in (0, 1):
        alone = PotentialFlowPlanner(
            world, robot_scenario(scenario, starts[r], 0.0), PotentialFlowPlanner.Params()
        )
        shared = batch.templates[batch.group[r]].panels
        assert shared.corner_radius == alone.panels.corner_radius
        np.testing.assert_array_equal(shared.model.z1, alone.panels.model.z1)
    assert batch.templates[0].panels.corner_radius > batch.templates[1].panels.corner_radius
    assert_batch_equals_adapter(scenario, starts, PlannerSpec(name="potential-flow"))


@pytest.mark.parametrize(
    ("name", "params"),
    [
        (
            "papers/potential-flow-fig3-vortices",
            {"variant": "paper", "initial_speed": 1.2, "circulations": {0: 1.55, 1: 1.74}},
        ),
        ("papers/potential-flow-fig4-moving-obstacle", {"variant": "paper"}),  # doublets, chasing domain
        ("papers/potential-flow-fig4a-chasing-domain", {"variant": "paper", "chasing_domain": False}),
        ("papers/potential-flow-fig5-complex", {"variant": "paper", "initial_speed": 0.8}),  # many bodies
        ("waypoint-disc", {"variant": "paper", "speed_model": "max_speed_mw"}),  # legs, braking M_W
    ],
)
def test_paper_variant_batch_equals_per_robot_planners(name, params):
    from apfcli.engine.world import World
    from apfcli.planners.potential_flow.batch import PaperBatch

    scenario = capped(load_scenario(SCENARIOS / f"{name}.yaml"), 25.0)
    starts = free_starts(scenario, 5, seed=3)
    validated = PotentialFlowPlanner.Params.model_validate(params)
    batch = PotentialFlowPlanner.for_batch(
        World(scenario), scenario, validated, starts, np.zeros(len(starts))
    )
    assert isinstance(batch, PaperBatch)
    assert_batch_equals_adapter(scenario, starts, PlannerSpec(name="potential-flow", params=params))


def test_robots_in_another_free_space_component_get_its_model():
    """A closed room: the robots inside plan in the room's free space (no body), those outside round the
    room (one body); two models, different numbers of vortices, each robot equal to its run alone."""
    from apfcli.engine.world import World
    from apfcli.scenario import scenario_from_dict

    walls = [
        [[8, 3], [14, 3], [14, 3.4], [8, 3.4]],
        [[8, 8.6], [14, 8.6], [14, 9], [8, 9]],
        [[8, 3], [8.4, 3], [8.4, 9], [8, 9]],
        [[13.6, 3], [14, 3], [14, 9], [13.6, 9]],
    ]
    scenario = scenario_from_dict(
        {
            "version": 1,
            "name": "closed-room",
            "workspace": {"bounds": [0, 0, 20, 12]},
            "robot": {"start": [1.5, 6.0], "max_speed": 1.0, "radius": 0.2},
            "targets": [[18.0, 6.0]],
            "obstacles": [{"type": "polygon", "points": w} for w in walls],
            "planner": {"name": "potential-flow"},
            "sim": {"dt": 0.05, "max_time": 8.0},
        }
    )
    starts = np.array([[1.5, 6.0], [11.0, 6.0], [2.0, 2.0], [11.5, 5.0]])
    batch = PotentialFlowPlanner.for_batch(
        World(scenario), scenario, PotentialFlowPlanner.Params(), starts, np.zeros(4)
    )
    assert batch.group.tolist() == [0, 1, 0, 1]
    assert [len(t.bodies) for t in batch.templates] == [1, 0]
    assert_batch_equals_adapter(scenario, starts, PlannerSpec(name="potential-flow"))


@pytest.mark.parametrize("chunk_rows", [None, 5])
def test_shots_stepped_together_equal_each_shot_alone(chunk_rows):
    """The lockstep shooting (apfcli.planners.potential_flow.shooting) gives every leg the streamline lengths
    of its shot alone, to the last bit, with and without circulations and with the kernel's rows cut into
    chunks (a small CHUNK_ELEMENTS stands in for a large scene); stopping a shot once no live streamline
    can succeed changes none of them."""
    from apfcli.flow import panels as flow_panels
    from apfcli.planners.potential_flow import shooting
    from apfcli.planners.potential_flow.shooting import _lockstep
    from apfcli.world import World

    scenario = load_scenario(SCENARIOS / "u-cup.yaml")
    planner = PotentialFlowPlanner(World(scenario), scenario, PotentialFlowPlanner.Params())
    field = planner.panels
    requests = []
    for start in free_starts(scenario, 5, seed=7):
        source = field.fluid_point(complex(*start))
        for gamma in (0.0, 0.4):
            requests.append((source, field.sinks[0], np.full(len(planner.bodies), gamma), 0.2))
    patch = (
        mock.patch.object(flow_panels, "CHUNK_ELEMENTS", chunk_rows * field.model.n_panels)
        if chunk_rows
        else mock.patch.object(flow_panels, "CHUNK_ELEMENTS", flow_panels.CHUNK_ELEMENTS)
    )
    with patch:
        departures, together = _lockstep(field, requests)
        alone = np.concatenate([_lockstep(field, [request])[1] for request in requests])
        with mock.patch.object(shooting, "EARLY_STOP", False):  # every streamline stepped to its end
            every_step = np.concatenate([_lockstep(field, [request])[1] for request in requests])
    np.testing.assert_array_equal(together, alone)
    np.testing.assert_array_equal(together, every_step)
    assert np.isfinite(together).any(axis=1).all()  # every leg has a streamline that reaches the goal
    assert departures == [field.shoot(*request) for request in requests]
    assert all(d is not None and abs(abs(d) - 1.0) < 1e-12 for d in departures)
