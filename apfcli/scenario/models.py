"""The pydantic models of the scenario format (version 1): the file's structure, types and defaults.

The format is a contract with users (docs/scenario-format.md): optional fields may be added, none renamed
or dropped. This module imports nothing from apf above it; the planner registry is imported lazily, inside
the methods that name a default planner.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    field_validator,
    model_serializer,
    model_validator,
)

from apfcli.scenario.limits import MAX_COORDINATE, MAX_NAME_LENGTH, MAX_SPEED

FORMAT_VERSIONS = (1,)
NAME_PATTERN = re.compile(r"^[A-Za-z0-9._-]+$")

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
NonNegativeInt = Annotated[int, Field(ge=0)]
# Coordinates and lengths are bounded (limits.py): beyond ±1e6 m squared distances lose the digits that
# decide a collision, and geometry code overflows.
Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE, le=MAX_COORDINATE, allow_inf_nan=False)]
Length = Annotated[float, Field(gt=0, le=MAX_COORDINATE, allow_inf_nan=False)]
Speed = Annotated[float, Field(gt=0, le=MAX_SPEED, allow_inf_nan=False)]
VelocityComponent = Annotated[float, Field(ge=-MAX_SPEED, le=MAX_SPEED, allow_inf_nan=False)]
Point = Annotated[
    list[Coordinate], Field(min_length=2, max_length=2, description="A point [x, y] in metres.")
]
Velocity = Annotated[list[VelocityComponent], Field(min_length=2, max_length=2)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class Workspace(_Model):
    bounds: Annotated[list[Coordinate], Field(min_length=4, max_length=4)] = Field(
        description="[xmin, ymin, xmax, ymax] in metres; the rectangle's edges are walls."
    )

    @field_validator("bounds")
    @classmethod
    def _ordered(cls, bounds: list[float]) -> list[float]:
        xmin, ymin, xmax, ymax = bounds
        if not (xmin < xmax and ymin < ymax):
            raise ValueError("bounds must be [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax")
        return bounds


class Robot(_Model):
    start: Point = Field(description="Start position of the robot centre.")
    heading: FiniteFloat | None = Field(
        None,
        description="Initial heading, degrees counter-clockwise from +x; default: towards the first target.",
    )
    radius: Length = Field(0.2, description="The robot is a disc of this radius (m).")
    max_speed: Speed = Field(description="Speed limit enforced by the simulator (m/s).")
    max_accel: PositiveFloat | None = Field(
        None, description="Limit on the change of the velocity vector (m/s^2); null = unlimited."
    )
    max_turn_rate: PositiveFloat | None = Field(
        None, description="Limit on the change of heading (deg/s); null = turns at once."
    )


def _number_as_text(value: Any) -> Any:
    """`name: 2024` and `name: 1e3` are names, not numbers (YAML reads them as an int and a float). The
    loader hands over the text as written (``1e3``); plain data without it gets ``str(value)``."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return str(value)
    return value


Text = Annotated[str, BeforeValidator(_number_as_text)]
# The length bound first, so that it constrains the string (after a number became text).
Name = Annotated[str, Field(max_length=MAX_NAME_LENGTH), BeforeValidator(_number_as_text)]


class Target(_Model):
    position: Point = Field(description="Target position [x, y].")
    tolerance: Length | None = Field(
        None, description="Reached when the robot centre is this close (m); default: goal_tolerance."
    )
    name: Name | None = Field(None, description="A label for plots and reports.")


def _target_short_form(value: Any) -> Any:
    return {"position": value} if isinstance(value, list) else value


TargetEntry = Annotated[Target, BeforeValidator(_target_short_form)]


class Circle(_Model):
    type: Literal["circle"] = Field(description="A static disc.")
    center: Point = Field(description="Centre [x, y] (m).")
    radius: Length = Field(description="Radius (m).")


class Polygon(_Model):
    type: Literal["polygon"] = Field(description="A static polygon.")
    points: list[Point] = Field(
        min_length=3, description="Vertices in either orientation; simple, may be non-convex."
    )


class Rectangle(_Model):
    type: Literal["rectangle"] = Field(description="A static rectangle, sugar for a polygon.")
    center: Point = Field(description="Centre [x, y] (m).")
    size: Annotated[list[Length], Field(min_length=2, max_length=2)] = Field(
        description="[width, height] in m."
    )
    angle: FiniteFloat = Field(0.0, description="Rotation in degrees, counter-clockwise.")

    def vertices(self) -> list[list[float]]:
        cx, cy = self.center
        half_w, half_h = self.size[0] / 2, self.size[1] / 2
        cos_a, sin_a = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        corners = [(-half_w, -half_h), (half_w, -half_h), (half_w, half_h), (-half_w, half_h)]
        return [[cx + x * cos_a - y * sin_a, cy + x * sin_a + y * cos_a] for x, y in corners]


