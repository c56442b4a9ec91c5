"""`sensing_range` (docs/algorithms.md §6.8): every planner ignores the obstacles beyond it and reacts to those
within it; the simulator still sees every collision; the batch paths equal the single runs."""

from __future__ import annotations

import math
from unittest import mock

import numpy as np
import pytest

from apfcli.engine.world import World
from apfcli.planners import load_planner_class
from apfcli.planners.base import Observation, PerRobotPlanners
from apfcli.planners.classic import ClassicPlanner
from apfcli.planners.follow_wall import FollowWallPlanner
from apfcli.scenario import PlannerSpec
from apfcli.sim import simulate_many
from tests.conftest import make_scenario

PLANNERS = ["classic", "follow-wall", "boot-point", "potential-flow"]
ROBOT = np.array([5.0, 5.0])
# A circle ahead of the robot, its surface 1.5 m from the robot centre: inside classic's rho0 (2 m beyond
# the 0.3 m inflation) and the sonars' 5 m, so that every planner reacts to it when it sees it.
CIRCLE = {"type": "circle", "center": [7.0, 5.2], "radius": 0.5}
SURFACE = float(np.hypot(2.0, 0.2) - 0.5)


def command(name: str, obstacles: list, sensing_range: float | None, t: float = 0.0):
    """The first command of a fresh ``name`` planner at ROBOT heading for (19, 5), in a scene with
    ``obstacles``."""
    scenario = make_scenario(robot={"start": ROBOT.tolist()}, obstacles=obstacles, planner={"name": name})
    world = World(scenario)
    params = {} if sensing_range is None else {"sensing_range": sensing_range}
    planner = load_planner_class(name).from_spec(world, scenario, params)

    def observe(position: np.ndarray, t: float) -> Observation:
        positions, velocities = world.moving.state(t)
        return Observation(
            t=t,
            position=position,
            velocity=np.zeros(2),
            heading=0.0,
            target_index=0,
            target=planner.targets[0],
            moving_positions=positions,
            moving_velocities=velocities,
        )

    if name == "potential-flow":
        # the leg's first steps leave the compensating source along the shot streamline: one call from
        # 0.3 m back, so that the call that counts reads the flow itself
        planner.command(observe(ROBOT - [0.3, 0.0], t))
    out = planner.command(observe(ROBOT.copy(), t))
    return np.asarray(out.velocity, dtype=float), out.readings


@pytest.mark.parametrize("name", PLANNERS)
def test_an_obstacle_beyond_the_range_is_not_seen_and_one_within_it_is(name: str) -> None:
    short, long = SURFACE - 0.2, SURFACE + 0.2
    empty_short, _ = command(name, [], short)
    unseen, readings = command(name, [CIRCLE], short)
    np.testing.assert_array_equal(unseen, empty_short)  # exactly as if the circle were not there
    if readings is not None:
        assert (readings < 0).all()  # no sonar echoes off it
    empty_long, _ = command(name, [], long)
    seen, readings = command(name, [CIRCLE], long)
    assert np.hypot(*(seen - empty_long)) > 1e-3, (seen, empty_long)  # it turns the robot
    if readings is not None:
        assert (readings > 0).any()


@pytest.mark.parametrize("name", ["classic", "follow-wall", "boot-point"])
def test_a_range_beyond_everything_changes_nothing(name: str) -> None:
    np.testing.assert_array_equal(command(name, [CIRCLE], 50.0)[0], command(name, [CIRCLE], None)[0])


@pytest.mark.parametrize("name", PLANNERS)
def test_a_moving_disc_beyond_the_range_is_ignored(name: str) -> None:
    # A disc coming at the robot from ahead and to the left, its surface 1.23 m away at t = 0.
    disc = {"type": "moving_disc", "start": [6.6, 5.3], "radius": 0.4, "velocity": [-0.5, 0.0]}
    short, long = 1.0, 1.4
    np.testing.assert_array_equal(command(name, [disc], short)[0], command(name, [], short)[0])
    assert np.hypot(*(command(name, [disc], long)[0] - command(name, [], long)[0])) > 1e-3


