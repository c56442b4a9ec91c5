"""Metrics of a run (docs/metrics.md) and the shortest reference path they are measured against.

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
    by the robot radius: a visibility graph over the free space's reflex corners, solved with scipy. Its
    edges are found without testing every pair of corners (`_visibility_edges`): the cost grows about
    linearly with the corners of a forest of obstacles, not with their square (benchmarks/reference_path.py
    measures it)."""
    return _reference_path_cached(scenario.model_dump_json())


@lru_cache(maxsize=64)
def _reference_path_cached(scenario_json: str) -> ReferencePath:
    from apfcli.scenario import Scenario

    return _compute_reference_path(Scenario.model_validate_json(scenario_json))


def free_space(scenario: Scenario):
    """The region the robot centre may occupy, ignoring moving discs (shapely geometry)."""
    import shapely
    from shapely.geometry import Polygon as ShapelyPolygon
    from shapely.geometry import box

    radius = scenario.robot.radius
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    inner = box(xmin + radius, ymin + radius, xmax - radius, ymax - radius)
    circles = [circle for _, circle in scenario.static_circles()]
    inflated = []
    if circles:  # in one call: the same polygons as one buffer per circle, without a Python loop over 9 000
        centres = shapely.points(np.array([circle.center for circle in circles], dtype=float))
        radii = np.array([circle.radius for circle in circles], dtype=float) + radius
        inflated = list(shapely.buffer(centres, radii, quad_segs=_QUAD_SEGMENTS))
    inflated += [
        ShapelyPolygon(points).buffer(radius, quad_segs=_QUAD_SEGMENTS)
        for _, points in scenario.static_polygons()
    ]
    if not inflated:
        return inner
    return inner.difference(shapely.union_all(inflated))


def _compute_reference_path(scenario: Scenario) -> ReferencePath:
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
    i, j = _visibility_edges(free, nodes, neighbours, n_fixed, _obstacle_cores(scenario))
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
    nodes: np.ndarray, edges: np.ndarray, at: np.ndarray, to: np.ndarray, n_fixed: int
) -> np.ndarray:
    """Whether the segment at->to leaves each corner tangentially (both ring neighbours on one side).

    A shortest path only bends round a corner; a segment that would cut into the obstacle there is useless.
    Start and targets (the first n_fixed nodes) have no such constraint. ``edges`` (K, 2, 2) are each
    corner's ring neighbours minus the corner.
    """
    result = np.ones(len(at), dtype=bool)
    corner = at >= n_fixed
    if not corner.any():
        return result
    k = at[corner] - n_fixed
    direction = nodes[to[corner]] - nodes[at[corner]]
    side_prev = _cross2(direction, edges[k, 0])
    side_next = _cross2(direction, edges[k, 1])
    result[corner] = side_prev * side_next >= -1e-12
    return result


# ---------------------------------------------------------------------------------------------------------
# Visibility edges without testing every pair
#
# A pair of nodes is an edge when the segment between them leaves both ends tangentially (`_tangent_at`) and
# lies in the free space. Testing every pair costs the square of the node count (32 nodes per circle). Here
# each corner's tangent directions form two narrow cones (the corner's turn angle wide, 11.25° on a circle
# inflated with 8 chords per quarter); each cone is cut into bins and every bin gets a distance beyond which
# it is certainly blocked, by an obstacle core that spans the whole bin (or by the end of the nodes' bounding
# box). Only nodes inside a corner's cones and nearer than their bin's blocking distance are candidates,
# found with spatial indexes (one per class of tangent orientations: both ends must be tangent); the
# candidates then go through the same two tests as before, but that a corner's segment to its own ring
# neighbour, an edge of the free space's boundary, passes the visibility test by construction. Every
# pruning step only drops pairs that the tests would reject, so the edges, and hence the path, are the
# same as with every pair tested (tests/test_reference_path.py checks it against that implementation).

