"""The library layer under the CLI (apfcli.app): run, compare and batch called directly, typed results."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from apfcli.app import (
    AppError,
    ExecutionOptions,
    RunOptions,
    RunRecord,
    batch,
    compare,
    run_scenario,
)
from apfcli.expectations import Failure
from apfcli.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
ONE_WORKER = ExecutionOptions(jobs=1)


def copy(folder: Path, original: str, **changes) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    data = yaml.safe_load((SCENARIOS / f"{original}.yaml").read_text())
    data.update(changes)
    path = folder / f"{data['name']}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_run_scenario_returns_a_typed_record_that_matches_the_files(tmp_path: Path) -> None:
    record = run_scenario(SCENARIOS / "open-field.yaml", tmp_path, options=RunOptions(plots=False))
    assert isinstance(record, RunRecord)
    assert record.folder == tmp_path / "open-field" / "classic"
    assert record.status == "reached" and record.failures == [] and record.verdict == "met"
    assert record.expectations_checked == 3  # reached, collision_free, max_path_length_ratio
    assert json.loads((record.folder / "metrics.json").read_text()) == record.metrics
    assert record.run is not None and len(record.run.x) == record.metrics["steps"] + 1
    # The run ends at the goal (18, 10) within its tolerance.
    assert abs(record.run.x[-1] - 18) < 0.5 and abs(record.run.y[-1] - 10) < 0.5
    assert sorted(p.name for p in record.folder.iterdir()) == [
        "metrics.json",
        "timing.json",
        "trajectory.csv",
    ]


def test_run_scenario_takes_a_scenario_object_and_reports_unmet_expectations(tmp_path: Path) -> None:
    scenario = load_scenario(SCENARIOS / "u-cup.yaml", planner="classic")
    record = run_scenario(scenario, tmp_path, options=RunOptions(plots=False, require=("reached",)))
    # The file expects classic to be stuck; --require reached does not override the file's own entry.
    assert record.status == "stuck" and record.failures == [] and record.verdict == "met"
    record = run_scenario(
        copy(tmp_path / "in", "u-cup", expect={}),
        tmp_path,
        options=RunOptions(plots=False, require=("reached", "collision_free")),
    )
    assert record.failures == [Failure("reached", True, False, "required by --require")]
    assert record.failure_texts == ["reached: expected true, measured false (required by --require)"]
    assert record.verdict == "failed"


def test_compare_returns_one_comparison_per_scenario_and_an_aggregate(tmp_path: Path) -> None:
    files = [copy(tmp_path / "in", "open-field"), copy(tmp_path / "in", "u-cup")]
    result = compare(
        files,
        tmp_path / "out",
        planners="classic,boot-point",
        options=RunOptions(plots=False),
        execution=ONE_WORKER,
    )
    assert [c.scenario.name for c in result.comparisons] == ["open-field", "u-cup"]
    assert [[r.planner_name for r in c.records] for c in result.comparisons] == [
        ["classic", "boot-point"],
        ["classic", "boot-point"],
    ]
    statuses = {(r.scenario_name, r.planner_name): r.status for r in result.records}
    assert statuses[("u-cup", "classic")] == "stuck"  # the trap
    assert statuses[("u-cup", "boot-point")] == "reached"  # boot points lead out of it
    assert result.aggregate is not None
    by_planner = {a.planner: a for a in result.aggregate}
    assert (by_planner["classic"].runs, by_planner["classic"].successes) == (2, 1)
    assert (by_planner["boot-point"].runs, by_planner["boot-point"].successes) == (2, 2)
    assert (tmp_path / "out" / "compare" / "aggregate.csv").is_file()
    assert all(r.run is not None for r in result.records)  # kept for the overlay figures


def test_compare_refuses_bad_input_before_anything_runs(tmp_path: Path) -> None:
    named = copy(tmp_path / "in", "open-field", name="compare")
    other = copy(tmp_path / "in", "u-cup")
    with pytest.raises(AppError, match="'compare' is the name of the folder of the aggregate"):
        compare([named, other], tmp_path / "out", planners="classic")
    with pytest.raises(AppError, match="--backend"):
        compare([other], tmp_path / "out", execution=ExecutionOptions(backend="spark"))
    assert not (tmp_path / "out").exists()


def test_batch_collects_invalid_files_and_resumes(tmp_path: Path) -> None:
    folder = tmp_path / "suite"
    copy(folder, "open-field")
    copy(folder, "u-cup")
    (folder / "broken.yaml").write_text("version: 1\nname: broken\n")
    out = tmp_path / "out"
    result = batch([folder], out, execution=ONE_WORKER)
    assert [f.source for f in result.invalid] == [str(folder / "broken.yaml")]
    assert [r.scenario_name for r in result.records] == ["open-field", "u-cup"]
    assert result.outcome.complete and not result.failed and not any(r.resumed for r in result.records)
    summary = json.loads((result.summary_folder / "summary.json").read_text())
    assert [row["scenario"] for row in summary["runs"]] == ["open-field", "u-cup"]
    assert [row["expectations"] for row in summary["runs"]] == ["met", "met"]

    again = batch([folder], out, execution=ExecutionOptions(jobs=1, resume=True))
    assert all(r.resumed for r in again.records)
    assert [r.metrics for r in again.records] == [r.metrics for r in result.records]


def test_batch_fail_fast_stops_at_the_first_unmet_expectation(tmp_path: Path) -> None:
    folder = tmp_path / "suite"
    for k in range(3):
        copy(folder, "u-cup", name=f"cup-{k}", expect={"classic": {"reached": True}})
    result = batch([folder], tmp_path / "out", execution=ExecutionOptions(jobs=1, fail_fast=True))
    assert result.outcome.stopped_early and len(result.records) == 1 and result.failed
    assert result.outcome.planned == 3 and not result.outcome.complete


def test_batch_usage_errors_raise_app_error(tmp_path: Path) -> None:
    with pytest.raises(AppError, match="no such file or folder"):
        batch([tmp_path / "missing"], tmp_path / "out")
    with pytest.raises(AppError, match="--name"):
        batch([SCENARIOS / "u-cup.yaml"], tmp_path / "out", name="../up")


def test_results_convert_to_a_dataframe(tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas")
    result = batch([SCENARIOS / "u-cup.yaml"], tmp_path, execution=ONE_WORKER)
    frame = result.to_dataframe()
    assert isinstance(frame, pd.DataFrame)
    assert list(frame["scenario"]) == ["u-cup"] and list(frame["status"]) == ["stuck"]


def test_the_package_exports_the_workflows(tmp_path: Path) -> None:
    import apfcli
    import apfcli.app.jobs  # noqa: F401 - the lower layer loaded first must not shadow anything

    assert apfcli.batch is batch and apfcli.compare is compare and apfcli.run_scenario is run_scenario
    record = apfcli.run_scenario(
        str(SCENARIOS / "u-cup.yaml"), str(tmp_path), options=RunOptions(plots=False)
    )
    assert record.status == "stuck" and record.folder == tmp_path / "u-cup" / "classic"