@pytest.mark.parametrize("name", ["classic", "follow-wall"])
def test_a_short_sighted_robot_runs_into_what_it_cannot_see_and_the_simulator_reports_it(name: str) -> None:
    scenario = make_scenario(
        obstacles=[{"type": "circle", "center": [8.0, 5.0], "radius": 1.0}],
        planner={"name": name, "params": {"sensing_range": 0.05}},
    )
    run = simulate_many(scenario, None, None, record="full")[0]
    assert run.status == "collision"
    # where the robot touched the circle: its centre one robot radius (0.2 m) from the circle's surface
    contact = run.positions[-1]
    assert abs(np.hypot(*(contact - [8.0, 5.0])) - 1.2) < 0.06
    seeing = make_scenario(
        obstacles=[{"type": "circle", "center": [8.0, 5.0], "radius": 1.0}],
        planner={"name": name, "params": {"sensing_range": 3.0}},
    )
    assert simulate_many(seeing, None, None, record="full")[0].status != "collision"


def _per_robot(cls, world, scenario, params, starts, headings):
    return PerRobotPlanners(cls, world, scenario, params, starts, headings)


@pytest.mark.parametrize(("name", "cls"), [("classic", ClassicPlanner), ("follow-wall", FollowWallPlanner)])
def test_the_batch_path_equals_single_runs_with_a_range(name: str, cls) -> None:
    obstacles = [
        {"type": "circle", "center": [6.0, 5.0], "radius": 1.0},
        {"type": "circle", "center": [12.0, 3.5], "radius": 1.2},
        {"type": "rectangle", "center": [14.5, 7.75], "size": [1.0, 3.5]},
        {"type": "moving_disc", "start": [16.0, 2.0], "radius": 0.4, "velocity": [-0.4, 0.3], "bounce": True},
    ]
    scenario = make_scenario(obstacles=obstacles, sim={"max_time": 30.0})
    spec = PlannerSpec(name=name, params={"sensing_range": 1.5})
    starts = np.array([[1.0, 5.0], [1.0, 2.0], [2.0, 8.0], [9.0, 8.0]])
    batch = simulate_many(scenario, starts, spec, record="full")
    with mock.patch.object(cls, "for_batch", classmethod(_per_robot)):
        alone = simulate_many(scenario, starts, spec, record="full")
    unlimited = simulate_many(scenario, starts, PlannerSpec(name=name), record="full")
    differs = False
    for b, a, u in zip(batch, alone, unlimited, strict=True):
        assert b.status == a.status
        assert b.mode == a.mode
        np.testing.assert_array_equal(b.positions, a.positions)
        if b.readings is not None:
            np.testing.assert_array_equal(b.readings, a.readings)
        differs |= len(u.positions) != len(b.positions) or not np.array_equal(u.positions, b.positions)
    assert differs  # the range changed what the robots did: the comparison is not of two unlimited runs


def test_unset_range_leaves_the_parameters_dump_as_before() -> None:
    from apfcli.planners.classic import ClassicParams

    assert "sensing_range" not in ClassicParams().model_dump(mode="json")
    assert ClassicParams(sensing_range=2.5).model_dump(mode="json")["sensing_range"] == 2.5
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError):
            ClassicParams(sensing_range=bad)


