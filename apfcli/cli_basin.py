"""`apf basin`: outcome maps of every free start on a grid (or from a file), many robots in lockstep."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from apfcli.app.figures import FORMAT_HELP, WIDTH_HELP

EXAMPLE = "apf basin scenarios/u-cup.yaml --planners classic,potential-flow --grid 60"


def basin(
    scenario: Path = typer.Argument(..., help="Scenario YAML file.", show_default=False),
    planner: str | None = typer.Option(None, "--planner", "-p", help="One planner (default: the file's)."),
    planners: str | None = typer.Option(
        None, "--planners", help="Several planners, comma-separated, or `all`: one panel each."
    ),
    grid: int = typer.Option(100, "--grid", "-n", help="Starts on an N x N grid of cell centres."),
    starts: Path | None = typer.Option(
        None, "--starts", help="CSV file of x,y starts instead of a grid.", show_default=False
    ),
    target: int | None = typer.Option(
        None, "--target", help="Only towards this target (from 0, as in trajectory.csv); default: all."
    ),
    overrides: list[str] | None = typer.Option(
        None, "--set", "-s", help="Override a field (repeatable).", metavar="PATH=VALUE"
    ),
    out: Path = typer.Option(Path("outputs"), "--out", "-o", help="Output root folder."),
    plots: bool = typer.Option(True, "--plots/--no-plots", help="Write basin.png and basin.svg."),
    as_json: bool = typer.Option(False, "--json", help="Print the summaries as JSON on stdout."),
    figure_format: str | None = typer.Option(
        None, "--format", help=FORMAT_HELP, metavar="FMT,...", show_default=False
    ),
    width: str | None = typer.Option(None, "--width", help=WIDTH_HELP, metavar="WIDTH", show_default=False),
) -> None:
    """Outcome maps: every free start simulated together (many robots in lockstep) to the targets.

    Each start cell is coloured by its outcome (reached, shaded by time to goal; stuck; timeout;
    collision); cells where the robot would overlap an obstacle at t = 0 are blocked, not run. Writes
    OUT/<scenario>/basin/<planner>/basin.csv, basin.json, basin.png, basin.svg (and, for several
    planners, one figure with a panel each in OUT/<scenario>/basin/).

    Example: apf basin scenarios/u-cup.yaml --planners classic,potential-flow --grid 60
    """
    from apfcli import cli

    if planner is not None and planners is not None:
        raise cli.UserError("give --planner or --planners, not both")
    if starts is not None and grid != 100:
        raise cli.UserError("give --grid or --starts, not both")
    if not 2 <= grid <= 500:
        raise cli.UserError(f"--grid: between 2 and 500 cells per side, not {grid}")
    from apfcli.app.common import check_writable_folder, planner_selection
    from apfcli.app.figures import figure_options

    cli._check_planner_name(planner)
    figure_width, figure_formats = figure_options(figure_format, width)
    selection = planner_selection(planners)
    loaded = cli.load(scenario, overrides, planner)
    if target is not None and not 0 <= target < len(loaded.targets):
        raise cli.UserError(
            f"--target: the scenario has targets 0 to {len(loaded.targets) - 1}, not {target}"
        )
    check_writable_folder(out)

    from apfcli.app.basin import StartsFileError, grid_starts, read_starts, towards_target
    from apfcli.app.basin import basin as run_basin
    from apfcli.app.jobs import planner_specs_for
    from apfcli.outputs import dumps_json, run_folder, write_text

    if target is not None:
        loaded = towards_target(loaded, target)
    if starts is not None:
        try:
            points, shape = read_starts(starts, loaded), None
        except StartsFileError as error:
            raise cli.UserError(str(error)) from None
    else:
        points, shape = grid_starts(loaded, grid), (grid, grid)
    specs = [loaded.planner_spec] if selection is None else planner_specs_for(loaded, selection)
    results = []
    for spec in specs:
        with cli._sim_progress(loaded, f"{spec.display_name} · {len(points)} robots", as_json) as progress:
            result = run_basin(loaded, spec, points, shape, progress)
        results.append(result)
        folder = run_folder(out, loaded.name, "basin") / spec.display_name
        write_text(folder / "basin.csv", result.csv_text())
        write_text(folder / "basin.json", dumps_json(result.summary()))
        if plots:
            from apfcli.plotting import basin_figure, figure_layout, save_figure

            with figure_layout(figure_width, figure_formats):
                save_figure(basin_figure([result]), folder / "basin")
    if plots and len(results) > 1:
        from apfcli.plotting import basin_figure, figure_layout, save_figure

        with figure_layout(figure_width, figure_formats):
            save_figure(basin_figure(results), run_folder(out, loaded.name, "basin") / "basin")
    summaries = [r.summary() for r in results]
    if as_json:
        from apfcli.outputs import json_ready

        typer.echo(json.dumps(json_ready({"basins": summaries}), indent=2))
        return
    from rich.table import Table

    table = Table(title=f"{loaded.name}: outcome by start ({len(points)} starts)", title_justify="left")
    for header in (
        "planner",
        "run",
        "reached",
        "stuck",
        "timeout",
        "collision",
        "median time s",
        "µs/robot-step",
    ):
        table.add_column(header, justify="left" if header == "planner" else "right")
    for result, summary in zip(results, summaries, strict=True):
        shares = summary["fractions"]
        median = summary["median_time_reached"]
        cost = result.wall_time / max(result.robot_steps, 1) * 1e6
        table.add_row(
            result.planner,
            str(summary["run"]),
            *(f"{shares[k]:.1%}" for k in ("reached", "stuck", "timeout", "collision")),
            "—" if median is None else f"{median:.1f}",
            f"{cost:.1f}",
        )
    cli.out_console.print(table)
    cli.out_console.print(f"outputs in {run_folder(out, loaded.name, 'basin')}", soft_wrap=True)


def register(app: typer.Typer) -> None:
    from apfcli.cli import handle_errors

    app.command(name="basin")(handle_errors(basin))
