"""What the workflows share: their options, one finished run as a typed record, and the execution of a
plan of jobs (resume, database, fail-fast, each run's files written as it finishes).

The lower layer is ``apfcli.app.jobs`` (jobs, workers, joblib backends) and ``apfcli.app.reports``
(summary rows, JUnit, SQLite); this layer decides what to run and what to record, and returns results that
the CLI only renders.
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apfcli.app.errors import AppError
from apfcli.app.jobs import (
    BACKENDS,
    InvalidFile,
    Job,
    MissingExtra,
    default_workers,
    load_run,
    previous_result,
    require_dask,
    run_from_plain,
    run_jobs,
    write_result,
)
from apfcli.app.reports import ResultsDatabase, expectations_verdict, failure_text, run_key, summary_row
from apfcli.expectations import Failure

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.sim import Run


@dataclass(frozen=True)
class RunOptions:
    """What each run writes and is held to."""

    plots: bool = True  # path.png / path.svg per run
    straighten: bool | None = None  # None: the planner's default (on for boot-point)
    animate: bool = False  # run.gif per run (compare: compare.gif per scenario)
    require: tuple[str, ...] = ()  # conditions demanded of every run (see jobs.REQUIRABLE)
    # every figure's width and formats (apfcli.plotting.figure_layout; checked by figure_options)
    figure_width: str = "screen"
    figure_formats: tuple[str, ...] = ("png", "svg")

    def __post_init__(self) -> None:
        # refused here, before any run, rather than in a worker as it draws the first figure
        from apfcli.app.figures import figure_options

        figure_options(",".join(self.figure_formats), self.figure_width)


@dataclass(frozen=True)
class ExecutionOptions:
    """How the runs are executed and recorded."""

    jobs: int | None = None  # workers; None: all cores
    backend: str = "loky"  # loky or dask
    scheduler: str | None = None  # a dask scheduler address; None: a local cluster
    resume: bool = False  # skip runs whose complete results are already in the output folder
    fail_fast: bool = False  # stop at the first unmet expectation
    database: Path | None = None  # append every executed run to this SQLite file
    command: str = "apf"  # recorded with the database's experiment

    @property
    def workers(self) -> int:
        return self.jobs or default_workers()


@dataclass
class RunRecord:
    """One finished run: what it measured, what it broke, where its files are."""

    job: Job
    metrics: dict[str, Any]  # the content of metrics.json
    timing: dict[str, float]  # the content of timing.json
    failures: list[Failure]  # unmet expectations
    expectations_checked: int  # 0: nothing was expected of this run
    folder: Path
    resumed: bool = False  # found complete in the output folder (--resume), not run again
    run: Run | None = None  # the trajectory, when the workflow kept it

    @classmethod
    def from_result(cls, job: Job, result: dict[str, Any], folder: Path, run: Run | None = None) -> RunRecord:
        return cls(
            job=job,
            metrics=result["metrics"],
            timing=result["timing"],
            failures=[Failure(**f) for f in result["failures"]],
            expectations_checked=result["expectations_checked"],
            folder=folder,
            resumed=bool(result.get("resumed")),
            run=run,
        )

    @property
    def scenario_name(self) -> str:
        return self.job.scenario_name

    @property
    def planner_name(self) -> str:
        return self.job.planner_name

    @property
    def status(self) -> str:
        return self.metrics["status"]

    @property
    def verdict(self) -> str:
        """`met`, `failed`, or `none` when nothing was expected of the run."""
        return expectations_verdict(self.expectations_checked, self.failures)

    @property
    def failure_texts(self) -> list[str]:
        return [failure_text(asdict(f)) for f in self.failures]

    def summary_row(self) -> dict[str, Any]:
        """The flat row of summary.csv / compare.csv (every metric, the verdict, the timings)."""
        return summary_row(
            self.job.source,
            {
                "metrics": self.metrics,
                "timing": self.timing,
                "failures": [asdict(f) for f in self.failures],
                "expectations_checked": self.expectations_checked,
                "index": self.job.index,
            },
        )


def records_dataframe(records: Sequence[RunRecord]):
    """The summary rows as a pandas DataFrame (pandas is optional: imported only here)."""
    from apfcli.frames import dataframe

    return dataframe([record.summary_row() for record in records])


class PlanResult:
    """What every workflow result over a plan of runs offers: its records, whether one failed, a frame."""

    outcome: PlanOutcome

    @property
    def records(self) -> list[RunRecord]:
        return self.outcome.records

    @property
    def failed(self) -> bool:
        return self.outcome.failed

    def to_dataframe(self):
        """One row per run (pandas, optional)."""
        return records_dataframe(self.records)


@dataclass(frozen=True)
class PlanStart:
    """Told to the caller before the runs start."""

    to_run: int
    resumed: int
    invalid: Sequence[InvalidFile] = ()


@dataclass
class PlanOutcome:
    """The finished runs of a plan, in job order, and whether the plan stopped before its end."""

    records: list[RunRecord] = field(default_factory=list)
    planned: int = 0
    interrupted_by: int | None = None  # the signal that stopped it (Ctrl-C, SIGTERM)
    stopped_early: bool = False  # --fail-fast
    experiment_id: int | None = None  # the database's experiment of the executed runs (--db)

    @property
    def complete(self) -> bool:
        return len(self.records) == self.planned

    @property
    def failed(self) -> bool:
        return any(record.failures for record in self.records)


class _StopEarly(Exception):
    """fail_fast: a run broke an expectation."""


def check_execution(execution: ExecutionOptions) -> None:
    """Refuse unusable execution options before anything runs."""
    if execution.backend not in BACKENDS or execution.backend == "sequential":
        raise AppError(f"--backend: use loky or dask, not {execution.backend!r}")
    if execution.scheduler and execution.backend != "dask":
        raise AppError("--scheduler needs --backend dask")
    if execution.jobs is not None and execution.jobs < 1:
        raise AppError("-j/--jobs must be at least 1")
    if execution.backend == "dask":
        try:
            require_dask()
        except MissingExtra as error:
            raise AppError(str(error)) from None
    if execution.database is not None:
        if execution.database.is_dir():
            raise AppError(f"--db {execution.database}: is a folder; give a file name such as runs.sqlite")
        check_writable_folder(execution.database.parent)


def check_writable_folder(folder: Path) -> None:
    """Check an output folder up front (without creating it), so that an unusable path fails before the
    work rather than after it: the folder, or its nearest existing ancestor, must be a writable folder."""
    existing = folder
    while not existing.exists() and existing != existing.parent:
        if existing.is_symlink():  # would fail only when the first file is written, after the work
            raise AppError(f"{folder}: {existing} is a symbolic link to nothing ({os.readlink(existing)})")
        existing = existing.parent
    if not existing.is_dir():
        raise AppError(f"{folder}: {existing} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise AppError(f"{folder}: {existing} is not writable")


def execute_plan(
    jobs: Sequence[Job],
    out: Path,
    execution: ExecutionOptions,
    *,
    animate_each: bool = False,
    keep_runs: bool = False,
    invalid: Sequence[InvalidFile] = (),
    on_start: Callable[[PlanStart], None] | None = None,
    on_finished: Callable[[RunRecord], None] | None = None,
) -> PlanOutcome:
    """Run the jobs not already done, writing each run's files (and database row) as it finishes.

    ``animate_each`` writes run.gif into every run folder; ``keep_runs`` keeps the trajectories on the
    records (resumed runs are read back from their trajectory.csv). Ctrl-C or SIGTERM end the plan early
    with ``interrupted_by`` set; every run finished by then is kept on disk and in the outcome.
    """
    from apfcli.app.jobs import job_folder, scene_of

    records: dict[int, RunRecord] = {}
    to_run = []
    for job in jobs:
        previous = previous_result(out, job) if execution.resume else None
        if previous is None:
            to_run.append(job)
            continue
        folder = job_folder(out, job)
        run = load_run(job, folder, previous["metrics"]) if keep_runs else None
        records[job.index] = RunRecord.from_result(job, previous, folder, run)
    if on_start is not None:
        on_start(PlanStart(to_run=len(to_run), resumed=len(records), invalid=invalid))

    database = None
    if execution.database is not None:
        try:
            database = ResultsDatabase(
                execution.database, execution.command, execution.backend, execution.workers
            )
        except sqlite3.DatabaseError as error:
            raise AppError(f"--db {execution.database}: {error}") from None
    if database is not None:
        # A run finished on disk whose row is missing (an interrupt between its metrics.json and its row)
        # gains it now; a run already recorded is not added again (its run key is in the database).
        for job in jobs:
            if job.index in records:
                database.add(records[job.index].summary_row(), run_key(out, records[job.index].folder))

    def on_result(job: Job, result: dict[str, Any]) -> None:
        # One step per finished run (run_jobs defers Ctrl-C until it is done): its files, metrics.json
        # last (the folder's commit record), then its database row, keyed by the run so that a resume
        # after an interrupt between the two adds it once, then the record in memory.
        folder = job_folder(out, job)
        scene = scene_of(job, result)
        run = run_from_plain(scene, result["run"]) if keep_runs or animate_each else None
        record = RunRecord.from_result(job, result, folder, run if keep_runs else None)
        extra = None
        if animate_each:
            from apfcli.plotting import animate

            extra = {"run.gif": lambda path: animate(scene, [run], path)}
        write_result(out, job, result, extra)
        if database is not None:
            database.add(record.summary_row(), run_key(out, folder))
        records[job.index] = record
        if on_finished is not None:
            on_finished(record)
        if execution.fail_fast and record.failures:
            raise _StopEarly

    from apfcli.app.jobs import Interrupted

    outcome = PlanOutcome(planned=len(jobs))
    try:
        run_jobs(
            to_run,
            n_jobs=execution.jobs,
            backend=execution.backend,
            scheduler=execution.scheduler,
            on_result=on_result,
        )
    except Interrupted as error:
        outcome.interrupted_by = error.signal_number
    except _StopEarly:
        outcome.stopped_early = True
    finally:
        if database is not None:
            outcome.experiment_id = database.experiment_id
            database.close()
    outcome.records = [records[job.index] for job in jobs if job.index in records]
    return outcome


def record_aggregates(execution: ExecutionOptions, outcome: PlanOutcome, aggregates: Sequence[dict]) -> None:
    """Add the aggregates to the database's experiment of these runs (--db); none when no run was
    executed (a resumed plan with nothing left to do adds no experiment)."""
    if execution.database is None or outcome.experiment_id is None:
        return
    database = ResultsDatabase(execution.database, execution.command, execution.backend, execution.workers)
    try:
        database.experiment_id = outcome.experiment_id
        database.add_aggregates(aggregates)
    finally:
        database.close()


def planner_selection(text: str | None) -> str | None:
    """Check a --planners value: None, `scenario`, `all`, or known planner names separated by commas."""
    if text is None or text in ("scenario", "all"):
        return text
    from apfcli.planners import planner_names

    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in planner_names()]
    if not names or unknown:
        raise AppError(
            f"--planners: unknown planner(s) {', '.join(unknown) or repr(text)}; "
            f"known: {', '.join(planner_names())}"
        )
    return ",".join(names)


def required_conditions(text: str | None) -> tuple[str, ...]:
    """Check a --require value: conditions of jobs.REQUIRABLE separated by commas."""
    if text is None:
        return ()
    from apfcli.app.jobs import REQUIRABLE

    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    unknown = [n for n in names if n not in REQUIRABLE]
    if not names or unknown:
        raise AppError(
            f"--require: unknown condition(s) {', '.join(unknown) or repr(text)}; use {', '.join(REQUIRABLE)}"
        )
    return names