# Obstacle cores that block: each inflated circle's inscribed disc (the chords stay outside it) shrunk by
# this much (m). A segment through a core passes at least this deep inside an obstacle, far beyond
# _COVER_TOLERANCE, so the exact visibility test rejects it too.
_CORE_MARGIN = 1e-5
# Within this distance (m) of a corner every node is a candidate whatever its direction: the tangent test's
# absolute tolerance (1e-12 on a product of cross products) admits directions outside the cones only there.
_NEAR = 0.01
# Bins per tangent cone, each with its own blocking distance.
_CONE_BINS = 16
# The first radius (m) searched for blocking cores; doubled for the cones with bins still open.
_FIRST_RADIUS = 4.0
# Classes of line orientations over [0, π) for the candidates' lookup; best about as wide as a cone.
_ORIENTATION_CLASSES = 16
# Up to this many nodes every pair is tested (in one block): quicker than pruning for small scenes.
_EVERY_PAIR_UP_TO = 1000
# Segments given to the exact visibility test at once (bounds the memory of their shapely geometries).
_LINES_PER_BLOCK = 65536
# Rows (corner cones) handled per block, which bounds the memory of the candidate pairs.
_ROWS_PER_BLOCK = 8192


@dataclass(frozen=True)
class _TangentCones:
    """The two tangent cones of each of K corners, as 2K rows: row k is corner k's first cone (the
    directions between the incoming and the outgoing edge), row K + k the opposite one."""

    apex: np.ndarray  # (2K, 2)
    axis: np.ndarray  # (2K,) angle of the bisector
    half_width: np.ndarray  # (2K,) half the opening, widened by the tangent test's tolerance
    bounded: np.ndarray  # (2K,) False where pruning by direction is not safe (a cone near a half-plane)
    reach: np.ndarray  # (2K, _CONE_BINS) distance beyond which no point of the bin is visible (inf: open)
    bin_width: np.ndarray  # (2K,)

    def allows(self, nodes: np.ndarray, at: np.ndarray, to: np.ndarray, n_fixed: int) -> np.ndarray:
        """Whether node ``to`` may be visible from corner ``at`` along a tangent (waypoints: always): it lies
        in one of the corner's cones nearer than the bin's blocking distance, or within _NEAR."""
        result = np.ones(len(at), dtype=bool)
        corner = at >= n_fixed
        if not corner.any():
            return result
        k = at[corner] - n_fixed
        offset = nodes[to[corner]] - nodes[at[corner]]
        distance = np.hypot(offset[:, 0], offset[:, 1])
        relative = _wrap_angle(np.arctan2(offset[:, 1], offset[:, 0]) - self.axis[k])
        opposite = np.abs(relative) > math.pi / 2
        row = np.where(opposite, k + len(self.axis) // 2, k)
        relative = np.where(opposite, _wrap_angle(relative - math.pi), relative)
        position = np.floor((relative + self.half_width[row]) / self.bin_width[row])
        inside = (position >= 0) & (position <= _CONE_BINS)  # == _CONE_BINS: on the far edge
        bins = np.clip(position, 0, _CONE_BINS - 1).astype(np.intp)
        result[corner] = (
            ~self.bounded[row] | (distance <= _NEAR) | (inside & (distance <= self.reach[row, bins]))
        )
        return result


def _obstacle_cores(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Centres (M, 2) and radii (M,) of discs inside the inflated static circles, each at least _CORE_MARGIN
    inside its chord polygon (polygons and walls have none: they only prune less)."""
    circles = [circle for _, circle in scenario.static_circles()]
    if not circles:
        return np.empty((0, 2)), np.empty(0)
    centres = np.array([circle.center for circle in circles], dtype=float)
    inflated = np.array([circle.radius for circle in circles], dtype=float) + scenario.robot.radius
    inscribed = inflated * math.cos(math.pi / (4 * _QUAD_SEGMENTS))  # the chords' distance from the centre
    return centres, np.maximum(inscribed - _CORE_MARGIN, 0.0)


def _wrap_angle(angle: np.ndarray) -> np.ndarray:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _tangent_cones(corners: np.ndarray, neighbours: np.ndarray) -> _TangentCones:
    """The cones of directions that pass `_tangent_at` at each corner, without their blocking distances."""
    incoming = corners - neighbours[:, 0]
    outgoing = neighbours[:, 1] - corners
    angle_in = np.arctan2(incoming[:, 1], incoming[:, 0])
    angle_out = np.arctan2(outgoing[:, 1], outgoing[:, 0])
    turn = _wrap_angle(angle_in - angle_out)  # clockwise, in (0, π) at a reflex corner
    axis = angle_in - turn / 2
    # For a direction outside the cone by ε at distance L the test's product is below -L² |u1| |u2| sin ε
    # min(sin τ, cos(τ/2)) (u1, u2: the corner's edges, τ: its turn), so beyond _NEAR its tolerance of 1e-12
    # admits at most this ε: the cone is widened by it.
    edge_product = np.hypot(*incoming.T) * np.hypot(*outgoing.T)
    worst = np.maximum(_NEAR**2 * edge_product * np.minimum(np.sin(turn), np.cos(turn / 2)), 1e-300)
    tolerance = np.arcsin(np.minimum(1e-12 / worst, 1.0)) + 1e-9
    half_width = turn / 2 + tolerance
    bounded = (half_width < math.pi / 2 - 1e-3) & (tolerance < 1e-3)

    def twice(values: np.ndarray) -> np.ndarray:
        return np.concatenate([values, values])

    return _TangentCones(
        apex=twice(corners),
        axis=np.concatenate([axis, axis + math.pi]),
        half_width=twice(half_width),
        bounded=twice(bounded),
        reach=np.full((2 * len(corners), _CONE_BINS), np.inf),
        bin_width=twice(2.0 * half_width / _CONE_BINS),
    )


def _open_sector_boxes(cones: _TangentCones, rows: np.ndarray, inner: np.ndarray, outer: np.ndarray):
    """Bounding boxes of the part of each row's cone between distances inner and outer, over the bins still
    open at ``inner`` (reach > inner; from the first such bin to the last), as the boxes' diagonals (shapely
    segments, quicker to make than boxes: an index query without a predicate only reads the envelope)."""
    import shapely

    open_bins = cones.reach[rows] > inner[:, None]
    first = np.argmax(open_bins, axis=1)
    last = _CONE_BINS - 1 - np.argmax(open_bins[:, ::-1], axis=1)
    width = cones.bin_width[rows]
    start = cones.axis[rows] - cones.half_width[rows] + first * width
    half = (last + 1 - first) * width / 2
    axis, apex = start + half, cones.apex[rows]
    far = outer / np.cos(half)  # the trapezoid between the edge rays holds the sector
    points = []
    for side in (-1.0, 1.0):
        direction = np.stack([np.cos(axis + side * half), np.sin(axis + side * half)], axis=1)
        points += [apex + inner[:, None] * direction, apex + far[:, None] * direction]
    stacked = np.stack(points)
    low, high = stacked.min(axis=0), stacked.max(axis=0)
    pad = 1e-9 * (1.0 + np.abs(stacked).max(axis=0))  # rounding of the corners above
    return shapely.linestrings(np.stack([low - pad, high + pad], axis=1))


def _blocking_reach(cones: _TangentCones, centres: np.ndarray, radii: np.ndarray, span: float) -> None:
    """Fill cones.reach: for each bin, the smallest far distance of a core whose angular span covers the
    whole bin (every ray of the bin crosses that core, so nothing beyond it is visible), searching the
    distances up to _FIRST_RADIUS, then up to twice that, ... up to ``span``."""
    import shapely

    if len(centres) == 0:
        return
    tree = shapely.STRtree(shapely.box(*(centres - radii[:, None]).T, *(centres + radii[:, None]).T))
    active = np.flatnonzero(cones.bounded)
    inner, outer = 0.0, _FIRST_RADIUS
    while len(active):
        for start in range(0, len(active), _ROWS_PER_BLOCK):
            _block_by_cores(
                cones, active[start : start + _ROWS_PER_BLOCK], inner, outer, tree, centres, radii
            )
        if outer >= span:
            break
        # A bin blocked within `outer` is final: a core not met yet has every point farther than `outer`.
        active = active[~(cones.reach[active] <= outer).all(axis=1)]
        inner, outer = outer, 2.0 * outer


def _block_by_cores(cones: _TangentCones, rows: np.ndarray, inner: float, outer: float, tree, centres, radii):
    """Lower the reach of the rows' bins by the cores that meet their cones between inner and outer."""
    boxes = _open_sector_boxes(cones, rows, np.full(len(rows), inner), np.full(len(rows), outer))
    row_index, core = tree.query(boxes)
    row = rows[row_index]
    offset = centres[core] - cones.apex[row]
    distance = np.hypot(offset[:, 0], offset[:, 1])
    radius = radii[core]
    outside = distance > radius  # a corner is never inside a core; kept safe all the same
    row, offset, distance, radius = row[outside], offset[outside], distance[outside], radius[outside]
    half_span = np.arcsin(radius / distance)
    centre = _wrap_angle(np.arctan2(offset[:, 1], offset[:, 0]) - cones.axis[row])
    width = cones.bin_width[row]
    # Bins [first, last] lie wholly inside the core's span (angles measured from the cone's first edge).
    first = np.maximum(np.ceil((centre - half_span + cones.half_width[row]) / width), 0).astype(np.intp)
    last = np.minimum(np.floor((centre + half_span + cones.half_width[row]) / width) - 1, _CONE_BINS - 1)
    count = np.maximum(last.astype(np.intp) - first + 1, 0)
    far = distance + radius
    # A core over the whole cone (most near ones) lowers the row at once; the others bin by bin.
    whole = count == _CONE_BINS
    row_reach = np.full(len(cones.axis), np.inf)
    np.minimum.at(row_reach, row[whole], far[whole])
    touched = np.unique(row[whole])
    cones.reach[touched] = np.minimum(cones.reach[touched], row_reach[touched, None])
    part = np.flatnonzero(~whole & (count > 0))
    pair = np.repeat(part, count[part])
    flat = row[pair] * _CONE_BINS + first[pair] + _within_runs(count[part])
    np.minimum.at(cones.reach.reshape(-1), flat, far[pair])  # reshape of a contiguous array: a view


def _bound_by_extent(cones: _TangentCones, low: np.ndarray, high: np.ndarray) -> None:
    """Cap each bin's reach at the farthest point of the nodes' bounding box [low, high] in its directions:
    no node lies beyond (the box is convex, so that point is on a bin edge or is a box corner)."""
    bounded = np.flatnonzero(cones.bounded)
    for start in range(0, len(bounded), _ROWS_PER_BLOCK):
        rows = bounded[start : start + _ROWS_PER_BLOCK]
        apex, width = cones.apex[rows], cones.bin_width[rows]
        first_edge = cones.axis[rows] - cones.half_width[rows]
        edges = first_edge[:, None] + width[:, None] * np.arange(_CONE_BINS + 1)
        exit_distance = np.full(edges.shape, np.inf)
        for axis_index, trig in ((0, np.cos), (1, np.sin)):
            component = trig(edges)
            ahead = np.where(component > 0, high[axis_index], low[axis_index]) - apex[:, axis_index, None]
            with np.errstate(divide="ignore", invalid="ignore"):
                distance = np.where(component != 0, ahead / component, np.inf)
            np.minimum(exit_distance, distance, out=exit_distance)
        farthest = np.maximum(exit_distance[:, :-1], exit_distance[:, 1:])
        for corner in ([low[0], low[1]], [low[0], high[1]], [high[0], low[1]], [high[0], high[1]]):
            offset = np.asarray(corner) - apex
            relative = _wrap_angle(np.arctan2(offset[:, 1], offset[:, 0]) - first_edge)
            position = np.floor(relative / width)
            at = np.flatnonzero((position >= 0) & (position < _CONE_BINS))
            bins = position[at].astype(np.intp)
            distance = np.hypot(offset[at, 0], offset[at, 1])
            farthest[at, bins] = np.maximum(farthest[at, bins], distance)
        farthest = farthest * (1.0 + 1e-9) + 1e-9  # rounding of the exits above
        cones.reach[rows] = np.minimum(cones.reach[rows], farthest)


def _visibility_edges(
    free, nodes: np.ndarray, neighbours: np.ndarray, n_fixed: int, cores: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Every pair i < j of nodes whose segment is tangent at both ends (`_tangent_at`) and covered by the
    free space (within _COVER_TOLERANCE), sorted by (i, j): the edges of the visibility graph."""
    import shapely

    n_nodes = len(nodes)
    edges = neighbours - nodes[n_fixed:, None, :]  # as `neighbours[k] - nodes[n_fixed + k]`: the same numbers
    region = free.buffer(_COVER_TOLERANCE)
    shapely.prepare(region)
    low = nodes.min(axis=0)
    found_i, found_j = [], []
    if n_nodes <= _EVERY_PAIR_UP_TO:  # small scenes: every pair at once is quicker than pruning
        blocks = [(np.triu_indices(n_nodes, k=1), None)]
    else:
        cones = _tangent_cones(nodes[n_fixed:], neighbours)
        blocks = ((pairs, cones) for pairs in _candidate_pairs(nodes, n_fixed, cones, cores))
    for (i, j), cones in blocks:
        # The most selective test first: the far end's tangent (about 6 % pass on circles).
        keep = _tangent_at(nodes, edges, j, i, n_fixed)
        i, j = i[keep], j[keep]
        if cones is not None:
            keep = cones.allows(nodes, j, i, n_fixed)
            i, j = i[keep], j[keep]
            keep = cones.allows(nodes, i, j, n_fixed)
            i, j = i[keep], j[keep]
        keep = _tangent_at(nodes, edges, i, j, n_fixed)
        found_i.append(i[keep])
        found_j.append(j[keep])
    # A pair may come from several blocks (cone boxes overlap near their corner): once each.
    pair = np.unique(np.concatenate(found_i) * n_nodes + np.concatenate(found_j))
    i, j = pair // n_nodes, pair % n_nodes
    # Nearby segments one after another: the prepared region's index is then walked in cache order.
    cell = np.floor((nodes[i] - low) / 4.0).astype(np.int64)
    order = np.lexsort((cell[:, 0], cell[:, 1]))
    # A corner's segment to its ring neighbour is an edge of the free space's boundary, inside the region
    # by construction (and nearly half of all edges): no need to test it.
    visible = np.zeros(len(i), dtype=bool)
    if len(neighbours):
        k = np.maximum(i - n_fixed, 0)
        visible = (i >= n_fixed) & (
            (neighbours[k, 0] == nodes[j]).all(axis=1) | (neighbours[k, 1] == nodes[j]).all(axis=1)
        )
    order = order[~visible[order]]
    for start in range(0, len(order), _LINES_PER_BLOCK):
        block = order[start : start + _LINES_PER_BLOCK]
        lines = shapely.linestrings(np.stack([nodes[i[block]], nodes[j[block]]], axis=1))
        visible[block] = shapely.covers(region, lines)
    return i[visible], j[visible]  # sorted by (i, j), as np.unique left them


def _candidate_pairs(
    nodes: np.ndarray, n_fixed: int, cones: _TangentCones, cores: tuple[np.ndarray, np.ndarray]
):
    """Blocks of pairs (i, j), i < j, that hold every pair visible along tangents: for the start and the
    targets, every later node; for each corner, the nodes in its cones' pieces (each cone cut at 4, 8, 16,
    ... m, over its bins still open there) and those within _NEAR, and for the rare cones that cannot be
    pruned by direction, every later node."""
    import shapely

    n_nodes, n_corners = len(nodes), len(nodes) - n_fixed
    low, high = nodes.min(axis=0), nodes.max(axis=0)
    span = float(np.hypot(*(high - low))) + 1.0
    _bound_by_extent(cones, low, high)  # first: a cone facing a near wall needs no far search
    _blocking_reach(cones, *cores, span)

    for waypoint in range(n_fixed):  # they are few
        j = np.arange(waypoint + 1, n_nodes)
        yield np.full(len(j), waypoint), j

    # An index per class of line orientations (mod π): a corner is filed under the classes its tangent
    # orientations overlap, and a cone only looks up the classes of its own orientations, since a pair
    # needs the segment's orientation in both ends' cones (a quarter of the nodes of a plain lookup).
    first_class, class_count = _orientation_classes(cones, n_corners)
    member_corner = np.repeat(np.arange(n_corners), class_count)
    member_class = (np.repeat(first_class, class_count) + _within_runs(class_count)) % _ORIENTATION_CLASSES
    by_class = np.argsort(member_class, kind="stable")
    members = np.split(
        member_corner[by_class], np.cumsum(np.bincount(member_class, minlength=_ORIENTATION_CLASSES))[:-1]
    )
    points = shapely.points(nodes)  # made once, shared by every index
    trees = [shapely.STRtree(points[n_fixed + corners]) for corners in members]

    rows = np.flatnonzero(cones.bounded)
    extent = np.minimum(cones.reach[rows].max(axis=1), span)
    # A long thin cone's single bounding box would hold many times the nodes its pieces' boxes do.
    piece_count = 1 + np.maximum(np.ceil(np.log2(np.maximum(extent, 1e-300) / 4.0)), 0).astype(np.intp)
    piece_row = np.repeat(rows, piece_count)
    piece = _within_runs(piece_count)
    piece_inner = np.where(piece == 0, 0.0, 4.0 * 2.0 ** (piece - 1.0))
    piece_outer = np.minimum(4.0 * 2.0**piece, np.repeat(extent, piece_count))
    for start in range(0, len(piece_row), _ROWS_PER_BLOCK):
        block = slice(start, start + _ROWS_PER_BLOCK)
        boxes = _open_sector_boxes(cones, piece_row[block], piece_inner[block], piece_outer[block])
        corner = piece_row[block] % n_corners
        box_of = np.repeat(np.arange(len(corner)), class_count[corner])
        box_class = (
            np.repeat(first_class[corner], class_count[corner]) + _within_runs(class_count[corner])
        ) % (_ORIENTATION_CLASSES)
        for orientation in np.unique(box_class):
            these = box_of[box_class == orientation]
            box_index, member = trees[orientation].query(boxes[these])
            i = corner[these[box_index]] + n_fixed
            j = members[orientation][member] + n_fixed
            yield i[j > i], j[j > i]

    node_tree = shapely.STRtree(points)
    corner_points = points[n_fixed:]
    for start in range(0, n_corners, _ROWS_PER_BLOCK):
        block = np.arange(start, min(start + _ROWS_PER_BLOCK, n_corners))
        query_index, j = node_tree.query(corner_points[block], predicate="dwithin", distance=_NEAR)
        i = block[query_index] + n_fixed
        yield i[j > i], j[j > i]

    for k in np.flatnonzero(~cones.bounded[:n_corners] | ~cones.bounded[n_corners:]):
        j = np.arange(k + n_fixed + 1, n_nodes)
        yield np.full(len(j), k + n_fixed), j


def _within_runs(counts: np.ndarray) -> np.ndarray:
    """0, 1, ..., counts[0] - 1, 0, 1, ..., counts[1] - 1, ...: the position of each repeated item."""
    return np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)


def _orientation_classes(cones: _TangentCones, n_corners: int) -> tuple[np.ndarray, np.ndarray]:
    """For each corner, the first of the consecutive orientation classes (of width π/_ORIENTATION_CLASSES,
    mod π) that its tangent cones overlap, and how many; every class for a corner not pruned by direction."""
    width = math.pi / _ORIENTATION_CLASSES
    start = np.mod(cones.axis[:n_corners] - cones.half_width[:n_corners], math.pi)
    first = np.floor(start / width).astype(np.intp)
    last = np.floor((start + 2.0 * cones.half_width[:n_corners]) / width).astype(np.intp)
    count = np.minimum(last - first + 1, _ORIENTATION_CLASSES)
    count[~cones.bounded[:n_corners]] = _ORIENTATION_CLASSES
    return first % _ORIENTATION_CLASSES, count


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
    """Every deterministic metric of docs/metrics.md for one run (JSON-ready: floats, ints, str, None)."""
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
        # the path's extent: which side of an obstacle it went round (the passes_*_of expectations)
        "path_min_x": float(positions[:, 0].min()),
        "path_max_x": float(positions[:, 0].max()),
        "path_min_y": float(positions[:, 1].min()),
        "path_max_y": float(positions[:, 1].max()),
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
