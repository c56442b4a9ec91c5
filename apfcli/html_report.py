"""One self-contained HTML page over result folders of `apf batch`, `apf compare` and `apf run`.

The page works offline: no script, style sheet or font from the network, every picture inline as a data
URI (small WebP thumbnails in the run table, larger pictures in the per-run cards). It holds the run table
(sortable by a click on a header, filterable by planner, status and scenario), the per-planner aggregate,
the failures first (each with its picture and the unmet expectations with their measured values), and a
card per run (path, time series from trajectory.csv, metrics, the scenario's description and the planner's
parameters). Large batches stay usable: the cards are closed `<details>` elements (those of failed runs
start open while there are at most ``OPEN_FAILED_CARDS_MAX``), and past ``FULL_PICTURES_MAX_RUNS`` runs
only failed runs carry their full picture inline; the others link to the picture beside the report.
A report of 1 008 runs with pictures is about 18 MB and opens in headless Chromium in a few seconds.

This module reads result folders only (summary.json, compare.csv, metrics.json, timing.json,
trajectory.csv, path.png), so the OMPL export (`apfcli.ompl_log`) shares its reader, ``read_results``.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from apfcli import __version__

STATUSES = ("reached", "collision", "stuck", "timeout")
THUMBNAIL_WIDTH = 160
CARD_PICTURE_WIDTH = 900
FAILURE_PICTURE_WIDTH = 480
# Beyond this many runs the page would grow by ~30 kB per run for pictures few readers open: only the
# failed runs keep theirs inline; the others link to path.png beside the report.
FULL_PICTURES_MAX_RUNS = 400
SERIES_POINTS = 300  # samples per time series drawn in a card
OPEN_FAILED_CARDS_MAX = 20  # the cards of failed runs start open, unless there are more than this many


class ResultsError(Exception):
    """A results path that cannot be read: names the file and what is wrong with it."""


# ---------------------------------------------------------------------------------------------------------
# Reading result folders


@dataclass
class ScenarioInfo:
    """What the report and the OMPL log take from the scenario file, when it can still be read."""

    description: str = ""
    goal: tuple[float, float] | None = None
    max_time: float | None = None
    note: str = ""  # why the file's information is missing or may not describe the run


@dataclass
class RunResult:
    scenario: str
    planner: str  # the label: what tables and folders call the run
    planner_type: str
    source: str  # the scenario file as recorded by the command, "" when unknown
    metrics: dict[str, Any]
    timing: dict[str, Any] | None
    failures: list[str] | None  # unmet expectations; None: not checked (a run folder without a summary)
    folder: Path | None  # the run folder, None when it is missing or holds another run's results
    info: ScenarioInfo = field(default_factory=ScenarioInfo)

    @property
    def failed(self) -> bool:
        return bool(self.failures)

    @property
    def picture(self) -> Path | None:
        if self.folder is None:
            return None
        path = self.folder / "path.png"
        return path if path.is_file() else None

    @property
    def trajectory(self) -> Path | None:
        if self.folder is None:
            return None
        path = self.folder / "trajectory.csv"
        return path if path.is_file() else None


@dataclass
class InvalidFile:
    source: str
    problems: list[str]


@dataclass
class Results:
    runs: list[RunResult] = field(default_factory=list)
    invalid: list[InvalidFile] = field(default_factory=list)
    sources: list[Path] = field(default_factory=list)  # the summaries and run folders read
    incomplete: list[Path] = field(default_factory=list)  # summaries of interrupted batches
    figures: list[tuple[str, Path]] = field(default_factory=list)  # (title, picture) made by apf compare
    notes: list[str] = field(default_factory=list)  # what was left out or may be stale, and why


def _compare_figures(compare_csv: Path) -> list[tuple[str, Path]]:
    """apf compare's overlay of every path (beside compare.csv) and its aggregate box plots."""
    found = []
    overlay = compare_csv.with_name("compare.png")
    if overlay.is_file():
        found.append((f"{compare_csv.parent.name}: every planner's path", overlay))
    repeated = compare_csv.with_name("aggregate.png")  # with repetitions: this scenario's box plots
    if repeated.is_file():
        found.append((f"{compare_csv.parent.name}: the metrics per planner over the repetitions", repeated))
    aggregate = compare_csv.parent.parent / "compare" / "aggregate.png"
    if aggregate.is_file() and compare_csv.parent.name in _aggregate_scenarios(aggregate.with_suffix(".csv")):
        found.append(("apf compare: the metrics per planner", aggregate))
    return found


def _aggregate_scenarios(aggregate_csv: Path) -> set[str]:
    """The scenarios whose runs the box plots of apf compare cover (an older compare's are not ours):
    the `scenario` column of its aggregate.csv (per scenario x planner; per run before 0.2's runs.csv)."""
    try:
        with aggregate_csv.open(encoding="utf-8", newline="") as f:
            return {row.get("scenario", "") for row in csv.DictReader(f)}
    except OSError:
        return set()


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise ResultsError(f"{path}: {error.strerror or error}") from None
    except ValueError as error:
        raise ResultsError(f"{path}: not valid JSON ({error})") from None


def _run_metrics(path: Path) -> dict[str, Any]:
    metrics = _read_json(path)
    missing = [
        key
        for key in ("scenario", "planner", "status")
        if not isinstance(metrics, dict) or key not in metrics
    ]
    if missing:
        raise ResultsError(f"{path}: not an apf metrics.json (no {', '.join(missing)})")
    return metrics


