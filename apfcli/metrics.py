"""Metrics of a run (DESIGN.md's table) and the shortest reference path they are measured against.

Everything here is deterministic: the same run gives the same numbers. Costs measured in wall-clock time
(`wall_time`, `step_time_us`, ...) are kept apart in ``timing_metrics`` so that metrics.json is
byte-identical on a rerun.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.scenario import Scenario
    from apfcli.sim import Run

# Chord count per quarter circle when inflated obstacles are approximated by polygons. The chords lie inside
# the true rounded shapes, so the free space is slightly too large and the reference length a lower bound
# (short by at most r(1 - cos(π/32)) ≈ 0.5 % of the inflation per corner passed).
_QUAD_SEGMENTS = 8
# Segments closer than this (m) to the free-space boundary count as inside (boundary-hugging visibility edges).
_COVER_TOLERANCE = 1e-7


@dataclass(frozen=True)
class ReferencePath:
    """The shortest collision-free path through the targets in order among inflated static obstacles.

    ``points`` goes through each target point; ``length`` is a lower bound on the length of any path that
    counts as visiting them, i.e. that comes within each target's tolerance: the through-points length
    minus twice each intermediate tolerance and once the goal's (entering a target's disc and coming back
    out cannot save more than that), never below zero.
    """

    length: float | None  # None when some leg has no collision-free path
    points: np.ndarray  # (K, 2) polyline; empty when there is no path
    through_points_length: float | None = None


def reference_path(scenario: Scenario) -> ReferencePath:
    """Shortest path for the robot centre through the targets in order, walls and static obstacles inflated
    by the robot radius: a visibility graph over the free space's reflex corners, solved with scipy."""
    return _reference_path_cached(scenario.model_dump_json())


@lru_cache(maxsize=64)
def _reference_path_cached(scenario_json: str) -> ReferencePath:
    from apfcli.scenario import Scenario

    return _compute_reference_path(Scenario.model_validate_json(scenario_json))


def free_space(scenario: Scenario):
    """The region the robot centre may occupy, ignoring moving discs (shapely geometry)."""
    import shapely
    from shapely.geometry import Point, box
    from shapely.geometry import Polygon as ShapelyPolygon

    radius = scenario.robot.radius
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    inner = box(xmin + radius, ymin + radius, xmax - radius, ymax - radius)
    inflated = [
        Point(circle.center).buffer(circle.radius + radius, quad_segs=_QUAD_SEGMENTS)
        for _, circle in scenario.static_circles()
    ]
    inflated += [
        ShapelyPolygon(points).buffer(radius, quad_segs=_QUAD_SEGMENTS)
        for _, points in scenario.static_polygons()
    ]
    if not inflated:
        return inner
    return inner.difference(shapely.union_all(inflated))


def _compute_reference_path(scenario: Scenario) -> ReferencePath:
    import shapely
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra
    from shapely.geometry import Point
    from shapely.ops import nearest_points  # not imported by `import shapely`

    free = free_space(scenario)
    waypoints = [np.array(scenario.robot.start, dtype=float)]
    slack = []  # how much of each target's tolerance a path can still save around the waypoint used
    for index, target in enumerate(scenario.targets):
        point = Point(target.position)
        tolerance = scenario.target_tolerance(index)
        if free.covers(point):
            waypoints.append(np.array(target.position, dtype=float))
            slack.append(tolerance)
            continue
        # A target closer to an obstacle than the robot radius: the centre can only get within tolerance.
        _, nearest = nearest_points(point, free)
        if point.distance(nearest) > tolerance:
            return ReferencePath(None, np.empty((0, 2)))
        waypoints.append(np.array([nearest.x, nearest.y]))
        slack.append(tolerance - point.distance(nearest))

    corners, neighbours = _reflex_corners(free)
    nodes = np.concatenate([np.array(waypoints), corners]) if len(corners) else np.array(waypoints)
    n_fixed = len(waypoints)
    i, j = np.triu_indices(len(nodes), k=1)
    keep = _tangent_at(nodes, neighbours, i, j, n_fixed) & _tangent_at(nodes, neighbours, j, i, n_fixed)
    i, j = i[keep], j[keep]
    lines = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
    region = free.buffer(_COVER_TOLERANCE)
    shapely.prepare(region)
    visible = shapely.covers(region, lines)
    i, j = i[visible], j[visible]
    lengths = np.linalg.norm(nodes[i] - nodes[j], axis=1)
    graph = coo_matrix((lengths, (i, j)), shape=(len(nodes), len(nodes))).tocsr()
    distances, predecessors = dijkstra(
        graph, directed=False, indices=np.arange(n_fixed - 1), return_predecessors=True
    )
    total = 0.0
    polyline: list[np.ndarray] = [nodes[0]]
    for leg in range(n_fixed - 1):
        length = distances[leg, leg + 1]
        if not np.isfinite(length):
            return ReferencePath(None, np.empty((0, 2)))
        total += float(length)
        chain = [leg + 1]
        while chain[-1] != leg:
            chain.append(int(predecessors[leg, chain[-1]]))
        polyline.extend(nodes[k] for k in reversed(chain[:-1]))
    bound = max(total - 2.0 * sum(slack[:-1]) - slack[-1], 0.0)
    return ReferencePath(bound, np.array(polyline), total)


