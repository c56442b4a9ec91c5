"""The `apf` command line: parses arguments, calls the library, renders results with rich. No algorithms.

Exit codes: 0 all good; 1 an expectation failed; 2 bad input or usage; 3 an internal error.
Results (tables, `ok` lines, "written" lines, or with ``--json`` the same as JSON) go to stdout; progress
bars, warnings and errors go to stderr. Heavy modules (numpy-based
simulation, matplotlib, scipy) are imported inside the commands that need them, so that `apf --help`,
`apf validate` and `apf planners` start quickly.
"""

from __future__ import annotations

import functools
import inspect
import json
import math
import sys
import typing
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

import typer
from rich.console import Console
from rich.table import Table

from apfcli import __version__

EXIT_OK, EXIT_EXPECTATION, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3
# Where `apf compare` with several scenarios writes its aggregate: OUT/compare/.
AGGREGATE_FOLDER = "compare"
SHOWCASE = "showcase.yaml"

app = typer.Typer(
    name="apf",
    help="Scenario runner for 2-D mobile-robot path planning with artificial potential fields.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)


def _make_console(stderr: bool) -> Console:
    # Off a terminal (CI logs, pipes) rich would wrap at 80 columns; tables read better wider. No emoji
    # codes: "file:100:1:" must not become a picture.
    stream = sys.stderr if stderr else sys.stdout
    return Console(stderr=stderr, highlight=False, emoji=False, width=None if stream.isatty() else 150)


# Results (tables, `ok` lines, "written" lines) go to stdout so that pipes and `tee` capture them;
# progress bars, warnings and errors go to stderr.
out_console = _make_console(stderr=False)
err_console = _make_console(stderr=True)
_state = {"debug": False}

F = TypeVar("F", bound=Callable[..., Any])


class UserError(Exception):
    """Bad input or usage: reported in one line, exit code 2, no traceback."""


def _version(value: bool) -> None:
    if value:
        typer.echo(f"apf {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks of errors."),
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Show the version."
    ),
) -> None:
    _state["debug"] = debug


def handle_errors(command: F) -> F:
    """Turn user errors into exit 2 with located messages and internal errors into exit 3.

    Also gives the command its own ``--debug`` option, so that ``apf run x.yaml --debug`` works as well as
    ``apf --debug run x.yaml``.
    """

    @functools.wraps(command)
    def wrapper(*args: Any, debug: bool = False, **kwargs: Any) -> Any:
        from apfcli.scenario import ScenarioError

        if debug:
            _state["debug"] = True
        try:
            return command(*args, **kwargs)
        except (typer.Exit, typer.Abort):
            raise
        except ScenarioError as error:
            for problem in error.problems:
                _print_problem(str(problem))
            raise typer.Exit(EXIT_USAGE) from None
        except UserError as error:
            _print_problem(str(error))
            raise typer.Exit(EXIT_USAGE) from None
        except KeyboardInterrupt:
            err_console.print("[yellow]interrupted[/yellow]")
            raise typer.Exit(130) from None
        except OSError as error:  # an output (or input) path that cannot be used: the user's to fix
            where = f"{error.filename}: " if error.filename else ""
            _print_problem(f"{where}{error.strerror or error}")
            raise typer.Exit(EXIT_USAGE) from None
        except Exception as error:
            if _state["debug"]:
                raise
            err_console.print(
                f"[red]internal error[/red] {type(error).__name__}: {_escape(str(error))}", soft_wrap=True
            )
            err_console.print("This is a bug in apf or a planner; rerun with --debug for the traceback.")
            raise typer.Exit(EXIT_INTERNAL) from None

    # typer reads the options from the signature: the command's own, plus --debug.
    signature = inspect.signature(command, eval_str=True)
    debug_option = inspect.Parameter(
        "debug",
        inspect.Parameter.KEYWORD_ONLY,
        default=typer.Option(False, "--debug", help="Show tracebacks of internal errors."),
        annotation=bool,
    )
    wrapper.__signature__ = signature.replace(  # type: ignore[attr-defined]
        parameters=[*signature.parameters.values(), debug_option]
    )
    wrapper.__annotations__ = {**typing.get_type_hints(command), "debug": bool}
    return wrapper  # type: ignore[return-value]


def _print_problem(text: str) -> None:
    # soft_wrap: one problem stays on one line whatever the terminal width (rich would otherwise wrap at
    # 80 columns when stderr is not a terminal), so that CI logs and grep see file:line and field together.
    err_console.print(f"[red]error[/red] {_escape(text)}", soft_wrap=True)


def _escape(text: str) -> str:
    from rich.markup import escape

    return escape(text)


def _print_json(data: Any) -> None:
    """Machine output on stdout: plain JSON, non-finite floats as null."""
    from apfcli.outputs import json_ready

    typer.echo(json.dumps(json_ready(data), indent=2, default=str))


