"""What every planner is: a parameter model, a vectorized velocity field, and a per-step command.

A planner never moves the robot (the simulator does, within the robot's limits), never reads YAML (it gets
a validated Scenario and its own validated Params) and never draws (plots call ``field``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, SerializerFunctionWrapHandler, model_serializer

from apfcli.engine.geometry import wrap_angle
from apfcli.scenario.limits import MAX_COORDINATE

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.engine.world import World
    from apfcli.scenario import Scenario
    from apfcli.sensors import RangeNoise, SonarRing

__all__ = [
    "ESCAPE_MODES",
    "BatchCommand",
    "BatchObservation",
    "BatchPlanner",
    "Command",
    "Observation",
    "PerRobotPlanners",
    "Planner",
    "PlannerParams",
    "wrap_angle",
]

# Modes in which a planner has left plain attraction to get out of a trap; `escapes` counts entries.
ESCAPE_MODES = frozenset({"vortex", "follow_wall", "boot_point"})


class PlannerParams(BaseModel):
    """Parameters every planner shares; each planner's own Params extends this."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    safety_margin: float = Field(
        0.1,
        ge=0,
        le=MAX_COORDINATE,
        description="Planning inflation beyond the robot radius (m): the planner keeps the robot centre "
        "this much further from obstacles than contact (docs/algorithms.md §6.1). At most 1e6 m, the "
        "coordinate limit (docs/scenario-format.md, Limits).",
    )
    safety_filter: bool | None = Field(
        None,
        description="Run the command through the safety filter (potential-flow's guard, docs/algorithms.md "
        "§6.9): the approach to every inflated static boundary is capped at half the gap per step and the "
        "step at half the clearance, within the robot's acceleration and turn-rate limits, and moving discs "
        "are approached no faster than the gap over 0.5 s. Default: the planner's own choice (on for the "
        "robust variants of follow-wall and boot-point; off for classic, the paper variants and "
        "potential-flow, which has its guard built in).",
    )
    sensing_range: float | None = Field(
        None,
        gt=0,
        le=MAX_COORDINATE,
        allow_inf_nan=False,
        description="How far the planner sees (m, from the robot centre to an obstacle's nearest point; at "
        "most 1e6 m): "
        "static obstacles and moving discs further away are invisible to it (the workspace walls, the map's "
        "frame, are always known); the simulator still checks every collision. Default: unlimited. "
        "potential-flow then models only what is within it (docs/algorithms.md §6.8).",
    )

    @model_serializer(mode="wrap")
    def _added_fields_only_when_given(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # Fields added after the first release are left out of a dump while unset, so that metrics.json's
        # planner_params (and resuming against older results) stay as they were.
        data = handler(self)
        if isinstance(data, dict) and data.get("sensing_range", 0) is None:
            del data["sensing_range"]
        return data


@dataclass(frozen=True)
class Observation:
    """What a planner may know at one instant: the robot's state and the present state of moving discs."""

    t: float
    position: np.ndarray  # (2,)
    velocity: np.ndarray  # (2,)
    heading: float  # rad
    target_index: int
    target: np.ndarray  # (2,) active target
    moving_positions: np.ndarray  # (M, 2) now, never the future
    moving_velocities: np.ndarray  # (M, 2)


@dataclass(frozen=True)
class Command:
    """A desired velocity (m/s, world frame) and the name of what the planner is doing."""

    velocity: np.ndarray
    mode: str = "attract"
    readings: np.ndarray | None = None  # range-sensor readings, recorded when a planner uses sensors


# not frozen: a frozen dataclass's __init__ costs microseconds, and the simulator makes one every step
@dataclass
class BatchObservation:
    """What R robots of a batch may know at one instant (rows: the active robots only).

    ``robots`` names each row's robot in the batch (0..count-1), so that a planner keeping per-robot
    state finds it. ``static_distances`` gives the signed distances (R, S) and unit gradients (R, S, 2) of
    the robots to every static column (:meth:`apfcli.engine.world.StaticGeometry.distances`), computed at
    most once per step and shared with the simulator's swept check.
    """

    t: float
    robots: np.ndarray  # (R,) int
    positions: np.ndarray  # (R, 2)
    velocities: np.ndarray  # (R, 2)
    headings: np.ndarray  # (R,) rad
    target_indices: np.ndarray  # (R,) int
    targets: np.ndarray  # (R, 2) each robot's active target
    moving_positions: np.ndarray  # (M, 2) now, never the future
    moving_velocities: np.ndarray  # (M, 2)
    _static_distances: Callable[[], tuple[np.ndarray, np.ndarray]] = field(repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.robots)

    def static_distances(self) -> tuple[np.ndarray, np.ndarray]:
        return self._static_distances()

    def row(self, k: int) -> Observation:
        """Row ``k`` as the one-robot :class:`Observation`."""
        return Observation(
            t=self.t,
            position=self.positions[k].copy(),
            velocity=self.velocities[k].copy(),
            heading=float(self.headings[k]),
            target_index=int(self.target_indices[k]),
            target=self.targets[k],
            moving_positions=self.moving_positions,
            moving_velocities=self.moving_velocities,
        )


@dataclass(frozen=True)
class BatchCommand:
    """Desired velocities (R, 2), what each robot's planner is doing, and sensor readings (R, K) if any."""

    velocities: np.ndarray
    modes: Sequence[str]
    readings: np.ndarray | None = None


class BatchPlanner(ABC):
    """A planner for every robot of a batch: prepared once, one call commands all active robots."""

    params: PlannerParams
    escape_modes: frozenset[str]
    reading_names: tuple[str, ...]

    @abstractmethod
    def command_many(self, obs: BatchObservation) -> BatchCommand:
        """Desired velocities for the rows of ``obs``; per-robot state is kept by robot index."""

    def add_range_noise(self, noise: RangeNoise) -> None:
        """Perturb the planner's range sensors (the scenario's ``noise.sensor_*``); without sensors,
        nothing to do. A batch planner with its own sonar rings overrides this."""
        return None


class Planner(ABC):
    """Base class of planners (the planner protocol of docs/engine.md with shared helpers)."""

    name: ClassVar[str]
    summary: ClassVar[str]
    Params: ClassVar[type[PlannerParams]] = PlannerParams
    escape_modes: ClassVar[frozenset[str]] = ESCAPE_MODES
    # Column names for Command.readings in trajectory.csv, or () when the planner uses no sensors.
    reading_names: tuple[str, ...] = ()
    # Whether `apf run` straightens this planner's path unless told otherwise (boot-point, as in its paper).
    straighten_by_default: ClassVar[bool] = False

    def __init__(self, world: World, scenario: Scenario, params: PlannerParams):
        self.world = world
        self.scenario = scenario
        self.params = params
        self.inflation = scenario.robot.radius + params.safety_margin
        self.targets = np.array([t.position for t in scenario.targets], dtype=float)
        self.max_speed = scenario.robot.max_speed

    def range_sensors(self) -> tuple[SonarRing, ...]:
        """The planner's sonar rings (for the scenario's sensor noise): every SonarRing it holds."""
        from apfcli.sensors import SonarRing

        return tuple(value for value in vars(self).values() if isinstance(value, SonarRing))

    def unseen_as_far(self, distance: np.ndarray) -> np.ndarray:
        """A distance table (N, K) in the world's column order (:class:`apfcli.engine.world.World`) with
        every obstacle beyond ``sensing_range`` of its row's point at +inf, so that nothing computed from
        it (a repulsion, a nearest clearance) sees that obstacle; the walls are always seen. The table
        itself when the range is unlimited (docs/algorithms.md §6.8)."""
        reach = self.params.sensing_range
        if reach is None:
            return distance
        static = self.world.static
        hidden = distance > reach
        hidden[:, static.n_circles + static.n_polygons : static.n_columns] = False
        return np.where(hidden, np.inf, distance)

    def seen_obstacles(self, position: np.ndarray, reach: float | None = None) -> tuple[int, ...]:
        """File indices (sorted) of the static obstacles within ``reach`` (default ``sensing_range``) of
        the robot centre at ``position`` (2,): what the planner sees of the static world there."""
        static = self.world.static
        obstacles = static.n_circles + static.n_polygons
        distance = static.column_distances(np.asarray(position, dtype=float).reshape(1, 2))[0, :obstacles]
        reach = self.params.sensing_range if reach is None else reach
        seen = np.arange(obstacles) if reach is None else np.flatnonzero(distance <= reach)
        sources = np.concatenate([static.circle_sources, static.polygon_sources]).astype(int)
        return tuple(sorted(int(i) for i in sources[seen]))

    def seen_scenario(self, obstacles: Sequence[int]) -> Scenario:
        """The scenario with only the static obstacles ``obstacles`` (file indices) and no moving disc: the
        world as a planner that sees just those knows it (the indices of the copy are 0..len-1, in order)."""
        kept = [self.scenario.obstacles[i] for i in obstacles]
        return self.scenario.model_copy(update={"obstacles": kept})

    def seen_moving(self, position: np.ndarray, moving_positions: np.ndarray) -> np.ndarray:
        """(M,) whether each moving disc, centred at ``moving_positions`` (M, 2), is within
        ``sensing_range`` of the robot at ``position`` (2,) (all of them when the range is unlimited)."""
        reach = self.params.sensing_range
        count = len(moving_positions)
        if reach is None or not count:
            return np.ones(count, dtype=bool)
        gaps = np.hypot(*(np.asarray(moving_positions) - position).T) - self.world.moving.radii
        return gaps <= reach

    @property
    def default_safety_filter(self) -> bool:
        """Whether the safety filter is on when ``safety_filter`` is not given (off unless a planner says)."""
        return False

    @property
    def uses_safety_filter(self) -> bool:
        chosen = self.params.safety_filter
        return self.default_safety_filter if chosen is None else chosen

    def _safety(self):
        safety = self.__dict__.get("_safety_filter")
        if safety is None:
            from apfcli.planners.flow_guard import SafetyFilter

            safety = self._safety_filter = SafetyFilter(
                self.world, self.inflation, sensing_range=self.params.sensing_range
            )
        return safety

    def filtered(self, obs: Observation, velocity: np.ndarray) -> np.ndarray:
        """``velocity`` through the safety filter (:class:`apfcli.planners.flow_guard.SafetyFilter`)."""
        return self._safety()(
            obs.position, velocity, obs.velocity, obs.heading, obs.moving_positions, obs.moving_velocities
        )

    def filtered_many(self, obs: BatchObservation, velocities: np.ndarray) -> np.ndarray:
        """Every row's velocity through the safety filter: the robots it provably leaves alone at once
        (:meth:`~apfcli.planners.flow_guard.SafetyFilter.unchanged`), the others one by one."""
        out = np.array(velocities, dtype=float)
        finite = np.isfinite(out).all(axis=1)
        rows = np.flatnonzero(finite)
        if not len(rows):
            return out
        left = self._safety().unchanged(
            obs.positions[rows], out[rows], obs.velocities[rows], obs.moving_positions, obs.moving_velocities
        )
        for k in rows[~left]:
            out[k] = self.filtered(obs.row(int(k)), out[k])
        return out

    @classmethod
    def from_spec(cls, world: World, scenario: Scenario, params: dict | None = None) -> Planner:
        return cls(world, scenario, cls.Params.model_validate(params or {}))

    @classmethod
    def scenario_problems(cls, scenario: Scenario, params: PlannerParams) -> list[tuple[tuple, str]]:
        """Problems of ``params`` that only the scenario reveals (e.g. an obstacle index that does not
        exist), as (path under ``params``, message); the loader reports them located, exit 2."""
        return []

    @abstractmethod
    def field(self, points: np.ndarray, t: float, target_index: int = 0) -> np.ndarray:
        """The planner's velocity field (N, 2) at many points at once, for target ``target_index``."""

    def flow_velocity(self, points: np.ndarray, t: float, target_index: int = 0) -> np.ndarray:
        """The planner's underlying field (N, 2) before the robot's speed is chosen from it: what
        `apf field` colours by. By default the field itself; a planner that saturates or normalises its
        field (potential-flow's heading at ``max_speed * M_W``) returns the raw one."""
        return self.field(points, t, target_index)

    def model_outlines(self) -> list[np.ndarray]:
        """Polylines (K, 2) of the obstacle model as the planner sees it (potential-flow's panels or
        ellipses), for `apf field`; none by default."""
        return []

    @abstractmethod
    def command(self, obs: Observation) -> Command:
        """The desired velocity for one robot at one instant; stateful behaviour lives here."""

    @classmethod
    def for_batch(
        cls, world: World, scenario: Scenario, params: PlannerParams, starts: np.ndarray, headings: np.ndarray
    ) -> BatchPlanner:
        """A planner for robots starting at ``starts`` (R, 2) with ``headings`` (R,) rad in ``scenario``.

        The default is :class:`PerRobotPlanners`, one instance of this class per robot, which makes every
        planner (a plug-in's too) work in a batch. A planner with a vectorized path overrides this.
        """
        return PerRobotPlanners(cls, world, scenario, params, starts, headings)


class PerRobotPlanners(BatchPlanner):
    """The per-robot adapter: one planner instance per robot, each commanded with its own Observation.

    Every instance sees a copy of the scenario whose robot starts where that robot starts (planners such
    as potential-flow prepare their first leg from the start), and all share one World (read-only).
    """

    def __init__(
        self,
        planner_class: type[Planner],
        world: World,
        scenario: Scenario,
        params: PlannerParams,
        starts: np.ndarray,
        headings: np.ndarray,
    ):
        self.planner_class = planner_class
        self.world = world
        self.scenario = scenario
        self.params = params
        self.escape_modes = planner_class.escape_modes
        self._starts = np.asarray(starts, dtype=float)
        self._headings = np.asarray(headings, dtype=float)
        self._instances: list[Planner | None] = [None] * len(self._starts)
        self._range_noise: RangeNoise | None = None
        first = self.instance(0)  # built now: its construction errors surface before the run starts
        self.reading_names = tuple(first.reading_names)

    def instance(self, robot: int) -> Planner:
        """Robot ``robot``'s planner, built on first use (a batch may hold many robots)."""
        planner = self._instances[robot]
        if planner is None:
            scenario = robot_scenario(self.scenario, self._starts[robot], self._headings[robot])
            planner = self.planner_class(self.world, scenario, self.params)
            self._add_noise_to(planner, robot)
            self._instances[robot] = planner
        return planner

    def add_range_noise(self, noise: RangeNoise) -> None:
        self._range_noise = noise
        for robot, planner in enumerate(self._instances):
            if planner is not None:
                self._add_noise_to(planner, robot)

    def _add_noise_to(self, planner: Planner, robot: int) -> None:
        if self._range_noise is not None:
            for ring in planner.range_sensors():  # each instance scans for its robot alone, as robot 0
                ring.noise = self._range_noise.for_robot(robot)

    def command_many(self, obs: BatchObservation) -> BatchCommand:
        count = len(obs)
        velocities = np.empty((count, 2))
        modes: list[str] = []
        readings: list[np.ndarray | None] = []
        for k in range(count):
            planner = self.instance(int(obs.robots[k]))
            row = obs.row(k)
            command = planner.command(row)
            velocity = np.asarray(command.velocity, dtype=float)
            if velocity.shape == (2,) and planner.uses_safety_filter and np.all(np.isfinite(velocity)):
                velocity = planner.filtered(row, velocity)
            velocities[k] = velocity if velocity.shape == (2,) else np.nan
            modes.append(command.mode)
            readings.append(None if command.readings is None else np.asarray(command.readings, dtype=float))
        stacked = None
        if count and all(r is not None for r in readings):
            stacked = np.stack(readings)  # type: ignore[arg-type]
        return BatchCommand(velocities, modes, stacked)


def robot_scenario(scenario: Scenario, start: np.ndarray, heading: float) -> Scenario:
    """``scenario`` with the robot starting at ``start`` with ``heading`` (rad), the same object when
    nothing changes."""
    import math

    same_start = np.array_equal(np.asarray(scenario.robot.start, dtype=float), start)
    file_heading = None if scenario.robot.heading is None else math.radians(scenario.robot.heading)
    if same_start and (file_heading is None or file_heading == heading):
        return scenario
    robot = scenario.robot.model_copy(
        update={"start": [float(start[0]), float(start[1])], "heading": math.degrees(float(heading))}
    )
    return scenario.model_copy(update={"robot": robot})
