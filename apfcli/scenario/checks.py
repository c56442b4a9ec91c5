"""Validation beyond the file's structure: pydantic errors located in the file, geometry, semantic rules,
and the planners' own parameter models (the planner registry is imported inside the functions that need
it, so that the models never depend on the planners)."""

from __future__ import annotations

import difflib
import math
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Literal, get_args, get_origin

import numpy as np
from pydantic import BaseModel, TypeAdapter, ValidationError

from apfcli.scenario.errors import Problem, ScenarioError, format_path
from apfcli.scenario.limits import (
    CORNERS_PER_CIRCLE,
    CORNERS_PER_POLYGON,
    CORNERS_PER_POLYGON_VERTEX,
    MAX_BOUNCES_PER_STEP,
    MAX_COORDINATE,
    MAX_REFERENCE_CORNERS,
    MAX_SPEED,
    MAX_STEPS,
)
from apfcli.scenario.models import (
    NAME_PATTERN,
    Circle,
    Expectation,
    MovingDisc,
    Obstacle,
    PlannerEntry,
    PlannerSpec,
    Polygon,
    Rectangle,
    Robot,
    Scenario,
    Sim,
    Target,
    TargetEntry,
    Workspace,
)
from apfcli.scenario.yaml_reader import LocatedData, Path_


class _Locator:
    """Turns a field path into a located Problem: the file's line and column, or the ``--set`` it came from."""

    def __init__(self, located: LocatedData):
        self.located = located

    def problem(self, path: Path_, message: str, *, key: bool = False) -> Problem:
        """A problem at ``path``: "(from --set ...)" when an override set ``path`` or a part of it, else located
        at the deepest part of ``path`` that the file has."""
        located = self.located
        field = format_path(path)
        for end in range(1, len(path) + 1):  # the override that replaced the outermost part wins
            origin = located.override_paths.get(path[:end])
            if origin is not None:
                return Problem(located.source, field, f"{message} (from {origin})")
        own_marks = located.key_marks if key else located.value_marks
        if path and path not in own_marks:  # a field the file does not have: an override may have made it
            for override_path, origin in located.override_paths.items():
                if override_path[: len(path)] == path:
                    return Problem(located.source, field, f"{message} (from {origin})")
        for end in range(len(path), -1, -1):
            prefix = path[:end]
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
            bound = item.get("ctx", {}).get("le", item.get("ctx", {}).get("ge"))
            bounded = kind in ("less_than", "less_than_equal", "greater_than", "greater_than_equal")
            if bounded and isinstance(value, float) and not math.isfinite(value):
                message = "must be a finite number"
            elif bounded and bound in _STATED_LIMITS and not prefix:  # the format's own limits
                what, unit = _STATED_LIMITS[bound]
                message = f"{what} beyond ±{abs(bound):g} {unit} (docs/scenario-format.md, Limits)"
            # Our own validators (value_error) already quote the value in their message.
            if kind not in ("missing", "extra_forbidden", "value_error") and isinstance(
                value, (int, float, str, bool)
            ):
                message += f" (got {_shorten(repr(value))})"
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


# ---------------------------------------------------------------------------------------------------------
# Validation in one pass


def validate_data(located: LocatedData) -> Scenario:
    """Validate located plain data into a Scenario, or raise ScenarioError listing every problem.

    Everything is reported in one pass: what the reader found (tags, duplicate keys), what the models
    refuse, and the semantic, limit and planner checks run on every part of the file that did validate
    (a misspelt robot field does not hide a target inside an obstacle).
    """
    _numbers_as_written(located)
    _yaml_booleans_as_choices(located.data)
    locator = _Locator(located)
    problems = list(located.problems)
    nulled = [format_path(path) for path in located.nulled_paths]
    scenario: Scenario | None = None
    try:
        scenario = Scenario.model_validate(located.data)
    except ValidationError as error:
        for problem in locator.from_pydantic(error):
            # A value the reader already refused (a tag, say) reads as null: do not report it twice.
            if not any(_under(problem.field, field) for field in nulled):
                problems.append(problem)
    parts = _Parts.of(scenario) if scenario is not None else _Parts.salvage(located.data)
    # Geometry on user input may overflow or divide by zero on the way to a refusal; the refusal is the
    # message, numpy's and shapely's RuntimeWarnings are noise.
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        problems.extend(_semantic_problems(parts, locator))
        problems.extend(_limit_problems(parts, locator))
        problems.extend(_planner_problems(parts, scenario, locator))
    if problems or scenario is None:
        raise ScenarioError(problems)
    return scenario