def main() -> None:
    """Console-script entry point."""
    app()


# ---------------------------------------------------------------------------------------------------------
# Scenario loading shared by the commands


def load(scenario_path: Path | None, overrides: list[str] | None = None, planner: str | None = None):
    """Load a scenario file, or the bundled showcase when no path is given."""
    from apfcli.scenario import load_scenario

    if scenario_path is None:
        text = resources.files("apfcli.data").joinpath(SHOWCASE).read_text(encoding="utf-8")
        return load_scenario(f"{SHOWCASE} (bundled)", overrides or (), planner, text=text)
    return load_scenario(scenario_path, overrides or (), planner)


def _writable_folder(folder: Path) -> None:
    """Check an output folder up front (without creating it), so that an unusable path fails before the
    work rather than after it: the folder, or its nearest existing ancestor, must be a writable folder."""
    import os

    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise UserError(f"{folder}: {existing} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise UserError(f"{folder}: {existing} is not writable")


def _check_planner_name(name: str | None) -> None:
    if name is None:
        return
    from apfcli.planners import planner_names

    if name not in planner_names():
        raise UserError(f"--planner: unknown planner {name!r}; known: {', '.join(planner_names())}")


# ---------------------------------------------------------------------------------------------------------
# apf run


@app.command()
@handle_errors
def run(
    scenario: Path | None = typer.Argument(
        None, help="Scenario YAML file; default: the bundled showcase scenario.", show_default=False
    ),
    planner: str | None = typer.Option(None, "--planner", "-p", help="Planner to use instead of the file's."),
    overrides: list[str] | None = typer.Option(
        None,
        "--set",
        "-s",
        help="Override a field, e.g. --set planner.params.k=2 (repeatable).",
        metavar="PATH=VALUE",
    ),
    out: Path = typer.Option(Path("outputs"), "--out", "-o", help="Output root folder."),
    as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON on stdout."),
    no_plot: bool = typer.Option(False, "--no-plot", help="Skip path.png and path.svg."),
    animate: bool = typer.Option(
        False, "--animate", help="Also write run.gif: the robot, its trail and the discs."
    ),
    straighten: bool | None = typer.Option(
        None,
        "--straighten/--no-straighten",
        help="Shortcut the path by line of sight (trajectory_straightened.csv); default: on for boot-point.",
        show_default=False,
    ),
    require: str | None = typer.Option(
        None,
        "--require",
        help="Demand these conditions of every run, e.g. collision_free,reached (true unless the "
        "scenario's own expect entry sets them); a run nothing is expected of is marked `none`.",
        metavar="COND,...",
    ),
) -> None:
    """Simulate one scenario with one planner, report metrics, write plots and the trajectory.

    Outputs go to OUT/<scenario>/<planner>/: trajectory.csv, metrics.json, timing.json, path.png, path.svg.
    Exit code 1 when the scenario's expectations are not met.
    """
    _check_planner_name(planner)
    required = _required_conditions(require)
    loaded = load(scenario, overrides, planner)
    _writable_folder(out)
    result = _run_one(
        loaded, out, plot=not no_plot, quiet=as_json, animate=animate, straighten=straighten, require=required
    )
    if as_json:
        typer.echo(json.dumps(_json_result(result), indent=2))
    else:
        _print_run_summary(result)
    raise typer.Exit(EXIT_EXPECTATION if result["failures"] else EXIT_OK)


def _required_conditions(text: str | None) -> tuple[str, ...]:
    """Check a --require value: conditions from batch.REQUIRABLE separated by commas."""
    if text is None:
        return ()
    from apfcli.batch import REQUIRABLE

    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    unknown = [n for n in names if n not in REQUIRABLE]
    if not names or unknown:
        raise UserError(
            f"--require: unknown condition(s) {', '.join(unknown) or repr(text)}; use {', '.join(REQUIRABLE)}"
        )
    return names


def _run_one(
    scenario,
    out: Path,
    *,
    plot: bool,
    quiet: bool,
    animate: bool = False,
    straighten: bool | None = None,
    require: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Run the scenario's planner in this process, through the same job code as compare and batch."""
    from apfcli.batch import execute, job_for, run_from_plain, write_result

    job = job_for(0, scenario.name, scenario, scenario.planner_spec, plot, straighten, require)
    with _sim_progress(scenario, job.planner_name, quiet) as progress:
        result = execute(job, progress=progress)
    folder = write_result(out, job, result)
    if animate:
        from apfcli.plotting import animate as write_animation

        write_animation(scenario, [run_from_plain(scenario, result["run"])], folder / "run.gif")
    from apfcli.reports import failure_text

    failures = [failure_text(f) for f in result["failures"]]
    return {
        "metrics": result["metrics"],
        "timing": result["timing"],
        "failures": failures,
        "expectations_checked": result["expectations_checked"],
        "folder": folder,
    }


@contextmanager
def _sim_progress(
    scenario, planner_name: str, quiet: bool
) -> Iterator[Callable[[float, float], None] | None]:
    """A transient bar of simulated time on stderr (terminals only)."""
    if quiet or not err_console.is_terminal:
        yield None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn(f"[bold]{_escape(scenario.name)}[/bold] · {planner_name}"),
        BarColumn(),
        TextColumn("sim t = {task.completed:.1f} / {task.total:.0f} s"),
        TimeElapsedColumn(),
        console=err_console,
        transient=True,
    ) as progress:
        task = progress.add_task("run", total=scenario.sim.max_time)
        yield lambda t, total: progress.update(task, completed=t)


@contextmanager
def _jobs_progress(total: int, quiet: bool) -> Iterator[Callable[[str], None]]:
    """A bar of finished runs on stderr; quiet when not a terminal or with --json."""
    if quiet or not err_console.is_terminal or total == 0:
        yield lambda label: None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("[bold]runs[/bold]"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        TextColumn("{task.description}"),
        console=err_console,
        transient=True,
    ) as progress:
        task = progress.add_task("", total=total)
        yield lambda label: progress.update(task, advance=1, description=_escape(label))


def _json_result(result: dict[str, Any]) -> dict[str, Any]:
    from apfcli.outputs import json_ready
    from apfcli.reports import expectations_verdict

    return json_ready(
        {
            **result["metrics"],
            **result["timing"],
            "expectations": expectations_verdict(result["expectations_checked"], result["failures"]),
            "expectations_failed": result["failures"],
            "output_folder": str(result["folder"]),
        }
    )


STATUS_STYLE = {
    "reached": "bold green",
    "collision": "bold red",
    "timeout": "bold yellow",
    "stuck": "bold yellow",
}


def _fmt(value: Any, digits: int = 3, unit: str = "") -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.{digits}f}{unit}"
    return f"{value}{unit}"


