"""Repetitions with controlled noise: seeded, reproducible, perturbing exactly what they say."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_scenario
from pydantic import ValidationError

from apfcli.app.repetitions import Noise, perturbed_discs, repeat
from apfcli.engine.world import World

DISCS = [
    {"type": "moving_disc", "radius": 0.4, "start": [6, 2], "velocity": [0.7, 0.9], "bounce": True},
    {"type": "moving_disc", "radius": 0.3, "waypoints": [[0, 12, 8], [5, 12, 2], [9, 15, 2]]},
]


def test_the_same_seed_gives_the_same_runs_and_another_seed_other_starts() -> None:
    scenario = make_scenario(obstacles=[{"type": "circle", "center": [10, 5], "radius": 1.0}])
    noise = Noise(start=0.3, heading=15, actuation=0.05)
    first = repeat(scenario, "classic", 6, seed=11, noise=noise)
    again = repeat(scenario, "classic", 6, seed=11, noise=noise)
    other = repeat(scenario, "classic", 6, seed=12, noise=noise)
    assert len(first) == 6 and len(first.rows()) == 6
    np.testing.assert_array_equal(first.starts, again.starts)
    np.testing.assert_array_equal(first.time, again.time)
    np.testing.assert_array_equal(first.path_length, again.path_length)
    assert not np.allclose(first.starts, other.starts)
    assert len({tuple(s) for s in first.starts}) == 6  # every repetition starts elsewhere
    assert all(row["seed"] == 11 for row in first.rows())


def test_without_noise_every_repetition_is_the_deterministic_run() -> None:
    scenario = make_scenario(obstacles=[{"type": "circle", "center": [10, 5], "radius": 1.0}])
    runs = repeat(scenario, "classic", 3, seed=0)
    assert len(set(runs.time)) == 1 and len(set(runs.path_length)) == 1


def test_start_jitter_has_the_stated_spread() -> None:
    scenario = make_scenario(sim={"max_time": 0.05})
    runs = repeat(scenario, "classic", 400, seed=3, noise=Noise(start=0.2))
    offsets = runs.starts - np.array(scenario.robot.start)
    assert offsets.std(axis=0) == pytest.approx([0.2, 0.2], rel=0.15)
    assert abs(offsets.mean(axis=0)).max() < 0.05


def test_a_phase_shift_moves_each_disc_along_its_own_motion() -> None:
    scenario = make_scenario(obstacles=DISCS)
    phases, factors = np.array([3.7, 2.0]), np.ones(2)
    shifted = World(perturbed_discs(scenario, phases, factors)).moving
    original = World(scenario).moving
    for t in (0.0, 1.3, 6.1, 12.0):
        expected = np.array([original.positions(t + phases[0])[0], original.positions(t + phases[1])[1]])
        np.testing.assert_allclose(shifted.positions(t), expected, atol=1e-9)


def test_a_speed_factor_runs_each_disc_faster_along_the_same_track() -> None:
    scenario = make_scenario(obstacles=DISCS)
    factors = np.array([1.5, 2.0])
    faster = World(perturbed_discs(scenario, np.zeros(2), factors)).moving
    original = World(scenario).moving
    for t in (0.0, 0.8, 2.5, 4.0):
        expected = np.array([original.positions(t * factors[0])[0], original.positions(t * factors[1])[1]])
        np.testing.assert_allclose(faster.positions(t), expected, atol=1e-9)


@pytest.mark.parametrize("field", ["start", "heading", "disc_phase", "disc_speed", "actuation"])
def test_a_negative_standard_deviation_is_refused(field: str) -> None:
    with pytest.raises(ValidationError):
        Noise(**{field: -0.1})


def test_at_least_one_repetition() -> None:
    with pytest.raises(ValueError):
        repeat(make_scenario(), "classic", 0)


def test_results_become_dataframes_with_the_same_numbers() -> None:
    pandas = pytest.importorskip("pandas", reason="pandas is in the test extra: pip install -e '.[test]'")
    scenario = make_scenario(obstacles=[{"type": "circle", "center": [10, 5], "radius": 1.0}])
    runs = repeat(scenario, "classic", 4, seed=5, noise=Noise(start=0.2))
    frame = runs.to_dataframe()
    assert isinstance(frame, pandas.DataFrame) and len(frame) == 4
    assert frame["time"].tolist() == runs.time.tolist()
    assert (frame["seed"] == 5).all() and frame["repetition"].tolist() == [0, 1, 2, 3]