def _reflex_corners(free) -> tuple[np.ndarray, np.ndarray]:
    """Corners of the free space where its boundary turns away from it (the only corners a shortest path
    can bend at), with each corner's two ring neighbours (K, 2, 2)."""
    from shapely.geometry import MultiPolygon
    from shapely.geometry.polygon import orient

    polygons = free.geoms if isinstance(free, MultiPolygon) else [free] if not free.is_empty else []
    corners, neighbours = [], []
    for polygon in polygons:
        if polygon.geom_type != "Polygon":
            continue
        polygon = orient(polygon, sign=1.0)  # exterior CCW, holes CW: the free side is always on the left
        for ring in [polygon.exterior, *polygon.interiors]:
            ring_points = _without_near_duplicates(np.asarray(ring.coords)[:-1])
            previous, following = np.roll(ring_points, 1, axis=0), np.roll(ring_points, -1, axis=0)
            incoming, outgoing = ring_points - previous, following - ring_points
            lengths = np.linalg.norm(incoming, axis=1) * np.linalg.norm(outgoing, axis=1)
            turn = _cross2(incoming, outgoing) / np.maximum(lengths, 1e-300)  # sine of the turn angle
            reflex = turn < -1e-9  # a right turn with the free side on the left
            corners.append(ring_points[reflex])
            neighbours.append(np.stack([previous[reflex], following[reflex]], axis=1))
    if not corners:
        return np.empty((0, 2)), np.empty((0, 2, 2))
    return np.concatenate(corners), np.concatenate(neighbours)