def _timing(folder: Path) -> dict[str, Any] | None:
    path = folder / "timing.json"
    return _read_json(path) if path.is_file() else None


def _from_folder(root: Path, row: dict[str, Any], where: Path, failures: list[str] | None) -> RunResult:
    """A run named by a summary row, with the full metrics of its folder when the folder holds that run."""
    for key in ("scenario", "planner"):
        if not isinstance(row.get(key), str):
            raise ResultsError(f"{where}: a run without a {key} name")
    folder = root / row["scenario"] / row["planner"]
    repetition = row.get("repetition")
    if repetition not in (None, ""):  # one of several repetitions: its own folder (docs/cli.md)
        from apfcli.app.jobs import REPETITION_FOLDER

        try:
            own = folder / REPETITION_FOLDER.format(int(repetition))
        except (TypeError, ValueError):
            raise ResultsError(f"{where}: repetition {repetition!r} is not an integer") from None
        folder = own if own.is_dir() else folder
    metrics_path = folder / "metrics.json"
    metrics: dict[str, Any] = dict(row)
    run_folder: Path | None = None
    if metrics_path.is_file():
        from_folder = _run_metrics(metrics_path)
        # A later run into the same folder (another batch, other parameters) is not this run.
        if all(from_folder.get(key) == row[key] for key in ("scenario_hash", "planner_params") if key in row):
            metrics = from_folder
            run_folder = folder
    return RunResult(
        scenario=row["scenario"],
        planner=row["planner"],
        planner_type=str(metrics.get("planner_type") or row["planner"]),
        source=str(row.get("file") or ""),
        metrics=metrics,
        timing=_timing(folder) if run_folder else None,
        failures=failures,
        folder=run_folder,
    )


def _read_summary(path: Path, results: Results) -> list[RunResult]:
    data = _read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("runs"), list):
        raise ResultsError(f"{path}: not an apf summary.json (no runs list)")
    root = path.parent.parent
    runs = []
    for index, row in enumerate(data["runs"]):
        if not isinstance(row, dict):
            raise ResultsError(f"{path}: runs[{index}] is not an object")
        run = _from_folder(root, row, path, [str(f) for f in row.get("expectations_failed") or []])
        if run.folder is None:
            results.notes.append(
                f"{path}: {run.scenario} · {run.planner}: the run folder is missing or holds a later run; "
                "its metrics are the summary's, without pictures or trajectory"
            )
        runs.append(run)
    for bad in data.get("invalid_files") or []:
        results.invalid.append(
            InvalidFile(str(bad.get("file", "?")), [str(p) for p in bad.get("problems", [])])
        )
    if data.get("complete") is False:
        results.incomplete.append(path)
    return runs


