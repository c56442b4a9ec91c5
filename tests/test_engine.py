"""The lockstep engine: robot i of a batch is the run of robot i alone, for every planner; the batched
swept check is exact (shapely); the outcome recorder agrees with the full trajectory; kinematic limits
for many robots equal the one-robot law."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import make_scenario, star_polygon
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, box
from shapely.geometry import Polygon as ShapelyPolygon

from apfcli.engine.kinematics import Limits, apply_limits, apply_limits_many
from apfcli.engine.world import World
from apfcli.planners.base import robot_scenario
from apfcli.scenario import PlannerSpec, load_scenario
from apfcli.sim import simulate, simulate_many

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
PLANNERS = ["classic", "follow-wall", "boot-point", "potential-flow"]
# Scenes that between them have circles, polygons, constant, bouncing and waypoint discs, several targets.
EQUIVALENCE_SCENES = [
    "u-cup.yaml",
    "crossing-disc.yaml",
    "waypoint-disc.yaml",
    "room-door-away.yaml",
    "papers/potential-flow-fig5-complex.yaml",
]


def free_starts(scenario, count: int, seed: int, margin: float = 0.4) -> np.ndarray:
    """``count`` random starts whose robot disc clears every obstacle (moving discs at t = 0) by ``margin``."""
    rng = np.random.default_rng(seed)
    world = World(scenario)
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    found: list[np.ndarray] = []
    while len(found) < count:
        points = np.column_stack([rng.uniform(xmin, xmax, 64), rng.uniform(ymin, ymax, 64)])
        clear = world.clearance(points, 0.0) > margin
        found.extend(points[clear])
    return np.array(found[:count])


def short(scenario, max_time: float = 30.0):
    """The scenario with its time limit capped, so that a test of many runs stays quick."""
    sim = scenario.sim.model_copy(update={"max_time": min(scenario.sim.max_time, max_time)})
    return scenario.model_copy(update={"sim": sim})


def scene(name: str):
    path = SCENARIOS / name
    if not path.exists():
        pytest.skip(f"{name} is not bundled")
    return short(load_scenario(path))


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("name", EQUIVALENCE_SCENES)
def test_robot_i_of_a_batch_is_the_run_of_robot_i_alone(name: str, planner: str) -> None:
    scenario = scene(name)
    starts = np.concatenate([[scenario.robot.start], free_starts(scenario, 3, seed=len(name))])
    batch = simulate_many(scenario, starts, planner)
    assert len(batch) == len(starts)
    for i, start in enumerate(starts):
        heading = batch_heading(scenario, start)
        alone = simulate(robot_scenario(scenario, start, heading), planner)
        assert batch.status[i] == alone.status, (i, start)
        assert batch.targets_reached[i] == alone.targets_reached
        assert batch.time[i] == pytest.approx(alone.t[-1], abs=1e-9)
        assert batch.steps[i] == alone.steps
        length = float(np.hypot(*np.diff(alone.positions, axis=0).T).sum())
        assert batch.path_length[i] == pytest.approx(length, abs=1e-9)
        assert batch.min_clearance_static[i] == pytest.approx(float(alone.swept_static.min()), abs=1e-12)


def batch_heading(scenario, start: np.ndarray) -> float:
    if scenario.robot.heading is not None:
        return math.radians(scenario.robot.heading)
    goal = scenario.targets[0].position
    return math.atan2(goal[1] - start[1], goal[0] - start[0])


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_classic_batches_of_random_free_starts_equal_single_runs(seed: int) -> None:
    scenario = short(
        make_scenario(
            obstacles=[
                {"type": "circle", "center": [8, 5], "radius": 1.5},
                {
                    "type": "polygon",
                    "points": star_polygon((14, 4), [1.0, 0.6, 1.2, 0.7, 1.1], [0, 0.3, 0.1, 0.5, 0.2]),
                },
                {
                    "type": "moving_disc",
                    "radius": 0.4,
                    "start": [10, 1],
                    "velocity": [0.2, 0.5],
                    "bounce": True,
                },
            ]
        ),
        20.0,
    )
    starts = free_starts(scenario, 5, seed)
    batch = simulate_many(scenario, starts, "classic", record="full")
    for i, start in enumerate(starts):
        alone = simulate(robot_scenario(scenario, start, batch_heading(scenario, start)), "classic")
        assert batch[i].status == alone.status
        np.testing.assert_array_equal(batch[i].positions, alone.positions)
        np.testing.assert_array_equal(batch[i].clearance, alone.clearance)


def test_the_outcome_recorder_agrees_with_the_full_trajectories() -> None:
    scenario = scene("crossing-disc.yaml")
    starts = free_starts(scenario, 6, seed=3)
    outcomes = simulate_many(scenario, starts, "classic")
    runs = simulate_many(scenario, starts, "classic", record="full")
    for i, run in enumerate(runs):
        assert outcomes.status[i] == run.status
        assert outcomes.steps[i] == run.steps
        assert outcomes.time[i] == run.t[-1]
        assert outcomes.path_length[i] == pytest.approx(
            np.hypot(*np.diff(run.positions, axis=0).T).sum(), abs=1e-9
        )
        moving = float(run.swept_moving.min()) if run.swept_moving.size else math.inf
        assert outcomes.min_clearance_moving[i] == moving
        assert (outcomes.collisions[i] is None) == (run.collision is None)


def test_each_robot_of_a_batch_stops_at_its_own_first_contact(register_planner) -> None:
    from conftest import ConstantVelocityPlanner

    register_planner("constant", ConstantVelocityPlanner)
    scenario = make_scenario(
        obstacles=[{"type": "circle", "center": [10, 5], "radius": 1.0}],
        targets=[[19, 9.5]],
        sim={"max_time": 40.0},
    )
    starts = np.array([[2.0, 5.0], [2.0, 8.0], [2.0, 5.9]])
    runs = simulate_many(scenario, starts, "constant", record="full")
    # straight along +x at 1 m/s: into the circle's front (x = 10 - 1 - 0.2), the xmax wall (x = 20 - 0.2),
    # and the circle's flank at height 0.9 above its centre (x = 10 - sqrt(1.2² - 0.9²))
    expected = [
        (8.8 - 2.0, "obstacles[0] (circle)"),
        (19.8 - 2.0, "wall xmax"),
        (10 - math.sqrt(1.2**2 - 0.9**2) - 2.0, "obstacles[0] (circle)"),
    ]
    for run, (time, label) in zip(runs, expected, strict=True):
        assert run.status == "collision"
        assert run.collision.obstacle == label
        assert run.collision.t == pytest.approx(time, abs=1e-6)
        assert run.clearance[-1] == pytest.approx(0.0, abs=1e-6)


def test_kinematic_limits_for_many_robots_follow_the_one_robot_law() -> None:
    rng = np.random.default_rng(7)
    count = 400
    desired = rng.normal(0, 2, (count, 2))
    previous = rng.normal(0, 1, (count, 2))
    previous *= np.minimum(1.0, 0.8 / np.hypot(*previous.T))[:, None]  # a previous velocity obeyed the limits
    heading = rng.uniform(-math.pi, math.pi, count)
    for limits in (
        Limits(0.05, 1.2),
        Limits(0.05, 1.2, max_accel=2.0),
        Limits(0.05, 1.2, max_turn=math.radians(90)),
        Limits(0.1, 0.8, max_accel=1.0, max_turn=math.radians(45)),
    ):
        velocity, new_heading = apply_limits_many(desired, previous, heading, limits)
        for k in range(count):
            v, h = apply_limits(
                desired[k],
                previous[k],
                heading[k],
                limits.dt,
                limits.max_speed,
                limits.max_accel,
                limits.max_turn,
            )
            np.testing.assert_allclose(velocity[k], v, atol=1e-12)
            assert math.isclose(math.cos(new_heading[k] - h), 1.0, abs_tol=1e-12)
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        assert (speed <= limits.max_speed + 1e-12).all()
        if limits.max_accel is not None:
            change = np.hypot(*(velocity - previous).T)
            assert (change <= limits.max_accel * limits.dt + 1e-12).all()


# ---------------------------------------------------------------------------------------------------------
# the batched swept check against shapely

BOUNDS = [-10.0, -10.0, 10.0, 10.0]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    n=st.integers(4, 10),
    radii=st.lists(st.floats(0.2, 2.0), min_size=10, max_size=10),
    jitter=st.lists(st.floats(0.0, 0.8), min_size=10, max_size=10),
    specs=st.lists(
        st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(0.05, 2.0)), min_size=1, max_size=4
    ),
    ends=st.lists(st.floats(-6.0, 6.0), min_size=24, max_size=24),
    restrict=st.booleans(),
)
def test_the_batched_sweep_equals_shapely_for_every_robot(n, radii, jitter, specs, ends, restrict) -> None:
    vertices = star_polygon((1.0, -1.0), radii[:n], jitter[:n])
    polygon = ShapelyPolygon(vertices)
    assume(polygon.is_valid)
    obstacles = [{"type": "polygon", "points": vertices}] + [
        {"type": "circle", "center": [x, y], "radius": r} for x, y, r in specs
    ]
    radius = 0.15
    world = World(
        make_scenario(
            workspace={"bounds": BOUNDS},
            robot={"start": [-9.5, -9.5], "radius": radius},
            targets=[[9.5, 9.5]],
            obstacles=obstacles,
        )
    )
    points = np.array(ends).reshape(-1, 2)
    p0, p1 = points[0::2], points[1::2]
    clear = world.clearance(p0, 0.0) > 0
    assume(clear.any())
    p0, p1 = p0[clear], p1[clear]
    columns = None
    if restrict:  # the engine's selection: obstacles within reach of the step
        start = world.static.column_distances(p0)
        step = np.hypot(*(p1 - p0).T)
        columns = (start <= (start.min(axis=1) + 2 * step + 1e-9)[:, None]).any(axis=0)
    sweep = world.sweep_many(p0, p1, 0.0, 0.05, columns)
    for k in range(len(p0)):
        segment = LineString([p0[k], p1[k]]) if np.linalg.norm(p1[k] - p0[k]) > 0 else Point(p0[k])
        expected = min(
            polygon.distance(segment),
            *(segment.distance(Point(x, y)) - r for x, y, r in specs),
            box(*BOUNDS).exterior.distance(segment),
        )
        assert sweep.static_clearance[k] == pytest.approx(expected - radius, abs=1e-9)
        end = Point(p1[k])
        inside = polygon.contains(end)
        end_expected = min(
            -polygon.exterior.distance(end) if inside else polygon.distance(end),
            *(end.distance(Point(x, y)) - r for x, y, r in specs),
            box(*BOUNDS).exterior.distance(end),
        )
        if sweep.static_clearance[k] >= 0:  # the end distance is exact for a collision-free step
            assert sweep.end_clearance[k] == pytest.approx(end_expected - radius, abs=1e-9)


def test_results_do_not_depend_on_the_callers_blas_threads() -> None:
    # potential-flow factorises its panel system; the engine pins BLAS to one thread, so a caller with
    # two threads (the parent of a batch) and one with one (a worker) get the same bytes
    from threadpoolctl import threadpool_limits

    scenario = short(load_scenario(SCENARIOS / "room-door-away.yaml"), 15.0)
    runs = []
    for threads in (2, 1):
        with threadpool_limits(limits=threads, user_api="blas"):
            runs.append(simulate(scenario, "potential-flow"))
    np.testing.assert_array_equal(runs[0].positions, runs[1].positions)


# ---------------------------------------------------------------------------------------------------------
# the step's shortcuts (fewer numpy calls for one robot) are filters: they change no bit of any result


def _trajectories(runs) -> list[tuple]:
    return [
        (r.status, r.targets_reached, repr(r.collision), tuple(r.mode))
        + tuple(getattr(r, name).tobytes() for name in ("t", "x", "y", "heading", "speed", "target"))
        + tuple(getattr(r, name).tobytes() for name in ("clearance", "swept_static", "swept_moving"))
        for r in runs
    ]


@pytest.mark.parametrize("name", ["room-door-away.yaml", "u-cup.yaml", "crossing-disc.yaml"])
def test_the_steps_shortcuts_change_no_bit(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    import apfcli.engine.simulator as simulator
    import apfcli.engine.world as world_module

    scenario = scene(name)
    starts = np.concatenate([[scenario.robot.start], free_starts(scenario, 4, seed=11)])
    fast = {
        planner: _trajectories(simulate_many(scenario, starts, planner, record="full"))
        for planner in ("classic", "follow-wall")
    }
    # Without them: the reach check every step, the stuck fit at every check, the sweep always restricted
    # to the near obstacles (or never: both must agree).
    may_reach = simulator.Lockstep._may_reach

    def reach_every_step(self, *args):
        found = may_reach(self, *args)
        self._next_reach_check = 0
        return found

    monkeypatch.setattr(simulator.Lockstep, "_may_reach", reach_every_step)
    monkeypatch.setattr(simulator, "_may_be_stuck", lambda *args: True)
    for below in (-1, 10**9):
        monkeypatch.setattr(world_module, "_LOOK_AT_ALL_UP_TO", below)
        for planner, expected in fast.items():
            assert _trajectories(simulate_many(scenario, starts, planner, record="full")) == expected


def _outcomes(outcomes) -> tuple:
    arrays = ("starts", "status", "time", "targets_reached", "path_length", "min_clearance_static")
    arrays += ("min_clearance_moving", "escapes", "steps", "arrivals")
    return tuple(getattr(outcomes, name).tobytes() for name in arrays) + (repr(outcomes.collisions),)


@pytest.mark.parametrize("name", ["room-door-away.yaml", "u-cup.yaml", "crossing-disc.yaml"])
def test_outcome_runs_skip_only_static_sweeps_that_change_nothing(
    name: str, monkeypatch: pytest.MonkeyPatch, register_planner
) -> None:
    # An outcome run sweeps the static geometry only where the swept minimum may be a new least
    # clearance or a contact (Lockstep._static_sweep_is_moot); sweeping every step must give the same
    # bytes, also for robots that drive straight into things (the constant planner).
    from conftest import ConstantVelocityPlanner

    import apfcli.engine.simulator as simulator

    register_planner("constant", ConstantVelocityPlanner)
    scenario = scene(name)
    starts = np.concatenate([[scenario.robot.start], free_starts(scenario, 5, seed=7, margin=0.05)])
    runs = [("classic", {}), ("follow-wall", {}), ("constant", {"velocity": [0.9, -0.3]})]
    moot = simulator.Lockstep._static_sweep_is_moot
    skipped = []

    def counted(self, *args):
        skipped.append(moot(self, *args))
        return skipped[-1]

    monkeypatch.setattr(simulator.Lockstep, "_static_sweep_is_moot", counted)
    spec = {planner: PlannerSpec(name=planner, params=params) for planner, params in runs}
    batches = {planner: simulate_many(scenario, starts, spec[planner]) for planner in spec}
    fast_one = _outcomes(simulate_many(scenario, starts[1:2], spec["classic"]))
    assert any(skipped) and not all(skipped)
    assert (batches["constant"].status == "collision").any()
    monkeypatch.setattr(simulator.Lockstep, "_static_sweep_is_moot", lambda self, *args: False)
    for planner, batch in batches.items():
        assert _outcomes(simulate_many(scenario, starts, spec[planner])) == _outcomes(batch), planner
    assert _outcomes(simulate_many(scenario, starts[1:2], spec["classic"])) == fast_one


def test_a_robot_is_only_stuck_if_its_windows_ends_are_within_two_radii() -> None:
    from apfcli.engine.simulator import _may_be_stuck, _within_circles

    rng = np.random.default_rng(5)
    radius = 0.25
    for spread in (0.05, 0.17, 0.2, 0.3):
        window = rng.uniform(-spread, spread, (2000, 2, 31)) + rng.uniform(-1e3, 1e3, (2000, 2, 1))
        fits = _within_circles(window, radius)
        assert fits.any() or spread > 0.2
        for k in np.flatnonzero(fits):  # every window that fits passes the cheap test, whatever its ends
            newest, oldest = rng.integers(0, 31, 2)
            assert _may_be_stuck(window[k : k + 1], newest, oldest, radius)


def test_wall_distances_are_the_four_subtractions_to_the_bit() -> None:
    world = World(make_scenario(workspace={"bounds": [-3.7, 0.0, 20.1, 9.3]}))
    rng = np.random.default_rng(2)
    points = np.concatenate([rng.uniform(-5, 21, (500, 2)), [[-3.7, 0.0], [20.1, 9.3], [-0.0, 0.0]]])
    x, y = points[:, 0], points[:, 1]
    expected = np.column_stack([x - -3.7, 20.1 - x, y - 0.0, 9.3 - y])
    assert world.static.wall_distances(points).tobytes() == expected.tobytes()
    # the distance table's wall columns, and a sweep given that table equals one that is not
    distance, _ = world.static.distances(points)
    assert distance[:, -4:].tobytes() == expected.tobytes()
    p1 = points + rng.normal(0, 0.3, points.shape)
    given_table = world.static.sweep_many(points, p1, None, distance, with_column=False)
    alone = world.static.sweep_many(points, p1)
    assert given_table[1] is None
    assert given_table[0].tobytes() == alone[0].tobytes()
    assert given_table[2].tobytes() == alone[2].tobytes()
