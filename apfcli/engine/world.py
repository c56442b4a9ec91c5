"""The world: static geometry packed once into numpy arrays, moving discs, and vectorized queries.

Every query is a handful of numpy operations over all obstacles at once (never a Python loop over
obstacles, never a shapely call on the hot path). Distances are *signed surface distances* from the query
point to each obstacle (negative inside); clearance subtracts the robot radius. Obstacles are the columns of
a distance table, in this order: static circles, static polygons (rectangles included), the four walls
(xmin, xmax, ymin, ymax), then moving discs.

Collision checks are continuous: the swept step segment against the static geometry (exact segment-segment
and segment-point distances), and the exact closest approach of the robot and each moving disc over the
step, split at the instants where a disc's motion has a kink (a waypoint time, a bounce).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from apfcli.engine.geometry import (
    EPS,
    counter_clockwise,
    point_segment_distance,
    segment_edges_parts,
    segment_point_distance,
    segments_edges_parts,
    segments_points_distance,
)
from apfcli.scenario import MovingDisc, Scenario

__all__ = [
    "WALL_NAMES",
    "MovingDiscs",
    "StaticGeometry",
    "Sweep",
    "SweepMany",
    "World",
    "point_segment_distance",
]
# Up to this many circles plus polygon edges a step's sweep looks at every obstacle: selecting the near
# ones (World.near_columns) costs more numpy calls than it saves (the result is the same either way).
_LOOK_AT_ALL_UP_TO = 16
WALL_NAMES = ("wall xmin", "wall xmax", "wall ymin", "wall ymax")
WALL_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])  # into the workspace
# x - xmin = x + (-xmin) and xmax - x = -x + xmax to the bit (StaticGeometry.wall_distances)
_WALL_SIGNS = np.array([1.0, -1.0])
_EPS = np.array(EPS)  # a 0-d array: a ufunc takes it in fewer steps than the Python float


# ---------------------------------------------------------------------------------------------------------
# Static geometry


class StaticGeometry:
    """Circles as centre/radius arrays, polygons as edge arrays, and the workspace box."""

    def __init__(self, scenario: Scenario):
        circles = scenario.static_circles()
        self.circle_sources = np.array([i for i, _ in circles], dtype=int)
        self.circle_centers = np.array([c.center for _, c in circles], dtype=float).reshape(-1, 2)
        self.circle_radii = np.array([c.radius for _, c in circles], dtype=float)
        # (1, C): for one robot, subtracting it from a (1, C) row needs no broadcasting (cheaper per call)
        self._radii_row = self.circle_radii[None]

        polygons = scenario.static_polygons()
        self.polygon_sources = np.array([i for i, _ in polygons], dtype=int)
        self.polygons = [counter_clockwise(np.asarray(points, dtype=float)) for _, points in polygons]
        counts = np.array([len(p) for p in self.polygons], dtype=int)
        self.edge_start = np.concatenate(self.polygons) if self.polygons else np.empty((0, 2))
        self.edge_end = (
            np.concatenate([np.roll(p, -1, axis=0) for p in self.polygons])
            if self.polygons
            else np.empty((0, 2))
        )
        self.edge_polygon = np.repeat(np.arange(len(self.polygons)), counts)
        n_edges = len(self.edge_start)
        # (P, Kmax) table of each polygon's edge indices, padded with n_edges (a column of +inf distances).
        k_max = int(counts.max()) if len(counts) else 0
        self.polygon_edges = np.full((len(self.polygons), k_max), n_edges, dtype=int)
        first = np.concatenate([[0], np.cumsum(counts)[:-1]]) if len(counts) else np.empty(0, dtype=int)
        for p, (start, count) in enumerate(zip(first, counts, strict=False)):
            self.polygon_edges[p, :count] = np.arange(start, start + count)

        self.bounds = np.array(scenario.workspace.bounds, dtype=float)
        # the same numbers as Python floats: unpacking them costs less per step than the array's
        self._bounds = tuple(float(b) for b in self.bounds)
        xmin, ymin, xmax, ymax = self._bounds
        self._wall_offsets = np.array([[-xmin, xmax], [-ymin, ymax]])  # see wall_distances
        self.n_circles = len(self.circle_radii)
        self.n_polygons = len(self.polygons)
        self.n_columns = self.n_circles + self.n_polygons + 4

    def polygon_contains(self, points: np.ndarray) -> np.ndarray:
        """(N, P) whether each point is strictly inside each polygon (crossing number, vectorized)."""
        if self.n_polygons == 0:
            return np.zeros((len(points), 0), dtype=bool)
        a, b = self.edge_start, self.edge_end
        px, py = points[:, 0:1], points[:, 1:2]
        straddles = (a[:, 1] > py) != (b[:, 1] > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
        crossings = (straddles & (px < x_cross)).astype(np.int64)  # (N, E)
        starts = self.polygon_edges[:, 0]
        return (np.add.reduceat(crossings, starts, axis=1) % 2).astype(bool)

    def wall_distances(self, points: np.ndarray) -> np.ndarray:
        """Signed distances (N, 4) from points (N, 2) to the walls xmin, xmax, ymin, ymax (x - xmin, xmax - x,
        y - ymin, ymax - y: multiplying by +-1 and adding the signed bound is exact, so these are the bits
        of the four subtractions, in two numpy calls)."""
        return self._walls_into(points, np.empty((len(points), 4)))

    def _walls_into(self, points: np.ndarray, out: np.ndarray) -> np.ndarray:
        """:meth:`wall_distances` written into ``out`` (N, 4), a view whose last axis is contiguous."""
        signed = np.multiply(points[:, :, None], _WALL_SIGNS)  # x, -x, y, -y
        np.add(signed, self._wall_offsets, out=out.reshape(len(points), 2, 2))
        return out

    def distances(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (N, S) to every static obstacle and wall, and unit gradients (N, S, 2)."""
        n = len(points)
        distance = np.empty((n, self.n_columns))
        gradient = np.empty((n, self.n_columns, 2))
        c, p = self.n_circles, self.n_polygons
        if c:
            diff = points[:, None, :] - self.circle_centers  # (N, C, 2): dx, dy
            squares = diff * diff
            norm = np.sqrt(squares[..., 0] + squares[..., 1])
            np.subtract(norm, self._radii_row, out=distance[:, :c])
            np.divide(diff, np.maximum(norm, _EPS)[..., None], out=gradient[:, :c])
        if p:
            d_edges, closest = point_segment_distance(points, self.edge_start, self.edge_end)
            d_padded = np.concatenate([d_edges, np.full((n, 1), np.inf)], axis=1)
            per_polygon = d_padded[:, self.polygon_edges]  # (N, P, Kmax)
            best = self.polygon_edges[np.arange(p)[None, :], per_polygon.argmin(axis=2)]  # (N, P)
            rows = np.arange(n)[:, None]
            nearest_distance = d_edges[rows, best]  # (N, P)
            nearest = closest[rows, best]  # (N, P, 2)
            sign = np.where(self.polygon_contains(points), -1.0, 1.0)
            away = points[:, None, :] - nearest
            gradient[:, c : c + p] = sign[..., None] * away / np.maximum(nearest_distance, EPS)[..., None]
            distance[:, c : c + p] = sign * nearest_distance
        self._walls_into(points, distance[:, c + p :])
        gradient[:, c + p :] = WALL_NORMALS
        return distance, gradient

    def min_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (N,) to the nearest static obstacle or wall (no gradients: cheaper)."""
        xmin, ymin, xmax, ymax = self.bounds
        x, y = points[:, 0], points[:, 1]
        nearest = np.minimum(np.minimum(x - xmin, xmax - x), np.minimum(y - ymin, ymax - y))
        if self.n_circles:
            gaps = np.hypot(x[:, None] - self.circle_centers[:, 0], y[:, None] - self.circle_centers[:, 1])
            nearest = np.minimum(nearest, (gaps - self.circle_radii).min(axis=1))
        if self.n_polygons:
            d_edges, _ = point_segment_distance(points, self.edge_start, self.edge_end)
            per_polygon = np.minimum.reduceat(d_edges, self.polygon_edges[:, 0], axis=1)
            signed = np.where(self.polygon_contains(points), -per_polygon, per_polygon)
            nearest = np.minimum(nearest, signed.min(axis=1))
        return nearest

    def sweep(self, p0: np.ndarray, p1: np.ndarray) -> tuple[float, int]:
        """Minimum distance from the segment p0-p1 to the static geometry, and the column that attains it."""
        best, column, _ = self.sweep_with_end(p0, p1)
        return best, column

    def sweep_with_end(self, p0: np.ndarray, p1: np.ndarray) -> tuple[float, int, float]:
        """Minimum distance from the segment p0-p1 to the static geometry, the column that attains it, and
        the distance at the end point p1 (computed on the way; exact when the segment is collision-free).

        The segment starts outside every obstacle (the previous step was collision-free), so it can only
        get inside a polygon by crossing an edge, which the segment-edge distance sees as 0.
        """
        xmin, ymin, xmax, ymax = self.bounds
        x0, y0, x1, y1 = float(p0[0]), float(p0[1]), float(p1[0]), float(p1[1])
        # The box is convex: the segment's distance to each wall is attained at an end point.
        walls = (min(x0, x1) - xmin, xmax - max(x0, x1), min(y0, y1) - ymin, ymax - max(y0, y1))
        best_wall = min(range(4), key=walls.__getitem__)
        best, column = float(walls[best_wall]), self.n_circles + self.n_polygons + best_wall
        end = min(x1 - xmin, xmax - x1, y1 - ymin, ymax - y1)
        if self.n_circles:
            gaps = segment_point_distance(p0, p1, self.circle_centers) - self.circle_radii
            k = int(gaps.argmin())
            if gaps[k] < best:
                best, column = float(gaps[k]), k
            end_gaps = (
                np.hypot(self.circle_centers[:, 0] - x1, self.circle_centers[:, 1] - y1) - self.circle_radii
            )
            end = min(end, float(end_gaps.min()))
        if self.n_polygons:
            d_edges, end_edges = segment_edges_parts(p0, p1, self.edge_start, self.edge_end)
            k = int(d_edges.argmin())
            if d_edges[k] < best:
                best, column = float(d_edges[k]), self.n_circles + int(self.edge_polygon[k])
            end = min(end, float(end_edges.min()))
        return best, column, end

    def column_distances(self, points: np.ndarray) -> np.ndarray:
        """Signed distances (N, S) from points (N, 2) to every static column (circles, polygons, walls),
        without gradients (cheaper than :meth:`distances`)."""
        columns = []
        x, y = points[:, 0:1], points[:, 1:2]
        if self.n_circles:
            gaps = np.hypot(x - self.circle_centers[:, 0], y - self.circle_centers[:, 1])
            columns.append(gaps - self.circle_radii)
        if self.n_polygons:
            d_edges, _ = point_segment_distance(points, self.edge_start, self.edge_end)
            per_polygon = np.minimum.reduceat(d_edges, self.polygon_edges[:, 0], axis=1)
            columns.append(np.where(self.polygon_contains(points), -per_polygon, per_polygon))
        columns.append(self.wall_distances(points))
        return np.concatenate(columns, axis=1)

    def sweep_many(
        self,
        p0: np.ndarray,
        p1: np.ndarray,
        columns: np.ndarray | None = None,
        start_distances: np.ndarray | None = None,
        with_column: bool = True,
        with_end: bool = True,
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """:meth:`sweep_with_end` for R segments p0-p1 (R, 2) at once: the minimum distance (R,) from each
        segment to the static geometry, the column (R,) that attains it, and the end point's distance (R,).

        ``columns`` (S,) bool restricts the obstacles looked at (the walls are always looked at); the
        caller guarantees that the others cannot attain either minimum (:meth:`World.near_columns`).
        ``start_distances`` (R, S), this geometry's distances at p0 (:meth:`distances` or
        :meth:`column_distances`), saves computing the walls' distances at p0 again. Without
        ``with_column`` the column is not looked for (None), and without ``with_end`` neither is the end
        point's distance (None): the minima alone take fewer numpy calls.
        """
        c, p = self.n_circles, self.n_polygons
        end_walls = self.wall_distances(p1)
        start_walls = self.wall_distances(p0) if start_distances is None else start_distances[:, c + p :]
        # The box is convex: the segment's distance to each wall is attained at an end point (and the
        # rounding of x - xmin is monotonic, so this is min(x0, x1) - xmin to the bit).
        walls = np.minimum(start_walls, end_walls)
        end = end_walls.min(axis=1) if with_end else None
        rows = column = None
        if with_column:
            wall = walls.argmin(axis=1)
            rows = np.arange(len(p0))
            best = walls[rows, wall]
            column = c + p + wall
        else:
            best = walls.min(axis=1)
        if columns is None:  # every circle, without a gather
            circles, centres, radii = None, self.circle_centers, self.circle_radii
        else:
            circles = np.flatnonzero(columns[:c])
            centres, radii = self.circle_centers[circles], self.circle_radii[circles]
        if len(radii):
            gaps = segments_points_distance(p0, p1, centres) - radii
            if with_column:
                k = gaps.argmin(axis=1)
                nearest = gaps[rows, k]
                closer = nearest < best
                best = np.where(closer, nearest, best)
                column = np.where(closer, k if circles is None else circles[k], column)
            else:
                best = np.minimum(best, gaps.min(axis=1))
            if with_end:
                gap = p1[:, None, :] - centres
                end_gaps = np.hypot(gap[..., 0], gap[..., 1]) - radii
                end = np.minimum(end, end_gaps.min(axis=1))
        if p:
            if columns is None:
                edges = np.arange(len(self.edge_start))
            else:
                edges = np.flatnonzero(columns[c : c + p][self.edge_polygon])
            if len(edges):
                d_edges, end_edges = segments_edges_parts(
                    p0, p1, self.edge_start[edges], self.edge_end[edges]
                )
                if with_column:
                    k = d_edges.argmin(axis=1)
                    nearest = d_edges[rows, k]
                    closer = nearest < best
                    best = np.where(closer, nearest, best)
                    column = np.where(closer, c + self.edge_polygon[edges[k]], column)
                else:
                    best = np.minimum(best, d_edges.min(axis=1))
                if with_end:
                    end = np.minimum(end, end_edges.min(axis=1))
        return best, column, end


# ---------------------------------------------------------------------------------------------------------
# Moving discs


_NO_DISCS = (np.empty((0, 2)), np.empty((0, 2)))
for _array in _NO_DISCS:
    _array.flags.writeable = False


class MovingDiscs:
    """Discs moving at constant velocity (optionally bouncing off the walls) or along timed waypoints."""

    def __init__(self, discs: list[tuple[int, MovingDisc]], bounds: np.ndarray):
        self.sources = np.array([i for i, _ in discs], dtype=int)
        self.radii = np.array([d.radius for _, d in discs], dtype=float)
        self.count = len(discs)
        self.bounds = bounds
        linear = [k for k, (_, d) in enumerate(discs) if d.waypoints is None]
        self.linear = np.array(linear, dtype=int)
        self.linear_start = np.array([discs[k][1].start for k in linear], dtype=float).reshape(-1, 2)
        self.linear_velocity = np.array([discs[k][1].velocity for k in linear], dtype=float).reshape(-1, 2)
        self.linear_bounce = np.array([discs[k][1].bounce for k in linear], dtype=bool)
        # Bouncing: the centre moves in the box shrunk by the radius, folded as a triangle wave.
        radii = self.radii[self.linear] if len(linear) else np.empty(0)
        self.bounce_low = (
            np.stack([bounds[0] + radii, bounds[1] + radii], axis=1) if len(linear) else np.empty((0, 2))
        )
        self.bounce_span = (
            np.stack([bounds[2] - bounds[0] - 2 * radii, bounds[3] - bounds[1] - 2 * radii], axis=1)
            if len(linear)
            else np.empty((0, 2))
        )
        timed = [k for k, (_, d) in enumerate(discs) if d.waypoints is not None]
        self.timed = np.array(timed, dtype=int)
        k_max = max((len(discs[k][1].waypoints or []) for k in timed), default=0)
        self.waypoint_times = np.full((len(timed), k_max), np.inf)
        self.waypoint_xy = np.zeros((len(timed), k_max, 2))
        self.waypoint_count = np.zeros(len(timed), dtype=int)
        for row, k in enumerate(timed):
            waypoints = np.asarray(discs[k][1].waypoints, dtype=float)
            n = len(waypoints)
            self.waypoint_times[row, :n] = waypoints[:, 0]
            self.waypoint_xy[row, :n] = waypoints[:, 1:]
            self.waypoint_xy[row, n:] = waypoints[-1, 1:]
            self.waypoint_count[row] = n
        # Bouncing discs' constants for finding wall hits inside a step (kinks of the motion).
        bounce = self.linear_bounce
        self.bounce_index = np.flatnonzero(bounce)
        self.bounce_span_b = self.bounce_span[bounce]
        self.bounce_velocity_b = self.linear_velocity[bounce]
        self.bounce_offset_b = self.linear_start[bounce] - self.bounce_low[bounce]
        self.has_kinks = bool(len(timed) or bounce.any())
        self.bounce_mask = bounce[:, None]
        self.safe_span = np.maximum(self.bounce_span, 1e-9)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities (M, 2) of every disc at time t (read-only arrays)."""
        if not self.count:
            return _NO_DISCS
        cached = self._cache.get(t)
        if cached is None:
            cached = self._state(t)
            cached[0].flags.writeable = False
            cached[1].flags.writeable = False
            if len(self._cache) >= 4:  # a step asks for a handful of instants: keep only the recent ones
                self._cache.pop(next(iter(self._cache)))
            self._cache[t] = cached
        return cached

    def _state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if len(self.linear) == self.count:  # the common case: no scatter into file order needed
            return self._linear_state(t)
        if len(self.timed) == self.count:
            return self._timed_state(t)
        positions = np.zeros((self.count, 2))
        velocities = np.zeros((self.count, 2))
        if len(self.linear):
            p, v = self._linear_state(t)
            positions[self.linear], velocities[self.linear] = p, v
        if len(self.timed):
            p, v = self._timed_state(t)
            positions[self.timed], velocities[self.timed] = p, v
        return positions, velocities

    def positions(self, t: float) -> np.ndarray:
        return self.state(t)[0]

    def _linear_state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        positions = self.linear_start + self.linear_velocity * t
        if not self.bounce_index.size:
            return positions, self.linear_velocity.copy()
        # Bouncing discs: the unfolded coordinate folded into [0, span] as a triangle wave (computed for
        # every linear disc with a safe span, then kept only for the bouncing ones: fewer numpy calls).
        span = self.safe_span
        phase = np.mod(positions - self.bounce_low, 2 * span)
        folded = self.bounce_low + span - np.abs(phase - span)
        positions = np.where(self.bounce_mask, folded, positions)
        velocities = np.where(self.bounce_mask & (phase >= span), -self.linear_velocity, self.linear_velocity)
        return positions, velocities

    def _timed_state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        times, xy, count = self.waypoint_times, self.waypoint_xy, self.waypoint_count
        rows = np.arange(len(times))
        index = np.sum(times <= t, axis=1) - 1  # segment start, -1 before the first waypoint
        before = index < 0
        after = index >= count - 1
        seg = np.clip(index, 0, np.maximum(count - 2, 0))
        t0 = times[rows, seg]
        t1 = np.where(count > 1, times[rows, np.minimum(seg + 1, times.shape[1] - 1)], t0 + 1.0)
        p0, p1 = xy[rows, seg], xy[rows, np.minimum(seg + 1, xy.shape[1] - 1)]
        duration = np.where(t1 > t0, t1 - t0, 1.0)
        fraction = np.clip((t - t0) / duration, 0.0, 1.0)
        positions = p0 + fraction[:, None] * (p1 - p0)
        velocities = (p1 - p0) / duration[:, None]
        positions = np.where(before[:, None], xy[:, 0], positions)
        positions = np.where(after[:, None], xy[rows, count - 1], positions)
        velocities = np.where((before | after)[:, None], 0.0, velocities)
        return positions, velocities

    def kinks(self, t0: float, t1: float) -> np.ndarray:
        """Sorted instants in (t0, t1) where some disc's velocity changes (waypoint times, bounces)."""
        if not self.has_kinks:
            return np.empty(0)
        instants = [self.waypoint_times[(self.waypoint_times > t0) & (self.waypoint_times < t1)].ravel()]
        if self.bounce_index.size:
            span, velocity, offset = self.bounce_span_b, self.bounce_velocity_b, self.bounce_offset_b
            k0 = np.floor((offset + velocity * t0) / span)
            k1 = np.floor((offset + velocity * t1) / span)
            crossing = k0 != k1
            if crossing.any():  # rare: a disc reaches a wall inside this very step
                for disc, axis in zip(*np.nonzero(crossing), strict=False):
                    low, high = sorted((k0[disc, axis], k1[disc, axis]))
                    ks = np.arange(low + 1, high + 1)
                    instants.append((ks * span[disc, axis] - offset[disc, axis]) / velocity[disc, axis])
        out = np.concatenate(instants)
        if out.size == 0:
            return out
        out = np.unique(out)
        return out[(out > t0) & (out < t1)]


