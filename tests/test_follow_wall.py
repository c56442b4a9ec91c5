"""`follow-wall`: the robust variant escapes traps safely; the paper's rules cycle or never fire."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from apfcli.metrics import compute_metrics, escapes
from apfcli.planners import load_planner_class
from apfcli.scenario import PlannerSpec, Scenario, load_scenario, scenario_from_dict
from apfcli.sim import Run, simulate

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def run_follow_wall(scenario: Scenario, **params) -> Run:
    spec = scenario.planner_spec_for("follow-wall")
    return simulate(scenario, PlannerSpec(name="follow-wall", params={**spec.params, **params}))


def swept_clearance(run: Run) -> float:
    """The least clearance over every instant of the run (the simulator's swept minima)."""
    return float(min(run.swept_static.min(), run.swept_moving.min()))


@pytest.mark.parametrize("name", ["u-cup", "room-door-away", "comb-dead-ends"])
def test_robust_variant_escapes_the_trap_without_collision_and_keeps_its_minimum_distance(name: str) -> None:
    scenario = load_scenario(SCENARIOS / f"{name}.yaml")
    assert simulate(scenario, "classic").status == "stuck"  # the trap is real
    run = run_follow_wall(scenario)
    assert run.status == "reached"
    assert run.collision is None
    min_distance = load_planner_class("follow-wall").Params().min_distance
    assert swept_clearance(run) >= min_distance
    # One activation of follow_wall is enough: hit, follow round, leave on the M-line.
    assert escapes(run.mode, run.escape_modes) == 1
    assert "failed" not in run.mode
    metrics = compute_metrics(run)
    assert metrics["targets_reached"] == 1


def test_the_sonar_readings_are_recorded_in_the_trajectory() -> None:
    scenario = load_scenario(SCENARIOS / "u-cup.yaml")
    run = run_follow_wall(scenario)
    assert run.reading_names == tuple(f"sonar{i}" for i in range(1, 11))
    assert run.readings is not None and run.readings.shape == (len(run.t), 10)
    readings = run.readings
    assert np.all((readings == -1) | ((readings >= 0) & (readings <= 5.0)))
    # Approaching the bottom of the cup the two front sonars see the bottom wall, at the same distance.
    first_follow = run.mode.index("follow_wall")
    before = readings[first_follow - 1]
    assert before[4] > 0 and before[4] == pytest.approx(before[5], abs=1e-9)
    # Following started by rule (6') or (7): the step bounced back (the goal behind) with both sonars on
    # one side seeing an arm, 3 m from the cup's axis less the radius: 2.8 m.
    assert math.cos(run.heading[first_follow]) < -0.99
    sides = readings[first_follow, [0, 1]], readings[first_follow, [8, 9]]
    assert any(np.all(pair > 0) for pair in sides)
    assert readings[first_follow, 0] == pytest.approx(2.8, abs=1e-6)


def test_paper_trap_robust_escapes_with_one_activation_in_about_the_reference_step_count() -> None:
    """docs/algorithms.md §3: one activation, goal reached in 155 steps (reference reconstruction)."""
    scenario = load_scenario(SCENARIOS / "papers" / "follow-wall-u-trap.yaml")
    run = run_follow_wall(scenario)
    assert run.status == "reached"
    assert escapes(run.mode, run.escape_modes) == 1
    assert 120 <= run.steps <= 200
    assert swept_clearance(run) >= 1.0  # the paper's minimum distance l = 1


def test_paper_variant_cycles_endlessly_in_a_cup_its_side_sonars_can_see() -> None:
    """Flaw (a): exit rule (8) fires at an arm's tip, the APF pulls the robot back, (6')/(7) fire again."""
    scenario = load_scenario(SCENARIOS / "papers" / "follow-wall-narrow-u-trap.yaml")
    run = run_follow_wall(scenario, variant="paper")
    assert run.status == "timeout"  # never arrives in 1000 steps
    assert run.collision is None
    activations = escapes(run.mode, run.escape_modes)
    assert activations >= 10
    # Every cycle ends back in the cup: the robot is never further right than the cup's bottom wall.
    assert run.x.max() < 121.0
    robust = run_follow_wall(scenario)
    assert robust.status == "reached" and escapes(robust.mode, robust.escape_modes) == 1


def test_paper_variant_never_activates_in_the_papers_wide_trap() -> None:
    """Flaw (b): the U is 80 wide, more than 2(R + 20): the side sonars see nothing, (6')/(7) never hold."""
    scenario = load_scenario(SCENARIOS / "papers" / "follow-wall-u-trap.yaml")
    run = run_follow_wall(scenario, variant="paper")
    assert run.status == "stuck"
    assert escapes(run.mode, run.escape_modes) == 0
    assert set(run.mode) == {"attract"}
    # Stuck at the bottom of the cup, inside it.
    assert 80.0 < run.x[-1] < 120.0 and 60.0 < run.y[-1] < 140.0
    assert run.readings is not None and np.all(run.readings[-1][[0, 1, 8, 9]] == -1)


def test_robust_variant_declares_failure_round_an_enclosure_and_stops() -> None:
    """The goal inside a closed box: after one loop round it, back at the hit point, the robot stops."""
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
            "sim": {"max_time": 200, "stuck_time": 5},
        }
    )
    run = simulate(scenario, "follow-wall")
    assert run.status == "stuck"
    assert run.collision is None
    assert run.mode[-1] == "failed"
    first_failed = run.mode.index("failed")
    # It went all the way round (perimeter of the inflated box ~ 4 x 7 m) before giving up...
    travelled = float(np.hypot(*np.diff(run.positions[: first_failed + 1], axis=0).T).sum())
    assert travelled > 24.0
    # ...and stood still from then on.
    assert np.allclose(run.positions[first_failed + 1 :], run.positions[first_failed + 1])
    assert math.dist(run.positions[-1], scenario.targets[0].position) > 3.0


