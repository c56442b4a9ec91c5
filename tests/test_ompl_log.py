"""OMPL benchmark logs (`apf export ompl`), read back by OMPL's own `ompl_benchmark_statistics` (the
PyPI package `ompl`, in the test extra) into the SQLite database that Planner Arena plots."""

from __future__ import annotations

import json
import math
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from apfcli import __version__
from apfcli.cli import app
from apfcli.html_report import ResultsError
from apfcli.ompl_log import RUN_PROPERTIES, log_paths, write_ompl_log

ROOT = Path(__file__).resolve().parents[1]
HEAD_ON = """\
version: 1
name: head-on
description: A fast disc drives straight at the robot along its line to the goal.
workspace: {bounds: [0, 0, 20, 12]}
robot: {start: [2, 6], max_speed: 1.0}
targets: [[18, 6]]
obstacles:
  - {type: moving_disc, radius: 1.0, start: [14, 6], velocity: [-5, 0]}
sim: {max_time: 20}
"""


def ompl_benchmark_statistics() -> str:
    beside = Path(sys.executable).with_name("ompl_benchmark_statistics")
    found = str(beside) if beside.is_file() else shutil.which("ompl_benchmark_statistics")
    if found is None:
        pytest.skip("no ompl_benchmark_statistics: pip install -e '.[test]' (the PyPI package ompl)")
    return found


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    """A batch whose runs end in every status: reached (open field), stuck (classic in the u-cup),
    collision (a disc at 5 m/s head-on), timeout (the open field with 3 s to cross it)."""
    folder = tmp_path_factory.mktemp("ompl")
    scenarios = folder / "scenarios"
    scenarios.mkdir()
    shutil.copy(ROOT / "scenarios" / "u-cup.yaml", scenarios)
    open_field = (ROOT / "scenarios" / "open-field.yaml").read_text()
    (scenarios / "open-field.yaml").write_text(open_field)
    short = open_field.replace("name: open-field", "name: open-field-short").replace(
        "max_time: 90", "max_time: 3"
    )
    assert "max_time: 3" in short
    (scenarios / "open-field-short.yaml").write_text(short.split("expect:")[0])
    (scenarios / "head-on.yaml").write_text(HEAD_ON)
    out = folder / "out"
    result = CliRunner().invoke(
        app, ["batch", str(scenarios), "--planners", "classic,potential-flow", "--out", str(out), "-j", "1"]
    )
    assert result.exit_code in (0, 1), result.output
    return out


def _summary(results: Path) -> list[dict]:
    return json.loads((results / "batch" / "summary.json").read_text())["runs"]