def _print_run_summary(result: dict[str, Any]) -> None:
    m, timing = result["metrics"], result["timing"]
    table = Table(title=f"{m['scenario']} · {m['planner']}", show_header=False, title_justify="left")
    table.add_column("metric", style="dim")
    table.add_column("value")
    status = m["status"]
    table.add_row("status", f"[{STATUS_STYLE.get(status, '')}]{status}[/]")
    table.add_row("targets reached", f"{m['targets_reached']} / {m['targets_total']}")
    table.add_row("time", _fmt(m["time"], 2, " s"))
    table.add_row("path length", _fmt(m["path_length"], 2, " m"))
    if "path_length_straightened" in m:
        table.add_row("  straightened", _fmt(m["path_length_straightened"], 2, " m"))
    table.add_row("shortest path", _fmt(m["shortest_path_length"], 2, " m"))
    table.add_row("path length ratio", _fmt(m["path_length_ratio"], 3))
    table.add_row("min clearance", _fmt(m["min_clearance"], 3, " m"))
    table.add_row(
        "  static / moving", f"{_fmt(m['min_clearance_static'], 3)} / {_fmt(m['min_clearance_moving'], 3)}"
    )
    table.add_row("smoothness", _fmt(m["smoothness"], 1, " deg/m"))
    table.add_row("oscillations", _fmt(m["oscillations"]))
    table.add_row("escapes", _fmt(m["escapes"]))
    table.add_row("steps", _fmt(m["steps"]))
    table.add_row(
        "step cost", f"{timing['step_time_us']:.0f} µs (planner {timing['planner_step_us']:.0f} µs)"
    )
    if m["collision"]:
        c = m["collision"]
        table.add_row(
            "collision", f"[red]{c['obstacle']} at ({c['x']:.3f}, {c['y']:.3f}), t = {c['t']:.2f} s[/red]"
        )
    out_console.print(table)
    if not result["expectations_checked"]:
        out_console.print(
            "[yellow]expectations: none[/yellow] (the scenario expects nothing of this planner)"
        )
    for failure in result["failures"]:
        out_console.print(f"[red]expectation failed[/red] {_escape(failure)}", soft_wrap=True)
    out_console.print(f"outputs in [bold]{_escape(str(result['folder']))}[/bold]", soft_wrap=True)


# ---------------------------------------------------------------------------------------------------------
# apf validate, planners, schema


@app.command()
@handle_errors
def validate(
    files: list[Path] = typer.Argument(..., help="Scenario files to check.", show_default=False),
    as_json: bool = typer.Option(
        False, "--json", help="Print every file with its problems as JSON on stdout."
    ),
) -> None:
    """Check scenario files against the format; list every problem (exit 2 if any).

    `ok FILE` lines go to stdout, problems (`file:line:col: field: message`) to stderr.
    """
    from apfcli.scenario import ScenarioError, load_scenario

    checked = []
    for path in files:
        try:
            load_scenario(path)
        except ScenarioError as error:
            problems = [str(problem) for problem in error.problems]
            for problem in problems:
                _print_problem(problem)
        else:
            problems = []
            if not as_json:
                out_console.print(f"[green]ok[/green] {_escape(str(path))}", soft_wrap=True)
        checked.append({"file": str(path), "valid": not problems, "problems": problems})
    bad = sum(1 for entry in checked if not entry["valid"])
    if as_json:
        _print_json({"files": checked})
    if bad:
        err_console.print(f"{bad} of {len(files)} file(s) invalid")
        raise typer.Exit(EXIT_USAGE)


