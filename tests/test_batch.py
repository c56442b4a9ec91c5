"""Batch execution: deterministic results whatever the backend, summaries, JUnit, SQLite, generation."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from apfcli.app.jobs import discover, plan_jobs, run_jobs
from apfcli.app.reports import DB_SCHEMA, ResultsDatabase, aggregate, junit_xml, rows_csv, summary_row
from apfcli.generate import KINDS, generate, to_yaml, write_scenarios
from apfcli.metrics import reference_path
from apfcli.scenario import load_scenario, scenario_from_dict

ROOT = Path(__file__).resolve().parent.parent
SMALL = [ROOT / "scenarios" / name for name in ("open-field.yaml", "u-cup.yaml", "crossing-disc.yaml")]


def deterministic(result: dict) -> dict:
    """Everything a run produced except wall-clock costs."""
    run = {k: v for k, v in result["run"].items() if k not in ("planner_time", "sim_time", "wall_time")}
    return {"metrics": result["metrics"], "failures": result["failures"], "run": repr(run)}


def test_discover_finds_yaml_recursively_in_sorted_order(tmp_path: Path) -> None:
    (tmp_path / "b").mkdir()
    for name in ("b/z.yml", "a.yaml", "b/c.yaml", "notes.txt"):
        (tmp_path / name).write_text("x")
    found = [p.relative_to(tmp_path).as_posix() for p in discover([tmp_path])]
    assert found == ["a.yaml", "b/c.yaml", "b/z.yml"]


def test_sequential_and_loky_give_the_same_results_in_job_order() -> None:
    plan = plan_jobs(SMALL, "classic")
    sequential = run_jobs(plan.jobs, backend="sequential")
    parallel = run_jobs(plan.jobs, n_jobs=2, backend="loky")
    assert [r["index"] for r in parallel] == list(range(len(plan.jobs)))
    assert [deterministic(r) for r in sequential] == [deterministic(r) for r in parallel]


def test_dask_local_cluster_gives_the_same_results() -> None:
    pytest.importorskip("distributed")
    plan = plan_jobs(SMALL[:2], "classic")
    sequential = run_jobs(plan.jobs, backend="sequential")
    on_dask = run_jobs(plan.jobs, n_jobs=2, backend="dask")
    assert [deterministic(r) for r in sequential] == [deterministic(r) for r in on_dask]


def test_invalid_files_are_collected_not_fatal(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nname: bad\n")
    plan = plan_jobs([SMALL[0], bad], "scenario")
    assert len(plan.jobs) == 1
    assert [f.source for f in plan.invalid] == [str(bad)]
    assert any("robot" in p for p in plan.invalid[0].problems)


def test_summary_rows_junit_and_aggregate_agree_with_the_runs() -> None:
    plan = plan_jobs(SMALL, "classic")
    results = run_jobs(plan.jobs, backend="sequential")
    rows = [summary_row(job.source, result) for job, result in zip(plan.jobs, results, strict=True)]
    for row, result in zip(rows, results, strict=True):
        for key in ("status", "path_length", "min_clearance", "steps", "path_length_ratio"):
            assert row[key] == result["metrics"][key]
    csv_text = rows_csv(rows)
    assert csv_text.count("\n") == len(rows) + 1
    # u-cup expects classic to be stuck: it is, so every expectation holds here.
    assert all(not row["expectations_failed"] for row in rows)

    failing = dict(rows[0], expectations_failed=["reached: expected true, measured false"])
    tree = ET.fromstring(junit_xml([failing, *rows[1:]], plan.invalid))
    suite = tree.find("testsuite")
    assert suite is not None
    assert int(suite.get("tests")) == len(rows)
    assert int(suite.get("failures")) == 1
    cases = suite.findall("testcase")
    assert len(cases) == len(rows)
    assert cases[0].find("failure").get("message").startswith("reached")
    properties = {p.get("name"): p.get("value") for p in cases[1].find("properties")}
    assert properties["status"] == rows[1]["status"]

    by_planner = aggregate(rows)
    assert len(by_planner) == 1
    classic = by_planner[0]
    assert (classic.runs, classic.successes, classic.collisions) == (3, 2, 0)
    assert classic.ratio_median is not None and classic.ratio_median >= 0.95


def test_results_database_appends_one_row_per_run(tmp_path: Path) -> None:
    plan = plan_jobs(SMALL[:2], "classic")
    results = run_jobs(plan.jobs, backend="sequential")
    rows = [summary_row(job.source, result) for job, result in zip(plan.jobs, results, strict=True)]
    path = tmp_path / "results.sqlite"
    for _ in range(2):  # two batches append to the same file
        db = ResultsDatabase(path, "apf batch test", "sequential", 1)
        for row in rows:
            db.add(row)
        db.close()
    with sqlite3.connect(path) as connection:
        tables = {r[0] for r in connection.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        assert {"experiments", "runs"} <= tables
        assert connection.execute("SELECT COUNT(*) FROM experiments").fetchone()[0] == 2
        assert connection.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 2 * len(rows)
        status = connection.execute("SELECT status FROM runs WHERE scenario = 'u-cup' LIMIT 1").fetchone()[0]
        assert status == "stuck"
    assert "CREATE TABLE IF NOT EXISTS runs" in DB_SCHEMA


@pytest.mark.parametrize("kind", KINDS)
def test_generated_scenarios_are_valid_solvable_and_reproducible(kind: str, tmp_path: Path) -> None:
    first = generate(kind, seed=7, count=3)
    assert [to_yaml(d) for d in first] == [to_yaml(d) for d in generate(kind, seed=7, count=3)]
    assert to_yaml(first[0]) != to_yaml(generate(kind, seed=8, count=1)[0])
    for path in write_scenarios(first, tmp_path):
        scenario = load_scenario(path)  # the written file validates
        assert reference_path(scenario).length is not None
    assert len({d["name"] for d in first}) == 3
    assert scenario_from_dict(first[0]).name == first[0]["name"]


# ---------------------------------------------------------------------------------------------------------
# Recording a finished run: interrupts at every write


def interrupting_at(call: int):
    """An atomic_write that raises KeyboardInterrupt (as Ctrl-C would) at its ``call``-th use, after
    creating its temporary file: the worst moment."""
    from apfcli import outputs

    real = outputs.atomic_write
    calls = []

    def atomic_write(path, write, binary=False):
        calls.append(path.name)
        if len(calls) - 1 == call:

            def write_then_interrupt(f) -> None:
                write(f)
                raise KeyboardInterrupt

            return real(path, write_then_interrupt, binary)
        return real(path, write, binary)

    return atomic_write, calls


def test_an_interrupt_at_any_write_leaves_a_run_that_resume_redoes(tmp_path: Path, monkeypatch) -> None:
    from apfcli import outputs
    from apfcli.app.jobs import execute, expected_files, previous_result, write_result

    [job] = plan_jobs([SMALL[0]], "classic", plot=True, straighten=True).jobs
    result = execute(job)
    names = expected_files(job)
    assert sorted(names) == sorted(
        [
            "trajectory.csv",
            "timing.json",
            "metrics.json",
            "path.png",
            "path.svg",
            "timeseries.png",
            "timeseries.svg",
            "trajectory_straightened.csv",
        ]
    )
    for call in range(len(names) + 1):
        out = tmp_path / f"interrupted-at-{call}"
        # An earlier complete run of the same job is in the folder: the rewrite must not pass for it.
        write_result(out, job, result)
        assert previous_result(out, job) is not None
        patched, calls = interrupting_at(call)
        monkeypatch.setattr(outputs, "atomic_write", patched)
        try:
            write_result(out, job, result)
            interrupted = False
        except KeyboardInterrupt:
            interrupted = True
        finally:
            monkeypatch.undo()
        assert interrupted == (call < len(names))
        assert calls[-1] == "metrics.json" or interrupted  # metrics.json is written last
        folder = out / job.scenario_name / job.planner_name
        assert not [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]  # nothing half-written
        if interrupted:
            assert not (folder / "metrics.json").exists()
            assert previous_result(out, job) is None  # --resume runs it again
        else:
            assert previous_result(out, job)["metrics"] == result["metrics"]


def test_resume_requires_every_file_the_run_writes(tmp_path: Path) -> None:
    from apfcli.app.jobs import execute, expected_files, previous_result, write_result

    [job] = plan_jobs([SMALL[0]], "classic", plot=True, straighten=True).jobs
    result = execute(job)
    write_result(tmp_path, job, result)
    folder = tmp_path / job.scenario_name / job.planner_name
    for name in expected_files(job):
        data = (folder / name).read_bytes()
        (folder / name).unlink()
        assert previous_result(tmp_path, job) is None, name
        (folder / name).write_bytes(data)
    assert previous_result(tmp_path, job) is not None
    [animated] = plan_jobs([SMALL[0]], "classic", plot=True, straighten=True, animate=True).jobs
    assert previous_result(tmp_path, animated) is None  # no run.gif yet


def test_a_signal_while_a_run_is_recorded_waits_for_the_record_and_a_second_is_ignored() -> None:
    import signal

    from apfcli.app.jobs import _StopSignals

    signals = _StopSignals()
    recorded = []
    with pytest.raises(KeyboardInterrupt), signals.recording_section():
        signals.handler(signal.SIGTERM, None)  # deferred
        recorded.append("files")
        signals.handler(signal.SIGINT, None)  # already stopping: ignored
        recorded.append("database row")
    assert recorded == ["files", "database row"]
    assert signals.received == [signal.SIGTERM, signal.SIGINT]
    signals.handler(signal.SIGINT, None)  # while stopping, outside a record: still nothing raised


def test_failure_texts_speak_yaml() -> None:
    from apfcli.app.reports import failure_text

    def text(condition, expected, measured, note=""):
        return failure_text(
            {"condition": condition, "expected": expected, "measured": measured, "note": note}
        )

    assert text("reached", True, False) == "reached: expected true, measured false"
    assert text("max_path_length_ratio", 1.2, None, "goal not reached") == (
        "max_path_length_ratio: expected <= 1.2, measured null (goal not reached)"
    )
    assert text("min_clearance", 0.0, -0.0123) == "min_clearance: expected >= 0.0, measured -0.0123"
    assert text("status", "stuck", "timeout") == "status: expected stuck, measured timeout"
    assert text("max_time", 5, float("inf")) == "max_time: expected <= 5, measured .inf"
