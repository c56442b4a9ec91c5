"""`apf run`: one scenario, one planner, in this process; its files in OUT/<scenario>/<planner>/, or with
repetitions in OUT/<scenario>/<planner>/rep-000/, ... beside runs.csv, aggregate.csv and aggregate.json."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from apfcli.app.common import RunOptions, RunRecord, check_writable_folder
from apfcli.scenario import Scenario


def load(source: str | Path | None, overrides: Iterable[str] = (), planner: str | None = None) -> Scenario:
    """Load a scenario file, or the bundled showcase scenario when ``source`` is None."""
    from importlib import resources

    from apfcli.scenario import load_scenario

    if source is None:
        name = "showcase.yaml"
        text = resources.files("apfcli.data").joinpath(name).read_text(encoding="utf-8")
        return load_scenario(f"{name} (bundled)", overrides, planner, text=text)
    return load_scenario(source, overrides, planner)


def run_scenario(
    scenario: Scenario | str | Path | None = None,
    out: str | Path = Path("outputs"),
    *,
    planner: str | None = None,
    overrides: Iterable[str] = (),
    options: RunOptions = RunOptions(),
    progress: Callable[[float, float], None] | None = None,
    seed: int = 0,
) -> RunRecord:
    """Simulate one scenario (a Scenario, a file, or the bundled showcase) with its planner or ``planner``,
    through the same job code as compare and batch; write its outputs; return the record with the run.

    ``progress(t, max_time)`` is called as simulated time advances. A scenario with `noise` runs as
    repetition 0 of ``seed`` (its `repeat` is ignored here: :func:`run_repetitions` runs them all).
    """
    from apfcli.app.jobs import jobs_for

    out = Path(out)
    if not isinstance(scenario, Scenario):
        scenario = load(scenario, overrides, planner)
    check_writable_folder(out)
    [job] = jobs_for(
        0,
        scenario.name,
        scenario,
        scenario.planner_spec,
        options.plots,
        options.straighten,
        options.require,
        options.animate,
        repeat=1,
        seed=seed,
        figure_width=options.figure_width,
        figure_formats=options.figure_formats,
    )
    from apfcli.app.jobs import execute

    return _write_job(job, execute(job, progress=progress), out, options)


def _write_job(job, result: dict, out: Path, options: RunOptions) -> RunRecord:
    from apfcli.app.jobs import run_from_plain, scene_of, write_result

    scene = scene_of(job, result)
    run = run_from_plain(scene, result["run"])
    extra = None
    if options.animate:
        from apfcli.plotting import animate

        extra = {"run.gif": lambda path: animate(scene, [run], path)}
    folder = write_result(out, job, result, extra)
    return RunRecord.from_result(job, result, folder, run)


@dataclass
class RepetitionsResult:
    """The repetitions of one scenario x planner (`apf run --repeat N`): a record per repetition, in
    order, and their aggregate (an aggregate.csv row, docs/metrics.md "Aggregates")."""

    folder: Path  # OUT/<scenario>/<planner>: runs.csv, aggregate.csv, aggregate.json, rep-000/, ...
    records: list[RunRecord] = field(default_factory=list)
    aggregate: dict | None = None

    @property
    def failed(self) -> bool:
        return any(record.failures for record in self.records)

    def to_dataframe(self):
        """One row per repetition (pandas, optional)."""
        from apfcli.app.common import records_dataframe

        return records_dataframe(self.records)


def run_repetitions(
    scenario: Scenario | str | Path | None = None,
    out: str | Path = Path("outputs"),
    *,
    planner: str | None = None,
    overrides: Iterable[str] = (),
    options: RunOptions = RunOptions(),
    repeat: int | None = None,
    seed: int = 0,
    on_finished: Callable[[RunRecord], None] | None = None,
) -> RepetitionsResult:
    """``repeat`` repetitions (None: the file's `repeat`) of one scenario with its planner, in this
    process, in lockstep where they share a scene (docs/engine.md), each written as it finishes; then
    runs.csv and the aggregate files."""
    from apfcli.app.comparison import check_repetitions
    from apfcli.app.jobs import execute_group, jobs_for, lockstep_groups
    from apfcli.app.reports import rows_csv, summary_columns, write_aggregates
    from apfcli.outputs import run_folder, write_text

    out = Path(out)
    check_repetitions(repeat, seed)
    if not isinstance(scenario, Scenario):
        scenario = load(scenario, overrides, planner)
    check_writable_folder(out)
    spec = scenario.planner_spec
    jobs = jobs_for(
        0,
        scenario.name,
        scenario,
        spec,
        options.plots,
        options.straighten,
        options.require,
        options.animate,
        repeat=repeat,
        seed=seed,
        figure_width=options.figure_width,
        figure_formats=options.figure_formats,
    )
    result = RepetitionsResult(folder=run_folder(out, scenario.name, spec.display_name))
    for group in lockstep_groups(jobs):
        for job, job_result in zip(group, execute_group(group), strict=True):
            record = _write_job(job, job_result, out, options)
            result.records.append(record)
            if on_finished is not None:
                on_finished(record)
    if len(jobs) > 1:
        rows = [record.summary_row() for record in result.records]
        write_text(result.folder / "runs.csv", rows_csv(rows, summary_columns(rows)))
        [result.aggregate] = write_aggregates(result.folder, rows)
    return result