@app.command()
@handle_errors
def planners(as_json: bool = typer.Option(False, "--json", help="Print as JSON on stdout.")) -> None:
    """List the planners, their parameters, defaults and meaning."""
    from apfcli.planners import load_planner_class, planner_names

    described = []
    for name in planner_names():
        planner_class = load_planner_class(name)
        params = []
        for field_name, field in planner_class.Params.model_fields.items():
            default = field.get_default(call_default_factory=True)
            params.append({"name": field_name, "default": default, "description": field.description or ""})
        doc = (sys.modules[planner_class.__module__].__doc__ or "").strip()
        described.append({"name": name, "summary": planner_class.summary, "doc": doc, "params": params})
    if as_json:
        from apfcli.outputs import json_ready

        typer.echo(json.dumps(json_ready(described), indent=2, default=str))
        return
    for planner in described:
        table = Table(title=f"[bold]{planner['name']}[/bold] — {planner['summary']}", title_justify="left")
        table.add_column("parameter", style="cyan", no_wrap=True)
        table.add_column("default", no_wrap=True)
        table.add_column("meaning")
        for param in planner["params"]:
            table.add_row(
                param["name"],
                _escape(json.dumps(param["default"], default=str)),
                _escape(param["description"]),
            )
        out_console.print(table)
        if planner["doc"]:
            out_console.print(_escape(planner["doc"]), style="dim")
        out_console.print()


@app.command()
@handle_errors
def schema(
    out: Path | None = typer.Option(None, "--out", "-o", help="Write to this file instead of stdout."),
) -> None:
    """Print the JSON Schema of the scenario format (Draft-07, for editors' YAML servers)."""
    from apfcli.outputs import write_text
    from apfcli.scenario import json_schema

    text = json.dumps(json_schema(), indent=2) + "\n"
    if out is None:
        sys.stdout.write(text)
    else:
        write_text(out, text)
        out_console.print(f"schema written to {out}")


# ---------------------------------------------------------------------------------------------------------
# apf compare and apf batch


def _planner_selection(text: str | None) -> str | None:
    """Check a --planners value: `scenario`, `all`, or known planner names separated by commas."""
    if text is None or text in ("scenario", "all"):
        return text
    from apfcli.planners import planner_names

    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in planner_names()]
    if not names or unknown:
        raise UserError(
            f"--planners: unknown planner(s) {', '.join(unknown) or text!r}; known: {', '.join(planner_names())}"
        )
    return ",".join(names)


def _check_jobs(jobs: int | None) -> None:
    if jobs is not None and jobs < 1:
        raise UserError("-j/--jobs must be at least 1")


RESULT_COLUMNS = (
    ("status", "status"),
    ("time", "time s"),
    ("path_length", "path m"),
    ("path_length_ratio", "× shortest"),
    ("min_clearance", "min clr m"),
    ("smoothness", "deg/m"),
    ("oscillations", "osc."),
    ("escapes", "escapes"),
    ("step_time_us", "µs/step"),
)


def _cell(key: str, value: Any) -> str:
    if key == "status":
        return f"[{STATUS_STYLE.get(value, '')}]{value}[/]"
    if key in ("smoothness", "step_time_us"):
        return _fmt(value, 0)
    if key in ("time", "path_length"):
        return _fmt(value, 1)
    if key == "path_length_ratio":
        return _fmt(value, 2)
    return _fmt(value)


def _results_table(title: str, rows: list[dict[str, Any]], first: str = "planner") -> Table:
    table = Table(title=title, title_justify="left")
    table.add_column(first, style="cyan", no_wrap=True)
    for _, header in RESULT_COLUMNS:
        table.add_column(header, justify="right")
    table.add_column("expectations")
    for row in rows:
        failed = row["expectations_failed"]
        if failed:
            verdict = "[red]" + _escape("; ".join(failed)) + "[/red]"
        elif row["expectations"] == "none":
            verdict = "[yellow]none[/yellow]"
        else:
            verdict = "[green]ok[/green]"
        table.add_row(_escape(str(row[first])), *(_cell(key, row[key]) for key, _ in RESULT_COLUMNS), verdict)
    return table


