"""What a batch run keeps: every state of every robot (:class:`TrajectoryRecorder`, the :class:`Run` of
`apf run`), or only each robot's outcome (:class:`OutcomeRecorder`, so that 10 000 robots over thousands of
steps need not be stored).

The simulator calls ``record`` once per step with the rows of the robots that were active in it; a robot
that finished in the step records its final (possibly partial) step and then no more. A recorder says
what it needs: ``keeps_states`` (every state, or only the outcome, for which the simulator leaves out
what no outcome depends on) and ``static_floor`` (the swept static clearance below which a step changes
the outcome; None: every step's is recorded).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from apfcli.scenario import Scenario


@dataclass(frozen=True)
class Collision:
    t: float
    position: tuple[float, float]
    obstacle: str  # e.g. "obstacles[2] (circle)" or "wall xmax"


@dataclass
class Run:
    """Everything one simulation produced. Arrays have one entry per recorded state (steps + 1)."""

    scenario: Scenario
    planner_name: str  # the planner's display name: its compare label, else its registered name
    planner_params: dict
    status: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray  # rad
    speed: np.ndarray
    target: np.ndarray  # active target index at each state
    mode: list[str]  # what the planner was doing at each state
    clearance: np.ndarray  # clearance at each recorded state
    swept_static: np.ndarray  # minimum static clearance over each step (steps,)
    swept_moving: np.ndarray  # minimum moving-disc clearance over each step (steps,), inf without discs
    targets_reached: int
    collision: Collision | None
    planner_time: float  # s spent in the planner
    sim_time: float  # s spent in limits, collision checks and recording
    wall_time: float
    escape_modes: frozenset[str]
    readings: np.ndarray | None = None  # (states, sensors) when the planner used range sensors
    planner_type: str = ""  # the registered planner name (differs from planner_name for labelled entries)
    reading_names: tuple[str, ...] = ()
    commanded: np.ndarray | None = (
        None  # (states, 2) the planner's desired velocity for the step ending there
    )
    arrivals: np.ndarray | None = None  # (targets,) exact time each target was reached; NaN if never
    # (states, M, 4) x, y, vx, vy of every moving disc at each recorded state, as the simulator used them
    discs: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    @property
    def reached(self) -> bool:
        return self.status == "reached"

    @property
    def positions(self) -> np.ndarray:
        return np.stack([self.x, self.y], axis=1)


# not frozen: a frozen dataclass's __init__ costs microseconds per step, and this one is made every step
@dataclass
class StepRecord:
    """One step of the active robots ``rows`` (arrays over those rows): their state at the step's end."""

    rows: np.ndarray  # (A,) robot indices
    # (A,) time at the end of the step (earlier than the step's end for a finished robot); this field,
    # clearances and discs_at_start are None for a recorder that does not keep states
    t: np.ndarray | None
    positions: np.ndarray  # (A, 2)
    headings: np.ndarray  # (A,)
    speeds: np.ndarray  # (A,)
    commanded: np.ndarray  # (A, 2) the planner's desired velocities
    targets: np.ndarray  # (A,) active target index (the last one once reached)
    clearances: np.ndarray | None  # (A,) clearance at the end point
    # (A,) least static clearance over the step; None: not swept, each robot's provably above the
    # recorder's static_floor (never for a recorder that keeps states)
    swept_static: np.ndarray | None
    # (A,) least moving-disc clearance over the step (inf without discs; None without discs for a recorder
    # that does not keep states)
    swept_moving: np.ndarray | None
    modes: list[str]  # what each planner did in the step
    readings: np.ndarray | None  # (A, K)
    # (M, 4) x, y, vx, vy of the moving discs at the step's start, as the planners observed them and the
    # sweep started from (shared by every robot of the step); None without moving discs
    discs_at_start: np.ndarray | None = None


