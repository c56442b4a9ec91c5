"""apf's SQLite database: what each run row holds, old databases gaining the new columns, and a resumed
batch with nothing left to do adding no experiment."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
from typer.testing import CliRunner

from apfcli.cli import app

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
runner = CliRunner()

# Khatib's field drives a robot that brakes at only 1.5 m/s^2 into the circle it faces.
COLLIDING = """\
version: 1
name: into-the-circle
workspace: {bounds: [0, 0, 20, 10]}
robot: {start: [1, 5], max_speed: 3.0, max_accel: 1.5, radius: 0.2}
targets: [[19, 5]]
obstacles: [{type: circle, center: [10, 5], radius: 1.5}]
planner: {name: classic, params: {safety_margin: 0.0}}
"""


def rows(db: Path, query: str) -> list[tuple]:
    with sqlite3.connect(db) as connection:
        return connection.execute(query).fetchall()


def test_a_run_row_holds_type_costs_straightening_collision_and_order(tmp_path: Path) -> None:
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "circle.yaml").write_text(COLLIDING)
    (tmp_path / "scenes" / "cup.yaml").write_text((SCENARIOS / "u-cup.yaml").read_text())
    db = tmp_path / "results.sqlite"
    args = [
        "batch",
        str(tmp_path / "scenes"),
        "--planners",
        "classic,boot-point",
        "--out",
        str(tmp_path / "o"),
    ]
    result = runner.invoke(app, [*args, "--db", str(db), "-j", "1"])
    assert result.exit_code in (0, 1), result.output
    table = rows(
        db,
        "SELECT scenario, planner, planner_type, status, path_length_straightened, planner_step_us, "
        "sim_step_us, collision_t, collision_x, collision_y, collision_obstacle FROM runs ORDER BY run_index",
    )
    # the files in sorted order (circle.yaml, cup.yaml), each with its planners in the order asked
    assert [(r[0], r[1]) for r in table] == [
        ("into-the-circle", "classic"),
        ("into-the-circle", "boot-point"),
        ("u-cup", "classic"),
        ("u-cup", "boot-point"),
    ]
    assert all(r[2] == r[1] for r in table)  # no labels here: the type is the name
    by_key = {(r[0], r[1]): r for r in table}
    assert by_key[("u-cup", "boot-point")][4] is not None  # boot-point straightens its path
    assert by_key[("u-cup", "classic")][4] is None
    assert all(r[5] > 0 and r[6] > 0 for r in table)
    hit = by_key[("into-the-circle", "classic")]
    assert hit[3] == "collision" and hit[10] == "obstacles[0] (circle)" and hit[7] > 0
    # the robot's centre at the contact: one robot radius from the circle's edge
    assert abs(((hit[8] - 10.0) ** 2 + (hit[9] - 5.0) ** 2) ** 0.5 - (1.5 + 0.2)) < 1e-6


def test_resuming_with_nothing_left_adds_no_experiment(tmp_path: Path) -> None:
    db = tmp_path / "results.sqlite"
    args = ["batch", str(SCENARIOS / "u-cup.yaml"), "--out", str(tmp_path / "o"), "--db", str(db), "-j", "1"]
    assert runner.invoke(app, args).exit_code == 0
    assert runner.invoke(app, [*args, "--resume"]).exit_code == 0
    assert rows(db, "SELECT COUNT(*) FROM experiments") == [(1,)]
    assert rows(db, "SELECT COUNT(*) FROM runs") == [(1,)]


def test_an_older_database_gains_the_new_columns(tmp_path: Path) -> None:
    db = tmp_path / "old.sqlite"
    with sqlite3.connect(db) as connection:  # the 0.1 tables, abridged to what matters here
        connection.executescript(
            "CREATE TABLE experiments (id INTEGER PRIMARY KEY, started_at TEXT NOT NULL, host TEXT NOT NULL,"
            " platform TEXT NOT NULL, apf_version TEXT NOT NULL, command TEXT NOT NULL, backend TEXT NOT NULL,"
            " workers INTEGER NOT NULL);"
            "CREATE TABLE runs (id INTEGER PRIMARY KEY, experiment_id INTEGER NOT NULL, scenario_file TEXT,"
            " scenario TEXT, scenario_hash TEXT, planner TEXT, planner_params TEXT, status TEXT, reached INTEGER,"
            " collision_free INTEGER, targets_reached INTEGER, targets_total INTEGER, time REAL,"
            " path_length REAL, shortest_path_length REAL, path_length_ratio REAL, min_clearance REAL,"
            " min_clearance_static REAL, min_clearance_moving REAL, smoothness REAL, oscillations INTEGER,"
            " escapes INTEGER, steps INTEGER, wall_time REAL, step_time_us REAL, collision_obstacle TEXT,"
            " expectations_failed TEXT);"
        )
    args = ["batch", str(SCENARIOS / "u-cup.yaml"), "--out", str(tmp_path / "o"), "--db", str(db), "-j", "1"]
    assert runner.invoke(app, args).exit_code == 0
    assert rows(db, "SELECT planner_type, run_index FROM runs") == [("classic", 0)]


@pytest.mark.parametrize("where", ["between metrics.json and the row", "at metrics.json"])
def test_an_interrupt_between_a_runs_files_and_its_row_never_duplicates_the_row(tmp_path, monkeypatch, where):
    """The row is written after metrics.json, keyed by the run on disk: an interrupt between the two leaves
    the run finished and its row missing; --resume adds the row once, and a second --resume nothing. An
    interrupt at metrics.json itself leaves neither; --resume runs it again and records it once."""
    from apfcli import outputs
    from apfcli.app import reports

    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "circle.yaml").write_text(COLLIDING)
    (tmp_path / "scenes" / "cup.yaml").write_text((SCENARIOS / "u-cup.yaml").read_text())
    db, out = tmp_path / "results.sqlite", tmp_path / "out"
    args = ["batch", str(tmp_path / "scenes"), "--planners", "classic,boot-point", "--out", str(out)]
    args += ["--db", str(db), "-j", "1"]
    real_add, real_write = reports.ResultsDatabase.add, outputs.atomic_write
    seen = {"rows": 0, "metrics": 0}

    def add(self, row, key=None):
        seen["rows"] += 1
        if where.startswith("between") and seen["rows"] == 2:
            raise KeyboardInterrupt  # the second run: its metrics.json is on disk, its row not yet
        return real_add(self, row, key)

    def atomic_write(path, write, binary=False):
        if where.startswith("at") and path.name == "metrics.json":
            seen["metrics"] += 1
            if seen["metrics"] == 2:
                raise KeyboardInterrupt
        return real_write(path, write, binary)

    monkeypatch.setattr(reports.ResultsDatabase, "add", add)
    monkeypatch.setattr(outputs, "atomic_write", atomic_write)
    interrupted = runner.invoke(app, args)
    monkeypatch.undo()
    assert interrupted.exit_code != 0
    finished = list(out.glob("*/*/metrics.json"))
    assert len(finished) == (2 if where.startswith("between") else 1)
    assert rows(db, "SELECT COUNT(*) FROM runs") == [(1,)]

    for _ in range(2):  # resume, then resume again with nothing left to do
        assert runner.invoke(app, [*args, "--resume"]).exit_code == 0
        assert rows(db, "SELECT COUNT(*) FROM runs") == [(4,)]
        assert rows(db, "SELECT COUNT(DISTINCT scenario || '/' || planner) FROM runs") == [(4,)]
        assert rows(db, "SELECT COUNT(DISTINCT run_key) FROM runs") == [(4,)]