def _aggregate_table(rows: list[dict[str, Any]]) -> Table:
    from apfcli.reports import aggregate

    table = Table(title="per planner (medians and IQRs over successful runs)", title_justify="left")
    for header in ("planner", "success", "collisions", "× shortest (IQR)", "time s (IQR)"):
        table.add_column(header, justify="left" if header == "planner" else "right")
    for a in aggregate(rows):
        ratio = f"{a.ratio_median:.2f} ({a.ratio_iqr:.2f})" if a.ratio_median is not None else "—"
        time = f"{a.time_median:.1f} ({a.time_iqr:.1f})" if a.time_median is not None else "—"
        table.add_row(a.planner, f"{a.success_rate:.0%} of {a.runs}", str(a.collisions), ratio, time)
    return table


def _execute_all(jobs, *, n_jobs, backend, scheduler, quiet, on_each=None):
    """Run jobs with a progress bar; returns results in job order (a thin wrapper over batch.run_jobs)."""
    from apfcli.batch import run_jobs

    with _jobs_progress(len(jobs), quiet) as advance:

        def on_result(job, result) -> None:
            if on_each is not None:
                on_each(job, result)
            advance(f"{job.scenario_name} · {job.planner_name}")

        return run_jobs(jobs, n_jobs=n_jobs, backend=backend, scheduler=scheduler, on_result=on_result)


@app.command()
@handle_errors
def compare(
    scenarios: list[Path] = typer.Argument(..., help="Scenario files.", show_default=False),
    planners: str | None = typer.Option(
        None,
        "--planners",
        help="Comma-separated planners, or `all`; default: each file's `compare` list, else all.",
    ),
    out: Path = typer.Option(Path("outputs"), "--out", "-o", help="Output root folder."),
    jobs: int | None = typer.Option(
        None, "--jobs", "-j", help="Parallel worker processes (default: all cores)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the rows (and aggregate) as JSON on stdout."),
    no_plot: bool = typer.Option(False, "--no-plot", help="Skip the per-run and overlay figures."),
    animate: bool = typer.Option(False, "--animate", help="Also write compare.gif per scenario."),
    straighten: bool = typer.Option(
        False, "--straighten", help="Straighten every path (boot-point's always is)."
    ),
    require: str | None = typer.Option(
        None,
        "--require",
        help="Demand these conditions of every run, e.g. collision_free,reached (true unless the "
        "scenario's own expect entry sets them); a run nothing is expected of is marked `none`.",
        metavar="COND,...",
    ),
) -> None:
    """Run several planners on the same scenario(s) and compare them side by side.

    Writes OUT/<scenario>/<planner>/ per run, and OUT/<scenario>/compare.csv, compare.png, compare.svg
    (every path over the scene). With several scenarios, also OUT/compare/aggregate.csv and box plots of
    the metrics per planner (aggregate.png, aggregate.svg). Exit 1 if an expectation fails.
    """
    from apfcli.batch import job_for, planner_specs_for, run_from_plain, write_result
    from apfcli.reports import TIMING_FILE_COLUMNS, rows_csv, summary_row

    selection = _planner_selection(planners)
    required = _required_conditions(require)
    _check_jobs(jobs)
    loaded = [load(path) for path in scenarios]  # bad input stops here, before anything runs or is written
    _writable_folder(out)
    names = [s.name for s in loaded]
    if len(set(names)) != len(names):
        raise UserError("two scenarios share a name; their output folders would collide")
    if len(loaded) > 1 and AGGREGATE_FOLDER in names:
        path = scenarios[names.index(AGGREGATE_FOLDER)]
        raise UserError(
            f"{path}: name: {AGGREGATE_FOLDER!r} is the name of the folder of the aggregate over several "
            "scenarios; rename the scenario"
        )
    plan = []
    for path, scenario in zip(scenarios, loaded, strict=True):
        specs = scenario.compare_specs() if selection is None else planner_specs_for(scenario, selection)
        forced = True if straighten else None
        plan.extend(
            job_for(len(plan), str(path), scenario, spec, not no_plot, forced, required) for spec in specs
        )
    results = _execute_all(
        plan,
        n_jobs=jobs,
        backend="loky",
        scheduler=None,
        quiet=as_json,
        on_each=lambda job, result: write_result(out, job, result),
    )
    rows = [summary_row(job.source, result) for job, result in zip(plan, results, strict=True)]

    for scenario in loaded:
        mine = [
            (job, result, row)
            for job, result, row in zip(plan, results, rows, strict=True)
            if job.scenario_name == scenario.name
        ]
        folder = out / scenario.name
        from apfcli.outputs import write_text

        write_text(folder / "compare.csv", rows_csv([row for _, _, row in mine]))
        write_text(folder / "compare_timing.csv", rows_csv([row for _, _, row in mine], TIMING_FILE_COLUMNS))
        runs = [run_from_plain(scenario, result["run"]) for _, result, _ in mine]
        if not no_plot:
            from apfcli.metrics import reference_path
            from apfcli.plotting import compare_figure, save_figure

            figure = compare_figure(
                scenario, runs, [r["metrics"] for _, r, _ in mine], reference_path(scenario).points
            )
            save_figure(figure, folder / "compare")
        if animate:
            from apfcli.plotting import animate as write_animation

            write_animation(scenario, runs, folder / "compare.gif")
        if not as_json:
            out_console.print(
                _results_table(f"{scenario.name}  ({folder}/compare.csv)", [r for _, _, r in mine])
            )
    if len(loaded) > 1:
        from apfcli.outputs import write_text

        aggregate_folder = out / AGGREGATE_FOLDER
        write_text(aggregate_folder / "aggregate.csv", rows_csv(rows))
        if not no_plot:
            from apfcli.plotting import aggregate_figure, save_figure

            save_figure(aggregate_figure(rows), aggregate_folder / "aggregate")
        if not as_json:
            out_console.print(_aggregate_table(rows))
    failed = any(row["expectations_failed"] for row in rows)
    if as_json:
        from apfcli.outputs import json_ready

        typer.echo(json.dumps(json_ready({"runs": rows}), indent=2))
    raise typer.Exit(EXIT_EXPECTATION if failed else EXIT_OK)


