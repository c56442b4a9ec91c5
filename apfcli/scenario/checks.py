"""Validation beyond the file's structure: pydantic errors located in the file, geometry, semantic rules,
and the planners' own parameter models (the planner registry is imported inside the functions that need
it, so that the models never depend on the planners)."""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Sequence
from typing import Any

from pydantic import BaseModel, ValidationError

from apfcli.scenario.errors import Problem, ScenarioError, format_path
from apfcli.scenario.models import (
    NAME_PATTERN,
    Circle,
    Expectation,
    MovingDisc,
    PlannerSpec,
    Polygon,
    Rectangle,
    Robot,
    Scenario,
    Sim,
    Target,
    Workspace,
)
from apfcli.scenario.yaml_reader import LocatedData, Path_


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
