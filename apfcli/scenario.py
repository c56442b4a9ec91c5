"""The scenario format (version 1): pydantic models and a loader whose errors name file, line and field.

The format is a contract with users (SCENARIO_FORMAT.md): optional fields may be added, none renamed or
dropped. Loading has three stages, each of which collects every problem it can before failing:

1. YAML is composed with PyYAML's safe composer and turned into plain data by a small walker that keeps the
   line and column of every value, refuses tags other than plain data (``!!python/...``), duplicate keys,
   recursive anchors and alias bombs (the expanded size is computed before anything is expanded).
2. The data is validated by the pydantic models below (``extra="forbid"``, strict types).
3. Semantic rules that need geometry are checked: simple polygons, start and targets clear and inside,
   waypoint times, planner names and their own parameter models.

Problems from every stage are reported as ``file:line:col: field.path: message``.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

FORMAT_VERSIONS = (1,)
NAME_PATTERN = re.compile(r"^[A-Za-z0-9._-]+$")
MAX_FILE_BYTES = 5_000_000
MAX_EXPANDED_NODES = 200_000

# ---------------------------------------------------------------------------------------------------------
# Errors


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a scenario, located as precisely as the input allows."""

    source: str
    field: str
    message: str
    line: int | None = None
    column: int | None = None

    def __str__(self) -> str:
        where = self.source
        if self.line is not None:
            where += f":{self.line}"
            if self.column is not None:
                where += f":{self.column}"
        field = f" {self.field}:" if self.field else ""
        return f"{where}:{field} {self.message}"


class ScenarioError(ValueError):
    """A scenario that cannot be loaded; ``problems`` lists everything found."""

    def __init__(self, problems: Sequence[Problem]):
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


