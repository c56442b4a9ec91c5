"""`apf compare`: several planners on the same scenario(s), side by side.

Per scenario: OUT/<scenario>/<planner>/ per run (OUT/<scenario>/<planner>/rep-000/, ... with repetitions),
OUT/<scenario>/compare.csv and compare_timing.csv (one row per run), aggregate.csv and aggregate.json (one
row per planner), the overlay of every path (compare.png/svg; each planner's first repetition) and, when
asked, compare.gif; with repetitions also box plots per planner (aggregate.png/svg). With several scenarios
also OUT/compare/runs.csv (every run), aggregate.csv and aggregate.json (per scenario x planner) and box
plots per planner (aggregate.png/svg).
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
from apfcli.app.reports import PlannerAggregate
from apfcli.scenario import Scenario

# Where a comparison of several scenarios writes its aggregate: OUT/compare/.
AGGREGATE_FOLDER = "compare"


@dataclass
class ScenarioComparison:
    """The runs of one scenario, in the order of its planners."""

    source: str
    scenario: Scenario
    folder: Path  # OUT/<scenario>
    records: list[RunRecord]


@dataclass
class CompareResult(PlanResult):
    comparisons: list[ScenarioComparison] = field(default_factory=list)
    aggregate: list[PlannerAggregate] | None = None  # with several scenarios
    aggregate_folder: Path | None = None
    # per scenario x planner (aggregate.csv rows, docs/metrics.md "Aggregates"), every scenario's
    aggregates: list[dict] = field(default_factory=list)
    outcome: PlanOutcome = field(default_factory=PlanOutcome)


def compare(
    scenarios: Sequence[str | Path | Scenario],
    out: str | Path = Path("outputs"),
    *,
    planners: str | None = None,
    overrides: Iterable[str] = (),
    options: RunOptions = RunOptions(),
    execution: ExecutionOptions = ExecutionOptions(),
    junit: Path | None = None,
    on_start: Callable[[PlanStart], None] | None = None,
    on_finished: Callable[[RunRecord], None] | None = None,
    repeat: int | None = None,
    seed: int = 0,
) -> CompareResult:
    """Run every planner of ``planners`` (None: each file's `compare` list, else all; `all`; or a,b) on
    each scenario, ``repeat`` times (None: each file's `repeat`) with seed ``seed``. Bad input raises
    before anything runs or is written."""
    from apfcli.app.jobs import jobs_for, planner_specs_for, stop_signals
    from apfcli.app.reports import (
        TIMING_FILE_COLUMNS,
        aggregate,
        rows_csv,
        summary_columns,
        write_aggregates,
        write_junit,
    )
    from apfcli.app.run import load
    from apfcli.outputs import write_text

    out = Path(out)
    check_execution(execution)
    check_repetitions(repeat, seed)
    sources = [s.name if isinstance(s, Scenario) else str(s) for s in scenarios]
    loaded = [s if isinstance(s, Scenario) else load(s, overrides) for s in scenarios]
    check_writable_folder(out)
    if junit is not None:
        check_junit_path(junit)
    names = [s.name for s in loaded]
    if len(set(names)) != len(names):
        raise AppError("two scenarios share a name; their output folders would collide")
    if len(loaded) > 1 and AGGREGATE_FOLDER in names:
        raise AppError(
            f"{sources[names.index(AGGREGATE_FOLDER)]}: name: {AGGREGATE_FOLDER!r} is the name of the folder "
            "of the aggregate over several scenarios; rename the scenario"
        )
    plan = []
    for source, scenario in zip(sources, loaded, strict=True):
        specs = scenario.compare_specs() if planners is None else planner_specs_for(scenario, planners)
        for spec in specs:
            plan.extend(
                jobs_for(
                    len(plan),
                    source,
                    scenario,
                    spec,
                    options.plots,
                    options.straighten,
                    options.require,
                    repeat=repeat,
                    seed=seed,
                    figure_width=options.figure_width,
                    figure_formats=options.figure_formats,
                )
            )
    # One signal scope for the runs and the tables: a second Ctrl-C is ignored while they are written.
    with stop_signals():
        outcome = execute_plan(
            plan, out, execution, keep_runs=True, on_start=on_start, on_finished=on_finished
        )
        result = CompareResult(outcome=outcome)
        if not outcome.complete:  # interrupted: the finished runs are kept, the tables wait for --resume
            return result

        for source, scenario in zip(sources, loaded, strict=True):
            mine = [r for r in outcome.records if r.scenario_name == scenario.name]
            folder = out / scenario.name
            rows = [r.summary_row() for r in mine]
            write_text(folder / "compare.csv", rows_csv(rows, summary_columns(rows)))
            write_text(folder / "compare_timing.csv", rows_csv(rows, TIMING_FILE_COLUMNS))
            result.aggregates.extend(write_aggregates(folder, rows))
            # the overlay and the animation draw each planner's first repetition (one path per planner)
            first = [r for r in mine if not r.job.repetition]
            runs = [r.run for r in first]
            repeated = len(first) < len(mine)
            if options.plots:
                from apfcli.metrics import reference_path
                from apfcli.plotting import aggregate_figure, compare_figure, figure_layout, save_figure

                with figure_layout(options.figure_width, options.figure_formats):
                    figure = compare_figure(
                        scenario, runs, [r.metrics for r in first], reference_path(scenario).points
                    )
                    save_figure(figure, folder / "compare")
                    if repeated:
                        save_figure(aggregate_figure(rows), folder / "aggregate")
                if not repeated:  # box plots of an earlier comparison with repetitions would be stale
                    for suffix in (".png", ".svg", ".pdf"):
                        (folder / "aggregate").with_suffix(suffix).unlink(missing_ok=True)
            if options.animate:
                from apfcli.plotting import animate

                animate(scenario, runs, folder / "compare.gif")
            result.comparisons.append(ScenarioComparison(source, scenario, folder, mine))
        rows = [r.summary_row() for r in outcome.records]
        if len(loaded) > 1:
            result.aggregate_folder = out / AGGREGATE_FOLDER
            result.aggregate = aggregate(rows)
            write_text(result.aggregate_folder / "runs.csv", rows_csv(rows, summary_columns(rows)))
            write_aggregates(result.aggregate_folder, rows)
            if options.plots:
                from apfcli.plotting import aggregate_figure, figure_layout, save_figure

                with figure_layout(options.figure_width, options.figure_formats):
                    save_figure(aggregate_figure(rows), result.aggregate_folder / "aggregate")
        if junit is not None:
            write_junit(junit, rows, [])
        record_aggregates(execution, outcome, result.aggregates)
        return result


def check_repetitions(repeat: int | None, seed: int) -> None:
    """Refuse unusable --repeat and --seed values before anything runs."""
    if repeat is not None and repeat < 1:
        raise AppError(f"--repeat must be at least 1, not {repeat}")
    if not 0 <= seed < 2**63:  # numpy's SeedSequence entropy, stored in a 64-bit SQLite column
        raise AppError(f"--seed must be an integer from 0 to 2**63 - 1, not {seed}")


def check_junit_path(junit: Path) -> None:
    if junit.is_dir():
        raise AppError(f"--junit {junit}: is a folder; give a file name such as report.xml")
    check_writable_folder(junit.parent)
