"""`apf report` and `apf export ompl`: commands over finished result folders (they run nothing).

They are registered on the main app by ``register(app)``; they read only the files that `apf batch`,
`apf compare` and `apf run` write, through `apfcli.html_report` and `apfcli.ompl_log`.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer


def _fail(message: str) -> None:
    """Bad input: one located line on stderr, exit 2 (the CLI's own error handling)."""
    from apfcli.cli import UserError

    raise UserError(message)


def _results_console():
    from apfcli.cli import out_console

    return out_console


def _command_line() -> str:
    return shlex.join(["apf", *sys.argv[1:]])


def _check_output_file(path: Path, option: str, folder_ok: bool = False) -> None:
    if path.is_dir() and not folder_ok:
        _fail(f"{option} {path}: is a folder; give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    existing = parent
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        _fail(f"{option} {path}: {existing} is not a folder")


def report(
    results: list[Path] = typer.Argument(
        ...,
        help="Output folders of apf batch / compare / run (or their summary.json, compare.csv).",
        show_default=False,
    ),
    out: Path = typer.Option(Path("report.html"), "--out", "-o", help="The HTML file to write."),
) -> None:
    """One self-contained HTML page over finished results: works offline, pictures inline.

    The run table (click a header to sort; filter by planner, status, scenario), the per-planner
    aggregate, failures first with the unmet expectation and its measured value, and a card per run
    (path, time series, metrics, scenario description, planner parameters).

    Example: apf report results -o report.html
    """
    from apfcli.html_report import ResultsError, write_report

    _check_output_file(out, "--out")
    try:
        written = write_report(results, out, _command_line())
    except ResultsError as error:
        _fail(str(error))
    except OSError as error:
        _fail(f"{error.filename or out}: {error.strerror or error}")
    _results_console().print(f"report written to [bold]{written}[/bold]", soft_wrap=True)


def export_ompl(
    results: list[Path] = typer.Argument(
        ..., help="Output folders of apf batch / compare / run (or their summaries).", show_default=False
    ),
    out: Path = typer.Option(
        ...,
        "--out",
        "-o",
        help="The log file; with several scenarios one log per scenario, FILE-STEM.<scenario>.log; "
        "an existing folder: <scenario>.log in it.",
    ),
) -> None:
    """Write OMPL benchmark logs (one experiment per scenario) for ompl_benchmark_statistics and
    Planner Arena: `ompl_benchmark_statistics FILE... -d benchmark.db`.

    Example: apf export ompl results -o results.log
    """
    from apfcli.html_report import ResultsError
    from apfcli.ompl_log import write_ompl_log

    _check_output_file(out, "--out", folder_ok=True)
    try:
        written = write_ompl_log(results, out)
    except ResultsError as error:
        _fail(str(error))
    except OSError as error:
        _fail(f"{error.filename or out}: {error.strerror or error}")
    for path in written:
        _results_console().print(f"OMPL log written to [bold]{path}[/bold]", soft_wrap=True)


def register(app: typer.Typer) -> None:
    """Add `apf report` and `apf export ompl` to the main app."""
    from apfcli.cli import handle_errors

    app.command("report")(handle_errors(report))
    export = typer.Typer(
        name="export",
        help="Export finished results to other tools' formats.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
    )
    export.command("ompl")(handle_errors(export_ompl))
    app.add_typer(export, name="export")