Waypoint = Annotated[list[Coordinate], Field(min_length=3, max_length=3, description="[t, x, y]")]


class MovingDisc(_Model):
    type: Literal["moving_disc"] = Field(description="A disc moving at constant velocity or along waypoints.")
    radius: Length = Field(description="Radius (m).")
    start: Point | None = Field(None, description="Position at t = 0 (with velocity).")
    velocity: Velocity | None = Field(None, description="Constant velocity [vx, vy] in m/s (with start).")
    waypoints: list[Waypoint] | None = Field(
        None,
        min_length=1,
        description="Timed waypoints [[t, x, y], ...], times strictly increasing; piecewise linear, holding "
        "the first point before and the last point after.",
    )
    bounce: bool = Field(False, description="Constant velocity only: reflect elastically off the walls.")


Obstacle = Annotated[Circle | Polygon | Rectangle | MovingDisc, Field(discriminator="type")]


class PlannerSpec(_Model):
    name: str = Field(description="A planner name from `apf planners`.")
    params: dict[str, Any] = Field(default_factory=dict, description="The planner's own parameters.")
    label: Name | None = Field(
        None,
        description="Names this entry in tables, output folders and `expect` keys, so that one planner can be "
        "compared with itself under other parameters (e.g. follow-wall-paper); default: the planner name.",
    )

    @property
    def display_name(self) -> str:
        return self.label or self.name


def _planner_short_form(value: Any) -> Any:
    return {"name": value} if isinstance(value, str) else value


PlannerEntry = Annotated[PlannerSpec, BeforeValidator(_planner_short_form)]


class Sim(_Model):
    dt: PositiveFloat = Field(0.05, description="Time step (s).")
    max_time: PositiveFloat = Field(300.0, description="Time limit (s); the run ends as `timeout`.")
    stuck_time: PositiveFloat | None = Field(
        15.0, description="Seconds within stuck_radius that end the run as `stuck`; null = never."
    )
    stuck_radius: Length | None = Field(None, description="Default max(robot.radius, 0.25) (m).")
    danger_distance: PositiveFloat | None = Field(
        None,
        description="Clearance (m) to a moving disc below which the robot is in danger (the metrics "
        "time_in_danger and near_misses, docs/metrics.md); default 0.5.",
    )

    @model_serializer(mode="wrap")
    def _added_fields_only_when_given(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # Fields added after the first release are left out of a dump while unset (the scenario hash of an
        # older file stays as it was).
        data = handler(self)
        return {k: v for k, v in data.items() if not (k == "danger_distance" and v is None)}


Probability = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]


class Noise(_Model):
    """Standard deviations (and a probability) of the perturbations of each repetition (docs/metrics.md,
    repetitions); every one 0 by default, i.e. the deterministic run."""

    start: NonNegativeFloat = Field(0.0, description="Start position jitter (m): Gaussian, per axis.")
    heading: NonNegativeFloat = Field(0.0, description="Start heading jitter (deg): Gaussian.")
    disc_phase: NonNegativeFloat = Field(
        0.0, description="Moving-disc phase jitter (s): a Gaussian time offset of each disc's whole motion."
    )
    disc_speed: NonNegativeFloat = Field(
        0.0, description="Moving-disc speed-factor jitter: each disc's speed times a factor ~ N(1, sigma)."
    )
    sensor_sigma: NonNegativeFloat = Field(
        0.0,
        description="Range-sensor noise (m): a Gaussian error on each echo of a planner's sonars "
        "(follow-wall); a noisy reading beyond the range is no echo.",
    )
    sensor_dropout: Probability = Field(
        0.0,
        description="Probability that a sonar reading is lost, each sonar each step: it reads as nothing "
        "within range (no echo).",
    )
    actuation: NonNegativeFloat = Field(
        0.0,
        description="Actuation noise (m/s): a Gaussian error on each command, per axis, before the robot's "
        "limits.",
    )

    @property
    def moves_discs(self) -> bool:
        return self.disc_phase > 0 or self.disc_speed > 0

    @property
    def senses(self) -> bool:
        return self.sensor_sigma > 0 or self.sensor_dropout > 0

    @property
    def draws_during_run(self) -> bool:
        """Whether the run itself draws (sonar and actuation errors), not only its set-up."""
        return self.senses or self.actuation > 0

    @property
    def any(self) -> bool:
        return any(value > 0 for value in self.model_dump().values())