def test_a_scene_too_large_for_the_machine_is_refused_up_front_and_nothing_is_written(
    tmp_path, monkeypatch
) -> None:
    """max_panels is at most 10 000 (an 0.8 GB system), so on this machine every panel model fits; on a
    machine of 1 GB it would not: the refusal is tested there (the machine's memory patched)."""
    from typer.testing import CliRunner

    from apfcli.cli import app
    from apfcli.planners.potential_flow import panel_field

    memory = 1_000_000_000
    monkeypatch.setattr(panel_field, "machine_memory_bytes", lambda: memory)
    # A 900 m circle in a 2 km box: some 137 000 panels at 0.1 m, capped at max_panels = 10 000, a 0.8 GB
    # system (8 P^2 bytes), more than half of 1 GB.
    scene = tmp_path / "huge.yaml"
    scene.write_text(
        "version: 1\nname: huge\nworkspace: {bounds: [0, 0, 2000, 2000]}\n"
        "robot: {start: [1, 1], radius: 0.2, max_speed: 1}\ntargets: [[1999, 1999]]\n"
        "obstacles:\n  - {type: circle, center: [1000, 1000], radius: 900}\n"
        "planner: {name: potential-flow, params: {max_panels: 10000}}\n"
    )
    assert math.ceil((8000 + 2 * math.pi * 900.3) / 0.1) > 10000
    out = tmp_path / "out"
    runner = CliRunner()
    result = runner.invoke(app, ["run", str(scene), "-o", str(out)])
    assert result.exit_code == 2
    assert "planner.params.max_panels" in result.stderr and "about 10000 panels" in result.stderr
    fits = int(math.sqrt(0.5 * memory / 8)) - 1
    assert fits == 7904
    assert f"max_panels to at most {fits}" in result.stderr and "sensing_range" in result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""
    assert not out.exists()
    # what it proposes fits: the same scene with sensing_range, or with that many panels, validates
    for params in ("{sensing_range: 5}", f"{{max_panels: {fits}}}"):
        scene.write_text(scene.read_text().replace("{max_panels: 10000}", params))
        checked = runner.invoke(app, ["validate", str(scene)])
        assert checked.exit_code == 0, checked.stderr
        scene.write_text(scene.read_text().replace(params, "{max_panels: 10000}"))


def test_boot_points_are_searched_among_the_seen_obstacles_only() -> None:
    near = {"type": "circle", "center": [6.5, 5.0], "radius": 0.5}
    far = {"type": "rectangle", "center": [15.0, 5.0], "size": [1.0, 4.0]}
    for reach, expected in ((2.0, (1, 0)), (None, (1, 1))):
        scenario = make_scenario(robot={"start": ROBOT.tolist()}, obstacles=[near, far])
        world = World(scenario)
        params = {} if reach is None else {"sensing_range": reach}
        planner = load_planner_class("boot-point").from_spec(world, scenario, params)
        search = planner._seen_search(ROBOT)
        assert (search.world.static.n_circles, search.world.static.n_polygons) == expected
        assert (search is planner) == (reach is None)


def _local_flow(obstacles: list, params: dict):
    scenario = make_scenario(
        robot={"start": [1.0, 5.0]}, obstacles=obstacles, planner={"name": "potential-flow"}
    )
    world = World(scenario)
    planner = load_planner_class("potential-flow").from_spec(world, scenario, params)
    return planner, planner.local


def test_potential_flow_rebuilds_when_the_seen_set_changes_and_reuses_a_cached_model() -> None:
    obstacles = [
        {"type": "circle", "center": [5.0, 5.0], "radius": 0.5},
        {"type": "circle", "center": [9.0, 5.0], "radius": 0.5},
    ]
    planner, flow = _local_flow(obstacles, {"sensing_range": 1.5})
    assert flow is not None and flow.seen_set(np.array([1.0, 5.0])) == ((), ((0, round(5.0 / 1.5)),))
    # From x = 1 nothing (the xmin wall only), at 3.5 the first circle, at 7.0 both, then back.
    for x, seen in ((1.0, ()), (3.5, (0,)), (7.0, (0, 1)), (3.5, (0,))):
        inner = flow.inner(np.array([x, 5.0]), 0.0)
        assert flow.active[0] == seen
        assert inner.world.static.n_circles == len(seen)
    assert len(flow.rebuilds) == 3  # the way back found its model in the cache
    assert flow.switches == 4


def test_panels_are_never_coarsened_past_the_stated_bound() -> None:
    from apfcli.planners.potential_flow.local_field import MAX_COARSENING

    ring = [
        {"type": "circle", "center": [3.0 + 0.9 * k, 5.0 + (k % 2) * 0.5], "radius": 0.4} for k in range(4)
    ]
    planner, flow = _local_flow(ring, {"sensing_range": 6.0, "max_panels": 100})
    inner = flow.inner(np.array([1.0, 5.0]), 0.0)
    small = max(0.1, planner.inflation / 3.0)
    assert inner.panels.panel_length == pytest.approx(MAX_COARSENING * small)
    assert inner.panels.model.n_panels > 100  # more panels than the cap rather than coarser ones


