"""Machine-readable results of many runs: summary rows (CSV, JSON), JUnit XML, an SQLite database, and
the per-planner aggregate that `apf compare` and `apf batch` print (success rate, medians and IQRs)."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import platform
import socket
import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from apfcli import __version__
from apfcli.outputs import json_ready, write_json, write_text

METRIC_COLUMNS = (
    "status",
    "reached",
    "collision_free",
    "targets_reached",
    "targets_total",
    "time",
    "path_length",
    "shortest_path_length",
    "path_length_ratio",
    "min_clearance",
    "min_clearance_static",
    "min_clearance_moving",
    "smoothness",
    "oscillations",
    "escapes",
    "steps",
)
TIMING_COLUMNS = ("wall_time", "step_time_us", "planner_step_us", "sim_step_us")
RUN_KEY_COLUMNS = ("file", "scenario", "planner")
# Summary files hold only what the same input reproduces exactly (so that two result folders can be
# diffed); wall-clock costs go to timing.csv beside them.
SUMMARY_COLUMNS = (
    RUN_KEY_COLUMNS
    + ("scenario_hash",)
    + METRIC_COLUMNS
    + (
        "path_length_straightened",
        "collision_obstacle",
        "expectations",
        "expectations_failed",
        "planner_params",
    )
)
TIMING_FILE_COLUMNS = RUN_KEY_COLUMNS + TIMING_COLUMNS
# With repetitions among the runs, their files gain these columns (docs/metrics.md, "Repetitions").
REPETITION_COLUMNS = ("repetition", "seed")


def summary_columns(rows: Sequence[dict[str, Any]]) -> tuple[str, ...]:
    """SUMMARY_COLUMNS, and REPETITION_COLUMNS when some row is a repetition."""
    if any(row.get("repetition") is not None for row in rows):
        return SUMMARY_COLUMNS[:3] + REPETITION_COLUMNS + SUMMARY_COLUMNS[3:]
    return SUMMARY_COLUMNS


def summary_row(source: str, result: dict[str, Any]) -> dict[str, Any]:
    """One flat row per run: every metric, the timings and the unmet expectations."""
    metrics, timing = result["metrics"], result["timing"]
    row: dict[str, Any] = {
        "file": source,
        "scenario": metrics["scenario"],
        "planner": metrics["planner"],
        "scenario_hash": metrics.get("scenario_hash", ""),
    }
    row.update({key: metrics[key] for key in METRIC_COLUMNS})
    row.update({key: timing[key] for key in TIMING_COLUMNS})
    row["path_length_straightened"] = metrics.get("path_length_straightened")
    collision = metrics["collision"] or {}
    row["collision_obstacle"] = collision.get("obstacle")
    row["collision_t"], row["collision_x"], row["collision_y"] = (collision.get(k) for k in ("t", "x", "y"))
    row["planner_type"] = metrics.get("planner_type", metrics["planner"])
    row["seed"] = metrics.get("seed")
    if (
        "repetition" in metrics
    ):  # a repetition (rows of other runs keep their keys: their files stay as they were)
        row["repetition"] = metrics["repetition"]
    row["run_index"] = result.get("index")
    row["expectations"] = expectations_verdict(result.get("expectations_checked", 0), result["failures"])
    row["expectations_failed"] = [failure_text(f) for f in result["failures"]]
    row["planner_params"] = metrics["planner_params"]
    return row


# A run nothing was expected of is neither a pass nor a failure: it is marked, never silently green.
NO_EXPECTATIONS = "none"


def expectations_verdict(checked: int, failures: Sequence[Any]) -> str:
    """`failed`, `met`, or `none` when the run had no expectation to check."""
    if failures:
        return "failed"
    return "met" if checked else NO_EXPECTATIONS


def failure_text(failure: dict[str, Any]) -> str:
    """An unmet expectation in the words of the scenario file: `reached: expected true, measured false`
    (YAML's true/false/null, not Python's True/False/None)."""
    from apfcli.expectations import bound_of

    condition = failure["condition"]
    note = f" ({failure['note']})" if failure.get("note") else ""
    expected, measured = yaml_scalar(failure["expected"]), yaml_scalar(failure["measured"])
    return f"{condition}: expected {bound_of(condition)}{expected}, measured {measured}{note}"


def yaml_scalar(value: Any) -> str:
    """A value as a YAML file would spell it."""
    if value is None:
        return "null"
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if value != value:
            return ".nan"
        if value in (float("inf"), float("-inf")):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    if isinstance(value, str):
        return value
    return json.dumps(json_ready(value))


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "; ".join(str(v) for v in value)
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    return str(value)


def rows_csv(rows: Sequence[dict[str, Any]], columns: Sequence[str] = SUMMARY_COLUMNS) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_csv_value(row.get(column)) for column in columns])
    return buffer.getvalue()


def write_summary(
    folder: Path, rows: Sequence[dict[str, Any]], invalid: Sequence[Any], extra: dict | None = None
) -> None:
    """summary.csv and summary.json (one row per run, every deterministic metric, plus the files that did
    not validate), and timing.csv (the wall-clock costs of the same runs)."""
    write_text(folder / "summary.csv", rows_csv(rows, summary_columns(rows)))
    write_text(folder / "timing.csv", rows_csv(rows, TIMING_FILE_COLUMNS))
    write_json(
        folder / "summary.json",
        {
            "apf_version": __version__,
            **(extra or {}),
            "runs": [deterministic(row) for row in rows],
            "invalid_files": [{"file": f.source, "problems": f.problems} for f in invalid],
        },
    )


def deterministic(row: dict[str, Any]) -> dict[str, Any]:
    """A summary row without its wall-clock costs."""
    return {key: value for key, value in row.items() if key not in TIMING_COLUMNS}


# ---------------------------------------------------------------------------------------------------------
# Aggregates on disk: per scenario x planner over its runs (docs/metrics.md, "Aggregates")

AGGREGATE_FILES = ("aggregate.csv", "aggregate.json")


def aggregate_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One flat row per scenario x planner (apfcli.statistics.aggregate), in order of first appearance."""
    from apfcli.statistics import aggregate as aggregates_of

    return [a.flat() for a in aggregates_of(rows)]


