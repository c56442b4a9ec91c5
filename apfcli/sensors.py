"""Simulated range sensors: a ring of sonars on the robot's perimeter, read against the world (DESIGN.md).

A sonar at bearing φ (relative to the heading) sits on the robot's perimeter, at ``P + R e^{i(θ+φ)}``, and
looks along ``θ+φ`` with a beam of half-width ``w``: its *cone* is the set of points whose direction from
the sensor lies within ``w`` of the beam axis. The reading is the distance from the sensor to the nearest
obstacle point inside the cone, or −1 when nothing lies within ``max_range`` (the paper's "no echo").

The computation is exact, not a fan of sample rays (a fan misses a thin pole between its rays and
over-reads a wall seen at a grazing angle by up to ``d (1/cos(w/n) − 1)``). For ``0 < w < 90°`` the cone
is the intersection of two half-planes through the sensor, so:

* **Segments** (polygon edges and the four walls, which bound the obstacle "outside the box"): the part of
  a segment ``a + u (b − a)`` inside the cone is one interval of ``u`` (two linear inequalities, clipped to
  [0, 1]), and the distance to the sensor is convex in ``u``, so its minimum over the interval is the
  unconstrained foot of the perpendicular clipped into it. Polygons need no interior test: the sensor is
  outside every obstacle, so the nearest point of a polygon inside the cone lies on its boundary.
* **Discs** (static circles and moving discs at the present instant): if the direction to the centre lies
  in the cone, the nearest point of the disc lies on that line, at ``|c − s| − r``. Otherwise the nearest
  point of disc ∩ cone lies on the cone's boundary (a minimiser of a convex function over disc ∩ cone in
  the cone's interior would be the disc's own nearest point), that is on one of the two edge rays, where it
  is the ray's entry into the disc.

Every obstacle and every sensor is handled in one set of numpy operations, (sensors × segments) and
(sensors × discs) arrays: no Python loop over obstacles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.world import World

NO_ECHO = -1.0
# The paper's ring (ALGORITHMS.md §3): ten sonars from -90° (right) to +90° (left) in 20° steps.
DEFAULT_BEARINGS_DEG: tuple[float, ...] = tuple(-90.0 + 20.0 * i for i in range(10))
DEFAULT_HALF_WIDTH_DEG = 10.0
_EPS = 1e-12
# scan_many works on blocks of robots whose (apexes x obstacle pieces) tables stay below this many elements.
_BLOCK_ELEMENTS = 1_000_000


@dataclass(frozen=True)
class SonarScan:
    """One reading of every sonar: ``readings`` (K,) with −1 for no echo; where each echo came from."""

    readings: np.ndarray  # (K,) distance from each sensor to the nearest obstacle in its cone, or -1
    hits: np.ndarray  # (K, 2) the obstacle point that gave each reading; NaN where there is no echo
    origins: np.ndarray  # (K, 2) sensor positions on the robot's perimeter
    directions: np.ndarray  # (K,) beam axes, world angles in rad

    @property
    def echo(self) -> np.ndarray:
        """(K,) whether each sonar has an echo."""
        return self.readings >= 0


@dataclass(frozen=True)
class SonarScans:
    """:class:`SonarScan` for R robots at once: row ``i`` is robot ``i``'s scan."""

    readings: np.ndarray  # (R, K)
    hits: np.ndarray  # (R, K, 2)
    origins: np.ndarray  # (R, K, 2)
    directions: np.ndarray  # (R, K)

    @property
    def echo(self) -> np.ndarray:
        """(R, K) whether each sonar of each robot has an echo."""
        return self.readings >= 0

    def row(self, i: int) -> SonarScan:
        return SonarScan(self.readings[i], self.hits[i], self.origins[i], self.directions[i])


