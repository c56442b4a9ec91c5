"""The workflows under the `apf` commands, as a library: each takes typed options, runs, writes the same
files as the command, and returns a typed result that the CLI only renders (and tests call directly).

    run.py          run_scenario: one scenario, one planner, in this process; run_repetitions: N of them
    comparison.py   compare: several planners on the same scenario(s), tables, overlays, aggregate
    batch_run.py    batch: every scenario file under some paths, summaries, JUnit
    common.py       options, RunRecord, executing a plan (resume, database, fail-fast)
    jobs.py         the lower layer: plain-data jobs, workers, joblib backends (loky, dask), resume checks
    reports.py      the lower layer: summary rows (CSV, JSON), aggregates, JUnit XML, SQLite

::

    from pathlib import Path
    from apfcli.app import batch

    result = batch(["scenarios/benchmark"], Path("results"))
    print(sum(r.status == "reached" for r in result.records), "of", len(result.records))

Names are imported lazily, so that importing ``apfcli.app.errors`` (as the CLI does at start-up) is cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

_LAZY = {
    "AppError": "apfcli.app.errors",
    "ExecutionOptions": "apfcli.app.common",
    "PlanOutcome": "apfcli.app.common",
    "PlanStart": "apfcli.app.common",
    "RunOptions": "apfcli.app.common",
    "RunRecord": "apfcli.app.common",
    "run_scenario": "apfcli.app.run",
    "run_repetitions": "apfcli.app.run",
    "RepetitionsResult": "apfcli.app.run",
    "load": "apfcli.app.run",
    "compare": "apfcli.app.comparison",
    "CompareResult": "apfcli.app.comparison",
    "ScenarioComparison": "apfcli.app.comparison",
    "AGGREGATE_FOLDER": "apfcli.app.comparison",
    "batch": "apfcli.app.batch_run",
    "BatchResult": "apfcli.app.batch_run",
}

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.app.batch_run import BatchResult, batch
    from apfcli.app.common import ExecutionOptions, PlanOutcome, PlanStart, RunOptions, RunRecord
    from apfcli.app.comparison import AGGREGATE_FOLDER, CompareResult, ScenarioComparison, compare
    from apfcli.app.errors import AppError
    from apfcli.app.run import RepetitionsResult, load, run_repetitions, run_scenario

__all__ = [  # noqa: F822 - resolved lazily by __getattr__
    "AGGREGATE_FOLDER",
    "AppError",
    "BatchResult",
    "CompareResult",
    "ExecutionOptions",
    "PlanOutcome",
    "PlanStart",
    "RunOptions",
    "RepetitionsResult",
    "RunRecord",
    "ScenarioComparison",
    "batch",
    "compare",
    "load",
    "run_repetitions",
    "run_scenario",
]


def __getattr__(name: str) -> Any:
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'apfcli.app' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module_name), name)
