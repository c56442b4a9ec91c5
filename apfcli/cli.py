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
from enum import Enum
from pathlib import Path
from typing import Any, TypeVar

import typer
from rich.console import Console
from rich.table import Table

from apfcli import __version__
from apfcli.app.errors import AppError, Interrupted
from apfcli.planners import InvalidPlannerError  # light: the registry imports no planner until asked

EXIT_OK, EXIT_EXPECTATION, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3

app = typer.Typer(
    name="apf",
    help="Scenario runner for 2-D mobile-robot path planning with artificial potential fields.",
    no_args_is_help=True,
    add_completion=True,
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


# Bad input or usage: reported in one line, exit code 2, no traceback. The workflows (apfcli.app) raise
# the same type.
UserError = AppError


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
        except InvalidPlannerError as error:  # a broken plug-in: the installation is the user's to fix
            _print_problem(str(error))
            raise typer.Exit(EXIT_USAGE) from None
        except KeyboardInterrupt:
            err_console.print("[yellow]interrupted[/yellow]")
            raise typer.Exit(130) from None
        except Interrupted as error:  # stopped while the results of finished runs were being written
            err_console.print("[yellow]interrupted[/yellow]; rerun with --resume to finish")
            raise typer.Exit(128 + error.signal_number) from None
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


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    # Warnings meant for the user (a shadowed plug-in planner) as one line on stderr, not Python's
    # "file:line: Category: message" with a source line.
    err_console.print(f"[yellow]warning[/yellow] {_escape(str(message))}", soft_wrap=True)


def main() -> None:
    """Console-script entry point."""
    import warnings

    warnings.showwarning = _show_warning
    app()


# ---------------------------------------------------------------------------------------------------------
# Shared by the commands: loading, checks, the common options


def load(scenario_path: Path | None, overrides: list[str] | None = None, planner: str | None = None):
    """Load a scenario file, or the bundled showcase when no path is given."""
    from apfcli.app.run import load as load_or_showcase

    return load_or_showcase(scenario_path, overrides or (), planner)


def _check_planner_name(name: str | None) -> None:
    if name is None:
        return
    from apfcli.planners import planner_names

    if name not in planner_names():
        raise UserError(f"--planner: unknown planner {name!r}; known: {', '.join(planner_names())}")


def _deprecated(old: str, new: str) -> None:
    err_console.print(
        f"[yellow]warning[/yellow] {old} is deprecated and will be removed; use {new}", soft_wrap=True
    )


def _plots_choice(plots: bool | None, no_plot_deprecated: bool, default: bool) -> bool:
    """--plots/--no-plots, with the old --no-plot still accepted (with a warning)."""
    if no_plot_deprecated:
        _deprecated("--no-plot", "--no-plots")
        return False
    return default if plots is None else plots


class Backend(str, Enum):
    loky = "loky"
    dask = "dask"


# One spelling of each option across the commands.
def _planners_option(help: str, default: str | None = None):
    return typer.Option(default, "--planners", help=help, metavar="NAMES")


def _set_option():
    return typer.Option(
        None,
        "--set",
        "-s",
        help="Override a field, e.g. --set planner.params.k=2 (repeatable; checked like the file).",
        metavar="PATH=VALUE",
    )


def _out_option(help: str = "Output root folder."):
    return typer.Option(Path("outputs"), "--out", "-o", help=help, file_okay=False)


def _plots_option(default_text: str):
    return typer.Option(
        None,
        "--plots/--no-plots",
        help=f"Write path.png/svg per run (default: {default_text}).",
        show_default=False,
    )


def _no_plot_option():
    return typer.Option(False, "--no-plot", hidden=True, help="Deprecated spelling of --no-plots.")


def _straighten_option():
    return typer.Option(
        None,
        "--straighten/--no-straighten",
        help="Shortcut each path by line of sight (trajectory_straightened.csv); default: on for boot-point.",
        show_default=False,
    )


def _require_option():
    return typer.Option(
        None,
        "--require",
        help="Demand these conditions of every run, e.g. collision_free,reached (true unless the "
        "scenario's own expect entry sets them); a run nothing is expected of is marked `none`.",
        metavar="COND,...",
    )


def _jobs_option():
    return typer.Option(None, "--jobs", "-j", help="Parallel worker processes (default: all cores).")


def _backend_option():
    return typer.Option(
        Backend.loky,
        "--backend",
        help="loky (local processes) or dask (the optional extra \\[dask]: pip install -e '.\\[dask]').",
    )


def _scheduler_option():
    return typer.Option(
        None, "--scheduler", help="Dask scheduler address, e.g. tcp://host:8786; default: a local cluster."
    )


def _junit_option():
    return typer.Option(None, "--junit", help="Write a JUnit XML report to this file.", dir_okay=False)


def _db_option():
    return typer.Option(None, "--db", help="Append the runs to this SQLite database file.")


def _resume_option():
    return typer.Option(
        False,
        "--resume",
        help="Skip runs whose complete results are in OUT for the same scenario and parameters.",
    )


def _animate_option(help: str):
    return typer.Option(False, "--animate", help=help)


def _format_option():
    from apfcli.app.figures import FORMAT_HELP

    return typer.Option(None, "--format", help=FORMAT_HELP, metavar="FMT,...", show_default=False)


def _width_option():
    from apfcli.app.figures import WIDTH_HELP

    return typer.Option(None, "--width", help=WIDTH_HELP, metavar="WIDTH", show_default=False)


MAX_SEED = 2**63 - 1  # the SQLite `seed` column is a 64-bit integer


def _repeat_option():
    return typer.Option(
        None,
        "--repeat",
        min=1,
        help="Run each scenario x planner N times under the scenario's noise (default: the file's "
        "`repeat`, else 1); N > 1 writes OUT/<scenario>/<planner>/rep-000/, ...",
        metavar="N",
    )


def _seed_option():
    return typer.Option(
        0,
        "--seed",
        min=0,
        max=MAX_SEED,
        help="Seed S of the repetitions: repetition i draws from SeedSequence(S).spawn(N)[i].",
        metavar="S",
    )


def _command_line() -> str:
    return " ".join(["apf", *sys.argv[1:]])


# ---------------------------------------------------------------------------------------------------------
# apf run


@app.command()
@handle_errors
def run(
    scenario: Path | None = typer.Argument(
        None, help="Scenario YAML file; default: the bundled showcase scenario.", show_default=False
    ),
    planner: str | None = typer.Option(None, "--planner", "-p", help="Planner to use instead of the file's."),
    overrides: list[str] | None = _set_option(),
    out: Path = _out_option(),
    as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON on stdout."),
    plots: bool | None = _plots_option("on"),
    no_plot: bool = _no_plot_option(),
    animate: bool = _animate_option("Also write run.gif: the robot, its trail and the discs."),
    straighten: bool | None = _straighten_option(),
    require: str | None = _require_option(),
    figure_format: str | None = _format_option(),
    width: str | None = _width_option(),
    repeat: int | None = _repeat_option(),
    seed: int = _seed_option(),
) -> None:
    """Simulate one scenario with one planner, report metrics, write plots and the trajectory.

    Outputs go to OUT/<scenario>/<planner>/: trajectory.csv, metrics.json, timing.json, path.png, path.svg.
    Exit code 1 when the scenario's expectations are not met.

    Example: apf run scenarios/u-cup.yaml --planner boot-point --set sim.max_time=60
    """
    from apfcli.app.common import RunOptions, required_conditions
    from apfcli.app.figures import figure_options
    from apfcli.app.run import run_scenario

    _check_planner_name(planner)
    figure_width, figure_formats = figure_options(figure_format, width)
    options = RunOptions(
        plots=_plots_choice(plots, no_plot, default=True),
        straighten=straighten,
        animate=animate,
        require=required_conditions(require),
        figure_width=figure_width,
        figure_formats=figure_formats,
    )
    loaded = load(scenario, overrides, planner)
    from apfcli.app.jobs import repetition_count

    if repetition_count(loaded, repeat) > 1:  # repetitions: apfcli/cli_repeat.py
        from apfcli.cli_repeat import run_repetitions

        run_repetitions(loaded, out, options, repeat, seed, as_json)
    with _sim_progress(loaded, loaded.planner_spec.label or loaded.planner_spec.name, as_json) as progress:
        record = run_scenario(loaded, out, options=options, progress=progress, seed=seed)
    if as_json:
        _print_json(_json_record(record))
    else:
        _print_run_summary(record)
    raise typer.Exit(EXIT_EXPECTATION if record.failures else EXIT_OK)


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


def _json_record(record) -> dict[str, Any]:
    return {
        **record.metrics,
        **record.timing,
        "expectations": record.verdict,
        "expectations_failed": record.failure_texts,
        "output_folder": str(record.folder),
    }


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


def _print_run_summary(record) -> None:
    m, timing = record.metrics, record.timing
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
            "collision",
            f"[red]{_escape(c['obstacle'])} at ({c['x']:.3f}, {c['y']:.3f}), t = {c['t']:.2f} s[/red]",
        )
    out_console.print(table)
    if record.verdict == "none":
        out_console.print(
            "[yellow]expectations: none[/yellow] (the scenario expects nothing of this planner)"
        )
    for failure in record.failure_texts:
        out_console.print(f"[red]expectation failed[/red] {_escape(failure)}", soft_wrap=True)
    out_console.print(f"outputs in [bold]{_escape(str(record.folder))}[/bold]", soft_wrap=True)