class TrajectoryRecorder:
    """Every state of every robot, in arrays that grow by doubling (nothing is preallocated for the
    worst case of ``max_time / dt`` steps)."""

    keeps_states = True

    def __init__(self, count: int, reading_count: int | None):
        self.count = count
        self.reading_count = reading_count
        self._size = 0
        self._capacity = 0
        self._arrays: dict[str, np.ndarray] = {}
        self.modes: list[list[str]] = [[] for _ in range(count)]
        self.readings: list[list[np.ndarray]] = [[] for _ in range(count)]
        self.length = np.zeros(count, dtype=int)  # states recorded per robot
        # the moving discs' state at the start of each step (row k: the step from state k), shared by the
        # robots, so that each robot's states 0..n-2 find the discs as the step from them saw them
        self._disc_rows: list[np.ndarray] = []

    def _grow(self) -> None:
        capacity = max(64, 2 * self._capacity)
        shapes = {
            "t": (),
            "xy": (2,),
            "commanded": (2,),
            "heading": (),
            "speed": (),
            "target": (),
            "clearance": (),
            "swept_static": (),
            "swept_moving": (),
        }
        for name, tail in shapes.items():
            dtype = int if name == "target" else float
            grown = np.zeros((capacity, self.count, *tail), dtype=dtype)
            if self._size:
                grown[: self._size] = self._arrays[name][: self._size]
            self._arrays[name] = grown
        self._capacity = capacity

    def start(self, positions: np.ndarray, headings: np.ndarray, targets: np.ndarray, clearances: np.ndarray):
        self._grow()
        a = self._arrays
        a["t"][0] = 0.0
        a["xy"][0] = positions
        a["heading"][0] = headings
        a["target"][0] = targets
        a["clearance"][0] = clearances
        self._size = 1
        self.length[:] = 1

    def static_floor(self, rows: np.ndarray) -> None:
        """None: every step's swept static clearance is recorded."""
        return None

    def record(self, step: StepRecord) -> None:
        if self._size == self._capacity:
            self._grow()
        a, k, rows = self._arrays, self._size, step.rows
        # every robot active (rows is 0..count-1, sorted): whole rows, without a gather per array
        where = slice(None) if len(rows) == self.count else rows
        a["t"][k, where] = step.t
        a["xy"][k, where] = step.positions
        a["heading"][k, where] = step.headings
        a["speed"][k, where] = step.speeds
        a["commanded"][k, where] = step.commanded
        a["target"][k, where] = step.targets
        a["clearance"][k, where] = step.clearances
        a["swept_static"][k - 1, where] = step.swept_static
        a["swept_moving"][k - 1, where] = step.swept_moving
        if step.discs_at_start is not None and len(self._disc_rows) < k:
            self._disc_rows.append(step.discs_at_start)
        for j, robot in enumerate(rows.tolist()):
            self.modes[robot].append(step.modes[j])
            if step.readings is not None:
                self.readings[robot].append(step.readings[j])
        self.length[where] = k + 1
        self._size = k + 1

    def robot_arrays(self, robot: int) -> dict:
        """Robot ``robot``'s recorded arrays (copies), states 0..n."""
        n = int(self.length[robot])
        a = self._arrays
        arrays = {
            "t": a["t"][:n, robot].copy(),
            "x": a["xy"][:n, robot, 0].copy(),
            "y": a["xy"][:n, robot, 1].copy(),
            "heading": a["heading"][:n, robot].copy(),
            "speed": a["speed"][:n, robot].copy(),
            "commanded": a["commanded"][:n, robot].copy(),
            "target": a["target"][:n, robot].copy(),
            "clearance": a["clearance"][:n, robot].copy(),
            "swept_static": a["swept_static"][: n - 1, robot].copy(),
            "swept_moving": a["swept_moving"][: n - 1, robot].copy(),
        }
        modes = list(self.modes[robot])
        modes.append(modes[-1] if modes else "attract")  # the final state keeps the last step's mode
        arrays["mode"] = modes
        readings = self.readings[robot]
        arrays["readings"] = np.stack([*readings, readings[-1]]) if readings else None
        return arrays

    def disc_states(self, robot: int, final_state: np.ndarray | None) -> np.ndarray | None:
        """(states, M, 4): the discs at robot ``robot``'s states 0..n-2 as the steps from them used them,
        and ``final_state`` (M, 4), the discs at its last recorded time, after them; None without discs."""
        if final_state is None:
            return None
        n = int(self.length[robot])
        return np.stack([*self._disc_rows[: n - 1], final_state])