def _cross(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    return ax * by - ay * bx


def cone_distances(
    origins: np.ndarray,
    directions: np.ndarray,
    half_width: float,
    circle_centers: np.ndarray,
    circle_radii: np.ndarray,
    edge_start: np.ndarray,
    edge_end: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance from each apex to the nearest obstacle point inside its cone, and that point.

    ``origins`` (K, 2) cone apexes, ``directions`` (K,) axis angles (rad), ``half_width`` in (0, π/2) rad;
    discs ``circle_centers`` (C, 2) / ``circle_radii`` (C,); segments ``edge_start`` / ``edge_end`` (E, 2).
    Returns distances (K,) (+inf where the cone meets nothing) and points (K, 2) (NaN there).
    """
    if not 0.0 < half_width < 0.5 * math.pi:
        raise ValueError("the beam half-width must lie strictly between 0 and 90 degrees")
    origins = np.asarray(origins, dtype=float).reshape(-1, 2)
    directions = np.asarray(directions, dtype=float).reshape(-1)
    k = len(origins)
    # Unit vectors of the cone's right (clockwise) and left edge rays, (K, 1) columns for broadcasting.
    right_x, right_y = np.cos(directions - half_width)[:, None], np.sin(directions - half_width)[:, None]
    left_x, left_y = np.cos(directions + half_width)[:, None], np.sin(directions + half_width)[:, None]
    sx, sy = origins[:, 0:1], origins[:, 1:2]

    best = np.full(k, np.inf)
    best_point = np.full((k, 2), np.nan)

    if len(edge_start):
        # Segment points a + u v, relative to the apex: w + u v. Inside the cone: cross(e_r, w + u v) >= 0
        # and cross(w + u v, e_l) >= 0, each of the form alpha + u beta >= 0.
        wx, wy = edge_start[:, 0][None] - sx, edge_start[:, 1][None] - sy  # (K, E)
        vx = np.broadcast_to((edge_end[:, 0] - edge_start[:, 0])[None], wx.shape)
        vy = np.broadcast_to((edge_end[:, 1] - edge_start[:, 1])[None], wx.shape)
        u_low = np.zeros(wx.shape)
        u_high = np.ones(wx.shape)
        empty = np.zeros(wx.shape, dtype=bool)
        for alpha, beta in (
            (_cross(right_x, right_y, wx, wy), _cross(right_x, right_y, vx, vy)),
            (_cross(wx, wy, left_x, left_y), _cross(vx, vy, left_x, left_y)),
        ):
            with np.errstate(divide="ignore", invalid="ignore"):
                root = -alpha / beta
            u_low = np.where(beta > _EPS, np.maximum(u_low, root), u_low)
            u_high = np.where(beta < -_EPS, np.minimum(u_high, root), u_high)
            empty |= (np.abs(beta) <= _EPS) & (alpha < 0)  # parallel to the edge ray and outside it
        empty |= u_low > u_high
        length2 = np.maximum(vx * vx + vy * vy, _EPS)
        u = np.minimum(np.maximum(-(wx * vx + wy * vy) / length2, u_low), u_high)
        px, py = wx + u * vx, wy + u * vy
        distance = np.where(empty, np.inf, np.hypot(px, py))
        best, best_point = _keep_nearest(distance, px, py, sx, sy, best, best_point)

    if len(circle_radii):
        wx, wy = circle_centers[:, 0][None] - sx, circle_centers[:, 1][None] - sy  # (K, C) apex -> centre
        centre_distance = np.hypot(wx, wy)
        radii = np.broadcast_to(circle_radii[None], wx.shape)
        inside = centre_distance <= radii  # only when the robot overlaps a disc: the reading is 0
        axis_in_cone = (_cross(right_x, right_y, wx, wy) >= 0) & (_cross(wx, wy, left_x, left_y) >= 0)
        direct = np.where(axis_in_cone, centre_distance - radii, np.inf)
        # Entry of each edge ray into each disc, t = proj - sqrt(r² - perp²), where the ray meets it ahead.
        ray_entries = []
        for ex, ey in ((right_x, right_y), (left_x, left_y)):
            projection = wx * ex + wy * ey
            perpendicular2 = centre_distance**2 - projection**2
            meets = (projection > 0) & (perpendicular2 <= radii**2)
            entry = projection - np.sqrt(np.maximum(radii**2 - perpendicular2, 0.0))
            ray_entries.append(np.where(meets, np.maximum(entry, 0.0), np.inf))
        distance = np.minimum(direct, np.minimum(ray_entries[0], ray_entries[1]))
        distance = np.where(inside, 0.0, distance)
        # Where the nearest point is, in each case: along the centre line, or along one edge ray.
        along_axis = np.isfinite(direct) & (direct <= np.minimum(ray_entries[0], ray_entries[1]))
        along_right = ~along_axis & (ray_entries[0] <= ray_entries[1])
        reach = np.where(np.isfinite(distance), distance, 0.0)  # no point where nothing is met
        scale = np.where(centre_distance > _EPS, reach / np.maximum(centre_distance, _EPS), 0.0)
        px = np.where(along_axis | inside, wx * scale, np.where(along_right, right_x, left_x) * reach)
        py = np.where(along_axis | inside, wy * scale, np.where(along_right, right_y, left_y) * reach)
        best, best_point = _keep_nearest(distance, px, py, sx, sy, best, best_point)

    return best, best_point


def wall_segments(bounds: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The workspace rectangle's four sides as segments (start (4, 2), end (4, 2))."""
    xmin, ymin, xmax, ymax = (float(v) for v in bounds)
    corners = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]])
    return corners, np.roll(corners, -1, axis=0)