# ---------------------------------------------------------------------------------------------------------
# Models

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Point = Annotated[
    list[FiniteFloat], Field(min_length=2, max_length=2, description="A point [x, y] in metres.")
]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class Workspace(_Model):
    bounds: Annotated[list[FiniteFloat], Field(min_length=4, max_length=4)] = Field(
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
    radius: PositiveFloat = Field(0.2, description="The robot is a disc of this radius (m).")
    max_speed: PositiveFloat = Field(description="Speed limit enforced by the simulator (m/s).")
    max_accel: PositiveFloat | None = Field(
        None, description="Limit on the change of the velocity vector (m/s^2); null = unlimited."
    )
    max_turn_rate: PositiveFloat | None = Field(
        None, description="Limit on the change of heading (deg/s); null = turns at once."
    )


def _integer_as_text(value: Any) -> Any:
    """`name: 2024` is a name, not a number (YAML reads it as an int)."""
    return str(value) if isinstance(value, int) and not isinstance(value, bool) else value


Name = Annotated[str, BeforeValidator(_integer_as_text)]


class Target(_Model):
    position: Point = Field(description="Target position [x, y].")
    tolerance: PositiveFloat | None = Field(
        None, description="Reached when the robot centre is this close (m); default: goal_tolerance."
    )
    name: Name | None = Field(None, description="A label for plots and reports.")


def _target_short_form(value: Any) -> Any:
    return {"position": value} if isinstance(value, list) else value


TargetEntry = Annotated[Target, BeforeValidator(_target_short_form)]


class Circle(_Model):
    type: Literal["circle"]
    center: Point
    radius: PositiveFloat


class Polygon(_Model):
    type: Literal["polygon"]
    points: list[Point] = Field(
        min_length=3, description="Vertices in either orientation; simple, may be non-convex."
    )


class Rectangle(_Model):
    type: Literal["rectangle"]
    center: Point
    size: Annotated[list[PositiveFloat], Field(min_length=2, max_length=2)] = Field(
        description="[width, height] in m."
    )
    angle: FiniteFloat = Field(0.0, description="Rotation in degrees, counter-clockwise.")

    def vertices(self) -> list[list[float]]:
        cx, cy = self.center
        half_w, half_h = self.size[0] / 2, self.size[1] / 2
        cos_a, sin_a = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        corners = [(-half_w, -half_h), (half_w, -half_h), (half_w, half_h), (-half_w, half_h)]
        return [[cx + x * cos_a - y * sin_a, cy + x * sin_a + y * cos_a] for x, y in corners]


Waypoint = Annotated[list[FiniteFloat], Field(min_length=3, max_length=3, description="[t, x, y]")]


class MovingDisc(_Model):
    type: Literal["moving_disc"]
    radius: PositiveFloat
    start: Point | None = Field(None, description="Position at t = 0 (with velocity).")
    velocity: Point | None = Field(None, description="Constant velocity [vx, vy] in m/s (with start).")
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
    stuck_radius: PositiveFloat | None = Field(None, description="Default max(robot.radius, 0.25) (m).")


class Expectation(_Model):
    reached: bool | None = None
    collision_free: bool | None = None
    status: Literal["reached", "collision", "timeout", "stuck"] | None = None
    max_time: PositiveFloat | None = None
    max_path_length: PositiveFloat | None = None
    max_path_length_ratio: PositiveFloat | None = None
    min_clearance: FiniteFloat | None = None


# Optional sections that may be left empty in a file (`obstacles:` with every obstacle commented out reads
# as null): null means "not given", i.e. the default.
NULLABLE_SECTIONS = ("description", "obstacles", "planner", "compare", "sim", "expect")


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
    description: str = ""
    workspace: Workspace
    robot: Robot
    targets: list[TargetEntry] = Field(min_length=1, description="Visited in order; the last is the goal.")
    goal_tolerance: PositiveFloat = Field(0.2, description="Tolerance of targets that give none (m).")
    obstacles: list[Obstacle] = Field(default_factory=list)
    planner: PlannerEntry | None = Field(None, description="Default {name: potential-flow}.")
    compare: list[PlannerEntry] | None = Field(None, description="Planners `apf compare` runs by default.")
    sim: Sim = Field(default_factory=Sim)
    expect: dict[str, Expectation] = Field(
        default_factory=dict, description="Expected outcomes keyed by `all` or a planner name."
    )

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


# ---------------------------------------------------------------------------------------------------------
# YAML with locations

_PLAIN_TAGS = {
    "tag:yaml.org,2002:null",
    "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float",
    "tag:yaml.org,2002:str",
    "tag:yaml.org,2002:seq",
    "tag:yaml.org,2002:map",
}

Path_ = tuple[Any, ...]


class _ScenarioLoader(yaml.SafeLoader):
    """PyYAML's safe loader, also reading YAML 1.2 floats without a dot or exponent sign (``1e-3``, ``2E5``),
    which PyYAML's YAML 1.1 resolver reads as strings: a strict float field would refuse ``max_speed: 1e3``."""


_ScenarioLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


@dataclass
class LocatedData:
    """Plain data from a YAML file, with the (line, column) of every value and mapping key (1-based)."""

    data: Any
    source: str
    value_marks: dict[Path_, tuple[int, int]]
    key_marks: dict[Path_, tuple[int, int]]
    override_paths: dict[Path_, str]


def _mark(node: Node) -> tuple[int, int]:
    return node.start_mark.line + 1, node.start_mark.column + 1


def _short_tag(tag: str) -> str:
    return "!!" + tag.removeprefix("tag:yaml.org,2002:") if tag.startswith("tag:yaml.org,2002:") else tag


class _Walker:
    """Turns composed YAML nodes into plain data while recording where every value came from."""

    def __init__(self, loader: _ScenarioLoader, source: str):
        self.loader = loader
        self.source = source
        self.value_marks: dict[Path_, tuple[int, int]] = {}
        self.key_marks: dict[Path_, tuple[int, int]] = {}
        self.problems: list[Problem] = []

    def problem(self, node: Node, path: Path_, message: str) -> None:
        line, column = _mark(node)
        self.problems.append(Problem(self.source, format_path(path), message, line, column))

    def expanded_size(self, root: Node) -> int:
        """Number of nodes after expanding aliases, computed without expanding (alias-bomb guard)."""
        sizes: dict[int, int] = {}
        in_progress: set[int] = set()

        def size(node: Node) -> int:
            key = id(node)
            if key in sizes:
                return sizes[key]
            if key in in_progress:
                raise _RecursiveAnchor(node)
            in_progress.add(key)
            if isinstance(node, SequenceNode):
                total = 1 + sum(size(child) for child in node.value)
            elif isinstance(node, MappingNode):
                total = 1 + sum(size(k) + size(v) for k, v in node.value)
            else:
                total = 1
            in_progress.discard(key)
            sizes[key] = min(total, MAX_EXPANDED_NODES + 1)
            return sizes[key]

        return size(root)

    def walk(self, node: Node, path: Path_) -> Any:
        self.value_marks[path] = _mark(node)
        if node.tag not in _PLAIN_TAGS:
            self.problem(
                node, path, f"YAML tag {_short_tag(node.tag)} is not allowed: scenarios are plain data"
            )
            return None
        if isinstance(node, ScalarNode):
            return self.loader.construct_object(node)
        if isinstance(node, SequenceNode):
            return [self.walk(child, (*path, i)) for i, child in enumerate(node.value)]
        if isinstance(node, MappingNode):
            self.loader.flatten_mapping(node)  # resolves YAML merge keys (<<)
            out: dict[Any, Any] = {}
            for key_node, value_node in node.value:
                if not isinstance(key_node, ScalarNode) or key_node.tag not in _PLAIN_TAGS:
                    self.problem(key_node, path, "mapping keys must be plain scalars")
                    continue
                key = self.loader.construct_object(key_node)
                if key in out:
                    self.problem(key_node, (*path, key), f"duplicate key {key!r}")
                    continue
                self.key_marks[(*path, key)] = _mark(key_node)
                out[key] = self.walk(value_node, (*path, key))
            return out
        raise AssertionError(f"unexpected YAML node {node!r}")  # pragma: no cover


class _RecursiveAnchor(Exception):
    def __init__(self, node: Node):
        self.node = node


def read_yaml(path: str | Path, text: str | None = None) -> LocatedData:
    """Read a YAML scenario file into plain data with locations; raises ScenarioError."""
    path = Path(path)
    source = str(path)
    if text is None:
        try:
            if path.stat().st_size > MAX_FILE_BYTES:
                raise ScenarioError([Problem(source, "", f"file is larger than {MAX_FILE_BYTES} bytes")])
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ScenarioError([Problem(source, "", "no such file")]) from None
        except IsADirectoryError:
            raise ScenarioError([Problem(source, "", "is a directory, not a scenario file")]) from None
        except UnicodeDecodeError as error:
            raise ScenarioError([Problem(source, "", f"not UTF-8 text ({error.reason})")]) from None
        except OSError as error:
            raise ScenarioError([Problem(source, "", f"cannot read: {error.strerror}")]) from None
    loader = _ScenarioLoader(text)
    try:
        root = loader.get_single_node()
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        line = mark.line + 1 if mark else None
        column = mark.column + 1 if mark else None
        message = " ".join(str(part) for part in (error.context, error.problem) if part)
        raise ScenarioError([Problem(source, "", f"invalid YAML: {message}", line, column)]) from None
    except yaml.YAMLError as error:
        raise ScenarioError([Problem(source, "", f"invalid YAML: {error}")]) from None
    except RecursionError:
        raise ScenarioError([Problem(source, "", "YAML nesting is too deep")]) from None
    finally:
        loader.dispose()
    if root is None:
        raise ScenarioError(
            [Problem(source, "", "the file is empty; a scenario is a mapping (see `apf schema`)")]
        )
    walker = _Walker(loader, source)
    try:
        if walker.expanded_size(root) > MAX_EXPANDED_NODES:
            raise ScenarioError(
                [Problem(source, "", f"YAML expands to more than {MAX_EXPANDED_NODES} nodes (alias bomb?)")]
            )
        data = walker.walk(root, ())
    except _RecursiveAnchor as error:
        line, column = _mark(error.node)
        raise ScenarioError([Problem(source, "", "recursive YAML anchor", line, column)]) from None
    except RecursionError:
        raise ScenarioError([Problem(source, "", "YAML nesting is too deep")]) from None
    except yaml.YAMLError as error:
        raise ScenarioError([Problem(source, "", f"invalid YAML: {error}")]) from None
    if walker.problems:
        raise ScenarioError(walker.problems)
    if not isinstance(data, dict):
        line, column = _mark(root)
        raise ScenarioError([Problem(source, "", "a scenario must be a YAML mapping", line, column)])
    return LocatedData(data, source, walker.value_marks, walker.key_marks, {})


# ---------------------------------------------------------------------------------------------------------
# --set overrides

_OVERRIDE_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*(\[\d+\])*(\.[A-Za-z_][A-Za-z0-9_-]*(\[\d+\])*)*$")


def parse_override_path(text: str) -> Path_:
    """``planner.params.k`` -> ('planner', 'params', 'k'); ``obstacles[2].radius`` -> ('obstacles', 2, 'radius')."""
    if not _OVERRIDE_PATH.fullmatch(text):
        raise ValueError(f"{text!r} is not a field path like robot.max_speed or obstacles[2].radius")
    path: list[Any] = []
    for part in text.split("."):
        name, *indices = part.split("[")
        path.append(name)
        path.extend(int(index.rstrip("]")) for index in indices)
    return tuple(path)


def apply_overrides(located: LocatedData, overrides: Iterable[str]) -> None:
    """Apply ``path=value`` overrides (values parsed as YAML scalars or flow lists) in place."""
    problems = []
    for override in overrides:
        origin = f"--set {override}"
        path_text, sep, value_text = override.partition("=")
        try:
            if not sep:
                raise ValueError("expected path=value, e.g. --set planner.params.k=2")
            path = parse_override_path(path_text.strip())
            value = _parse_override_value(value_text)
            _set_path(located.data, path, value)
        except ValueError as error:
            problems.append(Problem(origin, "", str(error)))
            continue
        located.override_paths[path] = origin
    if problems:
        raise ScenarioError(problems)


def _parse_override_value(text: str) -> Any:
    try:
        value = yaml.load(text, Loader=_ScenarioLoader)  # a SafeLoader: no tags beyond plain data
    except yaml.YAMLError:
        raise ValueError(f"cannot parse value {text!r}") from None
    if isinstance(value, dict):
        raise ValueError("a --set value must be a number, string, boolean, null or a [list]")
    return value


def _is_planner_entry(path: Path_) -> bool:
    """``planner`` or ``compare[i]``: entries that have a short form (a bare planner name)."""
    return path == ("planner",) or (len(path) == 2 and path[0] == "compare" and isinstance(path[1], int))


def _set_path(data: Any, path: Path_, value: Any) -> None:
    node = data
    for depth, key in enumerate(path[:-1]):
        following = path[depth + 1]
        prefix = path[: depth + 1]
        if isinstance(key, int):
            if not isinstance(node, list) or key >= len(node):
                raise ValueError(f"{format_path(prefix)} does not exist")
        else:
            if not isinstance(node, dict):
                raise ValueError(f"{format_path(path[:depth])} is not a mapping")
            if key not in node or node[key] is None:
                if isinstance(following, int):
                    raise ValueError(f"{format_path(prefix)} does not exist")
                # `--set planner.params.k=2` on a file without a planner sets the default planner's k.
                node[key] = {}
                if prefix == ("planner",):
                    from apfcli.planners import default_planner_name

                    node[key] = {"name": default_planner_name()}
        # `planner: classic` is short for `{name: classic}`; expand it so that `planner.params.k` can be set.
        if _is_planner_entry(prefix) and isinstance(node[key], str):
            node[key] = {"name": node[key]}
        # `[x, y]` is short for `{position: [x, y]}`; expand it so that `targets[0].tolerance` can be set.
        is_target = len(prefix) == 2 and prefix[0] == "targets"
        if is_target and isinstance(node[key], list) and isinstance(following, str):
            node[key] = {"position": node[key]}
        node = node[key]
    last = path[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ValueError(f"{format_path(path)} does not exist")
    elif not isinstance(node, dict):
        raise ValueError(f"{format_path(path[:-1])} is not a mapping")
    node[last] = value


# ---------------------------------------------------------------------------------------------------------
# Validation


def format_path(path: Iterable[Any]) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


class _Locator:
    def __init__(self, located: LocatedData):
        self.located = located

    def problem(self, path: Path_, message: str, *, key: bool = False) -> Problem:
        """A problem at ``path``, located at the deepest part of ``path`` that the input has."""
        located = self.located
        for end in range(len(path), -1, -1):
            prefix = path[:end]
            if prefix in located.override_paths:
                return Problem(
                    located.source, format_path(path), f"{message} (from {located.override_paths[prefix]})"
                )
            marks = located.key_marks if key and end == len(path) else located.value_marks
            if prefix in marks:
                line, column = marks[prefix]
                return Problem(located.source, format_path(path), message, line, column)
        return Problem(located.source, format_path(path), message)

    def from_pydantic(self, error: ValidationError, prefix: Path_ = ()) -> list[Problem]:
        problems = []
        for item in error.errors(include_url=False):
            path = self._data_path((*prefix, *item["loc"]))
            kind = item["type"]
            message = item["msg"]
            if kind in ("union_tag_invalid", "union_tag_not_found"):
                path = (*path, "type")
                expected = item.get("ctx", {}).get("expected_tags", "")
                message = f"unknown obstacle type; expected one of {expected}"
            elif kind == "extra_forbidden":
                message = f"unknown field {path[-1]!r}" + _suggestion(self.located.data, path)
            elif kind == "missing":
                message = "required field is missing"
            elif kind == "value_error":
                message = message.removeprefix("Value error, ")
            value = item.get("input")
            # Our own validators (value_error) already quote the value in their message.
            if kind not in ("missing", "extra_forbidden", "value_error") and isinstance(
                value, (int, float, str, bool)
            ):
                message += f" (got {value!r})"
            problems.append(self.problem(path, message, key=kind == "extra_forbidden"))
        return problems

    def _data_path(self, loc: Path_) -> Path_:
        """Drop pydantic's union-tag components from ``loc`` by following the data it refers to."""
        node: Any = self.located.data
        path: list[Any] = []
        for index, part in enumerate(loc):
            last = index == len(loc) - 1
            if (
                isinstance(node, dict)
                and part in node
                or isinstance(node, list)
                and isinstance(part, int)
                and 0 <= part < len(node)
            ):
                node = node[part]
                path.append(part)
            elif last or isinstance(part, int):
                path.append(part)  # a missing field or item: named, located at its parent
            # else: a union member's name (e.g. 'circle' or 'list[float]'); not part of the data
        return tuple(path)


_KNOWN_FIELDS: dict[str, type[BaseModel]] = {
    "robot": Robot,
    "workspace": Workspace,
    "sim": Sim,
    "planner": PlannerSpec,
}
_OBSTACLE_MODELS: dict[str, type[BaseModel]] = {
    "circle": Circle,
    "polygon": Polygon,
    "rectangle": Rectangle,
    "moving_disc": MovingDisc,
}


def _suggestion(data: Any, path: Path_) -> str:
    """'; did you mean ...?' for a misspelt field name, when a close known name exists."""
    parent, unknown = path[:-1], path[-1]
    model: type[BaseModel] | None = None
    if not parent:
        model = Scenario
    elif len(parent) == 1 and parent[0] in _KNOWN_FIELDS:
        model = _KNOWN_FIELDS[parent[0]]
    elif len(parent) == 2 and parent[0] == "targets":
        model = Target
    elif len(parent) == 2 and parent[0] == "expect":
        model = Expectation
    elif len(parent) == 2 and parent[0] == "obstacles":
        try:
            model = _OBSTACLE_MODELS.get(data["obstacles"][parent[1]].get("type"))
        except (KeyError, IndexError, TypeError, AttributeError):
            model = None
    if model is None or not isinstance(unknown, str):
        return ""
    close = difflib.get_close_matches(unknown, list(model.model_fields), n=1)
    return f"; did you mean {close[0]!r}?" if close else f"; known fields: {', '.join(model.model_fields)}"


def validate_data(located: LocatedData) -> Scenario:
    """Validate located plain data into a Scenario, or raise ScenarioError listing every problem."""
    locator = _Locator(located)
    try:
        scenario = Scenario.model_validate(located.data)
    except ValidationError as error:
        raise ScenarioError(locator.from_pydantic(error)) from None
    problems = _semantic_problems(scenario, locator)
    if problems:
        raise ScenarioError(problems)
    return scenario


def load_scenario(
    path: str | Path, overrides: Iterable[str] = (), planner: str | None = None, text: str | None = None
) -> Scenario:
    """Load and validate a scenario file.

    ``overrides`` are ``path=value`` strings (``--set``), applied before validation so that they are
    checked like the file. ``planner`` replaces the file's planner (keeping its parameters only when the
    file configures that same planner, or lists it under `compare` with parameters).
    """
    located = read_yaml(path, text)
    if planner is not None:
        _select_planner(located.data, planner)
    apply_overrides(located, overrides)
    return validate_data(located)


def scenario_from_dict(data: Mapping[str, Any], source: str = "<data>") -> Scenario:
    """Validate a scenario given as plain data (as workers receive it)."""
    located = LocatedData(dict(data), source, {}, {}, {})
    return validate_data(located)


def _select_planner(data: dict[str, Any], name: str) -> None:
    current = data.get("planner")
    current_name = current.get("name") if isinstance(current, dict) else current
    if current_name == name:
        return
    params: Any = {}
    for entry in data.get("compare") or ():  # an unlabelled entry is the planner itself, not a variant
        if isinstance(entry, dict) and entry.get("name") == name and not entry.get("label"):
            params = entry.get("params", {})
            break
    data["planner"] = {"name": name, "params": params}


def _semantic_problems(scenario: Scenario, locator: _Locator) -> list[Problem]:
    """Rules that need geometry or the planner registry."""
    import shapely
    from shapely.geometry import Point as ShapelyPoint
    from shapely.geometry import Polygon as ShapelyPolygon
    from shapely.validation import explain_validity

    problems: list[Problem] = []
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    radius = scenario.robot.radius

    # (file index, distance from a point to the obstacle: 0 inside or on it); circles exactly, not as polygons.
    static_shapes: list[tuple[int, Callable[[float, float], float]]] = []
    for index, obstacle in enumerate(scenario.obstacles):
        where = ("obstacles", index)
        if isinstance(obstacle, Circle):
            (cx, cy), r = obstacle.center, obstacle.radius
            static_shapes.append(
                (index, lambda x, y, cx=cx, cy=cy, r=r: max(math.hypot(x - cx, y - cy) - r, 0.0))
            )
        elif isinstance(obstacle, (Polygon, Rectangle)):
            vertices = obstacle.points if isinstance(obstacle, Polygon) else obstacle.vertices()
            polygon = ShapelyPolygon(vertices)
            field = "points" if isinstance(obstacle, Polygon) else "size"
            # Collinear vertices first: shapely reports them as a "self-intersection", which misleads. The
            # hull, not the polygon's own area, because a bow-tie's signed halves cancel to zero area too.
            if polygon.convex_hull.area <= 1e-12:
                problems.append(locator.problem((*where, field), "the polygon has zero area"))
            elif not polygon.is_valid:
                problems.append(
                    locator.problem((*where, field), f"not a simple polygon: {explain_validity(polygon)}")
                )
            else:
                static_shapes.append(
                    (index, lambda x, y, polygon=polygon: shapely.distance(ShapelyPoint(x, y), polygon))
                )
        elif isinstance(obstacle, MovingDisc):
            problems.extend(_moving_disc_problems(obstacle, where, scenario.workspace.bounds, locator))

    # Start: inside the walls and clear of every obstacle (moving discs at t = 0 included).
    sx, sy = scenario.robot.start
    wall_clearance = min(sx - xmin, xmax - sx, sy - ymin, ymax - sy) - radius
    if wall_clearance < 0:
        problems.append(
            locator.problem(
                ("robot", "start"),
                f"the robot disc (radius {radius:g}) at {_fmt_point((sx, sy))} is not inside the workspace bounds",
            )
        )
    for index, distance_to in static_shapes:
        if distance_to(sx, sy) <= radius:
            problems.append(
                locator.problem(
                    ("robot", "start"),
                    f"the robot disc (radius {radius:g}) at the start touches obstacles[{index}]",
                )
            )
    for index, disc in scenario.moving_discs():
        if not _moving_disc_ok(disc):
            continue
        cx, cy = _moving_disc_position_at_zero(disc)
        if math.hypot(sx - cx, sy - cy) <= radius + disc.radius:
            problems.append(
                locator.problem(
                    ("robot", "start"),
                    f"the robot disc at the start touches obstacles[{index}] (a moving disc at t = 0)",
                )
            )

    # Targets: inside the walls, not inside (or on) a static obstacle.
    for target_index, target in enumerate(scenario.targets):
        tx, ty = target.position
        where = ("targets", target_index)
        if not (xmin < tx < xmax and ymin < ty < ymax):
            problems.append(
                locator.problem(where, f"target {_fmt_point((tx, ty))} is outside the workspace bounds")
            )
            continue
        for index, distance_to in static_shapes:
            if distance_to(tx, ty) == 0.0:
                problems.append(
                    locator.problem(where, f"target {_fmt_point((tx, ty))} lies inside obstacles[{index}]")
                )

    # A robot at full speed needs 2 r / v to cross the stuck circle: a shorter stuck_time calls it stuck.
    crossing = 2 * scenario.stuck_radius / scenario.robot.max_speed
    if scenario.sim.stuck_time is not None and scenario.sim.stuck_time <= crossing:
        problems.append(
            locator.problem(
                ("sim", "stuck_time"),
                f"must be longer than 2·stuck_radius/max_speed = {crossing:g} s, the time a robot at full "
                "speed takes to cross the stuck circle (or null to disable the check)",
            )
        )

    problems.extend(_planner_problems(scenario, locator))
    return problems


def _fmt_point(point: Sequence[float]) -> str:
    return "[" + ", ".join(f"{v:g}" for v in point) + "]"


def _moving_disc_ok(disc: MovingDisc) -> bool:
    has_constant = disc.start is not None and disc.velocity is not None
    return has_constant != (disc.waypoints is not None)


def _moving_disc_position_at_zero(disc: MovingDisc) -> tuple[float, float]:
    if disc.waypoints is not None:
        import numpy as np

        times = [w[0] for w in disc.waypoints]
        return (
            float(np.interp(0.0, times, [w[1] for w in disc.waypoints])),
            float(np.interp(0.0, times, [w[2] for w in disc.waypoints])),
        )
    assert disc.start is not None
    return disc.start[0], disc.start[1]


def _moving_disc_problems(
    disc: MovingDisc, where: Path_, bounds: Sequence[float], locator: _Locator
) -> list[Problem]:
    problems = []
    has_start, has_velocity, has_waypoints = (
        disc.start is not None,
        disc.velocity is not None,
        disc.waypoints is not None,
    )
    if has_waypoints and (has_start or has_velocity):
        field = "start" if has_start else "velocity"
        problems.append(
            locator.problem((*where, field), "give either start + velocity or waypoints, not both")
        )
    elif not has_waypoints and not (has_start and has_velocity):
        missing = "velocity" if has_start else "start"
        problems.append(
            locator.problem(
                (*where, missing),
                "a moving disc needs a motion: start + velocity, or waypoints [[t, x, y], ...]",
            )
        )
    if has_waypoints:
        assert disc.waypoints is not None
        for i in range(1, len(disc.waypoints)):
            if disc.waypoints[i][0] <= disc.waypoints[i - 1][0]:
                problems.append(
                    locator.problem(
                        (*where, "waypoints", i, 0),
                        f"waypoint times must be strictly increasing ({disc.waypoints[i][0]:g} after "
                        f"{disc.waypoints[i - 1][0]:g})",
                    )
                )
    if disc.bounce:
        if has_waypoints or not has_velocity:
            problems.append(
                locator.problem((*where, "bounce"), "bounce applies only to a constant-velocity disc")
            )
        elif has_start:
            assert disc.start is not None
            xmin, ymin, xmax, ymax = bounds
            x, y = disc.start
            r = disc.radius
            if 2 * r >= min(xmax - xmin, ymax - ymin):
                problems.append(
                    locator.problem((*where, "radius"), "a bouncing disc must fit inside the workspace")
                )
            elif not (xmin + r <= x <= xmax - r and ymin + r <= y <= ymax - r):
                problems.append(
                    locator.problem(
                        (*where, "start"), "a bouncing disc must start inside the walls (edge included)"
                    )
                )
    return problems


def _planner_problems(scenario: Scenario, locator: _Locator) -> list[Problem]:
    from apfcli.planners import UnknownPlannerError, load_planner_class, planner_names

    problems: list[Problem] = []

    def check(spec: PlannerSpec, where: Path_) -> None:
        try:
            planner_class = load_planner_class(spec.name)
        except UnknownPlannerError:
            problems.append(
                locator.problem(
                    (*where, "name"), f"unknown planner {spec.name!r}; known: {', '.join(planner_names())}"
                )
            )
            return
        try:
            params = planner_class.Params.model_validate(spec.params)
        except ValidationError as error:
            problems.extend(locator.from_pydantic(error, prefix=(*where, "params")))
            return
        for path, message in planner_class.scenario_problems(scenario, params):
            problems.append(locator.problem((*where, "params", *path), message))

    if scenario.planner is not None:
        check(scenario.planner, ("planner",))
    for index, entry in enumerate(scenario.compare or ()):
        check(entry, ("compare", index))
    labels = [
        spec.label
        for spec in [scenario.planner, *(scenario.compare or ())]
        if spec is not None and spec.label
    ]
    for label in labels:
        if ".." in label or not NAME_PATTERN.fullmatch(label):
            problems.append(
                locator.problem(("compare",), f"label {label!r} must match [A-Za-z0-9._-]+ without '..'")
            )
    known = list(dict.fromkeys([*planner_names(), *labels]))
    for key in scenario.expect:
        if key != "all" and key not in known:
            problems.append(
                locator.problem(
                    ("expect", key),
                    f"expectations are keyed by 'all', a planner name or a compare label; known: {', '.join(known)}",
                    key=True,
                )
            )
    return problems


# ---------------------------------------------------------------------------------------------------------
# JSON Schema


def json_schema() -> dict[str, Any]:
    """The JSON Schema of the format, in the Draft-07 subset that editors' YAML language servers read.

    Besides the pydantic-generated schema: `$defs` become `definitions`, targets and planner entries accept
    their short forms, and `planner.params` is described per planner (name -> its own parameter model).
    """
    from apfcli.planners import load_planner_class, planner_names

    schema = Scenario.model_json_schema(ref_template="#/definitions/{model}")
    definitions = schema.pop("$defs", {})
    point = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
    properties = schema["properties"]
    properties["targets"]["items"] = {"anyOf": [point, {"$ref": "#/definitions/Target"}]}

    label_schema = {
        "type": "string",
        "pattern": "^(?!.*\\.\\.)[A-Za-z0-9._-]+$",
        "description": PlannerSpec.model_fields["label"].description,
    }
    planner_variants = []
    for name in planner_names():
        params_schema = load_planner_class(name).Params.model_json_schema(
            ref_template="#/definitions/{model}"
        )
        definitions.update(params_schema.pop("$defs", {}))
        params_schema["title"] = f"{name} parameters"
        planner_variants.append(
            {
                "type": "object",
                "properties": {"name": {"const": name}, "params": params_schema, "label": label_schema},
                "required": ["name"],
                "additionalProperties": False,
            }
        )
    names_schema = {"type": "string", "enum": planner_names()}
    entry = {"anyOf": [names_schema, *planner_variants]}
    properties["planner"] = {"description": properties["planner"].get("description", ""), **entry}
    properties["compare"] = {
        "description": properties["compare"].get("description", ""),
        "type": "array",
        "items": entry,
    }
    definitions.pop("PlannerSpec", None)
    for key in NULLABLE_SECTIONS:
        section = properties[key]
        description = section.pop("description", None)
        properties[key] = {
            "anyOf": [section, {"type": "null"}],
            **({"description": description} if description else {}),
        }
    schema = {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "$id": "https://apf.invalid/scenario.schema.json",
        **schema,
        "definitions": definitions,
    }
    return _drop_keys(schema, {"discriminator"})


def _drop_keys(value: Any, keys: set[str]) -> Any:
    """Remove keywords outside Draft-07 (pydantic's OpenAPI `discriminator`)."""
    if isinstance(value, dict):
        return {k: _drop_keys(v, keys) for k, v in value.items() if k not in keys}
    if isinstance(value, list):
        return [_drop_keys(v, keys) for v in value]
    return value