# ---------------------------------------------------------------------------------------------------------
# The world


@dataclass(frozen=True)
class Sweep:
    """Minimum clearances over one step (robot radius subtracted) and what attained them."""

    static_clearance: float
    static_column: int
    moving_clearance: float  # +inf without moving discs
    moving_index: int  # -1 without moving discs
    end_clearance: float  # clearance at the step's end point; exact when the step is collision-free

    @property
    def clearance(self) -> float:
        return min(self.static_clearance, self.moving_clearance)


# not frozen: a frozen dataclass's __init__ costs microseconds per step, and this one is made every step
@dataclass
class SweepMany:
    """:class:`Sweep` for R robots: arrays (R,)."""

    static_clearance: np.ndarray | None  # None when the sweep was asked without the static geometry
    static_column: np.ndarray | None  # None when the sweep was asked without it
    moving_clearance: np.ndarray  # +inf without moving discs
    moving_index: np.ndarray  # -1 without moving discs
    end_clearance: np.ndarray | None  # None when the sweep was asked without it

    @property
    def clearance(self) -> np.ndarray:
        return np.minimum(self.static_clearance, self.moving_clearance)


class World:
    """Static geometry, moving discs and the robot radius, with vectorized distance and collision queries."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.static = StaticGeometry(scenario)
        self.moving = MovingDiscs(scenario.moving_discs(), self.static.bounds)
        self.robot_radius = scenario.robot.radius
        self.bounds = self.static.bounds
        self.n_static = self.static.n_columns
        self._no_disc_arrays: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def column_label(self, column: int) -> str:
        """What a distance-table column is, in the file's terms (``obstacles[3] (circle)``, ``wall xmax``)."""
        s = self.static
        if column < s.n_circles:
            return f"obstacles[{s.circle_sources[column]}] (circle)"
        column -= s.n_circles
        if column < s.n_polygons:
            index = int(s.polygon_sources[column])
            return f"obstacles[{index}] ({self.scenario.obstacles[index].type})"
        column -= s.n_polygons
        if column < 4:
            return WALL_NAMES[column]
        column -= 4
        return f"obstacles[{self.moving.sources[column]}] (moving_disc)"

    def distances(self, points: np.ndarray, t: float, moving: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Signed surface distances (N, K) from points to every obstacle column, and unit gradients (N, K, 2).

        Gradients point away from each obstacle (the direction in which its distance grows).
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        distance, gradient = self.static.distances(points)
        if moving and self.moving.count:
            return self.with_moving(points, distance, gradient, self.moving.positions(t))
        return distance, gradient

    def with_moving(
        self, points: np.ndarray, distance: np.ndarray, gradient: np.ndarray, centres: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Static distances (N, S) and gradients (N, S, 2) extended by the moving-disc columns, the discs
        at ``centres`` (M, 2)."""
        diff = points[:, None, :] - centres[None]
        norm = np.sqrt(np.einsum("nkj,nkj->nk", diff, diff))
        distance = np.concatenate([distance, norm - self.moving.radii], axis=1)
        gradient = np.concatenate([gradient, diff / np.maximum(norm, EPS)[..., None]], axis=1)
        return distance, gradient

    def clearance(self, points: np.ndarray, t: float) -> np.ndarray:
        """Clearance (N,) of the robot disc centred at each point: nearest obstacle distance minus radius."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        nearest = self.static.min_distance(points)
        if self.moving.count:
            centres = self.moving.positions(t)
            gaps = (
                np.hypot(points[:, 0:1] - centres[:, 0], points[:, 1:2] - centres[:, 1]) - self.moving.radii
            )
            nearest = np.minimum(nearest, gaps.min(axis=1))
        return nearest - self.robot_radius

    def sweep(self, p0: np.ndarray, p1: np.ndarray, t0: float, t1: float) -> Sweep:
        """Exact minimum clearances of the robot moving in a straight line p0 -> p1 during [t0, t1]."""
        static_distance, column, end_distance = self.static.sweep_with_end(p0, p1)
        moving_clearance, moving_index = np.inf, -1
        if self.moving.count:
            gaps = self._closest_approach(p0, p1, t0, t1)
            moving_index = int(gaps.argmin())
            moving_clearance = float(gaps[moving_index]) - self.robot_radius
            centres = self.moving.positions(t1)
            end_gaps = np.hypot(centres[:, 0] - p1[0], centres[:, 1] - p1[1]) - self.moving.radii
            end_distance = min(end_distance, float(end_gaps.min()))
        return Sweep(
            static_distance - self.robot_radius,
            column,
            moving_clearance,
            moving_index,
            end_distance - self.robot_radius,
        )

    def sweep_many(
        self,
        p0: np.ndarray,
        p1: np.ndarray,
        t0: float,
        t1: float,
        columns: np.ndarray | None = None,
        start_distances: np.ndarray | None = None,
        with_column: bool = True,
        with_end: bool = True,
        static: bool = True,
    ) -> SweepMany:
        """:meth:`sweep` for R robots moving p0 -> p1 (R, 2) during the same [t0, t1]; ``columns``,
        ``start_distances``, ``with_column`` (static_column None without it) and ``with_end``
        (end_clearance None without it) as in :meth:`StaticGeometry.sweep_many`. Without ``static`` only
        the moving discs are swept (static_clearance, static_column and end_clearance None): for a caller
        that has proved the static minimum cannot matter (the simulator's outcome runs). Without moving
        discs the moving clearances (+inf) and indices (-1) are shared read-only arrays: copy them before
        writing into them."""
        static_distance = column = end_distance = None
        with_end = with_end and static  # the end point's clearance needs its static distance
        if static:
            static_distance, column, end_distance = self.static.sweep_many(
                p0, p1, columns, start_distances, with_column, with_end
            )
        count = len(p0)
        if self.moving.count:
            gaps = self._closest_approach_many(p0, p1, t0, t1)
            moving_index = gaps.argmin(axis=1)
            moving_clearance = gaps[np.arange(count), moving_index] - self.robot_radius
            if with_end:
                centres = self.moving.positions(t1)
                end_gaps = (
                    np.hypot(p1[:, 0:1] - centres[:, 0], p1[:, 1:2] - centres[:, 1]) - self.moving.radii
                )
                end_distance = np.minimum(end_distance, end_gaps.min(axis=1))
        else:
            moving_clearance, moving_index = self._no_discs(count)
        return SweepMany(
            None if static_distance is None else static_distance - self.robot_radius,
            column,
            moving_clearance,
            moving_index,
            None if end_distance is None else end_distance - self.robot_radius,
        )

    def _no_discs(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """Read-only (count,) +inf clearances and -1 indices: what a sweep without moving discs returns,
        made once per batch size rather than every step."""
        cached = self._no_disc_arrays.get(count)
        if cached is None:
            cached = (np.full(count, np.inf), np.full(count, -1))
            for array in cached:
                array.flags.writeable = False
            self._no_disc_arrays[count] = cached
        return cached

    def near_columns(
        self, start_distances: np.ndarray, step_lengths: np.ndarray, nearest: np.ndarray | None = None
    ) -> np.ndarray | None:
        """(S,) bool: the static columns that can be nearest to some point of some robot's step, from the
        robots' distances (R, S) at the steps' starts and the steps' lengths (R,); None (look at every
        column) when there are too few obstacles for leaving some out to pay. ``nearest`` (R,), the rows'
        minima of ``start_distances``, saves computing them again.

        Distances are 1-Lipschitz, so an obstacle further than the nearest one plus twice the step at the
        start is neither the nearest on the step nor at its end (the 1e-9 m covers rounding)."""
        if self.static.n_circles + len(self.static.edge_start) <= _LOOK_AT_ALL_UP_TO:
            return None
        if nearest is None:
            nearest = start_distances.min(axis=1)
        reach = nearest + 2.0 * step_lengths + 1e-9
        return (start_distances <= reach[:, None]).any(axis=0)

    def _closest_approach_many(self, p0: np.ndarray, p1: np.ndarray, t0: float, t1: float) -> np.ndarray:
        """:meth:`_closest_approach` for R robots over the same interval: gaps (R, M). The discs' kinks are
        the same for every robot, so each piece is one (R, M) computation."""
        instants = np.concatenate([[t0], self.moving.kinks(t0, t1), [t1]])
        duration = max(t1 - t0, EPS)
        best = np.full((len(p0), self.moving.count), np.inf)
        centres_a = self.moving.positions(instants[0])
        step = p1 - p0
        for ta, tb in zip(instants[:-1], instants[1:], strict=False):
            centres_b = self.moving.positions(tb)
            robot_a = p0 + step * ((ta - t0) / duration)  # (R, 2)
            robot_b = p0 + step * ((tb - t0) / duration)
            start_x = robot_a[:, 0:1] - centres_a[:, 0]  # (R, M)
            start_y = robot_a[:, 1:2] - centres_a[:, 1]
            change_x = (robot_b[:, 0:1] - robot_a[:, 0:1]) - (centres_b[:, 0] - centres_a[:, 0])
            change_y = (robot_b[:, 1:2] - robot_a[:, 1:2]) - (centres_b[:, 1] - centres_a[:, 1])
            length2 = change_x * change_x + change_y * change_y
            s = np.minimum(
                np.maximum(-(start_x * change_x + start_y * change_y) / np.maximum(length2, EPS), 0.0), 1.0
            )
            gap = np.hypot(start_x + s * change_x, start_y + s * change_y) - self.moving.radii
            best = np.minimum(best, gap)
            centres_a = centres_b
        return best

    def _closest_approach(self, p0: np.ndarray, p1: np.ndarray, t0: float, t1: float) -> np.ndarray:
        """Minimum surface gap (M,) between the moving robot centre and each disc over [t0, t1].

        Between kinks both motions are linear, so the relative motion is a straight line and its closest
        point to the origin is exact.
        """
        instants = np.concatenate([[t0], self.moving.kinks(t0, t1), [t1]])
        duration = max(t1 - t0, EPS)
        best = np.full(self.moving.count, np.inf)
        centres_a = self.moving.positions(instants[0])
        for ta, tb in zip(instants[:-1], instants[1:], strict=False):
            centres_b = self.moving.positions(tb)
            robot_a = p0 + (p1 - p0) * ((ta - t0) / duration)
            robot_b = p0 + (p1 - p0) * ((tb - t0) / duration)
            start = robot_a - centres_a  # (M, 2)
            change = (robot_b - robot_a) - (centres_b - centres_a)
            length2 = np.einsum("ij,ij->i", change, change)
            s = np.minimum(
                np.maximum(-np.einsum("ij,ij->i", start, change) / np.maximum(length2, EPS), 0.0), 1.0
            )
            closest = start + s[:, None] * change
            gap = np.hypot(closest[:, 0], closest[:, 1]) - self.moving.radii
            best = np.minimum(best, gap)
            centres_a = centres_b
        return best

    def first_contact(self, p0: np.ndarray, p1: np.ndarray, t0: float, t1: float) -> float:
        """Fraction s in [0, 1] of the step at which the robot first touches an obstacle.

        Called once, when a sweep has found a collision. The least clearance over the first part of the
        step, ``sweep(p0, p0 + s (p1 - p0))``, is exact and can only fall as s grows, so bisection on its
        sign finds the first contact however briefly it lasts (sampling the clearance along the step misses
        a grazing touch between two samples and then reports a point past the contact).
        """

        def touched_by(s: float) -> bool:
            point = p0 + s * (p1 - p0)
            return self.sweep(p0, point, t0, t0 + s * (t1 - t0)).clearance < 0

        if touched_by(0.0):
            return 0.0
        if not touched_by(1.0):
            return 1.0
        low, high = 0.0, 1.0
        for _ in range(60):  # 2^-60 of a step: far below floating-point resolution of the positions
            middle = 0.5 * (low + high)
            if middle in (low, high):
                break
            if touched_by(middle):
                high = middle
            else:
                low = middle
        return high