class _StopBatch(Exception):
    """--fail-fast: a run broke an expectation."""


@app.command()
@handle_errors
def batch(
    paths: list[Path] = typer.Argument(
        ..., help="Scenario files or folders (searched recursively for *.yaml/*.yml).", show_default=False
    ),
    jobs: int | None = typer.Option(None, "--jobs", "-j", help="Parallel workers (default: all cores)."),
    planners: str = typer.Option(
        "scenario", "--planners", help="`scenario` (each file's), `all`, or a,b,..."
    ),
    backend: str = typer.Option(
        "loky",
        "--backend",
        help="`loky` (local processes) or `dask` (the optional extra \\[dask]: pip install -e '.\\[dask]').",
    ),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Dask scheduler address, e.g. tcp://host:8786; default: a local cluster."
    ),
    out: Path = typer.Option(Path("outputs"), "--out", "-o", help="Output root folder."),
    name: str = typer.Option("batch", "--name", help="Folder under OUT for summary.csv and summary.json."),
    junit: Path | None = typer.Option(None, "--junit", help="Write a JUnit XML report here."),
    db: Path | None = typer.Option(None, "--db", help="Append the runs to this SQLite database."),
    fail_fast: bool = typer.Option(False, "--fail-fast", help="Stop at the first unmet expectation."),
    resume: bool = typer.Option(
        False, "--resume", help="Skip runs already in OUT with the same scenario and parameters."
    ),
    plots: bool = typer.Option(False, "--plots", help="Also write path.png/svg for every run."),
    straighten: bool = typer.Option(
        False, "--straighten", help="Straighten every path (boot-point's always is)."
    ),
    as_json: bool = typer.Option(
        False, "--json", help="Print the summary as JSON on stdout (no progress bar)."
    ),
    require: str | None = typer.Option(
        None,
        "--require",
        help="Demand these conditions of every run, e.g. collision_free,reached (true unless the "
        "scenario's own expect entry sets them); a run nothing is expected of is marked `none`.",
        metavar="COND,...",
    ),
) -> None:
    """Run every scenario under PATH(s), each with its planner (or --planners), in parallel, for CI.

    Writes OUT/<scenario>/<planner>/ per run, and OUT/NAME/summary.csv and summary.json (one row per run,
    every metric and the unmet expectations). Exit 0 when every expectation holds, 1 when one fails, 2 when
    a file is invalid (after the valid ones ran). Ctrl-C or SIGTERM stops the workers and keeps the finished
    runs; --resume then does the rest.
    """
    from apfcli.batch import BACKENDS, Interrupted, discover, plan_jobs, previous_result, write_result
    from apfcli.reports import ResultsDatabase, summary_row, write_junit, write_summary

    if backend not in BACKENDS or backend == "sequential":
        raise UserError(f"--backend: use loky or dask, not {backend!r}")
    if scheduler and backend != "dask":
        raise UserError("--scheduler needs --backend dask")
    if backend == "dask":
        from apfcli.batch import MissingExtra, require_dask

        try:
            require_dask()
        except MissingExtra as error:
            raise UserError(str(error)) from None
    _check_jobs(jobs)
    from apfcli.outputs import run_folder

    try:
        run_folder(out, name, "summary")  # refuses unsafe --name values before anything runs
    except ValueError as error:
        raise UserError(f"--name: {error}") from None
    selection = _planner_selection(planners) or "scenario"
    required = _required_conditions(require)
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        raise UserError(f"no such file or folder: {', '.join(missing)}")
    files = discover(paths)
    if not files:
        raise UserError(f"no *.yaml or *.yml files under {', '.join(str(p) for p in paths)}")
    _writable_folder(out)
    if junit is not None:
        if junit.is_dir():
            raise UserError(f"--junit {junit}: is a folder; give a file name such as report.xml")
        _writable_folder(junit.parent)
    plan = plan_jobs(
        files,
        selection,
        plot=plots,
        straighten=True if straighten else None,
        require=required,
        summary_folder=name,
    )
    for bad in plan.invalid:
        for problem in bad.problems:
            _print_problem(problem)
    if fail_fast and plan.invalid:
        raise typer.Exit(EXIT_USAGE)

    results: dict[int, dict[str, Any]] = {}
    to_run = []
    for job in plan.jobs:
        previous = previous_result(out, job) if resume else None
        if previous is not None:
            results[job.index] = previous
        else:
            to_run.append(job)
    if resume and not as_json:
        err_console.print(f"resuming: {len(results)} run(s) already done, {len(to_run)} to run")

    from apfcli.batch import default_workers

    workers = jobs or default_workers()
    database = None
    if db is not None:
        import sqlite3

        try:
            database = ResultsDatabase(db, " ".join(["apf", *sys.argv[1:]]), backend, workers)
        except sqlite3.DatabaseError as error:
            raise UserError(f"--db {db}: {error}") from None
    # Resumed runs are not added again: the database records runs when they are executed.

    def on_each(job, result) -> None:
        write_result(out, job, result)
        results[job.index] = result
        if database is not None:
            database.add(summary_row(job.source, result))
        if fail_fast and result["failures"]:
            raise _StopBatch

    interrupted: Interrupted | None = None
    stopped = False
    try:
        _execute_all(
            to_run, n_jobs=jobs, backend=backend, scheduler=scheduler, quiet=as_json, on_each=on_each
        )
    except Interrupted as error:
        interrupted = error
    except _StopBatch:
        stopped = True
    finally:
        if database is not None:
            database.close()

    finished = [job for job in plan.jobs if job.index in results]
    rows = [summary_row(job.source, results[job.index]) for job in finished]
    summary_folder = out / name
    write_summary(summary_folder, rows, plan.invalid, {"complete": len(finished) == len(plan.jobs)})
    if junit is not None:
        write_junit(junit, rows, plan.invalid)
    failed = any(row["expectations_failed"] for row in rows)
    if as_json:
        from apfcli.outputs import json_ready

        typer.echo(
            json.dumps(
                json_ready({"runs": rows, "invalid_files": [b.source for b in plan.invalid]}), indent=2
            )
        )
    else:
        if rows:
            out_console.print(
                _results_table(
                    f"{len(rows)} run(s)",
                    [dict(r, run=f"{r['scenario']} · {r['planner']}") for r in rows],
                    first="run",
                )
            )
            out_console.print(_aggregate_table(rows))
        if plan.invalid:
            err_console.print(
                f"[red]{len(plan.invalid)} invalid file(s)[/red]: "
                + ", ".join(b.source for b in plan.invalid)
            )
        out_console.print(f"summary in [bold]{_escape(str(summary_folder))}[/bold]", soft_wrap=True)
    if interrupted is not None:
        err_console.print(
            f"[yellow]interrupted[/yellow]: {len(finished)} of {len(plan.jobs)} run(s) finished and kept; "
            "rerun with --resume to do the rest"
        )
        raise typer.Exit(128 + interrupted.signal_number)
    if stopped:
        err_console.print("[red]stopped at the first unmet expectation (--fail-fast)[/red]")
    if plan.invalid:
        raise typer.Exit(EXIT_USAGE)
    raise typer.Exit(EXIT_EXPECTATION if failed else EXIT_OK)


