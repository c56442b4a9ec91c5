"""`apf run`: one scenario, one planner, in this process; its files in OUT/<scenario>/<planner>/."""

from __future__ import annotations

from collections.abc import Callable, Iterable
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
) -> RunRecord:
    """Simulate one scenario (a Scenario, a file, or the bundled showcase) with its planner or ``planner``,
    through the same job code as compare and batch; write its outputs; return the record with the run.

    ``progress(t, max_time)`` is called as simulated time advances.
    """
    from apfcli.app.jobs import execute, job_for, run_from_plain, write_result

    out = Path(out)
    if not isinstance(scenario, Scenario):
        scenario = load(scenario, overrides, planner)
    check_writable_folder(out)
    job = job_for(
        0,
        scenario.name,
        scenario,
        scenario.planner_spec,
        options.plots,
        options.straighten,
        options.require,
        options.animate,
        options.figure_width,
        options.figure_formats,
    )
    result = execute(job, progress=progress)
    run = run_from_plain(scenario, result["run"])
    extra = None
    if options.animate:
        from apfcli.plotting import animate

        extra = {"run.gif": lambda path: animate(scenario, [run], path)}
    folder = write_result(out, job, result, extra)
    return RunRecord.from_result(job, result, folder, run)