@dataclass
class Outcomes:
    """Each robot's outcome of a batch run, arrays (R,) (what `apf basin` and repetitions need)."""

    starts: np.ndarray  # (R, 2)
    status: np.ndarray  # (R,) str: reached, collision, stuck or timeout
    time: np.ndarray  # (R,) s at the end of the run
    targets_reached: np.ndarray  # (R,) int
    path_length: np.ndarray  # (R,) m
    min_clearance_static: np.ndarray  # (R,) m, swept
    min_clearance_moving: np.ndarray  # (R,) m, swept; inf without moving discs
    escapes: np.ndarray  # (R,) int: entries into an escape mode
    steps: np.ndarray  # (R,) int
    arrivals: np.ndarray  # (R, targets) exact time each target was reached; NaN if never
    collisions: list[Collision | None]
    planner_time: float  # s, all robots
    sim_time: float  # s, all robots
    wall_time: float

    def __len__(self) -> int:
        return len(self.status)

    @property
    def reached(self) -> np.ndarray:
        return self.status == "reached"

    @property
    def min_clearance(self) -> np.ndarray:
        return np.minimum(self.min_clearance_static, self.min_clearance_moving)

    @property
    def robot_steps(self) -> int:
        return int(self.steps.sum())

    def rows(self) -> list[dict]:
        """One plain row per robot (start, outcome, metrics)."""
        return [
            {
                "start_x": float(self.starts[i, 0]),
                "start_y": float(self.starts[i, 1]),
                "status": str(self.status[i]),
                "time": float(self.time[i]),
                "targets_reached": int(self.targets_reached[i]),
                "path_length": float(self.path_length[i]),
                "min_clearance_static": float(self.min_clearance_static[i]),
                "min_clearance_moving": float(self.min_clearance_moving[i]),
                "escapes": int(self.escapes[i]),
                "steps": int(self.steps[i]),
            }
            for i in range(len(self))
        ]

    def to_dataframe(self):
        """The rows as a pandas DataFrame (pandas is needed for this only)."""
        from apfcli.frames import dataframe

        return dataframe(self.rows())


class OutcomeRecorder:
    """Each robot's outcome only: running sums and minima, updated per step."""

    keeps_states = False  # neither times, headings, speeds, commands, targets nor end clearances

    def __init__(self, count: int, escape_modes: frozenset[str]):
        self.count = count
        self.escape_modes = escape_modes
        self.path_length = np.zeros(count)
        self.min_static = np.full(count, np.inf)
        self.min_moving = np.full(count, np.inf)
        self.escapes = np.zeros(count, dtype=int)
        self.escaping = np.zeros(count, dtype=bool)
        self._any_escaping = False  # whether any robot is escaping now (most steps: no work for escapes)
        self._steps = np.zeros(count, dtype=int)
        self._steps_of_all = 0  # steps made by every robot since _steps was last brought up to date
        self._last = np.zeros((count, 2))
        self.first_clearance = np.zeros(count)

    def start(self, positions: np.ndarray, headings: np.ndarray, targets: np.ndarray, clearances: np.ndarray):
        self._last = positions.copy()
        self.first_clearance = clearances.copy()

    def static_floor(self, rows: np.ndarray) -> np.ndarray:
        """(A,) the least swept static clearance so far of the robots ``rows`` (+inf before their first
        step): a step whose swept static clearance is above it leaves their outcomes as they are."""
        return self.min_static if len(rows) == self.count else self.min_static[rows]

    def record(self, step: StepRecord) -> None:
        rows = step.rows
        swept_static = step.swept_static  # None: provably above min_static (static_floor), nothing to do
        if len(rows) == self.count:  # every robot active (rows is 0..count-1): in place, no gathers
            moved = step.positions - self._last
            self.path_length += np.hypot(moved[:, 0], moved[:, 1])
            self._last[:] = step.positions
            if swept_static is not None:
                np.minimum(self.min_static, swept_static, out=self.min_static)
            if step.swept_moving is not None:
                np.minimum(self.min_moving, step.swept_moving, out=self.min_moving)
            self._steps_of_all += 1  # a Python int: the array is brought up to date when read
        else:
            moved = step.positions - self._last[rows]
            self.path_length[rows] += np.hypot(moved[:, 0], moved[:, 1])
            self._last[rows] = step.positions
            if swept_static is not None:
                self.min_static[rows] = np.minimum(self.min_static[rows], swept_static)
            if step.swept_moving is not None:
                self.min_moving[rows] = np.minimum(self.min_moving[rows], step.swept_moving)
            steps = self.steps
            steps[rows] += 1
        if self.escape_modes.isdisjoint(step.modes):  # the common case, at C speed
            if self._any_escaping:
                self.escaping[rows] = False
                self._any_escaping = bool(self.escaping.any())
        else:
            inside = np.fromiter((mode in self.escape_modes for mode in step.modes), bool, count=len(rows))
            self.escapes[rows] += inside & ~self.escaping[rows]
            self.escaping[rows] = inside
            self._any_escaping = bool(self.escaping.any())

    @property
    def steps(self) -> np.ndarray:
        """(R,) int, the steps each robot made."""
        if self._steps_of_all:
            self._steps += self._steps_of_all
            self._steps_of_all = 0
        return self._steps

    def min_clearance_static(self) -> np.ndarray:
        # A robot that made no step has only its start.
        return np.where(self.steps > 0, self.min_static, self.first_clearance)