def _database(results: Path, tmp_path: Path) -> tuple[sqlite3.Connection, list[Path]]:
    logs = write_ompl_log([results], tmp_path / "apf.log")
    database = tmp_path / "benchmark.db"
    done = subprocess.run(
        [ompl_benchmark_statistics(), *map(str, logs), "-d", str(database)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return sqlite3.connect(database), logs


def test_the_batch_ends_in_every_status(results):
    statuses = {(row["scenario"], row["planner"]): row["status"] for row in _summary(results)}
    assert statuses[("u-cup", "classic")] == "stuck"
    assert statuses[("head-on", "classic")] == "collision"
    assert statuses[("open-field-short", "classic")] == "timeout"
    assert statuses[("open-field", "potential-flow")] == "reached"


def test_one_log_per_scenario_named_after_it(results, tmp_path):
    logs = write_ompl_log([results], tmp_path / "apf.log")
    assert [p.name for p in logs] == [
        "apf.head-on.log",
        "apf.open-field-short.log",  # in batch order: files sorted, "-" before "."
        "apf.open-field.log",
        "apf.u-cup.log",
    ]
    assert log_paths(tmp_path / "one.log", ["u-cup"]) == [tmp_path / "one.log"]
    assert log_paths(tmp_path, ["u-cup", "head-on"]) == [tmp_path / "u-cup.log", tmp_path / "head-on.log"]
    text = logs[3].read_text()
    assert text.startswith(f"apf version {__version__}\nExperiment u-cup\n")
    assert "\n1 enum type\nstatus|reached|collision|stuck|timeout\n2 planners\nclassic\n" in text
    assert text.endswith("\n.\n")


def test_ompl_reads_the_logs_into_exactly_apfs_numbers(results, tmp_path):
    connection, _ = _database(results, tmp_path)
    rows = _summary(results)
    experiments = {
        name: (eid, runcount, version, timelimit, totaltime, setup)
        for eid, name, runcount, version, timelimit, totaltime, setup in connection.execute(
            "SELECT id, name, runcount, version, timelimit, totaltime, setup FROM experiments"
        )
    }
    assert sorted(experiments) == ["head-on", "open-field", "open-field-short", "u-cup"]
    assert experiments["open-field-short"][3] == 3.0  # the scenario's sim.max_time is the time limit
    assert experiments["u-cup"][2] == f"apf {__version__}"
    assert "A fast disc drives straight at the robot" in experiments["head-on"][5]
    enums = connection.execute("SELECT value, description FROM enums WHERE name = 'status' ORDER BY value")
    assert [d for _, d in enums] == ["reached", "collision", "stuck", "timeout"]
    configs = dict(connection.execute("SELECT id, name FROM plannerConfigs"))
    assert sorted(set(configs.values())) == ["classic", "potential-flow"]

    columns = [name.replace(" ", "_") for name, _, _ in RUN_PROPERTIES]
    db_runs = connection.execute(
        f"SELECT experimentid, plannerid, {', '.join(columns)} FROM runs ORDER BY id"
    ).fetchall()
    assert len(db_runs) == len(rows) == 8
    status_names = ["reached", "collision", "stuck", "timeout"]
    seen = set()
    for experiment_id, planner_id, *values in db_runs:
        scenario = next(name for name, e in experiments.items() if e[0] == experiment_id)
        planner = configs[planner_id]
        row = next(r for r in rows if (r["scenario"], r["planner"]) == (scenario, planner))
        run_folder = results / scenario / planner
        metrics = json.loads((run_folder / "metrics.json").read_text())
        timing = json.loads((run_folder / "timing.json").read_text())
        record = dict(zip(columns, values, strict=True))
        assert status_names[record.pop("status")] == row["status"]
        assert record.pop("solved") == int(row["reached"])
        for key in ("wall_time", "step_time_us", "planner_step_us", "sim_step_us"):
            assert record.pop(key) == timing[key]  # bit for bit
        for key, value in record.items():
            expected = metrics.get(key)
            if isinstance(expected, bool):
                expected = int(expected)
            assert value == expected, (scenario, planner, key)  # bit for bit, NULL for none
        seen.add((scenario, planner))
    assert len(seen) == 8
    # The total time of an experiment is the wall time of its runs.
    for name, experiment in experiments.items():
        walls = [
            json.loads((results / name / p / "timing.json").read_text())["wall_time"]
            for p in ("classic", "potential-flow")
        ]
        assert experiment[4] == pytest.approx(sum(walls), rel=1e-12)


def test_planner_settings_are_the_parameters_of_the_run(results, tmp_path):
    connection, _ = _database(results, tmp_path)
    params = json.loads((results / "u-cup" / "classic" / "metrics.json").read_text())["planner_params"]
    settings = connection.execute("SELECT settings FROM plannerConfigs WHERE name = 'classic'").fetchall()
    # ompl_benchmark_statistics keeps each `name = value` line with its newline and a ';' after it.
    expected = "planner_type = classic\n;" + "".join(f"{k} = {json.dumps(v)}\n;" for k, v in params.items())
    assert expected in {s for (s,) in settings}


def test_progress_follows_each_run_from_start_to_end(results, tmp_path):
    connection, _ = _database(results, tmp_path)
    query = """SELECT progress.time, distance_to_goal, progress.clearance FROM progress
        JOIN runs ON runs.id = progress.runid JOIN experiments ON experiments.id = runs.experimentid
        JOIN plannerConfigs ON plannerConfigs.id = runs.plannerid
        WHERE experiments.name = ? AND plannerConfigs.name = ? ORDER BY progress.time"""
    for scenario, planner in (("open-field", "potential-flow"), ("u-cup", "classic"), ("head-on", "classic")):
        samples = np.array(connection.execute(query, (scenario, planner)).fetchall(), dtype=float)
        trajectory = np.genfromtxt(results / scenario / planner / "trajectory.csv", delimiter=",", names=True)
        metrics = json.loads((results / scenario / planner / "metrics.json").read_text())
        assert 2 <= len(samples) <= 200
        assert samples[0, 0] == 0.0 and samples[-1, 0] == trajectory["t"][-1]
        assert set(samples[:, 0]) <= set(trajectory["t"])
        # Every clearance sample is one of the run's, so none is below the run's minimum.
        assert samples[:, 2].min() >= metrics["min_clearance"] - 1e-6
        if metrics["reached"]:
            assert samples[-1, 1] <= 0.2 + 1e-6  # within the goal tolerance at the end
        else:
            assert samples[-1, 1] > 0.2
    # The first distance is the straight line from the scenario's start to its goal.
    scenario = yaml.safe_load((ROOT / "scenarios" / "u-cup.yaml").read_text())
    (sx, sy), (gx, gy) = scenario["robot"]["start"], scenario["targets"][-1]
    first = connection.execute(query, ("u-cup", "classic")).fetchone()
    assert first[1] == pytest.approx(math.hypot(gx - sx, gy - sy), abs=1e-9)


def test_export_command_writes_logs_and_refuses_bad_input(results, tmp_path):
    done = CliRunner().invoke(app, ["export", "ompl", str(results), "-o", str(tmp_path / "r.log")])
    assert done.exit_code == 0, done.output
    assert len(list(tmp_path.glob("r.*.log"))) == 4
    done = CliRunner().invoke(app, ["export", "ompl", str(tmp_path / "none"), "-o", str(tmp_path / "x.log")])
    assert done.exit_code == 2 and "none: no such file or folder" in done.output
    assert not list(tmp_path.glob("x*"))


def test_two_contents_of_one_scenario_are_not_merged_into_one_experiment(results, tmp_path):
    other = tmp_path / "other"
    text = (ROOT / "scenarios" / "u-cup.yaml").read_text().replace("max_speed: 1.0", "max_speed: 0.9")
    assert "max_speed: 0.9" in text
    (tmp_path / "u-cup.yaml").write_text(text)
    done = CliRunner().invoke(app, ["batch", str(tmp_path / "u-cup.yaml"), "--out", str(other), "-j", "1"])
    assert done.exit_code in (0, 1), done.output
    with pytest.raises(ResultsError, match="different contents"):
        write_ompl_log([results, other], tmp_path / "mixed.log")
    assert not list(tmp_path.glob("mixed*"))


@pytest.mark.parametrize("command", ["batch", "compare"])
def test_batch_and_compare_write_the_report_and_the_logs_on_request(tmp_path, command) -> None:
    scenario = Path(__file__).resolve().parents[1] / "scenarios" / "u-cup.yaml"
    html, log = tmp_path / "report.html", tmp_path / "results.log"
    extra = ["--planners", "classic"] if command == "compare" else []
    result = CliRunner().invoke(
        app,
        [
            command,
            str(scenario),
            *extra,
            "--out",
            str(tmp_path / "out"),
            "--no-plots",
            "--html",
            str(html),
            "--ompl-log",
            str(log),
        ],
    )
    assert result.exit_code == 0, result.output
    assert "<table" in html.read_text(encoding="utf-8")
    text = log.read_text(encoding="utf-8")
    assert "Experiment u-cup" in text and "classic" in text


def test_an_html_report_given_a_folder_is_refused_before_any_run(tmp_path) -> None:
    scenario = Path(__file__).resolve().parents[1] / "scenarios" / "u-cup.yaml"
    result = CliRunner().invoke(
        app, ["batch", str(scenario), "--out", str(tmp_path / "out"), "--html", str(tmp_path)]
    )
    assert result.exit_code == 2
    assert not (tmp_path / "out").exists()
