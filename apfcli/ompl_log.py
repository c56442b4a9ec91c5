"""OMPL benchmark logs of apf results, for OMPL's `ompl_benchmark_statistics` and Planner Arena.

OMPL's benchmark log format (documented with OMPL's benchmarking tools, "The benchmark logfile format")
holds one experiment per file, and `ompl_benchmark_statistics` reads one experiment from each file it is
given (``ompl_benchmark_statistics a.log b.log -d benchmark.db``). apf therefore writes one log per
scenario: FILE itself when the results hold one scenario, else FILE-STEM.<scenario>.log beside FILE;
given an existing folder, <scenario>.log in it.

The mapping:

* experiment: the scenario (its name; its description, file and content hash as the setup text; the
  scenario's ``sim.max_time`` as the time limit; the summed wall time of its runs as the total time);
* planner configuration: the planner label, its parameters (``name = JSON value``, in the planner's own
  order) and its type (``planner_type``) as the settings;
* run: one per run (repetitions: several runs per configuration), with the properties of
  ``RUN_PROPERTIES``; `time` is the simulated time of the run, `wall time` the computer's;
  `status` is the enum ``status|reached|collision|stuck|timeout``;
* progress, per run: time, distance to the goal and clearance, sampled from trajectory.csv (at most
  ``PROGRESS_SAMPLES`` rows, the first and last included), for Planner Arena's progress plots.

Numbers are written with Python's shortest round-trip representation, so that the database holds apf's
values exactly; a missing value (a ratio of a run that did not arrive, the moving-disc clearance of a
scene without moving discs) is left empty, which the reader stores as NULL.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from apfcli import __version__
from apfcli.html_report import (
    STATUSES,
    ResultsError,
    RunResult,
    read_results,
    read_trajectory,
    sample_indices,
)

PROGRESS_SAMPLES = 200


def _metric(key: str) -> Callable[[RunResult], Any]:
    return lambda run: run.metrics.get(key)


def _timing(key: str) -> Callable[[RunResult], Any]:
    return lambda run: (run.timing or {}).get(key)


# (OMPL property name, OMPL type, value). ompl_benchmark_statistics names a column after the property with
# spaces as underscores, so every column is named like apf's own metric (path_length_ratio, ...).
RUN_PROPERTIES: tuple[tuple[str, str, Callable[[RunResult], Any]], ...] = (
    ("time", "REAL", _metric("time")),
    ("solved", "BOOLEAN", _metric("reached")),
    ("status", "ENUM", lambda run: STATUSES.index(run.metrics["status"])),
    ("collision free", "BOOLEAN", _metric("collision_free")),
    ("targets reached", "INTEGER", _metric("targets_reached")),
    ("path length", "REAL", _metric("path_length")),
    ("shortest path length", "REAL", _metric("shortest_path_length")),
    ("path length ratio", "REAL", _metric("path_length_ratio")),
    ("path length straightened", "REAL", _metric("path_length_straightened")),
    ("min clearance", "REAL", _metric("min_clearance")),
    ("min clearance static", "REAL", _metric("min_clearance_static")),
    ("min clearance moving", "REAL", _metric("min_clearance_moving")),
    ("smoothness", "REAL", _metric("smoothness")),
    ("oscillations", "INTEGER", _metric("oscillations")),
    ("escapes", "INTEGER", _metric("escapes")),
    ("steps", "INTEGER", _metric("steps")),
    ("wall time", "REAL", _timing("wall_time")),
    ("step time us", "REAL", _timing("step_time_us")),
    ("planner step us", "REAL", _timing("planner_step_us")),
    ("sim step us", "REAL", _timing("sim_step_us")),
)
PROGRESS_PROPERTIES = (("time", "REAL"), ("distance to goal", "REAL"), ("clearance", "REAL"))


def log_value(value: Any) -> str:
    """One value as the log grammar has it: a number, or empty for none (stored as NULL)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    raise ValueError(f"not a number: {value!r}")


def _setting_value(value: Any) -> str:
    return json.dumps(value, sort_keys=True)


def planner_settings(run: RunResult) -> list[str]:
    """The configuration's `name = value` lines: its type, then its parameters in the planner's order."""
    lines = [f"planner_type = {run.planner_type}"]
    lines += [
        f"{name} = {_setting_value(value)}"
        for name, value in (run.metrics.get("planner_params") or {}).items()
    ]
    return lines


def _one_line(text: str) -> str:
    return " ".join(text.split())


@dataclass
class Experiment:
    scenario: str
    runs: list[RunResult]


def experiments(runs: list[RunResult]) -> list[Experiment]:
    """The runs grouped by scenario, in the order the scenarios first appear."""
    grouped: dict[str, list[RunResult]] = {}
    for run in runs:
        grouped.setdefault(run.scenario, []).append(run)
    for scenario, mine in grouped.items():
        hashes = sorted({str(run.metrics.get("scenario_hash")) for run in mine})
        if len(hashes) > 1:
            raise ResultsError(
                f"scenario {scenario!r}: the results hold runs of {len(hashes)} different contents of it "
                f"(hashes {', '.join(hashes)}); export them separately, one experiment each"
            )
    return [Experiment(scenario, mine) for scenario, mine in grouped.items()]