# ---------------------------------------------------------------------------------------------------------
# apf validate, planners, schema


STDIN = Path("-")
STDIN_MAX_BYTES = 5_000_000  # as the loader's limit for files


def _read_stdin() -> str:
    """Standard input as text, read with a byte bound (a pipe has no size to check beforehand)."""
    data = sys.stdin.buffer.read(STDIN_MAX_BYTES + 1)
    if len(data) > STDIN_MAX_BYTES:
        raise UserError(f"<stdin>: input is larger than {STDIN_MAX_BYTES} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise UserError(f"<stdin>: not UTF-8 text ({error.reason} at byte {error.start})") from None


@app.command()
@handle_errors
def validate(
    files: list[Path] = typer.Argument(
        ...,
        help="Scenario files, folders (searched recursively for *.yaml/*.yml), or - for standard input.",
        show_default=False,
    ),
    as_json: bool = typer.Option(
        False, "--json", help="Print every file with its problems as JSON on stdout."
    ),
) -> None:
    """Check scenario files against the format; list every problem (exit 2 if any).

    `ok FILE` lines go to stdout, problems (`file:line:col: field: message`) to stderr.

    Example: apf validate scenarios/ my-scene.yaml
    """
    from apfcli.scenario import ScenarioError, load_scenario

    sources: list[Path] = []
    for path in files:
        if path.is_dir():
            from apfcli.app.jobs import discover

            found = discover([path])
            if not found:
                raise UserError(f"{path}: no *.yaml or *.yml files in this folder")
            sources.extend(found)
        else:
            sources.append(path)
    checked = []
    for path in sources:
        try:
            if path == STDIN:
                load_scenario("<stdin>", text=_read_stdin())
            else:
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
        err_console.print(f"{bad} of {len(checked)} file(s) invalid")
        raise typer.Exit(EXIT_USAGE)


@app.command()
@handle_errors
def planners(as_json: bool = typer.Option(False, "--json", help="Print as JSON on stdout.")) -> None:
    """List the planners, their parameters, defaults and meaning.

    Example: apf planners | less
    """
    from apfcli.planners import load_planner_class, planner_names

    described = []
    from apfcli.planners import InvalidPlannerError

    for name in planner_names():
        try:
            planner_class = load_planner_class(name)
        except InvalidPlannerError as error:  # a broken plug-in: listed as such, the others still shown
            err_console.print(f"[yellow]warning[/yellow] {_escape(str(error))}", soft_wrap=True)
            continue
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


SCHEMA_FILE = "scenario.schema.json"


@app.command()
@handle_errors
def schema(
    out: Path | None = typer.Option(
        None, "--out", "-o", help=f"Write {SCHEMA_FILE} into this folder instead of printing it."
    ),
) -> None:
    """Print the JSON Schema of the scenario format (Draft-07, for editors' YAML servers).

    Example: apf schema -o scenarios/
    """
    from apfcli.outputs import write_text
    from apfcli.scenario import json_schema

    text = json.dumps(json_schema(), indent=2) + "\n"
    if out is None:
        sys.stdout.write(text)
        return
    if out.suffix == ".json" and not out.is_dir():
        # The old form named the file; -o/--out is a folder in every command now.
        _deprecated(f"--out FILE ({out})", "--out FOLDER")
        target = out
    else:
        target = out / SCHEMA_FILE
    write_text(target, text)
    out_console.print(f"schema written to {_escape(str(target))}", soft_wrap=True)


# ---------------------------------------------------------------------------------------------------------
# apf compare and apf batch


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


def _aggregate_table(aggregates) -> Table:
    table = Table(title="per planner (medians and IQRs over successful runs)", title_justify="left")
    for header in ("planner", "success", "collisions", "× shortest (IQR)", "time s (IQR)"):
        table.add_column(header, justify="left" if header == "planner" else "right")
    for a in aggregates:
        ratio = f"{a.ratio_median:.2f} ({a.ratio_iqr:.2f})" if a.ratio_median is not None else "—"
        time = f"{a.time_median:.1f} ({a.time_iqr:.1f})" if a.time_median is not None else "—"
        table.add_row(_escape(a.planner), f"{a.success_rate:.0%} of {a.runs}", str(a.collisions), ratio, time)
    return table


class _JobsBar:
    """A bar of finished runs on stderr, started when the workflow knows how many runs are left; silent off
    a terminal or with --json. Also prints what --resume and planning found."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.progress = None
        self.task = None

    def start(self, start) -> None:
        for bad in start.invalid:
            for problem in bad.problems:
                _print_problem(problem)
        if start.resumed and not self.quiet:
            err_console.print(f"resuming: {start.resumed} run(s) already done, {start.to_run} to run")
        if self.quiet or not err_console.is_terminal or start.to_run == 0:
            return
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.progress = Progress(
            TextColumn("[bold]runs[/bold]"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            TextColumn("{task.description}"),
            console=err_console,
            transient=True,
        )
        self.progress.start()
        self.task = self.progress.add_task("", total=start.to_run)

    def advance(self, record) -> None:
        if self.progress is not None:
            label = f"{record.scenario_name} · {record.planner_name}"
            self.progress.update(self.task, advance=1, description=_escape(label))

    def __enter__(self) -> _JobsBar:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.progress is not None:
            self.progress.stop()


def _execution(jobs, backend, scheduler, resume, db, fail_fast=False):
    from apfcli.app.common import ExecutionOptions

    return ExecutionOptions(
        jobs=jobs,
        backend=backend.value if isinstance(backend, Enum) else backend,
        scheduler=scheduler,
        resume=resume,
        fail_fast=fail_fast,
        database=db,
        command=_command_line(),
    )


def _report_interruption(outcome) -> None:
    if outcome.interrupted_by is None:
        return
    err_console.print(
        f"[yellow]interrupted[/yellow]: {len(outcome.records)} of {outcome.planned} run(s) finished and "
        "kept; rerun with --resume to do the rest"
    )
    raise typer.Exit(128 + outcome.interrupted_by)


def _html_option():
    return typer.Option(
        None,
        "--html",
        help="Also write apf report's HTML page of these results to this file.",
        dir_okay=False,
    )


def _ompl_log_option():
    return typer.Option(
        None, "--ompl-log", help="Also write OMPL benchmark logs of these results (as apf export ompl -o)."
    )


def _check_result_files(html: Path | None, ompl_log: Path | None) -> None:
    """--html and --ompl-log are checked before any run: not a folder (the page), a writable place."""
    from apfcli.app.common import check_writable_folder

    if html is not None:
        if html.is_dir():
            raise UserError(f"--html {html}: is a folder; give a file name such as report.html")
        check_writable_folder(html.parent if str(html.parent) else Path("."))
    if ompl_log is not None:
        check_writable_folder(
            ompl_log if ompl_log.is_dir() else (ompl_log.parent if str(ompl_log.parent) else Path("."))
        )


def _write_result_files(results: list[Path], html: Path | None, ompl_log: Path | None, quiet: bool) -> None:
    """The HTML report and the OMPL logs of finished results (the summaries just written)."""
    if not results or (html is None and ompl_log is None):
        return
    import shlex

    from apfcli.html_report import ResultsError

    try:
        if html is not None:
            from apfcli.html_report import write_report

            written = write_report(results, html, shlex.join(["apf", *sys.argv[1:]]))
            if not quiet:
                out_console.print(f"report written to [bold]{_escape(str(written))}[/bold]", soft_wrap=True)
        if ompl_log is not None:
            import socket

            from apfcli.ompl_log import write_ompl_log

            for path in write_ompl_log(results, ompl_log, host=socket.gethostname()):
                if not quiet:
                    out_console.print(
                        f"OMPL log written to [bold]{_escape(str(path))}[/bold]", soft_wrap=True
                    )
    except ResultsError as error:
        raise UserError(str(error)) from None


@app.command()
@handle_errors
def compare(
    scenarios: list[Path] = typer.Argument(..., help="Scenario files.", show_default=False),
    planners: str | None = _planners_option(
        "Comma-separated planners, or `all`; default: each file's `compare` list, else all."
    ),
    overrides: list[str] | None = _set_option(),
    out: Path = _out_option(),
    jobs: int | None = _jobs_option(),
    backend: Backend = _backend_option(),
    scheduler: str | None = _scheduler_option(),
    as_json: bool = typer.Option(False, "--json", help="Print the rows as JSON on stdout."),
    plots: bool | None = _plots_option("on; also the overlay and aggregate figures"),
    no_plot: bool = _no_plot_option(),
    animate: bool = _animate_option("Also write compare.gif per scenario."),
    straighten: bool | None = _straighten_option(),
    require: str | None = _require_option(),
    junit: Path | None = _junit_option(),
    db: Path | None = _db_option(),
    resume: bool = _resume_option(),
    html: Path | None = _html_option(),
    ompl_log: Path | None = _ompl_log_option(),
    figure_format: str | None = _format_option(),
    width: str | None = _width_option(),
    repeat: int | None = _repeat_option(),
    seed: int = _seed_option(),
) -> None:
    """Run several planners on the same scenario(s) and compare them side by side.

    Writes OUT/<scenario>/<planner>/ per run, and OUT/<scenario>/compare.csv (one row per run),
    aggregate.csv and aggregate.json (per planner, with 95 % intervals), compare.png, compare.svg (every
    path over the scene). With several scenarios, also OUT/compare/runs.csv, aggregate.csv, aggregate.json
    and box plots of the metrics per planner (aggregate.png, aggregate.svg). Exit 1 if an expectation fails.

    Example: apf compare scenarios/u-cup.yaml scenarios/twin-cylinders.yaml --planners classic,boot-point
    """
    from apfcli.app.common import RunOptions, planner_selection, required_conditions
    from apfcli.app.figures import figure_options
    from apfcli.app.jobs import stop_signals

    figure_width, figure_formats = figure_options(figure_format, width)
    options = RunOptions(
        plots=_plots_choice(plots, no_plot, default=True),
        straighten=straighten,
        animate=animate,
        require=required_conditions(require),
        figure_width=figure_width,
        figure_formats=figure_formats,
    )
    selection = planner_selection(planners)
    execution = _execution(jobs, backend, scheduler, resume, db)
    _check_result_files(html, ompl_log)
    with stop_signals(ignore_once_stopped=True):
        _compare(
            scenarios,
            out,
            selection,
            overrides,
            options,
            execution,
            junit,
            as_json,
            html,
            ompl_log,
            repeat,
            seed,
        )


def _compare(
    scenarios, out, selection, overrides, options, execution, junit, as_json, html, ompl_log, repeat, seed
) -> None:
    from apfcli.app.comparison import compare as run_compare

    with _JobsBar(quiet=as_json) as bar:
        result = run_compare(
            scenarios,
            out,
            planners=selection,
            overrides=overrides or (),
            options=options,
            execution=execution,
            junit=junit,
            on_start=bar.start,
            on_finished=bar.advance,
            repeat=repeat,
            seed=seed,
        )
    _report_interruption(result.outcome)
    rows = [record.summary_row() for record in result.records]
    if as_json:
        _print_json({"runs": rows, "aggregates": result.aggregates})
    else:
        repeated = any(a["n"] > 1 for a in result.aggregates)
        for comparison in [] if repeated else result.comparisons:  # repetitions: rows in compare.csv
            out_console.print(
                _results_table(
                    f"{comparison.scenario.name}  ({comparison.folder}/compare.csv)",
                    [r.summary_row() for r in comparison.records],
                )
            )
        if result.aggregate is not None:
            out_console.print(_aggregate_table(result.aggregate))
        if repeated:
            from apfcli.cli_repeat import print_repetitions

            print_repetitions(result.aggregates, result.records)
            for comparison in result.comparisons:
                out_console.print(f"one row per run in {_escape(str(comparison.folder / 'compare.csv'))}")
    _write_result_files(
        [c.folder / "compare.csv" for c in result.comparisons if (c.folder / "compare.csv").is_file()],
        html,
        ompl_log,
        quiet=as_json,
    )
    raise typer.Exit(EXIT_EXPECTATION if result.failed else EXIT_OK)


@app.command()
@handle_errors
def batch(
    paths: list[Path] = typer.Argument(
        ..., help="Scenario files or folders (searched recursively for *.yaml/*.yml).", show_default=False
    ),
    planners: str = _planners_option("`scenario` (each file's), `all`, or a,b,...", default="scenario"),
    overrides: list[str] | None = _set_option(),
    out: Path = _out_option(),
    jobs: int | None = _jobs_option(),
    backend: Backend = _backend_option(),
    scheduler: str | None = _scheduler_option(),
    name: str = typer.Option("batch", "--name", help="Folder under OUT for summary.csv and summary.json."),
    junit: Path | None = _junit_option(),
    db: Path | None = _db_option(),
    fail_fast: bool = typer.Option(False, "--fail-fast", help="Stop at the first unmet expectation."),
    resume: bool = _resume_option(),
    plots: bool | None = _plots_option("off"),
    animate: bool = _animate_option("Also write run.gif for every run."),
    straighten: bool | None = _straighten_option(),
    require: str | None = _require_option(),
    as_json: bool = typer.Option(
        False, "--json", help="Print the summary as JSON on stdout (no progress bar)."
    ),
    html: Path | None = _html_option(),
    ompl_log: Path | None = _ompl_log_option(),
    figure_format: str | None = _format_option(),
    width: str | None = _width_option(),
    repeat: int | None = _repeat_option(),
    seed: int = _seed_option(),
) -> None:
    """Run every scenario under PATH(s), each with its planner (or --planners), in parallel, for CI.

    Writes OUT/<scenario>/<planner>/ per run, and OUT/NAME/summary.csv and summary.json (one row per run,
    every metric and the unmet expectations). Exit 0 when every expectation holds, 1 when one fails, 2 when
    a file is invalid (after the valid ones ran). Ctrl-C or SIGTERM stops the workers and keeps the finished
    runs; --resume then does the rest.

    Example: apf batch scenarios/ --junit report.xml --require collision_free -j 4
    """
    from apfcli.app.common import RunOptions, planner_selection, required_conditions
    from apfcli.app.figures import figure_options
    from apfcli.app.jobs import stop_signals

    figure_width, figure_formats = figure_options(figure_format, width)
    options = RunOptions(
        plots=_plots_choice(plots, False, default=False),
        straighten=straighten,
        animate=animate,
        require=required_conditions(require),
        figure_width=figure_width,
        figure_formats=figure_formats,
    )
    selection = planner_selection(planners) or "scenario"
    execution = _execution(jobs, backend, scheduler, resume, db, fail_fast)
    _check_result_files(html, ompl_log)
    with stop_signals(ignore_once_stopped=True):
        _batch(
            paths,
            out,
            selection,
            overrides,
            options,
            execution,
            name,
            junit,
            as_json,
            html,
            ompl_log,
            repeat,
            seed,
        )


def _batch(
    paths, out, selection, overrides, options, execution, name, junit, as_json, html, ompl_log, repeat, seed
) -> None:
    from apfcli.app.batch_run import batch as run_batch

    with _JobsBar(quiet=as_json) as bar:
        result = run_batch(
            paths,
            out,
            planners=selection,
            overrides=overrides or (),
            options=options,
            execution=execution,
            name=name,
            junit=junit,
            on_start=bar.start,
            on_finished=bar.advance,
            repeat=repeat,
            seed=seed,
        )
    if execution.fail_fast and result.invalid and not result.records:
        raise typer.Exit(EXIT_USAGE)
    rows = [record.summary_row() for record in result.records]
    if as_json:
        _print_json(
            {
                "runs": rows,
                "aggregates": result.aggregates,
                "invalid_files": [b.source for b in result.invalid],
            }
        )
    else:
        repeated = any(a["n"] > 1 for a in result.aggregates)
        if rows and not repeated:  # with repetitions the rows are in summary.csv, the aggregate below
            from apfcli.app.reports import aggregate

            out_console.print(
                _results_table(
                    f"{len(rows)} run(s)",
                    [dict(r, run=f"{r['scenario']} · {r['planner']}") for r in rows],
                    first="run",
                )
            )
            out_console.print(_aggregate_table(aggregate(rows)))
        if repeated:
            from apfcli.cli_repeat import print_repetitions

            print_repetitions(result.aggregates, result.records)
        if result.invalid:
            err_console.print(
                f"[red]{len(result.invalid)} invalid file(s)[/red]: "
                + _escape(", ".join(b.source for b in result.invalid)),
                soft_wrap=True,
            )
        out_console.print(f"summary in [bold]{_escape(str(result.summary_folder))}[/bold]", soft_wrap=True)
    summary = result.summary_folder / "summary.json"
    _write_result_files([summary] if rows and summary.is_file() else [], html, ompl_log, quiet=as_json)
    _report_interruption(result.outcome)
    if result.outcome.stopped_early:
        err_console.print("[red]stopped at the first unmet expectation (--fail-fast)[/red]")
    if result.invalid:
        raise typer.Exit(EXIT_USAGE)
    raise typer.Exit(EXIT_EXPECTATION if result.failed else EXIT_OK)


# ---------------------------------------------------------------------------------------------------------
# apf generate


class Kind(str, Enum):
    """The scenario families of apfcli.generate (a test checks that the two lists agree)."""

    forest = "forest"
    polygons = "polygons"
    traffic = "traffic"
    maze = "maze"
    stress = "stress"  # a large world: 1 000 circles on a 100 m square


@app.command()
@handle_errors
def generate(
    kind: Kind = typer.Argument(..., help="The family of scenarios.", show_default=False),
    seed: int = typer.Option(0, "--seed", help="Random seed; the same seed gives the same files."),
    count: int = typer.Option(10, "--count", "-n", help="How many scenarios."),
    out: Path = typer.Option(Path("generated"), "--out", "-o", help="Folder for the files.", file_okay=False),
    force: bool = typer.Option(False, "--force", help="Overwrite files that already exist."),
    as_json: bool = typer.Option(False, "--json", help="Print the written files as JSON on stdout."),
) -> None:
    """Write random scenario files, valid by construction and solvable (checked with the shortest path).

    Example: apf generate forest --seed 3 --count 20 -o generated/forest
    """
    from apfcli.generate import generate as make
    from apfcli.generate import write_scenarios

    if count < 1:
        raise UserError("--count must be at least 1")
    scenarios = make(kind.value, seed, count)
    existing = [out / f"{data['name']}.yaml" for data in scenarios if (out / f"{data['name']}.yaml").exists()]
    if existing and not force:
        shown = ", ".join(str(p) for p in existing[:3]) + (" ..." if len(existing) > 3 else "")
        raise UserError(f"{len(existing)} file(s) already exist: {shown}; pass --force to overwrite them")
    paths = write_scenarios(scenarios, out)
    if as_json:
        _print_json({"kind": kind.value, "seed": seed, "files": [str(p) for p in paths]})
        return
    out_console.print(
        f"wrote {len(paths)} {kind.value} scenario(s) to [bold]{_escape(str(out))}[/bold]", soft_wrap=True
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
    time: float = typer.Option(0.0, "--time", "-t", help="Time (s): where the moving discs are."),
    time_deprecated: float | None = typer.Option(
        None, "--t", hidden=True, help="Deprecated spelling of -t/--time."
    ),
    target: int | None = typer.Option(
        None,
        "--target",
        help="Active target, counted from 0 as in trajectory.csv's target column (apf 0.1 counted "
        "from 1) [default: 0].",
        show_default=False,
    ),
    arrows: bool = typer.Option(False, "--arrows", help="Overlay unit arrows of the flow direction."),
    bodies: bool = typer.Option(
        False, "--bodies", help="Draw the obstacle model as the planner sees it (panels, merged ellipses)."
    ),
    resolution: int = typer.Option(160, "--resolution", help="Grid points across the workspace."),
    overrides: list[str] | None = _set_option(),
    out: Path = _out_option(),
    as_json: bool = typer.Option(False, "--json", help="Print the written files as JSON on stdout."),
    figure_format: str | None = _format_option(),
    width: str | None = _width_option(),
) -> None:
    """Draw the planner's velocity field as streamlines over the scene (the paper's Fig. 1), coloured by
    the flow's own speed, with its stagnation points and saddles marked.

    Writes OUT/<scenario>/<planner>/field.png and field.svg; the path of an earlier run into the same
    folder (its trajectory.csv) is drawn on top when it is of the same scenario and planner parameters.

    Example: apf field scenarios/u-cup.yaml -p potential-flow -t 2.5 --target 0
    """
    from apfcli.app.figures import figure_options

    _check_planner_name(planner)
    figure_width, figure_formats = figure_options(figure_format, width)
    if time_deprecated is not None:
        _deprecated("--t", "-t/--time")
        time = time_deprecated
    loaded = load(scenario, overrides, planner)
    last = len(loaded.targets) - 1
    if target is None:
        target = 0
    elif not 0 <= target <= last:
        hint = "; targets are counted from 0 now, as in trajectory.csv" if target == last + 1 else ""
        raise UserError(f"--target: the scenario has targets 0 to {last}, not {target}{hint}")
    if resolution < 10 or resolution > 1000:
        raise UserError("--resolution must be between 10 and 1000")
    if not math.isfinite(time) or time < 0:
        raise UserError("-t/--time must be a finite time >= 0")
    from apfcli.app.jobs import scenario_hash
    from apfcli.outputs import run_folder
    from apfcli.plotting import field_figure, figure_layout, save_figure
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
    with figure_layout(figure_width, figure_formats):
        figure = field_figure(
            loaded, instance, time, target, resolution=resolution, arrows=arrows, path=path, bodies=bodies
        )
        written = save_figure(figure, folder / "field")
    if as_json:
        _print_json({"files": [str(p) for p in written], "path_drawn": path is not None})
        return
    others = "".join(f" and .{p.suffix[1:]}" for p in written[1:])
    out_console.print(f"field written to [bold]{_escape(str(written[0]))}[/bold]{others}", soft_wrap=True)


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


# ---------------------------------------------------------------------------------------------------------
# Commands in their own modules: `apf basin` (apfcli/cli_basin.py); `apf report` and `apf export ompl`
# (commands over finished results, apfcli/cli_results.py).

from apfcli.cli_basin import register as _register_basin  # noqa: E402
from apfcli.cli_results import register as _register_results_commands  # noqa: E402

_register_basin(app)
_register_results_commands(app)