# ---------------------------------------------------------------------------------------------------------
# apf generate


@app.command()
@handle_errors
def generate(
    kind: str = typer.Argument(..., help="forest, polygons, traffic or maze.", show_default=False),
    seed: int = typer.Option(0, "--seed", help="Random seed; the same seed gives the same files."),
    count: int = typer.Option(10, "--count", "-n", help="How many scenarios."),
    out: Path = typer.Option(Path("generated"), "--out", "-o", help="Folder for the files."),
    force: bool = typer.Option(False, "--force", help="Overwrite files that already exist."),
    as_json: bool = typer.Option(False, "--json", help="Print the written files as JSON on stdout."),
) -> None:
    """Write random scenario files, valid by construction and solvable (checked with the shortest path)."""
    from apfcli.generate import KINDS, write_scenarios
    from apfcli.generate import generate as make

    if kind not in KINDS:
        raise UserError(f"unknown kind {kind!r}; kinds: {', '.join(KINDS)}")
    if count < 1:
        raise UserError("--count must be at least 1")
    scenarios = make(kind, seed, count)
    existing = [out / f"{data['name']}.yaml" for data in scenarios if (out / f"{data['name']}.yaml").exists()]
    if existing and not force:
        shown = ", ".join(str(p) for p in existing[:3]) + (" ..." if len(existing) > 3 else "")
        raise UserError(f"{len(existing)} file(s) already exist: {shown}; pass --force to overwrite them")
    paths = write_scenarios(scenarios, out)
    if as_json:
        _print_json({"kind": kind, "seed": seed, "files": [str(p) for p in paths]})
        return
    out_console.print(
        f"wrote {len(paths)} {kind} scenario(s) to [bold]{_escape(str(out))}[/bold]", soft_wrap=True
    )