def _read_compare_csv(path: Path, results: Results) -> list[RunResult]:
    try:
        with path.open(encoding="utf-8", newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as error:
        raise ResultsError(f"{path}: {error.strerror or error}") from None
    runs = []
    for line, row in enumerate(rows, start=2):
        if not row.get("scenario") or not row.get("planner"):
            raise ResultsError(f"{path}:{line}: not an apf compare.csv row (no scenario or planner)")
        try:
            params = json.loads(row.get("planner_params") or "null")
        except ValueError:
            raise ResultsError(f"{path}:{line}: planner_params is not JSON") from None
        # The CSV's numbers are rounded to 6 digits: the metrics come from the run folder; the CSV gives
        # the scenario file, the run's identity (hash, parameters) and the unmet expectations.
        plain = {"scenario": row["scenario"], "planner": row["planner"], "file": row.get("file", "")}
        if row.get("scenario_hash"):
            plain["scenario_hash"] = row["scenario_hash"]
        if row.get("repetition"):
            plain["repetition"] = row["repetition"]
        if params is not None:
            plain["planner_params"] = params
        failed = [text for text in (row.get("expectations_failed") or "").split("; ") if text]
        run = _from_folder(path.parent.parent, plain, path, failed)
        if run.folder is None:
            results.notes.append(
                f"{path}:{line}: {row['scenario']} · {row['planner']} left out: its run folder is missing "
                "or holds a later run (other scenario content or parameters)"
            )
            continue
        runs.append(run)
    return runs


def _read_run_folder(folder: Path) -> RunResult:
    metrics = _run_metrics(folder / "metrics.json")
    return RunResult(
        scenario=str(metrics["scenario"]),
        planner=str(metrics["planner"]),
        planner_type=str(metrics.get("planner_type") or metrics["planner"]),
        source="",
        metrics=metrics,
        timing=_timing(folder),
        failures=None,
        folder=folder,
    )


def _summaries_in(folder: Path) -> list[Path]:
    """summary.json of batches and compare.csv of compares, in OUT or in OUT/<name>/ (sorted)."""
    found = []
    for pattern in ("summary.json", "*/summary.json", "compare.csv", "*/compare.csv"):
        found.extend(sorted(folder.glob(pattern)))
    return found


def read_results(paths: list[Path]) -> Results:
    """The runs under the given paths: output folders of `apf batch` or `apf compare` (their summaries
    name the runs and the unmet expectations), summary.json or compare.csv files, or run folders of
    `apf run` (metrics.json; expectations not checked). A run reached twice is read once."""
    results = Results()
    seen: set[tuple[str, str, str]] = set()

    def add(runs: list[RunResult], source: Path) -> None:
        results.sources.append(source)
        if source.name == "compare.csv":
            for figure in _compare_figures(source):
                if figure not in results.figures:
                    results.figures.append(figure)
        for run in runs:
            key = (str(run.folder.resolve()) if run.folder else str(source), run.scenario, run.planner)
            if key not in seen:
                seen.add(key)
                results.runs.append(run)

    for path in paths:
        if not path.exists():
            raise ResultsError(f"{path}: no such file or folder")
        if path.is_file():
            if path.name.endswith(".json") and path.name != "metrics.json":
                add(_read_summary(path, results), path)
            elif path.suffix == ".csv":
                add(_read_compare_csv(path, results), path)
            elif path.name == "metrics.json":
                add([_read_run_folder(path.parent)], path.parent)
            else:
                raise ResultsError(f"{path}: not a summary.json, compare.csv or metrics.json")
            continue
        summaries = _summaries_in(path)
        if summaries:
            for summary in summaries:
                if summary.suffix == ".json":
                    add(_read_summary(summary, results), summary)
                else:
                    add(_read_compare_csv(summary, results), summary)
            continue
        folders = sorted(p.parent for p in path.rglob("metrics.json"))
        if not folders:
            raise ResultsError(
                f"{path}: no apf results here (no summary.json, compare.csv or metrics.json); give the --out "
                "folder of apf batch, compare or run"
            )
        for folder in folders:
            add([_read_run_folder(folder)], folder)
    if not results.runs and not results.invalid:
        raise ResultsError(f"{', '.join(str(p) for p in paths)}: the results hold no run")
    _attach_scenario_info(results.runs)
    return results


def _attach_scenario_info(runs: list[RunResult]) -> None:
    """Description, goal and time limit from each scenario file, read once per file."""
    cache: dict[tuple[str, str, str], ScenarioInfo] = {}
    for run in runs:
        root = run.folder.parent.parent if run.folder is not None else None
        key = (run.source, str(run.metrics.get("scenario_hash")), str(root))
        if key not in cache:
            cache[key] = scenario_info(run.source, run.metrics.get("scenario_hash"), root)
        run.info = cache[key]


def _candidates(source: str, results_root: Path | None) -> list[Path]:
    """Where a scenario file recorded as ``source`` may be: as recorded (from here), and, for a relative
    path, from the folders above the results (the command that made them ran in one of them)."""
    path = Path(source)
    if path.is_absolute() or results_root is None:
        return [path]
    bases = [results_root.resolve(), *list(results_root.resolve().parents)[:4]]
    return list(dict.fromkeys([path, *(base / path for base in bases)]))


def scenario_info(source: str, expected_hash: str | None, results_root: Path | None = None) -> ScenarioInfo:
    """What the scenario file says, from the first candidate file whose content is the run's (by hash);
    from another candidate with a note when none is."""
    from apfcli.app.jobs import scenario_hash
    from apfcli.scenario import ScenarioError, load_scenario

    if not source:
        return ScenarioInfo(note="the scenario file is not recorded with this run")
    changed: ScenarioInfo | None = None
    for path in _candidates(source, results_root):
        if not path.is_file():
            continue
        try:
            scenario = load_scenario(path)
        except ScenarioError:
            changed = changed or ScenarioInfo(note=f"{path}: the scenario file no longer validates")
            continue
        info = ScenarioInfo(
            description=scenario.description.strip(),
            goal=(float(scenario.targets[-1].position[0]), float(scenario.targets[-1].position[1])),
            max_time=float(scenario.sim.max_time),
        )
        if not expected_hash or scenario_hash(scenario) == expected_hash:
            return info
        if changed is None or changed.goal is None:
            info.note = f"{path} has changed since this run (or the run overrode fields with --set)"
            changed = info
    return changed or ScenarioInfo(note=f"{source}: the scenario file is not here any more")


# ---------------------------------------------------------------------------------------------------------
# Trajectories and pictures


@dataclass
class Series:
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    speed: np.ndarray
    clearance: np.ndarray


def read_trajectory(path: Path) -> Series:
    """The numeric columns of a trajectory.csv that the report and the OMPL log use."""
    wanted = ("t", "x", "y", "speed", "clearance")
    try:
        with path.open(encoding="utf-8", newline="") as f:
            reader = csv.reader(f)
            header = next(reader, [])
            missing = [name for name in wanted if name not in header]
            if missing:
                raise ResultsError(f"{path}: no column {', '.join(missing)} in the header")
            columns = [header.index(name) for name in wanted]
            values = [[float(row[c]) for c in columns] for row in reader if row]
    except OSError as error:
        raise ResultsError(f"{path}: {error.strerror or error}") from None
    except (ValueError, IndexError) as error:
        raise ResultsError(f"{path}: a row that is not numbers where expected ({error})") from None
    data = np.array(values, dtype=float).reshape(-1, len(wanted))
    return Series(*(data[:, k] for k in range(len(wanted))))


def sample_indices(count: int, samples: int) -> np.ndarray:
    """At most ``samples`` row indices spread evenly over ``count`` rows, the first and last included."""
    if count <= samples:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, samples).round().astype(int))


