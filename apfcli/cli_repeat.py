"""What `apf run`, `compare` and `batch` print of repetitions (--repeat): the aggregate with its 95 %
intervals and the unmet expectations, instead of one table row per run (the rows are in the files)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from apfcli.cli import EXIT_EXPECTATION, EXIT_OK, _escape, _JobsBar, _print_json, out_console


def run_repetitions(loaded, out: Path, options, repeat: int | None, seed: int, as_json: bool) -> None:
    """`apf run --repeat N` (N > 1): every repetition, then the aggregate; exits 1 if one broke an expectation."""
    from apfcli.app.common import PlanStart
    from apfcli.app.jobs import repetition_count
    from apfcli.app.run import run_repetitions as run_all

    with _JobsBar(quiet=as_json) as bar:
        bar.start(PlanStart(to_run=repetition_count(loaded, repeat), resumed=0))
        result = run_all(loaded, out, options=options, repeat=repeat, seed=seed, on_finished=bar.advance)
    rows = [record.summary_row() for record in result.records]
    if as_json:
        _print_json({"runs": rows, "aggregates": [result.aggregate]})
    else:
        # one row per repetition is in runs.csv; the terminal gets what they add up to
        out_console.print(interval_table([result.aggregate]))
        print_failures(result.records)
        out_console.print(
            f"one row per repetition in [bold]{_escape(str(result.folder / 'runs.csv'))}[/bold]"
        )
        out_console.print(f"outputs in [bold]{_escape(str(result.folder))}[/bold]", soft_wrap=True)
    raise typer.Exit(EXIT_EXPECTATION if result.failed else EXIT_OK)


def print_repetitions(aggregates, records) -> None:
    """After compare or batch with repetitions: the aggregate table and the unmet expectations."""
    out_console.print(interval_table(aggregates))
    print_failures(records)


def print_failures(records) -> None:
    """Every unmet expectation of runs not shown in a table (repetitions), with the run's folder."""
    for record in records:
        for failure in record.failure_texts:
            out_console.print(
                f"[red]expectation failed[/red] {_escape(str(record.folder))}: {_escape(failure)}",
                soft_wrap=True,
            )


def interval_table(aggregates) -> Table:
    """The aggregate rows (aggregate.csv) with their 95 % intervals."""
    table = Table(title="aggregate (95 % intervals: Wilson; bootstrap of the median)", title_justify="left")
    for header in ("scenario · planner", "n", "success [95 %]", "× shortest [95 %]", "time s [95 %]"):
        table.add_column(header, justify="left" if header.startswith("scenario") else "right")

    def median(a: dict, name: str, digits: int) -> str:
        if a[f"{name}_median"] is None:
            return "—"
        return (
            f"{a[f'{name}_median']:.{digits}f} "
            f"[{a[f'{name}_ci_low']:.{digits}f}, {a[f'{name}_ci_high']:.{digits}f}]"
        )

    for a in aggregates:
        table.add_row(
            _escape(f"{a['scenario']} · {a['planner']}"),
            str(a["n"]),
            f"{a['success_rate']:.0%} [{a['success_low']:.0%}, {a['success_high']:.0%}]",
            median(a, "path_length_ratio", 2),
            median(a, "time", 1),
        )
    return table
