"""Outcome maps (`apf basin`): from which starts does a planner reach the goal?

Every cell centre of an N x N grid over the workspace (or every start of a file) is a robot; the free ones
are simulated together by the lockstep engine (:func:`apfcli.engine.simulator.simulate_many`), each to the
scenario's targets, and each start is classified by its outcome: ``reached`` (with its time to the goal),
``stuck`` (the basin of a local minimum), ``timeout`` or ``collision``. Cells where the robot disc would
overlap an obstacle at t = 0 (static, or a moving disc where it starts) are ``blocked`` and not run.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from apfcli.scenario import PlannerSpec, Scenario

OUTCOMES = ("reached", "stuck", "timeout", "collision", "blocked")
BASIN_COLUMNS = (
    "x",
    "y",
    "status",
    "time",
    "path_length",
    "targets_reached",
    "min_clearance",
    "escapes",
)
MAX_STARTS = 250_000  # a 500 x 500 grid; more would take hours and gigabytes
MAX_STARTS_FILE_BYTES = 20_000_000


class StartsFileError(ValueError):
    """A starts file that cannot be used: names the file, the line and what is wrong."""


@dataclass
class Basin:
    """One planner's outcome map over a set of starts."""

    scenario: Scenario
    planner: str  # display name
    starts: np.ndarray  # (N, 2)
    status: np.ndarray  # (N,) str, one of OUTCOMES
    time: np.ndarray  # (N,) s; NaN where blocked
    path_length: np.ndarray
    targets_reached: np.ndarray  # (N,) int; -1 where blocked
    min_clearance: np.ndarray
    escapes: np.ndarray  # (N,) int; -1 where blocked
    grid: tuple[int, int] | None  # (columns, rows) for a grid, None for a starts file
    robot_steps: int
    wall_time: float

    def counts(self) -> dict[str, int]:
        return {outcome: int(np.sum(self.status == outcome)) for outcome in OUTCOMES}

    def fractions(self) -> dict[str, float]:
        """Share of each outcome among the starts that were run (blocked cells excluded)."""
        counts = self.counts()
        run = len(self.status) - counts["blocked"]
        return {k: (v / run if run else 0.0) for k, v in counts.items() if k != "blocked"}

    def summary(self) -> dict:
        return {
            "scenario": self.scenario.name,
            "planner": self.planner,
            "grid": list(self.grid) if self.grid else None,
            "starts": len(self.status),
            "run": len(self.status) - self.counts()["blocked"],
            "counts": self.counts(),
            "fractions": self.fractions(),
            "median_time_reached": _median(self.time[self.status == "reached"]),
        }

    def rows(self) -> list[dict]:
        """One row per start: the columns of basin.csv (None where blocked)."""
        blocked = self.status == "blocked"
        return [
            {
                "x": float(self.starts[k, 0]),
                "y": float(self.starts[k, 1]),
                "status": str(self.status[k]),
                "time": None if blocked[k] else float(self.time[k]),
                "path_length": None if blocked[k] else float(self.path_length[k]),
                "targets_reached": None if blocked[k] else int(self.targets_reached[k]),
                "min_clearance": None if blocked[k] else float(self.min_clearance[k]),
                "escapes": None if blocked[k] else int(self.escapes[k]),
            }
            for k in range(len(self.status))
        ]

    def to_dataframe(self):
        """:meth:`rows` as a pandas DataFrame (pandas is needed for this only)."""
        from apfcli.frames import dataframe

        return dataframe(self.rows())

    def csv_text(self) -> str:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(BASIN_COLUMNS)
        for k in range(len(self.status)):
            blocked = self.status[k] == "blocked"
            writer.writerow(
                [
                    f"{self.starts[k, 0]:.6f}",
                    f"{self.starts[k, 1]:.6f}",
                    self.status[k],
                    "" if blocked else f"{self.time[k]:.6f}",
                    "" if blocked else f"{self.path_length[k]:.6f}",
                    "" if blocked else int(self.targets_reached[k]),
                    "" if blocked else f"{self.min_clearance[k]:.6f}",
                    "" if blocked else int(self.escapes[k]),
                ]
            )
        return buffer.getvalue()