_STATED_LIMITS = {
    bound: what
    for limit, what in ((MAX_COORDINATE, ("a coordinate or length", "m")), (MAX_SPEED, ("a speed", "m/s")))
    for bound in (limit, -limit)
}


def _shorten(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else f"{text[: limit - 5]}...{text[-2:]} ({len(text)} characters)"


def _under(field: str, parent: str) -> bool:
    return field == parent or field.startswith((parent + ".", parent + "["))


# Fields that hold text which YAML may read as a number (`name: 2024`, `name: 1e3`).
def _text_paths(data: dict[str, Any]) -> list[Path_]:
    paths: list[Path_] = [("name",), ("description",), ("planner", "label")]
    for section, field in (("targets", "name"), ("compare", "label")):
        entries = data.get(section)
        if isinstance(entries, list):
            paths.extend((section, index, field) for index in range(len(entries)))
    return paths


def _numbers_as_written(located: LocatedData) -> None:
    """A name written as a number keeps the text the file has: `name: 1e3` is the name '1e3', not 1000.0."""
    data = located.data
    if not isinstance(data, dict):
        return
    for path in _text_paths(data):
        parent: Any = data
        for part in path[:-1]:
            parent = _child(parent, part)
        last = path[-1]
        value = parent.get(last) if isinstance(parent, dict) else None
        if isinstance(value, (int, float)) and not isinstance(value, bool) and path in located.scalar_text:
            parent[last] = located.scalar_text[path]


def _child(node: Any, part: Any) -> Any:
    if isinstance(node, dict):
        return node.get(part)
    if isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
        return node[part]
    return None


def _literal_choices(annotation: Any) -> tuple[Any, ...]:
    """The values of a Literal annotation, also inside Optional/Union; () for other types."""
    if get_origin(annotation) is Literal:
        return get_args(annotation)
    return tuple(choice for arg in get_args(annotation) for choice in _literal_choices(arg))


def _yaml_booleans_as_choices(data: Any) -> None:
    """`vortex: off` unquoted is a boolean in YAML 1.1 (and `off`/`on` are words a user means): a boolean
    given to a planner parameter whose choices include 'off' (false) or 'on' (true) is read as that word."""
    from apfcli.planners import InvalidPlannerError, UnknownPlannerError, load_planner_class

    if not isinstance(data, dict):
        return
    compare = data.get("compare")
    entries = [data.get("planner"), *(compare if isinstance(compare, list) else ())]
    for entry in entries:
        if not (isinstance(entry, dict) and isinstance(entry.get("params"), dict)):
            continue
        try:
            params_model = load_planner_class(str(entry.get("name"))).Params
        except (UnknownPlannerError, InvalidPlannerError):
            continue  # reported by the planner checks
        params = entry["params"]
        for key, value in params.items():
            field = params_model.model_fields.get(key) if isinstance(key, str) else None
            if field is None or not isinstance(value, bool):
                continue
            choices = _literal_choices(field.annotation)
            word = "on" if value else "off"
            if word in choices and value not in choices:
                params[key] = word


@dataclass
class _Parts:
    """The parts of a scenario that validated, so that semantic checks run even when others did not."""

    workspace: Workspace | None
    robot: Robot | None
    obstacles: list[tuple[int, Any]]
    targets: list[tuple[int, Target]]
    sim: Sim | None
    planners: list[tuple[Path_, PlannerSpec]]
    expect_keys: list[Any]

    @classmethod
    def of(cls, scenario: Scenario) -> _Parts:
        planners: list[tuple[Path_, PlannerSpec]] = []
        if scenario.planner is not None:
            planners.append((("planner",), scenario.planner))
        planners.extend((("compare", i), entry) for i, entry in enumerate(scenario.compare or ()))
        return cls(
            scenario.workspace,
            scenario.robot,
            list(enumerate(scenario.obstacles)),
            list(enumerate(scenario.targets)),
            scenario.sim,
            planners,
            list(scenario.expect),
        )

    @classmethod
    def salvage(cls, data: dict[str, Any]) -> _Parts:
        def valid(adapter: TypeAdapter[Any], value: Any) -> Any:
            try:
                return adapter.validate_python(value)
            except ValidationError:
                return None

        def items(section: str) -> list[tuple[int, Any]]:
            values = data.get(section)
            return list(enumerate(values)) if isinstance(values, list) else []

        sim = Sim() if data.get("sim") is None else valid(_SIM, data.get("sim"))
        planners: list[tuple[Path_, PlannerSpec]] = []
        if data.get("planner") is not None:
            spec = valid(_PLANNER_ENTRY, data["planner"])
            if spec is not None:
                planners.append((("planner",), spec))
        for index, raw in items("compare"):
            spec = valid(_PLANNER_ENTRY, raw)
            if spec is not None:
                planners.append((("compare", index), spec))
        obstacles = [(i, o) for i, raw in items("obstacles") if (o := valid(_OBSTACLE, raw)) is not None]
        targets = [(i, t) for i, raw in items("targets") if (t := valid(_TARGET, raw)) is not None]
        expect = data.get("expect")
        return cls(
            valid(_WORKSPACE, data.get("workspace")),
            valid(_ROBOT, data.get("robot")),
            obstacles,
            targets,
            sim,
            planners,
            list(expect) if isinstance(expect, dict) else [],
        )

    @property
    def stuck_radius(self) -> float | None:
        if self.sim is not None and self.sim.stuck_radius is not None:
            return self.sim.stuck_radius
        return None if self.robot is None else max(self.robot.radius, 0.25)


_WORKSPACE = TypeAdapter(Workspace)
_ROBOT = TypeAdapter(Robot)
_SIM = TypeAdapter(Sim)
_OBSTACLE: TypeAdapter[Any] = TypeAdapter(Obstacle)
_TARGET = TypeAdapter(TargetEntry)
_PLANNER_ENTRY = TypeAdapter(PlannerEntry)


# ---------------------------------------------------------------------------------------------------------
# Semantic rules (geometry)


def _semantic_problems(parts: _Parts, locator: _Locator) -> list[Problem]:
    """Rules that need geometry: simple polygons, moving-disc motions, start and targets clear and inside."""
    import shapely
    from shapely.geometry import Point as ShapelyPoint
    from shapely.geometry import Polygon as ShapelyPolygon
    from shapely.validation import explain_validity

    problems: list[Problem] = []
    bounds = parts.workspace.bounds if parts.workspace is not None else None

    # (file index, distance from a point to the obstacle: 0 inside or on it); circles exactly, not as polygons.
    static_shapes: list[tuple[int, Callable[[float, float], float]]] = []
    for index, obstacle in parts.obstacles:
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
            problems.extend(_moving_disc_problems(obstacle, where, bounds, locator))

    robot = parts.robot
    if robot is not None and bounds is not None:
        # Start: inside the walls and clear of every obstacle (moving discs at t = 0 included).
        xmin, ymin, xmax, ymax = bounds
        radius = robot.radius
        sx, sy = robot.start
        wall_clearance = min(sx - xmin, xmax - sx, sy - ymin, ymax - sy) - radius
        if wall_clearance < 0:
            problems.append(
                locator.problem(
                    ("robot", "start"),
                    f"the robot disc (radius {radius:g}) at {_fmt_point((sx, sy))} is not inside the "
                    "workspace bounds",
                )
            )
    if robot is not None:
        sx, sy = robot.start
        radius = robot.radius
        for index, distance_to in static_shapes:
            if distance_to(sx, sy) <= radius:
                problems.append(
                    locator.problem(
                        ("robot", "start"),
                        f"the robot disc (radius {radius:g}) at the start touches obstacles[{index}]",
                    )
                )
        for index, disc in parts.obstacles:
            if not isinstance(disc, MovingDisc) or not _moving_disc_ok(disc):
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
    for target_index, target in parts.targets:
        tx, ty = target.position
        where = ("targets", target_index)
        if bounds is not None:
            xmin, ymin, xmax, ymax = bounds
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
    stuck_radius = parts.stuck_radius
    if robot is not None and parts.sim is not None and stuck_radius is not None:
        crossing = 2 * stuck_radius / robot.max_speed
        if parts.sim.stuck_time is not None and parts.sim.stuck_time <= crossing:
            problems.append(
                locator.problem(
                    ("sim", "stuck_time"),
                    f"must be longer than 2·stuck_radius/max_speed = {crossing:g} s, the time a robot at "
                    "full speed takes to cross the stuck circle (or null to disable the check)",
                )
            )
    return problems


def _fmt_point(point: Sequence[float]) -> str:
    return "[" + ", ".join(f"{v:g}" for v in point) + "]"


def _moving_disc_ok(disc: MovingDisc) -> bool:
    has_constant = disc.start is not None and disc.velocity is not None
    return has_constant != (disc.waypoints is not None)


def _moving_disc_position_at_zero(disc: MovingDisc) -> tuple[float, float]:
    if disc.waypoints is not None:
        times = [w[0] for w in disc.waypoints]
        return (
            float(np.interp(0.0, times, [w[1] for w in disc.waypoints])),
            float(np.interp(0.0, times, [w[2] for w in disc.waypoints])),
        )
    assert disc.start is not None
    return disc.start[0], disc.start[1]


def _moving_disc_problems(
    disc: MovingDisc, where: Path_, bounds: Sequence[float] | None, locator: _Locator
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
        elif has_start and bounds is not None:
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


# ---------------------------------------------------------------------------------------------------------
# Limits: the work a scenario implies


def _limit_problems(parts: _Parts, locator: _Locator) -> list[Problem]:
    """Refuse what the simulator cannot take in bounded time and memory (limits.py): the number of steps,
    the stuck window, and the wall hits of a bouncing disc within one step."""
    problems: list[Problem] = []
    sim = parts.sim
    if sim is None:
        return problems
    steps = sim.max_time / sim.dt
    if not steps <= MAX_STEPS:  # also catches an overflow to inf
        # Name the field that is out of the ordinary: a long max_time, else a small dt.
        field = "max_time" if sim.max_time > Sim.model_fields["max_time"].default else "dt"
        value = sim.max_time if field == "max_time" else sim.dt
        other = f" at dt {sim.dt:g} s" if field == "max_time" else f" over max_time {sim.max_time:g} s"
        problems.append(
            locator.problem(
                ("sim", field),
                f"{value:g} s{other} gives {_estimate(steps)} steps; at most {MAX_STEPS:.0e} "
                "(docs/scenario-format.md, Limits)",
            )
        )
    # The stuck window only when the run length is fine: a tiny dt is one problem, not two.
    elif sim.stuck_time is not None and not sim.stuck_time / sim.dt <= MAX_STEPS:
        problems.append(
            locator.problem(
                ("sim", "stuck_time"),
                f"{sim.stuck_time:g} s at dt {sim.dt:g} s gives a stuck window of "
                f"{_estimate(sim.stuck_time / sim.dt)} steps; at most {MAX_STEPS:.0e} (or null to disable)",
            )
        )
    corners = _reference_corners(parts)
    if corners > MAX_REFERENCE_CORNERS:
        problems.append(
            locator.problem(
                ("obstacles",),
                f"the static obstacles have about {corners} corners once inflated, for the shortest "
                f"reference path; at most {MAX_REFERENCE_CORNERS} (docs/scenario-format.md, Limits)",
            )
        )
    if parts.workspace is not None:
        xmin, ymin, xmax, ymax = parts.workspace.bounds
        for index, disc in parts.obstacles:
            if not (isinstance(disc, MovingDisc) and disc.bounce and disc.velocity is not None):
                continue
            span_x, span_y = xmax - xmin - 2 * disc.radius, ymax - ymin - 2 * disc.radius
            if span_x <= 0 or span_y <= 0:
                continue  # refused above: the disc does not fit
            vx, vy = disc.velocity
            hits = (abs(vx) / span_x + abs(vy) / span_y) * sim.dt
            if hits > MAX_BOUNCES_PER_STEP:
                problems.append(
                    locator.problem(
                        ("obstacles", index, "velocity"),
                        f"a bouncing disc at {math.hypot(vx, vy):g} m/s meets the walls {_estimate(hits)} "
                        f"times per step of {sim.dt:g} s; at most {MAX_BOUNCES_PER_STEP} "
                        "(docs/scenario-format.md, Limits)",
                    )
                )
    return problems


def _reference_corners(parts: _Parts) -> int:
    """An upper estimate of the corners of the inflated static obstacles (limits.py)."""
    corners = 0
    for _, obstacle in parts.obstacles:
        if isinstance(obstacle, Circle):
            corners += CORNERS_PER_CIRCLE
        elif isinstance(obstacle, (Polygon, Rectangle)):
            vertices = len(obstacle.points) if isinstance(obstacle, Polygon) else 4
            corners += CORNERS_PER_POLYGON_VERTEX * vertices + CORNERS_PER_POLYGON
    return corners


def _estimate(value: float) -> str:
    return f"{value:.1e}" if math.isfinite(value) else "more than 1e308"


# ---------------------------------------------------------------------------------------------------------
# Planners


def _planner_problems(parts: _Parts, scenario: Scenario | None, locator: _Locator) -> list[Problem]:
    """Planner names (with a did-you-mean), their parameters against the planner's own model, labels and
    `expect` keys. A planner's scenario-dependent checks need the whole scenario, so they run only when
    the rest validated."""
    from apfcli.planners import InvalidPlannerError, UnknownPlannerError, load_planner_class, planner_names

    problems: list[Problem] = []

    def check(spec: PlannerSpec, where: Path_) -> None:
        try:
            planner_class = load_planner_class(spec.name)
        except UnknownPlannerError:
            problems.append(
                locator.problem(
                    (*where, "name"),
                    f"unknown planner {spec.name!r}; {_did_you_mean(spec.name, planner_names())}"
                    f"known: {', '.join(planner_names())}",
                )
            )
            return
        except InvalidPlannerError as error:  # a broken plug-in: the user's installation to fix
            problems.append(locator.problem((*where, "name"), str(error)))
            return
        try:
            params = planner_class.Params.model_validate(spec.params)
        except ValidationError as error:
            problems.extend(locator.from_pydantic(error, prefix=(*where, "params")))
            return
        non_finite = list(_non_finite(params.model_dump(), ()))
        for path, value in non_finite:
            problems.append(
                locator.problem((*where, "params", *path), f"must be a finite number (got {value!r})")
            )
        if non_finite:
            return
        if scenario is not None:
            for path, message in planner_class.scenario_problems(scenario, params):
                problems.append(locator.problem((*where, "params", *path), message))

    for where, spec in parts.planners:
        check(spec, where)
    labels = [spec.label for _, spec in parts.planners if spec.label]
    for label in labels:
        if ".." in label or not NAME_PATTERN.fullmatch(label):
            problems.append(
                locator.problem(("compare",), f"label {label!r} must match [A-Za-z0-9._-]+ without '..'")
            )
    known = list(dict.fromkeys([*planner_names(), *labels]))
    for key in parts.expect_keys:
        if key != "all" and key not in known:
            problems.append(
                locator.problem(
                    ("expect", key),
                    "expectations are keyed by 'all', a planner name or a compare label; "
                    f"{_did_you_mean(str(key), ['all', *known])}known: {', '.join(known)}",
                    key=True,
                )
            )
    return problems


def _non_finite(value: Any, path: Path_) -> Iterator[tuple[Path_, float]]:
    """(path, value) of every infinite or NaN number in a planner's validated parameters: no planner
    parameter means anything at infinity, and planners compute with them (`k: .inf` gives NaN forces)."""
    if isinstance(value, float) and not math.isfinite(value):
        yield path, value
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _non_finite(item, (*path, key))
    elif isinstance(value, (list, tuple)):
        for index, item in enumerate(value):
            yield from _non_finite(item, (*path, index))


def _did_you_mean(unknown: str, known: Sequence[str]) -> str:
    """ "did you mean 'potential-flow'? " for a near miss (case, '_' for '-', a typo), else ''."""

    def normal(name: str) -> str:
        return name.lower().replace("_", "-").replace(" ", "-")

    for name in known:
        if normal(name) == normal(unknown):
            return f"did you mean {name!r}? "
    close = difflib.get_close_matches(unknown, list(known), n=1)
    return f"did you mean {close[0]!r}? " if close else ""
