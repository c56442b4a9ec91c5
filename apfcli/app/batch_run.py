"""`apf batch`: every scenario file under some paths, each with its planner (or a selection), for CI.

OUT/<scenario>/<planner>/ per run (rep-000/, rep-001/, ... under it with repetitions); OUT/NAME/summary.csv,
summary.json and timing.csv (one row per run), aggregate.csv and aggregate.json (one row per scenario x
planner); optionally a JUnit report and rows appended to an SQLite database. Invalid files do not stop the valid
ones: they are reported with the results.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from apfcli.app.common import (
    AppError,
    ExecutionOptions,
    PlanOutcome,
    PlanResult,
    PlanStart,
    RunOptions,
    RunRecord,
    check_execution,
    check_writable_folder,
    execute_plan,
    record_aggregates,
)
from apfcli.app.comparison import check_junit_path, check_repetitions
from apfcli.app.jobs import InvalidFile


@dataclass
class BatchResult(PlanResult):
    summary_folder: Path
    invalid: list[InvalidFile] = field(default_factory=list)
    aggregates: list[dict] = field(default_factory=list)  # aggregate.csv rows
    outcome: PlanOutcome = field(default_factory=PlanOutcome)


def batch(
    paths: Sequence[str | Path],
    out: str | Path = Path("outputs"),
    *,
    planners: str = "scenario",
    overrides: Iterable[str] = (),
    options: RunOptions = RunOptions(plots=False),
    execution: ExecutionOptions = ExecutionOptions(),
    name: str = "batch",
    junit: Path | None = None,
    on_start: Callable[[PlanStart], None] | None = None,
    on_finished: Callable[[RunRecord], None] | None = None,
    repeat: int | None = None,
    seed: int = 0,
) -> BatchResult:
    """Run every *.yaml/*.yml under ``paths``. Usage errors raise AppError before anything runs; invalid
    scenario files are collected in ``invalid`` (with ``execution.fail_fast`` nothing runs then). Each
    scenario x planner runs ``repeat`` times (None: the file's `repeat`) with seed ``seed``."""
    from apfcli.app.jobs import discover, plan_jobs, stop_signals
    from apfcli.app.reports import write_aggregates, write_junit, write_summary
    from apfcli.outputs import run_folder

    out = Path(out)
    check_execution(execution)
    check_repetitions(repeat, seed)
    try:
        run_folder(out, name, "summary")  # refuses unsafe --name values before anything runs
    except ValueError as error:
        raise AppError(f"--name: {error}") from None
    paths = [Path(p) for p in paths]
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        raise AppError(f"no such file or folder: {', '.join(missing)}")
    files = discover(paths)
    if not files:
        raise AppError(f"no *.yaml or *.yml files under {', '.join(str(p) for p in paths)}")
    check_writable_folder(out)
    if junit is not None:
        check_junit_path(junit)
    plan = plan_jobs(
        files,
        planners,
        plot=options.plots,
        straighten=options.straighten,
        require=options.require,
        summary_folder=name,
        overrides=tuple(overrides),
        animate=options.animate,
        figure_width=options.figure_width,
        figure_formats=options.figure_formats,
        repeat=repeat,
        seed=seed,
    )
    result = BatchResult(summary_folder=out / name, invalid=plan.invalid)
    if execution.fail_fast and plan.invalid:
        if on_start is not None:
            on_start(PlanStart(to_run=0, resumed=0, invalid=plan.invalid))
        result.outcome = PlanOutcome(planned=len(plan.jobs), stopped_early=True)
        return result
    # One signal scope for the runs and the summaries: after a first Ctrl-C the summaries of the finished
    # runs are still written, whatever else arrives; a Ctrl-C while they are written waits for them.
    with stop_signals() as signals:
        result.outcome = execute_plan(
            plan.jobs,
            out,
            execution,
            animate_each=options.animate,
            invalid=plan.invalid,
            on_start=on_start,
            on_finished=on_finished,
        )
        with signals.recording_section():
            rows = [record.summary_row() for record in result.records]
            write_summary(result.summary_folder, rows, plan.invalid, {"complete": result.outcome.complete})
            result.aggregates = write_aggregates(result.summary_folder, rows)
            if junit is not None:
                write_junit(junit, rows, plan.invalid)
            record_aggregates(execution, result.outcome, result.aggregates)
    return result


__all__ = ["AppError", "BatchResult", "batch"]