def _median(values: np.ndarray) -> float | None:
    return float(np.median(values)) if len(values) else None


def grid_starts(scenario: Scenario, size: int) -> np.ndarray:
    """Cell centres (size*size, 2) of a size x size grid over the workspace, row by row from ymin."""
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    xs = xmin + (np.arange(size) + 0.5) * (xmax - xmin) / size
    ys = ymin + (np.arange(size) + 0.5) * (ymax - ymin) / size
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def read_starts(path: Path, scenario: Scenario) -> np.ndarray:
    """Starts from a CSV file of ``x,y`` rows (an optional header line naming x and y first)."""
    if not path.is_file():
        raise StartsFileError(f"{path}: not a regular file")
    with path.open("rb") as f:
        data = f.read(MAX_STARTS_FILE_BYTES + 1)  # bounded whatever the file claims its size is
    if len(data) > MAX_STARTS_FILE_BYTES:
        raise StartsFileError(f"{path}: larger than {MAX_STARTS_FILE_BYTES // 1_000_000} MB")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise StartsFileError(f"{path}: not UTF-8 text") from None
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    starts = []
    for number, line in enumerate(text.splitlines(), start=1):
        cells = [c.strip() for c in line.split(",")]
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if number == 1 and [c.lower() for c in cells[:2]] == ["x", "y"]:
            continue
        if len(cells) < 2:
            raise StartsFileError(f"{path}:{number}: expected `x,y`, got {line.strip()!r}")
        try:
            x, y = float(cells[0]), float(cells[1])
        except ValueError:
            raise StartsFileError(f"{path}:{number}: x and y must be numbers, got {line.strip()!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)) or not (xmin <= x <= xmax and ymin <= y <= ymax):
            raise StartsFileError(
                f"{path}:{number}: start ({x:g}, {y:g}) is outside the workspace {list(scenario.workspace.bounds)}"
            )
        starts.append((x, y))
        if len(starts) > MAX_STARTS:
            raise StartsFileError(f"{path}: more than {MAX_STARTS} starts")
    if not starts:
        raise StartsFileError(f"{path}: no starts (expected `x,y` rows)")
    return np.array(starts, dtype=float)


def basin(
    scenario: Scenario,
    spec: PlannerSpec,
    starts: np.ndarray,
    grid: tuple[int, int] | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> Basin:
    """Simulate every free start of ``starts`` with ``spec`` in lockstep and classify the outcomes."""
    from apfcli.engine.simulator import simulate_many
    from apfcli.engine.world import World

    world = World(scenario)
    clearance = world.clearance(starts, 0.0)
    free = clearance > 0
    count = len(starts)
    status = np.full(count, "blocked", dtype=object)
    time = np.full(count, np.nan)
    path_length = np.full(count, np.nan)
    targets_reached = np.full(count, -1)
    min_clearance = np.full(count, np.nan)
    escapes = np.full(count, -1)
    robot_steps, wall_time = 0, 0.0
    if free.any():
        outcomes = simulate_many(scenario, starts[free], spec, progress=progress, world=world)
        status[free] = outcomes.status
        time[free] = outcomes.time
        path_length[free] = outcomes.path_length
        targets_reached[free] = outcomes.targets_reached
        min_clearance[free] = outcomes.min_clearance
        escapes[free] = outcomes.escapes
        robot_steps, wall_time = outcomes.robot_steps, outcomes.wall_time
    return Basin(
        scenario=scenario,
        planner=spec.display_name,
        starts=starts,
        status=status.astype(str),
        time=time,
        path_length=path_length,
        targets_reached=targets_reached,
        min_clearance=min_clearance,
        escapes=escapes,
        grid=grid,
        robot_steps=robot_steps,
        wall_time=wall_time,
    )


def towards_target(scenario: Scenario, index: int) -> Scenario:
    """The scenario with target ``index`` (from 0) as its only target: the basin of that target."""
    return scenario.model_copy(update={"targets": [scenario.targets[index]]})