def test_parameters_are_validated() -> None:
    params_class = load_planner_class("follow-wall").Params
    defaults = params_class()
    assert (
        defaults.variant == "robust"
        and defaults.sonar_range == 5.0
        and len(defaults.sonar_bearings_deg) == 10
    )
    for bad in (
        {"variant": "literal"},
        {"sonar_half_width_deg": 90},
        {"sonar_bearings_deg": [0, 0, 10, 20]},
        {"x": 1},
    ):
        with pytest.raises(ValidationError):
            params_class(**bad)
    for field in params_class.model_fields.values():
        assert field.description


SHOWCASE = Path(__file__).resolve().parent.parent / "apfcli" / "data" / "showcase.yaml"


@pytest.mark.parametrize("path", ["batch", "per-robot"])
def test_the_hit_memory_holds_no_echo_of_a_moving_disc(path: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """No point a scan adds to the memory lies within a moving disc's radius of where the disc is then;
    the echoes it leaves out are those of the discs. Both the batch planner (what `apf run` uses) and the
    scalar planner (the per-robot adapter) are checked."""
    from apfcli.planners.base import PerRobotPlanners
    from apfcli.planners.follow_wall import FollowWallPlanner
    from apfcli.planners.follow_wall_batch import FollowWallBatch

    scenario = load_scenario(SHOWCASE)
    radii = np.array([o.radius for o in scenario.obstacles if o.type == "moving_disc"])
    stored_gaps: list[np.ndarray] = []  # per stored point, its least (distance - radius) to a disc
    left_out_gaps: list[np.ndarray] = []

    def record(stored: np.ndarray, left_out: np.ndarray, moving_positions: np.ndarray) -> None:
        for points, out in ((stored, stored_gaps), (left_out, left_out_gaps)):
            gaps = np.hypot(points[:, 0:1] - moving_positions[:, 0], points[:, 1:2] - moving_positions[:, 1])
            out.append((gaps - radii).min(axis=1))

    if path == "per-robot":
        original = FollowWallPlanner._remember

        def checked(self, scan, moving_positions):
            before = self.memory_next
            original(self, scan, moving_positions)
            added = (self.memory_next - before) % len(self.memory)
            stored = self.memory[(before + np.arange(added)) % len(self.memory)]
            record(stored, self._moving_hits, moving_positions)

        monkeypatch.setattr(FollowWallPlanner, "_remember", checked)
        monkeypatch.setattr(
            FollowWallPlanner, "for_batch", classmethod(lambda cls, *args: PerRobotPlanners(cls, *args))
        )
    else:
        original_command, original_remember = FollowWallBatch.command_many, FollowWallBatch._remember
        moving_now: list[np.ndarray] = []

        def command_many(self, obs):
            moving_now[:] = [obs.moving_positions]
            return original_command(self, obs)

        def remember(self, robots, hits, static_echo):
            before = self.memory_next[robots].copy()
            original_remember(self, robots, hits, static_echo)
            added = (self.memory_next[robots] - before) % self.capacity
            stored = self.memory[robots[0], (before[0] + np.arange(added[0])) % self.capacity]
            echo = ~np.isnan(hits[0, :, 0])
            record(stored, hits[0][echo & ~static_echo[0]], moving_now[0])

        monkeypatch.setattr(FollowWallBatch, "command_many", command_many)
        monkeypatch.setattr(FollowWallBatch, "_remember", remember)
    run = simulate(scenario, "follow-wall")
    assert run.status == "reached"
    stored, left_out = np.concatenate(stored_gaps), np.concatenate(left_out_gaps)
    assert len(stored) > 1000 and len(left_out) > 50  # the sonars saw walls and discs, many times
    assert stored.min() > 0.01  # every stored echo lies clear of every disc (by more than 1 cm)
    assert np.abs(left_out).max() < 1e-9  # every echo left out lies on a disc's boundary


def test_follow_wall_reaches_every_target_of_the_showcase_among_moving_discs() -> None:
    """With moving-disc echoes remembered the robot stopped at their ghosts (stuck at 45 s, 2 of 3
    targets); now it reaches all three, with one activation, without touching a disc."""
    scenario = load_scenario(SHOWCASE)
    run = simulate(scenario, "follow-wall")
    metrics = compute_metrics(run)
    assert run.status == "reached" and metrics["targets_reached"] == 3
    assert run.collision is None and run.t[-1] < 40.0
    assert escapes(run.mode, run.escape_modes) <= 1
    assert swept_clearance(run) > 0.1


@pytest.mark.parametrize("index", range(6))
def test_follow_wall_reaches_the_generated_traffic_scenarios(index: int) -> None:
    """Moving discs crossing open ground: with their echoes remembered, follow-wall ended traffic-s1-001
    stuck and traffic-s1-004 in a collision with a disc; now every one is reached without contact."""
    scenario = load_scenario(SCENARIOS / "benchmark" / f"traffic-s1-{index:03d}.yaml")
    run = simulate(scenario, "follow-wall")
    assert run.status == "reached" and run.collision is None
    assert run.swept_moving.min() > 0.3  # measured 0.44 to 0.98 m from the nearest disc