# ---------------------------------------------------------------------------------------------------------
# apf field


@app.command()
@handle_errors
def field(
    scenario: Path = typer.Argument(..., help="Scenario YAML file.", show_default=False),
    planner: str | None = typer.Option(
        None, "--planner", "-p", help="Planner whose field to draw (default: the file's)."
    ),
    t: float = typer.Option(0.0, "--t", help="Time (s): where the moving discs are."),
    target: int = typer.Option(1, "--target", help="Active target, numbered from 1 as in the plots."),
    arrows: bool = typer.Option(False, "--arrows", help="Overlay unit arrows of the flow direction."),
    resolution: int = typer.Option(160, "--resolution", help="Grid points across the workspace."),
    overrides: list[str] | None = typer.Option(
        None, "--set", "-s", help="Override a field (repeatable).", metavar="PATH=VALUE"
    ),
    out: Path = typer.Option(Path("outputs"), "--out", "-o", help="Output root folder."),
    as_json: bool = typer.Option(False, "--json", help="Print the written files as JSON on stdout."),
) -> None:
    """Draw the planner's velocity field as streamlines over the scene (the paper's Fig. 1).

    Writes OUT/<scenario>/<planner>/field.png and field.svg; the path of an earlier run into the same
    folder (its trajectory.csv) is drawn on top when it is of the same scenario and planner parameters.
    """
    _check_planner_name(planner)
    loaded = load(scenario, overrides, planner)
    if not 1 <= target <= len(loaded.targets):
        raise UserError(f"--target: the scenario has targets 1 to {len(loaded.targets)}, not {target}")
    if resolution < 10 or resolution > 1000:
        raise UserError("--resolution must be between 10 and 1000")
    if not math.isfinite(t) or t < 0:
        raise UserError("--t must be a finite time >= 0")
    from apfcli.batch import scenario_hash
    from apfcli.outputs import run_folder
    from apfcli.plotting import field_figure, save_figure
    from apfcli.sim import make_planner
    from apfcli.world import World

    spec = loaded.planner_spec
    instance = make_planner(loaded, World(loaded), spec)
    folder = run_folder(out, loaded.name, spec.name)
    # The scene as `apf run --planner P` saw it, or as compare and batch did (the file's own planner).
    hashes = {scenario_hash(loaded)}
    if planner is not None:
        hashes.add(scenario_hash(load(scenario, overrides)))
    path = _previous_path(folder, hashes, spec)
    figure = field_figure(loaded, instance, t, target - 1, resolution=resolution, arrows=arrows, path=path)
    written = save_figure(figure, folder / "field")
    if as_json:
        _print_json({"files": [str(p) for p in written], "path_drawn": path is not None})
        return
    out_console.print(f"field written to [bold]{_escape(str(written[0]))}[/bold] and .svg", soft_wrap=True)


def _previous_path(folder: Path, scenario_hashes: set[str], spec):
    """The x, y columns of an earlier run's trajectory.csv in ``folder``, or None.

    The path is drawn only when that run was of this very scene and planner: its metrics.json must name
    one of ``scenario_hashes`` and the same planner parameters; otherwise a warning says why it is left out.
    """
    csv_path, metrics_path = folder / "trajectory.csv", folder / "metrics.json"
    if not csv_path.is_file():
        return None
    from apfcli.planners import load_planner_class

    try:
        metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        metrics = None
    params = load_planner_class(spec.name).Params.model_validate(spec.params).model_dump(mode="json")
    if not isinstance(metrics, dict):
        reason = f"{metrics_path} is missing or unreadable"
    elif metrics.get("scenario_hash") not in scenario_hashes:
        reason = "it was run on a different scenario (another scenario_hash in metrics.json)"
    elif metrics.get("planner_type") != spec.name or metrics.get("planner_params") != params:
        reason = "it was run with other planner parameters"
    else:
        reason = None
    if reason is not None:
        err_console.print(
            f"[yellow]warning[/yellow] the path in {_escape(str(csv_path))} is not drawn: {_escape(reason)}",
            soft_wrap=True,
        )
        return None
    import numpy as np

    try:
        data = np.genfromtxt(csv_path, delimiter=",", names=True, usecols=("x", "y"), encoding="utf-8")
    except (OSError, ValueError):
        return None
    return np.column_stack([np.atleast_1d(data["x"]), np.atleast_1d(data["y"])])