def _image_data_uri(path: Path, width: int) -> str:
    from PIL import Image, features

    with Image.open(path) as image:
        picture = image.convert("RGB")
    picture.thumbnail((width, width * 4))
    buffer = io.BytesIO()
    if features.check("webp"):
        picture.save(buffer, "WEBP", quality=75, method=4)
        kind = "webp"
    else:  # pragma: no cover - Pillow's wheels include WebP
        picture.save(buffer, "PNG", optimize=True)
        kind = "png"
    return f"data:image/{kind};base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _polyline(
    xs: np.ndarray, ys: np.ndarray, box: tuple[float, float, float, float], same_scale: bool
) -> str:
    """SVG points for the values mapped into box (left, top, width, height), y upwards; with
    ``same_scale`` both axes share one scale, so that a path keeps its shape."""
    left, top, width, height = box
    xmin, ymin = float(np.min(xs)), float(np.min(ys))
    dx, dy = float(np.max(xs)) - xmin, float(np.max(ys)) - ymin
    sx = width / dx if dx > 0 else 0.0
    sy = height / dy if dy > 0 else 0.0
    if same_scale:
        sx = sy = min(s for s in (sx, sy) if s > 0) if max(sx, sy) > 0 else 0.0
    return " ".join(
        f"{left + (x - xmin) * sx:.1f},{top + height - (y - ymin) * sy:.1f}"
        for x, y in zip(xs, ys, strict=True)
    )


def _path_svg(series: Series, width: int, height: int) -> str:
    """The path alone (no scene): drawn when the run folder has no path.png (batch without --plots)."""
    if len(series.t) == 0:
        return ""
    pad = 6
    index = sample_indices(len(series.t), 400)
    points = _polyline(series.x[index], series.y[index], (pad, pad, width - 2 * pad, height - 2 * pad), True)
    first, last = points.split(" ")[0].split(","), points.split(" ")[-1].split(",")
    return (
        f'<svg class="path" viewBox="0 0 {width} {height}" width="{width}" height="{height}" role="img" '
        'aria-label="path (no path.png: run with plots for the scene)">'
        f'<rect width="{width}" height="{height}" fill="#fafafa" stroke="#ccc"/>'
        f'<polyline points="{points}" fill="none" stroke="#1f77b4" stroke-width="1.5"/>'
        f'<circle cx="{first[0]}" cy="{first[1]}" r="3" fill="#2ca02c"/>'
        f'<circle cx="{last[0]}" cy="{last[1]}" r="3" fill="#d62728"/></svg>'
    )


def _series_svg(
    name: str, unit: str, t: np.ndarray, values: np.ndarray, width: int = 300, height: int = 90
) -> str:
    finite = np.isfinite(values)
    if not finite.any():
        return ""
    t, values = t[finite], values[finite]
    left, bottom, top = 34, 16, 14
    box = (left, top, width - left - 6, height - top - bottom)
    points = _polyline(t, values, box, False)
    low, high = float(values.min()), float(values.max())
    return (
        f'<svg class="series" viewBox="0 0 {width} {height}" width="{width}" height="{height}" role="img" '
        f'aria-label="{html.escape(name)} over time">'
        f'<text x="{left}" y="10" class="lbl">{html.escape(name)} ({unit})</text>'
        f'<text x="{left - 3}" y="{top + 4}" class="ax" text-anchor="end">{_num(high, 3)}</text>'
        f'<text x="{left - 3}" y="{height - bottom}" class="ax" text-anchor="end">{_num(low, 3)}</text>'
        f'<text x="{width - 6}" y="{height - 3}" class="ax" text-anchor="end">{_num(float(t[-1]), 4)} s</text>'
        f'<line x1="{left}" y1="{height - bottom}" x2="{width - 6}" y2="{height - bottom}" stroke="#bbb"/>'
        f'<polyline points="{points}" fill="none" stroke="#1f77b4" stroke-width="1.2"/></svg>'
    )


# ---------------------------------------------------------------------------------------------------------
# Numbers


def _num(value: Any, digits: int = 4) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return "–"
        return f"{value:.{digits}g}"
    return str(value)