class Expectation(_Model):
    """Conditions on a run's outcome, each checked against a key of metrics.json (docs/metrics.md)."""

    reached: bool | None = Field(None, description="The run reached the last target (status `reached`).")
    collision_free: bool | None = Field(None, description="The run ended in anything but `collision`.")
    status: Literal["reached", "collision", "timeout", "stuck"] | None = Field(
        None, description="The run ended with this status."
    )
    max_time: PositiveFloat | None = Field(
        None, description="The goal was reached within this time (s); a run that did not reach it fails."
    )
    max_path_length: PositiveFloat | None = Field(
        None, description="The goal was reached along a path at most this long (m)."
    )
    max_path_length_ratio: PositiveFloat | None = Field(
        None, description="The goal was reached with path length / shortest path length at most this."
    )
    min_clearance: FiniteFloat | None = Field(
        None,
        description="The clearance to every obstacle and wall stayed at least this (m), over every step; "
        "a collision fails it.",
    )
    min_clearance_static: FiniteFloat | None = Field(
        None,
        description="The clearance to static obstacles and walls stayed at least this (m); a collision with "
        "one fails it.",
    )
    min_clearance_moving: FiniteFloat | None = Field(
        None,
        description="The clearance to moving discs stayed at least this (m); a collision with one fails it; "
        "met when the scenario has no moving disc.",
    )
    min_escapes: NonNegativeInt | None = Field(
        None,
        description="The planner entered an escape mode (vortex, wall following, boot point) at least "
        "this many times.",
    )
    max_escapes: NonNegativeInt | None = Field(
        None, description="The planner entered an escape mode at most this many times."
    )
    targets_reached: NonNegativeInt | None = Field(
        None, description="Exactly this many targets were reached, in order."
    )
    passes_north_of: FiniteFloat | None = Field(
        None, description="The path reached y >= this somewhere (m): it went round on the north side."
    )
    passes_south_of: FiniteFloat | None = Field(
        None, description="The path reached y <= this somewhere (m): it went round on the south side."
    )
    passes_east_of: FiniteFloat | None = Field(None, description="The path reached x >= this somewhere (m).")
    passes_west_of: FiniteFloat | None = Field(None, description="The path reached x <= this somewhere (m).")
    max_straightening_ratio: PositiveFloat | None = Field(
        None,
        description="The straightened path (boot-point, or --straighten) is at most this fraction of the "
        "path's length: the paper's shorter route.",
    )

    @model_serializer(mode="wrap")
    def _added_conditions_only_when_given(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # Conditions added after the first release are left out of a dump while unset, so that the dump of
        # an older file, and the scenario hash computed from it (`apf batch --resume`), stay as they were.
        data = handler(self)
        return {k: v for k, v in data.items() if not (k in _ADDED_CONDITIONS and v is None)}


_ADDED_CONDITIONS = frozenset(
    {
        "min_clearance_static",
        "min_clearance_moving",
        "min_escapes",
        "max_escapes",
        "targets_reached",
        "passes_north_of",
        "passes_south_of",
        "passes_east_of",
        "passes_west_of",
        "max_straightening_ratio",
    }
)


# Optional sections that may be left empty in a file (`obstacles:` with every obstacle commented out reads
# as null): null means "not given", i.e. the default.
NULLABLE_SECTIONS = ("description", "obstacles", "planner", "compare", "sim", "expect", "noise", "repeat")


class Scenario(_Model):
    @model_validator(mode="before")
    @classmethod
    def _empty_sections_are_defaults(cls, data: Any) -> Any:
        if isinstance(data, dict):
            return {k: v for k, v in data.items() if not (v is None and k in NULLABLE_SECTIONS)}
        return data

    version: int = Field(description="Format version; this build reads 1.", json_schema_extra={"enum": [1]})
    name: Name = Field(
        description="[A-Za-z0-9._-]+ without '..'; output folders are named after it.",
        json_schema_extra={"pattern": "^(?!.*\\.\\.)[A-Za-z0-9._-]+$"},
    )
    description: Text = Field("", description="Free text for people; apf does not read it.")
    workspace: Workspace = Field(description="The rectangle the robot moves in; its edges are walls.")
    robot: Robot = Field(description="The robot: a disc with speed, acceleration and turn-rate limits.")
    targets: list[TargetEntry] = Field(min_length=1, description="Visited in order; the last is the goal.")
    goal_tolerance: Length = Field(0.2, description="Tolerance of targets that give none (m).")
    obstacles: list[Obstacle] = Field(
        default_factory=list, description="Static obstacles and moving discs; `type` says which."
    )
    planner: PlannerEntry | None = Field(None, description="Default {name: potential-flow}.")
    compare: list[PlannerEntry] | None = Field(None, description="Planners `apf compare` runs by default.")
    sim: Sim = Field(default_factory=Sim, description="The simulation: time step and how a run ends.")
    expect: dict[str, Expectation] = Field(
        default_factory=dict,
        description="Expected outcomes keyed by `all`, a planner name or a compare label; checked by "
        "`apf run`, `compare` and `batch`.",
    )
    noise: Noise | None = Field(
        None,
        description="Perturbations of each repetition (start, heading, moving discs, sonars, actuation); "
        "default none: every repetition is the deterministic run.",
    )
    repeat: Annotated[int, Field(ge=1)] | None = Field(
        None,
        description="Repetitions of each run (`--repeat` overrides it), each with its own generator from "
        "SeedSequence(seed).spawn; default 1.",
    )

    @model_serializer(mode="wrap")
    def _added_sections_only_when_given(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # Sections added after the first release are left out of a dump while unset (the scenario hash of
        # an older file stays as it was).
        data = handler(self)
        return {k: v for k, v in data.items() if not (k in ("noise", "repeat") and v is None)}

    @field_validator("version")
    @classmethod
    def _known_version(cls, version: int) -> int:
        if version not in FORMAT_VERSIONS:
            readable = ", ".join(str(v) for v in FORMAT_VERSIONS)
            raise ValueError(f"this build of apf reads scenario format version {readable}; got {version}")
        return version

    @field_validator("name")
    @classmethod
    def _safe_name(cls, name: str) -> str:
        if not NAME_PATTERN.fullmatch(name) or ".." in name or name == ".":
            raise ValueError(
                f"{name!r} must match [A-Za-z0-9._-]+ and contain no '..' (it names output folders)"
            )
        return name

    # -- derived views used by the rest of apf ------------------------------------------------------------

    @property
    def planner_spec(self) -> PlannerSpec:
        """The planner `apf run` uses: the file's, else the format default."""
        if self.planner is not None:
            return self.planner
        from apfcli.planners import default_planner_name

        return PlannerSpec(name=default_planner_name())

    def planner_spec_for(self, name: str) -> PlannerSpec:
        """Parameters for planner ``name``: its unlabelled `compare` entry, else the file's planner entry, else
        defaults (labelled entries are variants, chosen only through the `compare` list)."""
        for entry in self.compare or ():
            if entry.name == name and entry.label is None:
                return entry
        if self.planner is not None and self.planner.name == name:
            return self.planner
        return PlannerSpec(name=name)

    def spec_named(self, name: str) -> PlannerSpec:
        """The planner entry called ``name`` in tables and `expect`: a compare label, else a planner name."""
        for entry in self.compare or ():
            if entry.label == name:
                return entry
        return self.planner_spec_for(name)

    def compare_specs(self) -> list[PlannerSpec]:
        """The planners `apf compare` runs by default: the file's `compare` list, else every planner.

        Every entry gets its own display name (its outputs go to a folder of that name): an entry repeated
        exactly runs once, and a planner listed again with other parameters but no `label` is called
        name-2, name-3, ... in list order.
        """
        if not self.compare:
            from apfcli.planners import planner_names

            return [self.planner_spec_for(name) for name in planner_names()]
        specs: list[PlannerSpec] = []
        for entry in self.compare:
            if entry in specs:
                continue
            display, copy = entry.display_name, 2
            while display in {spec.display_name for spec in specs}:
                display, copy = f"{entry.display_name}-{copy}", copy + 1
            specs.append(
                entry if display == entry.display_name else entry.model_copy(update={"label": display})
            )
        return specs

    @property
    def repetitions(self) -> int:
        """The file's `repeat`, else 1."""
        return 1 if self.repeat is None else self.repeat

    @property
    def noise_model(self) -> Noise:
        """The file's `noise`, else no noise."""
        return self.noise if self.noise is not None else Noise()

    def target_tolerance(self, index: int) -> float:
        tolerance = self.targets[index].tolerance
        return self.goal_tolerance if tolerance is None else tolerance

    @property
    def stuck_radius(self) -> float:
        if self.sim.stuck_radius is not None:
            return self.sim.stuck_radius
        return max(self.robot.radius, 0.25)

    def static_polygons(self) -> list[tuple[int, list[list[float]]]]:
        """(file index, vertices) of every polygon and rectangle."""
        out = []
        for index, obstacle in enumerate(self.obstacles):
            if isinstance(obstacle, Polygon):
                out.append((index, obstacle.points))
            elif isinstance(obstacle, Rectangle):
                out.append((index, obstacle.vertices()))
        return out

    def static_circles(self) -> list[tuple[int, Circle]]:
        return [(i, o) for i, o in enumerate(self.obstacles) if isinstance(o, Circle)]

    def moving_discs(self) -> list[tuple[int, MovingDisc]]:
        return [(i, o) for i, o in enumerate(self.obstacles) if isinstance(o, MovingDisc)]

    def expectation_for(self, planner_name: str, label: str | None = None) -> Expectation | None:
        """The `all` entry, then the planner's own entry, then its label's entry, later keys on top; None when
        nothing is expected."""
        merged: dict[str, Any] = {}
        for key in dict.fromkeys(("all", planner_name, label or planner_name)):
            if key in self.expect:
                merged.update(self.expect[key].model_dump(exclude_none=True))
        return Expectation(**merged) if merged else None