def _without_near_duplicates(points: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """Drop ring vertices that repeat their predecessor up to rounding (shapely's unions leave such pairs,
    e.g. 2.85 and 2.8499999999999996, and the corner between them would otherwise look straight)."""
    keep = np.linalg.norm(points - np.roll(points, 1, axis=0), axis=1) > tolerance
    return points[keep] if keep.any() else points[:1]


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _tangent_at(
    nodes: np.ndarray, neighbours: np.ndarray, at: np.ndarray, to: np.ndarray, n_fixed: int
) -> np.ndarray:
    """Whether the segment at->to leaves each corner tangentially (both ring neighbours on one side).

    A shortest path only bends round a corner; a segment that would cut into the obstacle there is useless.
    Start and targets (the first n_fixed nodes) have no such constraint.
    """
    result = np.ones(len(at), dtype=bool)
    corner = at >= n_fixed
    if not corner.any():
        return result
    k = at[corner] - n_fixed
    direction = nodes[to[corner]] - nodes[at[corner]]
    side_prev = _cross2(direction, neighbours[k, 0] - nodes[at[corner]])
    side_next = _cross2(direction, neighbours[k, 1] - nodes[at[corner]])
    result[corner] = side_prev * side_next >= -1e-12
    return result


# ---------------------------------------------------------------------------------------------------------
# Run metrics


def path_length(positions: np.ndarray) -> float:
    steps = np.diff(positions, axis=0)
    return float(np.hypot(steps[:, 0], steps[:, 1]).sum())


def smoothness(positions: np.ndarray) -> float:
    """Total absolute heading change per metre travelled (deg/m), over steps that moved."""
    steps = np.diff(positions, axis=0)
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    moved = lengths > 1e-9
    total_length = lengths.sum()
    if moved.sum() < 2 or total_length <= 0:
        return 0.0
    angles = np.arctan2(steps[moved, 1], steps[moved, 0])
    turns = np.abs((np.diff(angles) + math.pi) % (2 * math.pi) - math.pi)
    return float(np.degrees(turns.sum()) / total_length)


def oscillations(positions: np.ndarray) -> int:
    """Direction reversals: consecutive moving steps whose directions differ by more than 90°."""
    steps = np.diff(positions, axis=0)
    moved = np.hypot(steps[:, 0], steps[:, 1]) > 1e-9
    steps = steps[moved]
    if len(steps) < 2:
        return 0
    return int(np.sum(np.einsum("ij,ij->i", steps[:-1], steps[1:]) < 0))


def escapes(modes: list[str], escape_modes: frozenset[str]) -> int:
    """Times the planner entered an escape mode from a non-escape mode."""
    inside = np.array([mode in escape_modes for mode in modes], dtype=bool)
    if inside.size == 0:
        return 0
    return int(inside[0]) + int(np.sum(inside[1:] & ~inside[:-1]))


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def compute_metrics(run: Run, reference: ReferencePath | None = None) -> dict[str, Any]:
    """Every deterministic metric of DESIGN.md for one run (JSON-ready: floats, ints, str, None)."""
    if reference is None:
        reference = reference_path(run.scenario)
    positions = run.positions
    length = path_length(positions)
    # Swept minima cover every instant of every step, end points included; a run of no steps has only its start.
    moving_min = float(run.swept_moving.min()) if run.swept_moving.size else math.inf
    static_min = float(run.swept_static.min()) if run.swept_static.size else float(run.clearance[0])
    min_clearance = min(static_min, moving_min)
    # Only a complete path compares with the shortest one: a stuck run's short path is not "efficient".
    ratio = None
    if run.reached and reference.length is not None and reference.length > 0:
        ratio = length / reference.length
    collision = None
    if run.collision is not None:
        collision = {
            "t": run.collision.t,
            "x": run.collision.position[0],
            "y": run.collision.position[1],
            "obstacle": run.collision.obstacle,
        }
    return {
        "scenario": run.scenario.name,
        "planner": run.planner_name,
        "planner_type": run.planner_type or run.planner_name,
        "status": run.status,
        "reached": run.reached,
        "collision_free": run.status != "collision",
        "targets_reached": run.targets_reached,
        "targets_total": len(run.scenario.targets),
        "time": float(run.t[-1]),
        "path_length": length,
        "shortest_path_length": reference.length,
        "path_length_ratio": ratio,
        "min_clearance": min_clearance,
        "min_clearance_static": static_min,
        "min_clearance_moving": _finite_or_none(moving_min),
        "smoothness": smoothness(positions),
        "oscillations": oscillations(positions),
        "escapes": escapes(run.mode, run.escape_modes),
        "steps": run.steps,
        "collision": collision,
        **dynamic_metrics(run),
        "planner_params": run.planner_params,
    }


def timing_metrics(run: Run) -> dict[str, float]:
    """Wall-clock costs of a run (not deterministic, hence not in metrics.json)."""
    steps = max(run.steps, 1)
    return {
        "wall_time": run.wall_time,
        "step_time_us": (run.planner_time + run.sim_time) / steps * 1e6,
        "planner_step_us": run.planner_time / steps * 1e6,
        "sim_step_us": run.sim_time / steps * 1e6,
    }


# ---------------------------------------------------------------------------------------------------------
# Dynamic-obstacle and motion metrics (docs/metrics.md)

DEFAULT_DANGER_DISTANCE = 0.5  # m of clearance to a moving disc below which the robot is "in danger"


def time_to_collision(
    relative_position: np.ndarray, relative_velocity: np.ndarray, contact_distance: np.ndarray
) -> np.ndarray:
    """Constant-velocity time to collision: the first tau >= 0 with |d + w tau| = contact distance, for
    relative positions d and velocities w (..., 2) (robot minus disc); 0 when already in contact, inf when
    the discs never touch on their present courses."""
    d, w = relative_position, relative_velocity
    a = np.einsum("...j,...j->...", w, w)
    b = 2.0 * np.einsum("...j,...j->...", d, w)
    c = np.einsum("...j,...j->...", d, d) - contact_distance**2
    discriminant = b * b - 4.0 * a * c
    meets = (a > 0) & (discriminant >= 0)
    root = np.where(
        meets, (-b - np.sqrt(np.where(meets, discriminant, 0.0))) / np.where(a > 0, 2 * a, 1.0), np.inf
    )
    ttc = np.where(root >= 0, root, np.inf)
    return np.where(c <= 0, 0.0, ttc)


def velocities(run: Run) -> np.ndarray:
    """The applied velocity (states, 2) of the step ending at each recorded state (0 at the start)."""
    return run.speed[:, None] * np.column_stack([np.cos(run.heading), np.sin(run.heading)])


def dynamic_metrics(run: Run, danger_distance: float | None = None) -> dict[str, Any]:
    """Separation, time to collision and danger with respect to the moving discs, target arrivals, and
    the largest acceleration and jerk, from the recorded states (docs/metrics.md)."""
    from apfcli.engine.world import World

    if danger_distance is None:
        danger_distance = getattr(run.scenario.sim, "danger_distance", None) or DEFAULT_DANGER_DISTANCE
    positions = run.positions
    velocity = velocities(run)
    durations = np.diff(run.t)
    out: dict[str, Any] = {
        "arrival_times": [
            None if not np.isfinite(a) else float(a)
            for a in (run.arrivals if run.arrivals is not None else [])
        ],
        "max_acceleration": None,
        "max_jerk": None,
        "min_separation": [],
        "min_ttc": None,
        "min_ttc_time": None,
        "time_in_danger": 0.0,
        "near_misses": 0,
        "danger_distance": float(danger_distance),
    }
    moving_steps = durations > 1e-12
    if moving_steps.sum() >= 1:
        acceleration = np.diff(velocity, axis=0)[moving_steps] / durations[moving_steps, None]
        out["max_acceleration"] = float(np.hypot(acceleration[:, 0], acceleration[:, 1]).max())
        if len(acceleration) >= 2:
            jerk = np.diff(acceleration, axis=0) / durations[moving_steps][1:, None]
            out["max_jerk"] = float(np.hypot(jerk[:, 0], jerk[:, 1]).max())
    world = World(run.scenario)
    if not world.moving.count:
        return out
    states = [world.moving.state(float(t)) for t in run.t]
    centres = np.stack([s[0] for s in states])  # (K, M, 2)
    disc_velocity = np.stack([s[1] for s in states])
    gap = positions[:, None, :] - centres
    contact = world.moving.radii + run.scenario.robot.radius
    separation = np.hypot(gap[..., 0], gap[..., 1]) - contact  # (K, M) clearance to each disc
    for m in range(world.moving.count):
        k = int(separation[:, m].argmin())
        out["min_separation"].append(
            {
                "disc": world.column_label(world.n_static + m),
                "separation": float(separation[k, m]),
                "t": float(run.t[k]),
                "x": float(positions[k, 0]),
                "y": float(positions[k, 1]),
            }
        )
    ttc = time_to_collision(gap, velocity[:, None, :] - disc_velocity, contact)  # (K, M)
    nearest = ttc.min(axis=1)
    k = int(nearest.argmin())
    if np.isfinite(nearest[k]):
        out["min_ttc"], out["min_ttc_time"] = float(nearest[k]), float(run.t[k])
    danger = separation.min(axis=1) < danger_distance  # at each state
    out["time_in_danger"] = float(durations[danger[1:]].sum())
    out["near_misses"] = int(danger[0]) + int(np.sum(danger[1:] & ~danger[:-1]))
    return out
