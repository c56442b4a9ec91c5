"""The `apf` command line: parses arguments, calls the library, renders results with rich. No algorithms.

Exit codes: 0 all good; 1 an expectation failed; 2 bad input or usage; 3 an internal error.
Human output goes to stderr; ``--json`` puts machine output on stdout. Heavy modules (numpy-based
simulation, matplotlib, scipy) are imported inside the commands that need them, so that `apf --help`,
`apf validate` and `apf planners` start quickly.
"""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

import typer
from rich.console import Console
from rich.table import Table

from apfcli import __version__

EXIT_OK, EXIT_EXPECTATION, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3
SHOWCASE = "showcase.yaml"

app = typer.Typer(
    name="apf",
    help="Scenario runner for 2-D mobile-robot path planning with artificial potential fields.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)
console = Console(stderr=True, highlight=False)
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
    """Turn user errors into exit 2 with located messages and internal errors into exit 3."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from apfcli.scenario import ScenarioError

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
            console.print("[yellow]interrupted[/yellow]")
            raise typer.Exit(130) from None
        except Exception as error:
            if _state["debug"]:
                raise
            console.print(
                f"[red]internal error[/red] {type(error).__name__}: {_escape(str(error))}", soft_wrap=True
            )
            console.print("This is a bug in apf or a planner; rerun with --debug for the traceback.")
            raise typer.Exit(EXIT_INTERNAL) from None

    return wrapper  # type: ignore[return-value]


def _print_problem(text: str) -> None:
    # soft_wrap: one problem stays on one line whatever the terminal width (rich would otherwise wrap at
    # 80 columns when stderr is not a terminal), so that CI logs and grep see file:line and field together.
    console.print(f"[red]error[/red] {_escape(text)}", soft_wrap=True)


def _escape(text: str) -> str:
    from rich.markup import escape

    return escape(text)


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
) -> None:
    """Simulate one scenario with one planner, report metrics, write plots and the trajectory.

    Outputs go to OUT/<scenario>/<planner>/: trajectory.csv, metrics.json, timing.json, path.png, path.svg.
    Exit code 1 when the scenario's expectations are not met.
    """
    _check_planner_name(planner)
    loaded = load(scenario, overrides, planner)
    result = _run_one(loaded, out, plot=not no_plot, quiet=as_json)
    if as_json:
        typer.echo(json.dumps(_json_result(result), indent=2))
    else:
        _print_run_summary(result)
    raise typer.Exit(EXIT_EXPECTATION if result["failures"] else EXIT_OK)


def _run_one(scenario, out: Path, *, plot: bool, quiet: bool) -> dict[str, Any]:
    from apfcli.expectations import check_expectations
    from apfcli.metrics import compute_metrics, reference_path, timing_metrics
    from apfcli.outputs import run_folder, write_run
    from apfcli.sim import simulate

    spec = scenario.planner_spec
    run = _simulate_with_progress(simulate, scenario, spec, quiet)
    reference = reference_path(scenario)
    metrics = compute_metrics(run, reference)
    timing = timing_metrics(run)
    failures = check_expectations(scenario, run.planner_name, metrics)
    folder = run_folder(out, scenario.name, run.planner_name)
    plots = None
    if plot:
        from apfcli.plotting import render_path

        plots = render_path(run, metrics, reference.points)
    written = write_run(folder, run, metrics, timing, plots)
    return {"metrics": metrics, "timing": timing, "failures": failures, "folder": folder, "written": written}


def _simulate_with_progress(simulate, scenario, spec, quiet: bool):
    if quiet or not console.is_terminal:
        return simulate(scenario, spec)
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn(f"[bold]{scenario.name}[/bold] · {spec.name}"),
        BarColumn(),
        TextColumn("sim t = {task.completed:.1f} / {task.total:.0f} s"),
        TimeElapsedColumn(),
        console=console,
        transient=True,
    ) as progress:
        task = progress.add_task("run", total=scenario.sim.max_time)
        return simulate(scenario, spec, progress=lambda t, total: progress.update(task, completed=t))


def _json_result(result: dict[str, Any]) -> dict[str, Any]:
    from apfcli.outputs import json_ready

    return json_ready(
        {
            **result["metrics"],
            **result["timing"],
            "expectations_failed": [str(f) for f in result["failures"]],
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
    console.print(table)
    for failure in result["failures"]:
        console.print(f"[red]expectation failed[/red] {_escape(str(failure))}", soft_wrap=True)
    if not result["failures"] and m.get("scenario"):
        pass
    console.print(f"outputs in [bold]{_escape(str(result['folder']))}[/bold]", soft_wrap=True)


# ---------------------------------------------------------------------------------------------------------
# apf validate, planners, schema


@app.command()
@handle_errors
def validate(
    files: list[Path] = typer.Argument(..., help="Scenario files to check.", show_default=False),
) -> None:
    """Check scenario files against the format; list every problem (exit 2 if any)."""
    from apfcli.scenario import ScenarioError, load_scenario

    bad = 0
    for path in files:
        try:
            load_scenario(path)
        except ScenarioError as error:
            bad += 1
            for problem in error.problems:
                _print_problem(str(problem))
        else:
            console.print(f"[green]ok[/green] {_escape(str(path))}", soft_wrap=True)
    if bad:
        console.print(f"{bad} of {len(files)} file(s) invalid")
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
        doc = (planner_class.__doc__ or "").strip()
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
        console.print(table)
        if planner["doc"]:
            console.print(_escape(planner["doc"]), style="dim")
        console.print()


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
        console.print(f"schema written to {out}")
