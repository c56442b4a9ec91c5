"""Writers for run outputs. Every write is atomic (a temporary file in the same folder, then a rename), so
an interrupted or failed run never leaves a half-written file, and the same input gives the same bytes."""

from __future__ import annotations

import json
import math
import os
import secrets
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any

import numpy as np

from apfcli.sim import Run

TRAJECTORY_COLUMNS = ("t", "x", "y", "heading_deg", "speed", "target", "mode", "clearance")
# After the range-sensor columns (so that every earlier column keeps its place): the planner's commanded
# velocity and the velocity the simulator applied, of the step ending at each state (0 at the start).
VELOCITY_COLUMNS = ("cmd_vx", "cmd_vy", "vx", "vy")
DISCS_FILE = "discs.csv"
DISCS_COLUMNS = ("t", "disc", "x", "y", "vx", "vy")
FIGURE_FORMATS = ("png", "svg", "pdf")  # apfcli.plotting.FORMATS (not imported: matplotlib is heavy)
# Optional outputs of a run folder, removed when a new run into the folder does not produce them.
# field.png/svg draw the folder's earlier path on top: a new run makes them stale too.
STALE_IF_NOT_REWRITTEN = (
    *(f"{stem}.{fmt}" for stem in ("path", "timeseries", "field") for fmt in FIGURE_FORMATS),
    "run.gif",
    "trajectory_straightened.csv",
    DISCS_FILE,
)


def atomic_write(path: Path, write: Callable[[IO[Any]], None], binary: bool = False) -> None:
    """Write ``path`` through ``write(file)`` into a temporary sibling, then rename it into place.

    The temporary name is chosen before the file is created, and created inside the ``try``: an interrupt
    (Ctrl-C) at any point, even right after the creation, removes it.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(6)}.tmp"
    try:
        handle = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(
            handle, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8", "newline": ""})
        ) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(temporary, 0o666 & ~_umask())  # mkstemp creates 0600; give the file ordinary permissions
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda f: f.write(text))


def json_ready(value: Any) -> Any:
    """Plain JSON types; non-finite floats become null (JSON has no inf or NaN)."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def dumps_json(data: Any) -> str:
    return json.dumps(json_ready(data), indent=2, allow_nan=False) + "\n"


def write_json(path: Path, data: Any) -> None:
    write_text(path, dumps_json(data))


def _fmt(value: float) -> str:
    return f"{value:.6f}"


def trajectory_rows(run: Run) -> Iterable[list[str]]:
    from apfcli.metrics import velocities

    heading_deg = np.degrees(run.heading)
    applied = velocities(run)
    for k in range(len(run.t)):
        row = [
            _fmt(run.t[k]),
            _fmt(run.x[k]),
            _fmt(run.y[k]),
            f"{heading_deg[k]:.3f}",
            _fmt(run.speed[k]),
            str(int(run.target[k])),
            run.mode[k],
            _fmt(run.clearance[k]),
        ]
        if run.readings is not None:
            row.extend(_fmt(v) for v in run.readings[k])
        # a Run read back from a file (a resumed compare's) has no commanded velocities: empty cells
        row.extend(["", ""] if run.commanded is None else [_fmt(v) for v in run.commanded[k]])
        row.extend(_fmt(v) for v in applied[k])
        yield row


def write_trajectory(path: Path, run: Run) -> None:
    """trajectory.csv: t,x,y,heading_deg,speed,target,mode,clearance (+ one column per range sensor),
    cmd_vx,cmd_vy,vx,vy (docs/metrics.md, "Files of a run")."""
    header = list(TRAJECTORY_COLUMNS) + list(run.reading_names) + list(VELOCITY_COLUMNS)

    def write(f: IO[str]) -> None:
        f.write(",".join(header) + "\n")
        for row in trajectory_rows(run):
            f.write(",".join(row) + "\n")

    atomic_write(path, write)


def _exact(value: float) -> str:
    return repr(float(value))  # the shortest text that reads back as the same float


def write_discs(path: Path, run: Run) -> None:
    """discs.csv: t,disc,x,y,vx,vy, one row per recorded state and moving disc (``disc``: its index in the
    file's ``obstacles``), the states the simulator used; t as in trajectory.csv, the rest exact."""
    sources = [index for index, _ in run.scenario.moving_discs()]

    def write(f: IO[str]) -> None:
        f.write(",".join(DISCS_COLUMNS) + "\n")
        for k, states in enumerate(run.discs):
            t = _fmt(run.t[k])
            for source, (x, y, vx, vy) in zip(sources, states, strict=True):
                f.write(f"{t},{source},{_exact(x)},{_exact(y)},{_exact(vx)},{_exact(vy)}\n")

    atomic_write(path, write)


def write_polyline_csv(path: Path, points: np.ndarray) -> None:
    """A plain x,y polyline (used for the straightened path)."""

    def write(f: IO[str]) -> None:
        f.write("x,y\n")
        for x, y in points:
            f.write(f"{_fmt(x)},{_fmt(y)}\n")

    atomic_write(path, write)


def run_folder(root: Path, scenario_name: str, planner_name: str) -> Path:
    """outputs/<scenario>/<planner>; both names are validated ([A-Za-z0-9._-]+, no '..')."""
    for part in (scenario_name, planner_name):
        if not part or "/" in part or "\\" in part or part in (".", "..") or ".." in part:
            raise ValueError(f"unsafe name for an output folder: {part!r}")
    return root / scenario_name / planner_name


METRICS_FILE = "metrics.json"


def write_run(
    folder: Path,
    run: Run,
    metrics: dict,
    timing: dict,
    plots: dict[str, bytes] | None = None,
    extra: dict[str, Callable[[Path], None]] | None = None,
    before_commit: Callable[[], None] | None = None,
    figures: dict[str, dict[str, bytes]] | None = None,
) -> list[Path]:
    """Write a run's outputs into ``folder``: trajectory.csv, timing.json, discs.csv with moving discs,
    path.<format> when ``plots`` (from ``apfcli.plotting.render_path``) are given, <stem>.<format> for
    each of the other ``figures`` (e.g. timeseries), each ``extra`` file through its writer, and
    metrics.json last.

    metrics.json is the run's commit record: it is removed first and written last, so a folder with a
    metrics.json holds every file of its run, and an interrupted write leaves a folder that ``--resume``
    runs again. ``before_commit`` is called just before it (to record the run elsewhere, e.g. a database).
    """
    (folder / METRICS_FILE).unlink(missing_ok=True)
    # Outputs of an earlier run into this folder that this run does not rewrite would be stale.
    for name in STALE_IF_NOT_REWRITTEN:
        (folder / name).unlink(missing_ok=True)
    written = [folder / "trajectory.csv", folder / "timing.json"]
    write_trajectory(written[0], run)
    write_json(written[1], timing)
    if run.discs is not None and len(run.discs) and run.discs.shape[1]:
        write_discs(folder / DISCS_FILE, run)
        written.append(folder / DISCS_FILE)
    for stem, images in {"path": plots or {}, **(figures or {})}.items():
        for fmt, data in images.items():
            path = folder / f"{stem}.{fmt}"
            atomic_write(path, lambda f, data=data: f.write(data), binary=True)
            written.append(path)
    for name, write in (extra or {}).items():
        write(folder / name)
        written.append(folder / name)
    if before_commit is not None:
        before_commit()
    write_json(folder / METRICS_FILE, metrics)
    written.append(folder / METRICS_FILE)
    return written
