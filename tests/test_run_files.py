"""The files of a run folder beyond the metrics: discs.csv (the moving discs as the simulator used them)
and the commanded and applied velocities of trajectory.csv."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from apfcli.app.common import RunOptions
from apfcli.app.run import run_scenario
from apfcli.engine import simulator
from apfcli.engine.world import World
from apfcli.outputs import DISCS_COLUMNS, TRAJECTORY_COLUMNS, VELOCITY_COLUMNS
from apfcli.scenario import scenario_from_dict


def two_discs_scene(**robot) -> dict:
    """A robot crossing a 10 m square along y = 2, away from a disc that bounces between the side walls
    (x from 0.3 to 9.7 at 2 m/s: first wall at t = 2.35 s) and a disc on timed waypoints."""
    return {
        "version": 1,
        "name": "two-discs",
        "workspace": {"bounds": [0, 0, 10, 10]},
        "robot": {"start": [1, 2], "max_speed": 1.0, "radius": 0.2, **robot},
        "targets": [[8.5, 2]],
        "obstacles": [
            {"type": "circle", "center": [5, 4], "radius": 0.5},
            {"type": "moving_disc", "radius": 0.3, "start": [5, 8], "velocity": [2, 0], "bounce": True},
            {"type": "moving_disc", "radius": 0.3, "waypoints": [[0, 2, 6], [3, 8, 6], [6, 8, 9]]},
        ],
        "sim": {"dt": 0.05, "max_time": 20},
        "planner": {"name": "classic"},
    }


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


@pytest.fixture
def observed(monkeypatch) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """What the planner was shown at every step: (t, disc positions, disc velocities)."""
    seen = []
    original = simulator.BatchObservation

    def recording(**fields):
        seen.append(
            (fields["t"], np.array(fields["moving_positions"]), np.array(fields["moving_velocities"]))
        )
        return original(**fields)

    monkeypatch.setattr(simulator, "BatchObservation", recording)
    return seen


def test_discs_csv_holds_the_disc_states_the_simulator_used(tmp_path, observed) -> None:
    scenario = scenario_from_dict(two_discs_scene())
    record = run_scenario(scenario, tmp_path, options=RunOptions(plots=False))
    run = record.run
    assert run.status == "reached" and run.t[-1] > 7.5  # long enough for the bouncing disc to turn back
    rows = read_rows(record.folder / "discs.csv")
    assert tuple(rows[0]) == DISCS_COLUMNS
    assert len(rows) == 2 * len(run.t)
    assert {r["disc"] for r in rows} == {"1", "2"}  # the discs' indices in the file's obstacles
    table = np.array([[float(r[c]) for c in ("x", "y", "vx", "vy")] for r in rows]).reshape(len(run.t), 2, 4)
    times = np.array([float(r["t"]) for r in rows[::2]])
    trajectory = read_rows(record.folder / "trajectory.csv")
    assert [r["t"] for r in rows[::2]] == [r["t"] for r in trajectory]  # the same states, the same times

    # the world's own disc-state function at the recorded times
    world = World(scenario)
    expected = np.stack([np.hstack(world.moving.state(float(t))) for t in run.t])
    assert np.abs(table - expected).max() <= 1e-12
    # what the planner observed at the start of every step (every state but the last)
    assert len(observed) == len(run.t) - 1
    assert np.allclose([t for t, _, _ in observed], run.t[:-1], rtol=0, atol=1e-12)
    shown = np.stack([np.hstack([p, v]) for _, p, v in observed])
    assert np.abs(table[:-1] - shown).max() <= 1e-12

    # and that is the motion the format describes: bounces and waypoints (docs/scenario-format.md)
    def at(t: float) -> np.ndarray:
        k = int(np.argmin(np.abs(times - t)))
        assert abs(run.t[k] - t) < 1e-9
        return table[k]

    assert at(3.0)[0] == pytest.approx([8.4, 8, -2, 0], abs=1e-12)  # hit x = 9.7 at 2.35 s, back 1.3 m
    assert at(1.5)[1] == pytest.approx([5, 6, 2, 0], abs=1e-12)  # half way from (2, 6) to (8, 6)
    assert at(4.5)[1] == pytest.approx([8, 7.5, 0, 1], abs=1e-12)
    assert at(7.0)[1] == pytest.approx([8, 9, 0, 0], abs=1e-12)  # holds the last waypoint
    assert table[:, 0, 0].min() >= 0.3 - 1e-12 and table[:, 0, 0].max() <= 9.7 + 1e-12
    assert (table[:, 0, 2] < 0).any() and (table[:, 0, 2] > 0).any()


def test_a_static_scene_has_no_discs_csv(tmp_path) -> None:
    data = two_discs_scene()
    data["obstacles"] = data["obstacles"][:1]
    record = run_scenario(scenario_from_dict(data), tmp_path, options=RunOptions(plots=False))
    assert not (record.folder / "discs.csv").exists()
    assert record.run.discs is None


def velocity_table(folder: Path) -> tuple[list[str], np.ndarray]:
    rows = read_rows(folder / "trajectory.csv")
    names = ["t", "x", "y", "speed", *VELOCITY_COLUMNS]
    return list(rows[0]), np.array([[float(r[c]) for c in names] for r in rows])


def test_trajectory_gains_the_commanded_and_the_applied_velocity(tmp_path) -> None:
    record = run_scenario(scenario_from_dict(two_discs_scene()), tmp_path, options=RunOptions(plots=False))
    header, table = velocity_table(record.folder)
    assert tuple(header) == TRAJECTORY_COLUMNS + VELOCITY_COLUMNS  # the old columns first, in their order
    t, x, y, speed, cmd_vx, cmd_vy, vx, vy = table.T
    assert (cmd_vx[0], cmd_vy[0], vx[0], vy[0]) == (0, 0, 0, 0)  # no step ends at the start
    applied = np.hypot(vx, vy)
    assert applied.max() <= 1.0 + 1e-6  # max_speed
    assert applied == pytest.approx(speed, abs=2e-6)
    # the simulator moves the robot by the applied velocity: p_k = p_{k-1} + v_k (t_k - t_{k-1})
    duration = np.diff(t)
    assert duration.min() > 0
    rounding = 2e-6 / duration.min() + 2e-6  # positions and velocities carry 6 decimals
    assert vx[1:] == pytest.approx(np.diff(x) / duration, abs=rounding)
    assert vy[1:] == pytest.approx(np.diff(y) / duration, abs=rounding)
    run = record.run
    step = np.diff(run.positions, axis=0) / duration[:, None]
    assert np.abs(step - table[1:, 6:8]).max() < 1e-5
    # without acceleration or turn limits the applied velocity is the command cut to max_speed
    commanded = np.column_stack([cmd_vx, cmd_vy])[1:]
    norm = np.hypot(commanded[:, 0], commanded[:, 1])
    assert norm.max() > 2.0  # classic asks for more than the robot can do
    clipped = commanded * np.minimum(1.0, 1.0 / norm)[:, None]
    assert np.abs(clipped - table[1:, 6:8]).max() < 1e-5


def test_with_an_acceleration_limit_the_applied_velocity_lags_the_command(tmp_path) -> None:
    scenario = scenario_from_dict(two_discs_scene(max_accel=0.5))
    record = run_scenario(scenario, tmp_path, options=RunOptions(plots=False))
    _, table = velocity_table(record.folder)
    t, applied = table[:, 0], table[:, 6:8]
    change = np.hypot(*np.diff(applied, axis=0).T)
    assert change.max() <= 0.5 * 0.05 + 2e-6  # max_accel * dt per step
    assert np.hypot(*applied[1].T) == pytest.approx(0.025, abs=2e-6)  # the first step: 0.5 m/s² for 0.05 s
    commanded = np.hypot(*table[1:, 4:6].T)
    assert (commanded - np.hypot(*applied[1:].T)).max() > 1.0
    assert t[-1] > 0