def write_aggregates(folder: Path, rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """aggregate.csv and aggregate.json over the run rows ``rows``; returns the aggregate rows."""
    from apfcli.statistics import AGGREGATE_COLUMNS

    flat = aggregate_rows(rows)
    write_text(folder / "aggregate.csv", rows_csv(flat, AGGREGATE_COLUMNS))
    write_json(folder / "aggregate.json", {"apf_version": __version__, "aggregates": flat})
    return flat


# ---------------------------------------------------------------------------------------------------------
# Aggregates per planner (the printed table)


@dataclass(frozen=True)
class PlannerAggregate:
    planner: str
    runs: int
    successes: int
    collisions: int
    ratio_median: float | None
    ratio_iqr: float | None
    time_median: float | None
    time_iqr: float | None

    @property
    def success_rate(self) -> float:
        return self.successes / self.runs if self.runs else 0.0


def _median_iqr(values: list[float]) -> tuple[float | None, float | None]:
    if not values:
        return None, None
    q1, median, q3 = np.percentile(values, [25, 50, 75])
    return float(median), float(q3 - q1)


def aggregate(rows: Sequence[dict[str, Any]]) -> list[PlannerAggregate]:
    """Success rate (with n), medians and IQRs of path-length ratio and time over successes, collisions."""
    planners = list(dict.fromkeys(row["planner"] for row in rows))
    out = []
    for planner in planners:
        mine = [row for row in rows if row["planner"] == planner]
        successes = [row for row in mine if row["reached"]]
        ratio = _median_iqr(
            [row["path_length_ratio"] for row in successes if row["path_length_ratio"] is not None]
        )
        time = _median_iqr([row["time"] for row in successes])
        collisions = sum(1 for row in mine if row["status"] == "collision")
        out.append(PlannerAggregate(planner, len(mine), len(successes), collisions, *ratio, *time))
    return out


# ---------------------------------------------------------------------------------------------------------
# JUnit XML


SKIPPED_MESSAGE = (
    "no expectations: the scenario has no `expect` entry for this planner "
    "(add one, or run with --require collision_free,reached)"
)


def junit_xml(rows: Sequence[dict[str, Any]], invalid: Sequence[Any], suite_name: str = "apf") -> str:
    """One testcase per scenario × planner (a failure per unmet expectation, metrics as properties), and
    one erroring testcase per scenario file that does not validate."""
    from xml.etree import ElementTree as ET

    failures = sum(1 for row in rows if row["expectations_failed"])
    skipped = sum(1 for row in rows if row.get("expectations") == NO_EXPECTATIONS)
    suites = ET.Element("testsuites", name=suite_name)
    suite = ET.SubElement(
        suites,
        "testsuite",
        name=suite_name,
        tests=str(len(rows) + len(invalid)),
        failures=str(failures),
        errors=str(len(invalid)),
        skipped=str(skipped),
        time=f"{sum(row['wall_time'] for row in rows):.3f}",
    )
    suites.set("tests", suite.get("tests"))
    suites.set("failures", suite.get("failures"))
    suites.set("errors", suite.get("errors"))
    suites.set("skipped", suite.get("skipped"))
    for row in rows:
        case = ET.SubElement(
            suite,
            "testcase",
            classname=row["file"],
            name=f"{row['scenario']}[{row['planner']}]",
            time=f"{row['wall_time']:.3f}",
        )
        properties = ET.SubElement(case, "properties")
        for key in METRIC_COLUMNS + ("scenario_hash",):
            ET.SubElement(properties, "property", name=key, value=_csv_value(row.get(key)))
        for text in row["expectations_failed"]:
            failure = ET.SubElement(case, "failure", message=text, type="expectation")
            failure.text = text
        if row.get("expectations") == NO_EXPECTATIONS:
            # Ran, but nothing was checked: CI shows it as skipped rather than passed.
            ET.SubElement(case, "skipped", message=SKIPPED_MESSAGE)
    for bad in invalid:
        case = ET.SubElement(
            suite, "testcase", classname=bad.source, name=f"{Path(bad.source).name}[validate]", time="0"
        )
        error = ET.SubElement(case, "error", message="invalid scenario file", type="ScenarioError")
        error.text = "\n".join(bad.problems)
    ET.indent(suites)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(suites, encoding="unicode") + "\n"


def write_junit(path: Path, rows: Sequence[dict[str, Any]], invalid: Sequence[Any]) -> None:
    write_text(path, junit_xml(rows, invalid))


# ---------------------------------------------------------------------------------------------------------
# SQLite

DB_SCHEMA = """
CREATE TABLE IF NOT EXISTS experiments (
    id INTEGER PRIMARY KEY,
    started_at TEXT NOT NULL,        -- UTC, ISO 8601
    host TEXT NOT NULL,
    platform TEXT NOT NULL,
    apf_version TEXT NOT NULL,
    command TEXT NOT NULL,
    backend TEXT NOT NULL,
    workers INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY,
    experiment_id INTEGER NOT NULL REFERENCES experiments(id),
    scenario_file TEXT NOT NULL,
    scenario TEXT NOT NULL,
    scenario_hash TEXT NOT NULL,
    planner TEXT NOT NULL,
    planner_params TEXT NOT NULL,    -- JSON
    status TEXT NOT NULL,
    reached INTEGER NOT NULL,
    collision_free INTEGER NOT NULL,
    targets_reached INTEGER NOT NULL,
    targets_total INTEGER NOT NULL,
    time REAL NOT NULL,
    path_length REAL NOT NULL,
    shortest_path_length REAL,
    path_length_ratio REAL,
    min_clearance REAL NOT NULL,
    min_clearance_static REAL NOT NULL,
    min_clearance_moving REAL,
    smoothness REAL NOT NULL,
    oscillations INTEGER NOT NULL,
    escapes INTEGER NOT NULL,
    steps INTEGER NOT NULL,
    wall_time REAL NOT NULL,
    step_time_us REAL NOT NULL,
    collision_obstacle TEXT,
    expectations_failed TEXT NOT NULL,  -- JSON list
    planner_type TEXT,               -- the registered planner behind the label in `planner`
    path_length_straightened REAL,   -- when the path was straightened
    planner_step_us REAL,
    sim_step_us REAL,
    collision_t REAL,                -- the first contact: time and the robot centre's place
    collision_x REAL,
    collision_y REAL,
    seed INTEGER,                    -- the repetition's seed, when the run is a repetition
    run_index INTEGER,               -- the run's place in the batch: ORDER BY run_index is scenario order
    repetition INTEGER,              -- the repetition's number (0-based), when the run is a repetition
    run_key TEXT                     -- the run's identity on disk (run_key()): a run is recorded once
);
CREATE INDEX IF NOT EXISTS runs_by_planner ON runs (planner, scenario_hash);
CREATE TABLE IF NOT EXISTS aggregates (
    id INTEGER PRIMARY KEY,
    experiment_id INTEGER NOT NULL REFERENCES experiments(id),
    scenario TEXT NOT NULL,
    planner TEXT NOT NULL,
    n INTEGER NOT NULL,
    success_rate REAL NOT NULL,
    success_low REAL NOT NULL,       -- Wilson 95 %
    success_high REAL NOT NULL,
    collision_rate REAL NOT NULL,
    stuck_rate REAL NOT NULL,
    timeout_rate REAL NOT NULL,
    path_length_ratio_n INTEGER NOT NULL,  -- then median, IQR and bootstrap 95 % interval of the median
    path_length_ratio_median REAL,
    path_length_ratio_iqr REAL,
    path_length_ratio_ci_low REAL,
    path_length_ratio_ci_high REAL,
    time_n INTEGER NOT NULL,
    time_median REAL,
    time_iqr REAL,
    time_ci_low REAL,
    time_ci_high REAL,
    min_clearance_n INTEGER NOT NULL,
    min_clearance_median REAL,
    min_clearance_iqr REAL,
    min_clearance_ci_low REAL,
    min_clearance_ci_high REAL
);
"""
_DB_RUN_COLUMNS = (
    ("scenario_file", "file"),
    ("scenario", "scenario"),
    ("scenario_hash", "scenario_hash"),
    ("planner", "planner"),
    ("planner_params", "planner_params"),
    *((c, c) for c in METRIC_COLUMNS),
    ("wall_time", "wall_time"),
    ("step_time_us", "step_time_us"),
    ("collision_obstacle", "collision_obstacle"),
    ("expectations_failed", "expectations_failed"),
    ("planner_type", "planner_type"),
    ("path_length_straightened", "path_length_straightened"),
    ("planner_step_us", "planner_step_us"),
    ("sim_step_us", "sim_step_us"),
    ("collision_t", "collision_t"),
    ("collision_x", "collision_x"),
    ("collision_y", "collision_y"),
    ("seed", "seed"),
    ("run_index", "run_index"),
    ("repetition", "repetition"),
    ("run_key", "run_key"),
)
# Columns added after the first release, with their types: an older database gains them on opening.
_ADDED_RUN_COLUMNS = {
    "planner_type": "TEXT",
    "path_length_straightened": "REAL",
    "planner_step_us": "REAL",
    "sim_step_us": "REAL",
    "collision_t": "REAL",
    "collision_x": "REAL",
    "collision_y": "REAL",
    "seed": "INTEGER",
    "run_index": "INTEGER",
    "repetition": "INTEGER",
    "run_key": "TEXT",
}


def run_key(out: Path, folder: Path) -> str:
    """A finished run's identity: a digest of its folder (relative to OUT) and the bytes of its timing.json
    and metrics.json, the last files it writes. Another execution of the same job differs in its measured
    times, so only the same run on disk has the same key."""
    digest = hashlib.sha256(folder.relative_to(out).as_posix().encode())
    for name in ("timing.json", "metrics.json"):
        digest.update(b"\0" + (folder / name).read_bytes())
    return digest.hexdigest()


class ResultsDatabase:
    """An SQLite file that batches append to: one experiment per batch, one row per run, committed as
    each run finishes (an interrupted batch keeps its finished runs)."""

    def __init__(self, path: Path, command: str, backend: str, workers: int):
        path.parent.mkdir(parents=True, exist_ok=True)
        self.connection = sqlite3.connect(path)
        self.connection.executescript(DB_SCHEMA)
        present = {row[1] for row in self.connection.execute("PRAGMA table_info(runs)")}
        for name, kind in _ADDED_RUN_COLUMNS.items():
            if name not in present:
                self.connection.execute(f"ALTER TABLE runs ADD COLUMN {name} {kind}")
        # a run is recorded once: resuming after an interrupt between its files and its row adds the row,
        # and never a second one (rows written before run_key existed have NULL keys, which never clash)
        self.connection.execute("CREATE UNIQUE INDEX IF NOT EXISTS runs_by_key ON runs (run_key)")
        self.connection.commit()
        self._experiment = (command, backend, workers)
        self.experiment_id: int | None = (
            None  # created with the first run: a batch with nothing to do adds none
        )

    def _start_experiment(self) -> int:
        command, backend, workers = self._experiment
        cursor = self.connection.execute(
            "INSERT INTO experiments (started_at, host, platform, apf_version, command, backend, workers) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            (
                datetime.now(timezone.utc).isoformat(timespec="seconds"),
                socket.gethostname(),
                platform.platform(),
                __version__,
                command,
                backend,
                workers,
            ),
        )
        self.connection.commit()
        return int(cursor.lastrowid)

    def has(self, key: str) -> bool:
        return self.connection.execute("SELECT 1 FROM runs WHERE run_key = ?", (key,)).fetchone() is not None

    def add(self, row: dict[str, Any], key: str | None = None) -> None:
        """Record a run (``key``: its :func:`run_key`); a run already recorded is not added again."""
        if key is not None:
            if self.has(key):
                return
            row = {**row, "run_key": key}
        if self.experiment_id is None:
            self.experiment_id = self._start_experiment()
        values = []
        for _, key in _DB_RUN_COLUMNS:
            value = json_ready(row.get(key))
            if isinstance(value, (dict, list)):
                value = json.dumps(value, sort_keys=True)
            values.append(value)
        names = ", ".join(name for name, _ in _DB_RUN_COLUMNS)
        marks = ", ".join("?" for _ in _DB_RUN_COLUMNS)
        self.connection.execute(
            f"INSERT INTO runs (experiment_id, {names}) VALUES (?, {marks})", (self.experiment_id, *values)
        )
        self.connection.commit()

    def add_aggregates(self, aggregates: Sequence[dict[str, Any]]) -> None:
        """The aggregates of this experiment's runs (aggregate_rows), once its runs are in."""
        from apfcli.statistics import AGGREGATE_COLUMNS

        if not aggregates:
            return
        if self.experiment_id is None:
            self.experiment_id = self._start_experiment()
        names = ", ".join(AGGREGATE_COLUMNS)
        marks = ", ".join("?" for _ in AGGREGATE_COLUMNS)
        self.connection.executemany(
            f"INSERT INTO aggregates (experiment_id, {names}) VALUES (?, {marks})",
            [(self.experiment_id, *(json_ready(a[c]) for c in AGGREGATE_COLUMNS)) for a in aggregates],
        )
        self.connection.commit()

    def close(self) -> None:
        self.connection.close()