def _sort_value(value: Any) -> str:
    """What the table sorts by: the full number (so that sorting is exact), '' for none."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    return repr(value) if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class PlannerSummary:
    planner: str
    runs: int
    reached: int
    collisions: int
    failed: int  # runs with unmet expectations
    ratio_median: float | None
    ratio_iqr: float | None
    time_median: float | None
    time_iqr: float | None
    clearance_median: float | None


def _median_iqr(values: list[float]) -> tuple[float | None, float | None]:
    if not values:
        return None, None
    q1, median, q3 = np.percentile(values, [25, 50, 75])
    return float(median), float(q3 - q1)


def planner_summaries(runs: list[RunResult]) -> list[PlannerSummary]:
    """Per planner label: success rate, collisions, unmet expectations, and medians (IQR) of path-length
    ratio and time over the runs that reached the goal, median minimum clearance over all runs."""
    out = []
    for planner in dict.fromkeys(run.planner for run in runs):
        mine = [run.metrics for run in runs if run.planner == planner]
        reached = [m for m in mine if m.get("reached")]
        ratio = _median_iqr(
            [m["path_length_ratio"] for m in reached if m.get("path_length_ratio") is not None]
        )
        time = _median_iqr([m["time"] for m in reached if m.get("time") is not None])
        clearance = _median_iqr([m["min_clearance"] for m in mine if m.get("min_clearance") is not None])[0]
        out.append(
            PlannerSummary(
                planner,
                len(mine),
                len(reached),
                sum(1 for m in mine if m.get("status") == "collision"),
                sum(1 for run in runs if run.planner == planner and run.failed),
                *ratio,
                *time,
                clearance,
            )
        )
    return out


# ---------------------------------------------------------------------------------------------------------
# The page

TABLE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    # (metric key, header, title)
    ("time", "time s", "time to the goal or to the end of the run (simulated s)"),
    ("path_length", "path m", "length of the path driven"),
    ("path_length_ratio", "× shortest", "path length / shortest collision-free path (runs that reached)"),
    ("min_clearance", "min clr m", "smallest distance to any obstacle over the run"),
    ("smoothness", "deg/m", "total turning per metre"),
    ("oscillations", "osc.", "heading reversals"),
    ("escapes", "escapes", "local-minimum escapes"),
    ("steps", "steps", "simulation steps"),
)

STYLE = """
body{font:14px/1.4 system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0;color:#222;background:#fff}
header{background:#1b2a3a;color:#fff;padding:12px 20px}
header h1{margin:0;font-size:20px} header p{margin:4px 0 0;color:#cfd8e3}
header code{color:#fff;background:#2c3e52;padding:1px 4px;border-radius:3px}
main{padding:8px 20px 40px}
h2{font-size:17px;margin:22px 0 8px;border-bottom:1px solid #ddd;padding-bottom:3px}
table{border-collapse:collapse;font-variant-numeric:tabular-nums}
th,td{padding:3px 8px;border-bottom:1px solid #eee;text-align:right;vertical-align:middle}
th{background:#f4f6f8;white-space:nowrap} #runs th{position:sticky;top:0;z-index:1}
#runs th{cursor:pointer;user-select:none} #runs th:hover{background:#e6ebf0}
#runs th.asc::after{content:" ▲"} #runs th.desc::after{content:" ▼"}
td.l,th.l{text-align:left} td.name{white-space:nowrap}
.st{font-weight:600} .reached{color:#1a7f37} .collision{color:#c62828} .stuck,.timeout{color:#b26a00}
.bad{background:#fff3f3} .fail{color:#c62828}
img.thumb,svg.thumb{width:120px;height:80px;object-fit:contain;display:block}
.filters{margin:6px 0 10px;display:flex;gap:14px;flex-wrap:wrap;align-items:center}
.filters select,.filters input{font:inherit;padding:2px 4px}
.card{border:1px solid #ddd;border-radius:6px;margin:8px 0;padding:0 10px}
.card>summary{cursor:pointer;padding:6px 0;font-weight:600}
.card .body{display:grid;grid-template-columns:minmax(0,640px) minmax(300px,1fr) minmax(260px,1fr);gap:18px;padding-bottom:10px;align-items:start}
@media (max-width:1100px){.card .body{grid-template-columns:1fr}}
.card img.full{width:100%;max-width:900px;height:auto;border:1px solid #eee}
img.mid{width:480px;max-width:100%;height:auto;display:block;margin-top:6px;border:1px solid #eee}
svg.series{display:block;margin-bottom:4px}
.card table td,.card table th{font-size:13px;padding:1px 6px}
.failure{border-left:4px solid #c62828;background:#fff7f7;padding:6px 10px;margin:8px 0}
.failure ul{margin:4px 0 0 18px;padding:0}
svg .lbl{font-size:11px;fill:#333} svg .ax{font-size:10px;fill:#666}
.muted{color:#666} pre.desc{white-space:pre-wrap;font:inherit;margin:4px 0;max-width:70ch}
.bar{fill:#1a7f37} .barbg{fill:#eee}
"""

SCRIPT = r"""
(function () {
  "use strict";
  var table = document.getElementById("runs");
  var body = table.tBodies[0];
  var rows = Array.prototype.slice.call(body.rows);
  var headers = table.tHead.rows[0].cells;
  function sortBy(column, numeric, descending) {
    // Keys read once per sort (not in the comparator): sorting 1000 rows stays well under a second.
    var sign = descending ? -1 : 1;
    var keyed = rows.map(function (row) {
      var text = row.cells[column].getAttribute("data-v") || "";
      return { row: row, empty: text === "", key: numeric ? Number(text) : text, i: Number(row.dataset.i) };
    });
    keyed.sort(function (a, b) {
      if (a.empty || b.empty) return a.empty === b.empty ? a.i - b.i : (a.empty ? 1 : -1);  // none last
      var c = numeric ? a.key - b.key : (a.key < b.key ? -1 : (a.key > b.key ? 1 : 0));
      return c !== 0 ? sign * c : a.i - b.i;
    });
    rows = keyed.map(function (k) { return k.row; });
    var fragment = document.createDocumentFragment();
    rows.forEach(function (row) { fragment.appendChild(row); });
    body.appendChild(fragment);
  }
  Array.prototype.forEach.call(headers, function (th, column) {
    if (th.dataset.sort === undefined) return;
    th.addEventListener("click", function () {
      var descending = th.classList.contains("asc");
      Array.prototype.forEach.call(headers, function (h) { h.classList.remove("asc", "desc"); });
      th.classList.add(descending ? "desc" : "asc");
      sortBy(column, th.dataset.sort === "num", descending);
    });
  });
  var filters = {
    planner: document.getElementById("f-planner"),
    status: document.getElementById("f-status"),
    scenario: document.getElementById("f-scenario")
  };
  var counter = document.getElementById("shown");
  function applyFilters() {
    var shown = 0;
    rows.forEach(function (row) {
      var visible = Object.keys(filters).every(function (name) {
        var wanted = filters[name].value;
        return wanted === "" || row.dataset[name] === wanted;
      });
      row.hidden = !visible;
      if (visible) shown += 1;
    });
    counter.textContent = String(shown);
  }
  Object.keys(filters).forEach(function (name) { filters[name].addEventListener("change", applyFilters); });
  document.addEventListener("click", function (event) {
    var link = event.target.closest("a[data-card]");
    if (!link) return;
    var card = document.getElementById(link.getAttribute("data-card"));
    if (card) card.open = true;
  });
  applyFilters();
})();
"""


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _status_cell(status: str) -> str:
    return f'<td class="l st {_e(status)}" data-v="{_e(status)}">{_e(status)}</td>'


def _expectation_cell(run: RunResult) -> str:
    if run.failures is None:
        return '<td class="l muted" data-v="">not checked</td>'
    if not run.failures:
        return '<td class="l" data-v="ok">ok</td>'
    text = "; ".join(run.failures)
    return f'<td class="l fail" data-v="{_e(text)}" title="{_e(text)}">{len(run.failures)} unmet</td>'


@dataclass
class _Pictures:
    thumbnail: str  # HTML
    full: str  # HTML
    failure: str = ""  # HTML: the picture beside a failure's unmet expectations


def _pictures(
    run: RunResult, series: Series | None, inline_full: bool, report_folder: Path, failure: bool
) -> _Pictures:
    """The run's picture as a table thumbnail, in its card (inline, or linked when ``inline_full`` is
    false) and, for a failure (``failure``), a middle-sized one beside its unmet expectations."""
    picture = run.picture
    if picture is not None:
        try:
            thumbnail = f'<img class="thumb" loading="lazy" alt="path" src="{_image_data_uri(picture, THUMBNAIL_WIDTH)}">'
            alt = f"path of {_e(run.scenario)} · {_e(run.planner)}"
            if inline_full:
                full = f'<img class="full" loading="lazy" alt="{alt}" src="{_image_data_uri(picture, CARD_PICTURE_WIDTH)}">'
            else:
                link = Path(os.path.relpath(picture.resolve(), report_folder.resolve())).as_posix()
                full = thumbnail + f'<p><a href="{_e(link)}">path.png</a> (beside this report)</p>'
            middle = (
                f'<img class="mid" loading="lazy" alt="{alt}" src="{_image_data_uri(picture, FAILURE_PICTURE_WIDTH)}">'
                if failure
                else ""
            )
            return _Pictures(thumbnail, full, middle)
        except OSError:
            pass  # an unreadable picture: draw the path from the trajectory instead
    if series is not None and len(series.t):
        drawn = _path_svg(series, 420, 300)
        return _Pictures(
            _path_svg(series, 120, 90).replace('class="path"', 'class="thumb"', 1),
            drawn + '<p class="muted">no path.png (rerun with --plots for the scene)</p>',
            drawn if failure else "",
        )
    return _Pictures('<span class="muted">–</span>', '<p class="muted">no picture and no trajectory</p>')


def _card(index: int, run: RunResult, pictures: _Pictures, series: Series | None, is_open: bool) -> str:
    m = run.metrics
    rows = []
    from apfcli.app.reports import METRIC_COLUMNS

    # the summary's metrics (reached and collision_free are told by the status), and the straightened
    # length where the path was straightened
    keys = [k for k in METRIC_COLUMNS if k not in ("reached", "collision_free")]
    keys.insert(keys.index("path_length_ratio") + 1, "path_length_straightened")
    for key in keys:
        if key in m:
            rows.append(f'<tr><th class="l">{_e(key)}</th><td>{_e(_num(m[key], 6))}</td></tr>')
    collision = m.get("collision")
    if collision:
        rows.append(f'<tr><th class="l">collision</th><td class="l">{_e(json.dumps(collision))}</td></tr>')
    for key, value in (run.timing or {}).items():
        rows.append(f'<tr><th class="l">{_e(key)}</th><td>{_e(_num(value, 4))}</td></tr>')
    params = "".join(
        f'<tr><th class="l">{_e(k)}</th><td class="l">{_e(json.dumps(v))}</td></tr>'
        for k, v in (m.get("planner_params") or {}).items()
    )
    charts = ""
    if series is not None and len(series.t):
        index_ = sample_indices(len(series.t), SERIES_POINTS)
        t = series.t[index_]
        charts = _series_svg("speed", "m/s", t, series.speed[index_]) + _series_svg(
            "clearance", "m", t, series.clearance[index_]
        )
        if run.info.goal is not None:
            gx, gy = run.info.goal
            distance = np.hypot(series.x[index_] - gx, series.y[index_] - gy)
            charts += _series_svg("distance to the goal", "m", t, distance)
    failures = ""
    if run.failures:
        failures = (
            '<div class="failure"><b>unmet expectations</b><ul>'
            + "".join(f"<li>{_e(text)}</li>" for text in run.failures)
            + "</ul></div>"
        )
    description = (f'<pre class="desc">{_e(run.info.description)}</pre>' if run.info.description else "") + (
        f'<p class="muted">{_e(run.info.note)}</p>' if run.info.note else ""
    )
    where = f'<p class="muted">folder: {_e(run.folder)}</p>' if run.folder else ""
    return (
        f'<details class="card" id="run-{index}"{" open" if is_open else ""}>'
        f'<summary>{_e(run.scenario)} · {_e(run.planner)} — <span class="{_e(m.get("status"))}">'
        f"{_e(m.get('status'))}</span>{' — expectation failed' if run.failed else ''}</summary>"
        f"{failures}"
        f'<div class="body"><div>{pictures.full}</div>'
        f"<div>{charts}<table>{''.join(rows)}</table></div>"
        f"<div><p><b>scenario</b> {_e(run.scenario)}"
        f"{f' ({_e(run.source)})' if run.source else ''}</p>{description}"
        f"<p><b>planner</b> {_e(run.planner)} (type {_e(run.planner_type)})</p>"
        f"<table>{params}</table>{where}</div></div></details>"
    )


def _strip_plot(values: list[float], low: float, high: float, width: int = 180, height: int = 14) -> str:
    """One dot per run on a shared axis [low, high], the median as a bar: how the runs spread."""
    if not values:
        return ""
    span = high - low if high > low else 1.0
    x = lambda v: 4 + (width - 8) * (v - low) / span  # noqa: E731
    dots = "".join(
        f'<circle cx="{x(v):.1f}" cy="{height / 2}" r="2.5" fill="#1f77b4" fill-opacity="0.45"/>'
        for v in values
    )
    median = float(np.median(values))
    return (
        f'<svg width="{width}" height="{height}" role="img" aria-label="spread of the runs">'
        f'<line x1="4" y1="{height / 2}" x2="{width - 4}" y2="{height / 2}" stroke="#ddd"/>{dots}'
        f'<line x1="{x(median):.1f}" y1="1" x2="{x(median):.1f}" y2="{height - 1}" stroke="#111" stroke-width="2"/></svg>'
    )


def _aggregate_section(runs: list[RunResult]) -> str:
    summaries = planner_summaries(runs)
    ratios = {
        planner: [
            float(run.metrics["path_length_ratio"])
            for run in runs
            if run.planner == planner
            and run.metrics.get("reached")
            and run.metrics.get("path_length_ratio") is not None
        ]
        for planner in dict.fromkeys(run.planner for run in runs)
    }
    every = [v for values in ratios.values() for v in values]
    low, high = (min(every), max(every)) if every else (1.0, 2.0)
    body = []
    for s in summaries:
        rate = s.reached / s.runs if s.runs else 0.0
        bar = (
            f'<svg width="104" height="12" role="img" aria-label="{rate:.0%} reached">'
            f'<rect class="barbg" width="104" height="12"/><rect class="bar" width="{104 * rate:.1f}" height="12"/></svg>'
        )
        iqr = lambda median, spread: "–" if median is None else f"{_num(median, 4)} ({_num(spread, 3)})"  # noqa: E731
        body.append(
            f'<tr><td class="l name">{_e(s.planner)}</td><td>{s.runs}</td><td>{rate:.0%}</td><td>{bar}</td>'
            f"<td>{s.collisions}</td><td>{s.failed}</td><td>{iqr(s.ratio_median, s.ratio_iqr)}</td>"
            f"<td>{_strip_plot(ratios[s.planner], low, high)}</td>"
            f"<td>{iqr(s.time_median, s.time_iqr)}</td><td>{_num(s.clearance_median, 4)}</td></tr>"
        )
    return (
        '<h2 id="aggregate">Per planner</h2><table id="aggregate-table"><thead><tr><th class="l">planner</th>'
        "<th>runs</th><th>reached</th><th></th><th>collisions</th><th>unmet</th>"
        "<th>× shortest (IQR)</th>"
        f'<th title="path length / shortest path of every run that reached, on one axis from {_num(low, 3)} to '
        f'{_num(high, 3)}; the bar is the median">per run, {_num(low, 3)}–{_num(high, 3)}</th>'
        "<th>time s (IQR)</th><th>min clr m</th>"
        f"</tr></thead><tbody>{''.join(body)}</tbody></table>"
        '<p class="muted">Medians (IQR) of the path-length ratio (× shortest) and time are over the runs that '
        "reached the goal; the median minimum clearance is over every run; unmet: runs that broke an "
        "expectation.</p>"
    )


def _figures_section(figures: list[tuple[str, Path]]) -> str:
    if not figures:
        return ""
    blocks = []
    # The per-planner box plots first, then the overlays per scenario.
    for title, path in sorted(figures, key=lambda figure: figure[1].name != "aggregate.png"):
        try:
            picture = f'<img class="full" loading="lazy" alt="{_e(title)}" src="{_image_data_uri(path, CARD_PICTURE_WIDTH)}">'
        except OSError:
            continue
        blocks.append(f'<details class="card"><summary>{_e(title)}</summary>{picture}</details>')
    return '<h2 id="figures">Figures</h2>' + "".join(blocks)


def _options(values: list[str]) -> str:
    return "".join(f'<option value="{_e(v)}">{_e(v)}</option>' for v in values)


def render_report(results: Results, command: str, report_folder: Path) -> str:
    """The HTML text of the report (see the module docstring)."""
    runs = results.runs
    inline_all = len(runs) <= FULL_PICTURES_MAX_RUNS
    order = sorted(range(len(runs)), key=lambda i: (not runs[i].failed, i))  # failures first
    table_rows, cards, failure_blocks = [], [], []
    failed_count = sum(1 for run in runs if run.failed)
    for position, i in enumerate(order):
        run = runs[i]
        series = None
        if run.trajectory is not None:
            series = read_trajectory(run.trajectory)
        pictures = _pictures(run, series, inline_all or run.failed, report_folder, run.failed)
        m = run.metrics
        status = str(m.get("status", ""))
        cells = "".join(
            f'<td data-v="{_e(_sort_value(m.get(key)))}">{_e(_num(m.get(key)))}</td>'
            for key, _, _ in TABLE_COLUMNS
        )
        row_class = ' class="bad"' if run.failed else ""
        table_rows.append(
            f'<tr data-i="{position}" data-scenario="{_e(run.scenario)}" data-planner="{_e(run.planner)}" '
            f'data-status="{_e(status)}"{row_class}>'
            f'<td class="l">{pictures.thumbnail}</td>'
            f'<td class="l" data-v="{_e(run.scenario)}"><a href="#run-{i}" data-card="run-{i}">{_e(run.scenario)}</a></td>'
            f'<td class="l name" data-v="{_e(run.planner)}">{_e(run.planner)}</td>'
            f"{_status_cell(status)}{cells}{_expectation_cell(run)}</tr>"
        )
        cards.append(_card(i, run, pictures, series, run.failed and failed_count <= OPEN_FAILED_CARDS_MAX))
        if run.failed:
            failure_blocks.append(
                f'<div class="failure"><b><a href="#run-{i}" data-card="run-{i}">{_e(run.scenario)} · '
                f'{_e(run.planner)}</a></b> <span class="{_e(status)}">{_e(status)}</span><ul>'
                + "".join(f"<li>{_e(text)}</li>" for text in run.failures or [])
                + f"</ul>{pictures.failure}</div>"
            )
    for bad in results.invalid:
        failure_blocks.insert(
            0,
            f'<div class="failure"><b>{_e(bad.source)}</b> does not validate<ul>'
            + "".join(f"<li>{_e(p)}</li>" for p in bad.problems)
            + "</ul></div>",
        )
    failed = sum(1 for run in runs if run.failed)
    not_checked = sum(1 for run in runs if run.failures is None)
    scenarios = sorted({run.scenario for run in runs})
    planners = list(dict.fromkeys(run.planner for run in runs))
    statuses = [s for s in STATUSES if any(run.metrics.get("status") == s for run in runs)]
    versions = sorted({str(run.metrics.get("apf_version")) for run in runs if run.metrics.get("apf_version")})
    headline = (
        f"{len(runs)} run(s) of {len(scenarios)} scenario(s) with {len(planners)} planner(s): "
        f"{sum(1 for r in runs if r.metrics.get('reached'))} reached the goal; "
        f"{failed} broke an expectation"
        + (f"; {not_checked} not checked (no summary)" if not_checked else "")
        + (f"; {len(results.invalid)} invalid file(s)" if results.invalid else "")
    )
    incomplete = "".join(
        f'<p class="fail">{_e(path)}: the batch was interrupted; these results are incomplete.</p>'
        for path in results.incomplete
    ) + "".join(f'<p class="muted">{_e(note)}</p>' for note in results.notes)
    header_cells = (
        '<th class="l">path</th><th class="l" data-sort="text">scenario</th>'
        '<th class="l" data-sort="text">planner</th><th class="l" data-sort="text">status</th>'
        + "".join(
            f'<th data-sort="num" title="{_e(title)}">{_e(name)}</th>' for _, name, title in TABLE_COLUMNS
        )
        + '<th class="l" data-sort="text">expectations</th>'
    )
    sources = ", ".join(_e(p) for p in results.sources)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width,initial-scale=1">
<title>apf report: {len(runs)} run(s)</title>
<style>{STYLE}</style></head>
<body>
<header><h1>apf report</h1>
<p>apf {_e(__version__)} · made by <code>{_e(command)}</code>{f" · results from apf {_e(', '.join(versions))}" if versions else ""}</p>
<p>{_e(headline)}</p></header>
<main>
{incomplete}
<h2 id="failures">Failures</h2>
{"".join(failure_blocks) or "<p>Every expectation holds.</p>"}
{_aggregate_section(runs) if runs else ""}
{_figures_section(results.figures)}
<h2 id="table">Runs</h2>
<div class="filters">
<label>planner <select id="f-planner"><option value="">all</option>{_options(planners)}</select></label>
<label>status <select id="f-status"><option value="">all</option>{_options(statuses)}</select></label>
<label>scenario <select id="f-scenario"><option value="">all</option>{_options(scenarios)}</select></label>
<span><span id="shown">{len(runs)}</span> of {len(runs)} shown · click a header to sort</span>
</div>
<table id="runs"><thead><tr>{header_cells}</tr></thead>
<tbody>{"".join(table_rows)}</tbody></table>
<h2 id="cards">Every run</h2>
{"".join(cards)}
<p class="muted">Read from {sources}.</p>
</main>
<script>{SCRIPT}</script>
</body></html>
"""


def write_report(results: list[Path], out: Path, command: str) -> Path:
    """Read the result folders (or summaries) ``results`` and write the report to ``out`` atomically."""
    from apfcli.outputs import write_text

    read = read_results(results)
    text = render_report(read, command, out.parent)
    write_text(out, text)
    return out