def _started(runs: list[RunResult]) -> str:
    """When the experiment's results were written: the oldest metrics.json (UTC)."""
    times = [
        (run.folder / "metrics.json").stat().st_mtime
        for run in runs
        if run.folder is not None and (run.folder / "metrics.json").is_file()
    ]
    if not times:
        return "unknown"
    return datetime.fromtimestamp(min(times), timezone.utc).strftime("%Y-%m-%d %H:%M:%S")


def _progress_line(run: RunResult) -> str:
    """One run's progress samples: `t,distance,clearance,;` per sample (the grammar's separators)."""
    if run.trajectory is None:
        return ""
    series = read_trajectory(run.trajectory)
    index = sample_indices(len(series.t), PROGRESS_SAMPLES)
    if run.info.goal is not None:
        distance = np.hypot(series.x[index] - run.info.goal[0], series.y[index] - run.info.goal[1])
    else:
        distance = np.full(len(index), np.nan)  # no scenario file: the goal is not known
    return "".join(
        f"{log_value(float(t))},{log_value(float(d))},{log_value(float(c))},;"
        for t, d, c in zip(series.t[index], distance, series.clearance[index], strict=True)
    )


def experiment_log(experiment: Experiment, host: str | None = None, started: str | None = None) -> str:
    """The text of one experiment's log, in OMPL's benchmark log grammar."""
    runs = experiment.runs
    first = runs[0]
    version = str(first.metrics.get("apf_version") or __version__)
    configurations: dict[tuple[str, str], list[RunResult]] = {}
    for run in runs:
        key = (run.planner, "\n".join(planner_settings(run)))
        configurations.setdefault(key, []).append(run)
    setup = [
        f"apf scenario {experiment.scenario}",
        f"file: {first.source or 'unknown'}",
        f"scenario hash: {first.metrics.get('scenario_hash', 'unknown')}",
    ]
    if first.info.description:
        setup.append(f"description: {_one_line(first.info.description)}")
    if first.info.note:
        setup.append(f"note: {first.info.note}")
    setup.append("run property units: time, wall time s (time simulated, wall time the computer's); lengths,")
    setup.append("clearances m; smoothness deg/m; step times microseconds per simulation step")
    wall_times = [
        run.timing["wall_time"] for run in runs if run.timing and run.timing.get("wall_time") is not None
    ]
    max_time = first.info.max_time
    lines = [
        f"apf version {version}",
        f"Experiment {experiment.scenario}",
        # Planner Arena offers experiment properties as problem parameters to group experiments by;
        # a scenario has none yet (the reference path length is a run property, beside the ratio).
        "0 experiment properties",
        f"Running on {_one_line(host) if host else 'unknown'}",
        f"Starting at {started or _started(runs)}",
        "<<<|",
        *(line if not line.startswith("|>>>") else " " + line for line in setup),
        "|>>>",
        "0 is the random seed",  # apf's runs are deterministic
        f"{log_value(max_time) if max_time is not None else 'nan'} seconds per run",
        "0 MB per run",  # apf sets no memory limit
        f"{max(len(mine) for mine in configurations.values())} runs per planner",
        f"{log_value(float(sum(wall_times)))} seconds spent to collect the data",
        "1 enum type",
        "status|" + "|".join(STATUSES),
        f"{len(configurations)} planners",
    ]
    for (label, settings), mine in configurations.items():
        lines.append(label)
        settings_lines = settings.split("\n")
        lines.append(f"{len(settings_lines)} common properties")
        lines.extend(settings_lines)
        lines.append(f"{len(RUN_PROPERTIES)} properties for each run")
        lines.extend(f"{name} {kind}" for name, kind, _ in RUN_PROPERTIES)
        lines.append(f"{len(mine)} runs")
        for run in mine:
            lines.append("".join(f"{log_value(value(run))}; " for _, _, value in RUN_PROPERTIES))
        progress = [_progress_line(run) for run in mine]
        if any(progress):
            lines.append(f"{len(PROGRESS_PROPERTIES)} progress properties for each run")
            lines.extend(f"{name} {kind}" for name, kind in PROGRESS_PROPERTIES)
            lines.append(f"{len(mine)} runs")
            lines.extend(progress)
        lines.append(".")
    return "\n".join(lines) + "\n"


def log_paths(file: Path, scenarios: list[str]) -> list[Path]:
    """An existing folder: <scenario>.log in it for each scenario. A file: FILE itself for one scenario,
    FILE-STEM.<scenario>.log beside it (with FILE's suffix, if any) for several."""
    if file.is_dir():
        return [file / f"{scenario}.log" for scenario in scenarios]
    if len(scenarios) == 1:
        return [file]
    suffix = file.suffix or ".log"
    return [file.with_name(f"{file.stem}.{scenario}{suffix}") for scenario in scenarios]


def write_ompl_log(
    results: list[Path], file: Path, host: str | None = None, started: str | None = None
) -> list[Path]:
    """Read the result folders ``results`` and write their OMPL benchmark log(s); returns the files.

    ``host`` and ``started`` (the batch's host and start time) are written when known; from result
    folders alone the host is `unknown` and the start the time the oldest metrics.json was written.
    Every log is rendered before any is written, so bad results leave no file behind.
    """
    from apfcli.outputs import write_text

    read = read_results(results)
    if not read.runs:
        raise ResultsError(f"{', '.join(str(p) for p in results)}: no run to export (only invalid files)")
    groups = experiments(read.runs)
    texts = [experiment_log(group, host, started) for group in groups]
    paths = log_paths(file, [group.scenario for group in groups])
    for path, text in zip(paths, texts, strict=True):
        write_text(path, text)
    return paths