# ---------------------------------------------------------------------------------------------------------
# A scene too large to be modelled whole (docs/algorithms.md §6.8): potential-flow models what is near


def test_a_scene_too_large_for_max_panels_is_modelled_near_the_robot_and_reached() -> None:
    """`apf generate stress` (1 000 circles on 100 m, no sensing_range): whole, it would need some 25 000
    panels at twice their length, more than 2 000; it is modelled within 3 m of the robot, with a warning,
    and reaches the goal on a path at most 1.15 times the shortest (the issue's bound)."""
    from apfcli.generate import generate
    from apfcli.metrics import compute_metrics, reference_path
    from apfcli.planners.potential_flow import LargeSceneWarning
    from apfcli.scenario import scenario_from_dict
    from apfcli.sim import simulate

    [data] = generate("stress", 0, 1)
    scenario = scenario_from_dict(data)
    with pytest.warns(LargeSceneWarning, match=r"within 3 m of the robot"):
        run = simulate(scenario, "potential-flow")
    assert run.status == "reached"
    metrics = compute_metrics(run, reference_path(scenario))
    assert 1.0 <= metrics["path_length_ratio"] <= 1.15


def test_the_whole_scene_model_never_coarsens_panels_past_twice_their_length() -> None:
    """u-cup's panels at their small-scene length (0.1 m): a cap of 85 % of their number coarsens them
    within the bound (at twice their length it needs about 74 %), a cap of 100 (the least allowed) switches to the model
    of what is near."""
    import warnings
    from pathlib import Path

    from apfcli.engine.world import World
    from apfcli.planners.potential_flow import LargeSceneWarning, PotentialFlowParams, PotentialFlowPlanner
    from apfcli.planners.potential_flow.panel_field import MAX_COARSENING
    from apfcli.scenario import load_scenario

    scenario = load_scenario(Path(__file__).resolve().parent.parent / "scenarios" / "u-cup.yaml")
    world = World(scenario)
    whole = PotentialFlowPlanner(world, scenario, PotentialFlowParams())
    small, count = whole.panels.panel_length, whole.panels.model.n_panels
    assert whole.local is None and small == pytest.approx(0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error", LargeSceneWarning)
        coarser = PotentialFlowPlanner(world, scenario, PotentialFlowParams(max_panels=int(count * 0.85)))
    assert coarser.local is None
    assert small < coarser.panels.panel_length <= MAX_COARSENING * small
    assert coarser.panels.model.n_panels < count
    with pytest.warns(LargeSceneWarning, match="more than max_panels"):
        near = PotentialFlowPlanner(world, scenario, PotentialFlowParams(max_panels=100))
    assert near.local is not None and near.local.reach == 3.0


def test_a_batch_on_a_scene_too_large_tries_the_whole_scene_once(monkeypatch) -> None:
    """The robots of a batch share their world: the whole-scene panel model that finds the scene too large
    is attempted once, not once per robot."""
    import warnings

    from apfcli.generate import generate
    from apfcli.planners.potential_flow.panel_field import PanelField
    from apfcli.scenario import scenario_from_dict
    from apfcli.sim import simulate_many

    [data] = generate("stress", 0, 1)
    data["sim"] = {"max_time": 0.5}
    scenario = scenario_from_dict(data)
    attempts = []
    real = PanelField.__init__

    def counted(self, planner):
        attempts.append(type(self))
        real(self, planner)

    monkeypatch.setattr(PanelField, "__init__", counted)
    start = np.array(scenario.robot.start)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_many(scenario, np.array([start, start + [0.0, 0.3], start + [0.0, -0.3]]), "potential-flow")
    assert attempts == [PanelField]  # the local models (LocalPanelField) have a constructor of their own