class SonarRing:
    """A ring of sonars on a disc robot, read against a World's static geometry and moving discs."""

    def __init__(
        self,
        world: World,
        robot_radius: float,
        bearings_deg: Sequence[float] = DEFAULT_BEARINGS_DEG,
        half_width_deg: float = DEFAULT_HALF_WIDTH_DEG,
        max_range: float = 20.0,
    ):
        if not bearings_deg:
            raise ValueError("a sonar ring needs at least one sonar")
        self.world = world
        self.robot_radius = float(robot_radius)
        self.bearings = np.radians(np.asarray(bearings_deg, dtype=float))
        self.half_width = math.radians(half_width_deg)
        self.max_range = float(max_range)
        walls_start, walls_end = wall_segments(world.bounds)
        # Static segments packed once: polygon edges and the four walls.
        self.edge_start = np.concatenate([world.static.edge_start, walls_start])
        self.edge_end = np.concatenate([world.static.edge_end, walls_end])
        # Bounding boxes of the segments: a cheap first cut to the ones within the sonars' reach.
        self.edge_low = np.minimum(self.edge_start, self.edge_end)
        self.edge_high = np.maximum(self.edge_start, self.edge_end)
        self.reach = self.robot_radius + self.max_range  # from the robot centre
        self.names = tuple(f"sonar{i + 1}" for i in range(len(self.bearings)))

    def __len__(self) -> int:
        return len(self.bearings)

    def scan(self, position: np.ndarray, heading: float, t: float) -> SonarScan:
        """Every sonar's reading for the robot at ``position`` with ``heading`` (rad) at time ``t``."""
        directions = heading + self.bearings
        origins = np.asarray(position, dtype=float)[None] + self.robot_radius * np.stack(
            [np.cos(directions), np.sin(directions)], axis=1
        )
        static, moving = self.world.static, self.world.moving
        if moving.count:
            centres = np.concatenate([static.circle_centers, moving.positions(t)])
            radii = np.concatenate([static.circle_radii, moving.radii])
        else:
            centres, radii = static.circle_centers, static.circle_radii
        # Only what lies within reach can echo: the exact computation runs on those alone.
        x, y = float(position[0]), float(position[1])
        near_edges = (
            (self.edge_low[:, 0] <= x + self.reach)
            & (self.edge_high[:, 0] >= x - self.reach)
            & (self.edge_low[:, 1] <= y + self.reach)
            & (self.edge_high[:, 1] >= y - self.reach)
        )
        near_discs = np.hypot(centres[:, 0] - x, centres[:, 1] - y) - radii <= self.reach
        distance, hits = cone_distances(
            origins,
            directions,
            self.half_width,
            centres[near_discs],
            radii[near_discs],
            self.edge_start[near_edges],
            self.edge_end[near_edges],
        )
        echo = distance <= self.max_range
        readings = np.where(echo, distance, NO_ECHO)
        hits = np.where(echo[:, None], hits, np.nan)
        return SonarScan(readings, hits, origins, directions)

    def scan_many(self, positions: np.ndarray, headings: np.ndarray, t: float) -> SonarScans:
        """:meth:`scan` for R robots at ``positions`` (R, 2) with ``headings`` (R,) at time ``t``, row by row
        the same numbers, computed for blocks of robots at once (R*K apexes in one :func:`cone_distances`).

        A block keeps the segments and discs within reach of any of its robots. The extra pieces a robot
        sees that way lie beyond its reach, so further than ``max_range`` from each of its sensors: they
        never beat an echo, and a reading beyond range is no echo either way.
        """
        positions = np.asarray(positions, dtype=float).reshape(-1, 2)
        headings = np.asarray(headings, dtype=float).reshape(-1)
        count, sonars = len(positions), len(self.bearings)
        directions = headings[:, None] + self.bearings[None]  # (R, K)
        origins = positions[:, None, :] + self.robot_radius * np.stack(
            [np.cos(directions), np.sin(directions)], axis=2
        )
        static, moving = self.world.static, self.world.moving
        if moving.count:
            centres = np.concatenate([static.circle_centers, moving.positions(t)])
            radii = np.concatenate([static.circle_radii, moving.radii])
        else:
            centres, radii = static.circle_centers, static.circle_radii
        distance = np.empty((count, sonars))
        hits = np.empty((count, sonars, 2))
        pieces = max(1, len(self.edge_start) + len(radii))
        block = max(1, _BLOCK_ELEMENTS // (sonars * pieces))
        for first in range(0, count, block):
            rows = slice(first, min(first + block, count))
            x, y = positions[rows, 0:1], positions[rows, 1:2]
            near_edges = (
                (self.edge_low[:, 0] <= x + self.reach)
                & (self.edge_high[:, 0] >= x - self.reach)
                & (self.edge_low[:, 1] <= y + self.reach)
                & (self.edge_high[:, 1] >= y - self.reach)
            ).any(axis=0)
            near_discs = (np.hypot(centres[:, 0] - x, centres[:, 1] - y) - radii <= self.reach).any(axis=0)
            block_distance, block_hits = cone_distances(
                origins[rows].reshape(-1, 2),
                directions[rows].reshape(-1),
                self.half_width,
                centres[near_discs],
                radii[near_discs],
                self.edge_start[near_edges],
                self.edge_end[near_edges],
            )
            distance[rows] = block_distance.reshape(-1, sonars)
            hits[rows] = block_hits.reshape(-1, sonars, 2)
        echo = distance <= self.max_range
        readings = np.where(echo, distance, NO_ECHO)
        hits = np.where(echo[..., None], hits, np.nan)
        return SonarScans(readings, hits, origins, directions)


def _keep_nearest(
    distance: np.ndarray,
    px: np.ndarray,
    py: np.ndarray,
    sx: np.ndarray,
    sy: np.ndarray,
    best: np.ndarray,
    best_point: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Per sensor (row), the nearest of these candidates if it beats the best so far, with its echo point."""
    rows = np.arange(len(distance))
    nearest = distance.argmin(axis=1)
    found = distance[rows, nearest] < best
    hit = np.stack([sx[:, 0] + px[rows, nearest], sy[:, 0] + py[rows, nearest]], axis=1)
    return np.where(found, distance[rows, nearest], best), np.where(found[:, None], hit, best_point)
