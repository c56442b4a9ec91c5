"""Simulated range sensors: a ring of sonars on the robot's perimeter, read against the world (docs/algorithms.md §3).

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

**Noise** (the scenario's ``noise.sensor_sigma`` and ``noise.sensor_dropout``, docs/scenario-format.md,
"Repetitions and noise"): a ring given a :class:`RangeNoise` perturbs every scan after the exact
computation. Each robot draws from its own generator, per scan: one Gaussian error per sonar (when sigma >
0), then one uniform number per sonar (when dropout > 0). An echo ``d`` becomes ``max(0, d + e)``, and its
hit point moves along the line of sight with it; a reading beyond the range, or dropped, is no echo.
Without noise the readings are the exact ones, bit for bit.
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
# The paper's ring (docs/algorithms.md §3): ten sonars from -90° (right) to +90° (left) in 20° steps.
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
class RangeNoise:
    """Noise on range readings: ``sigma`` (m), ``dropout`` (probability per sonar and scan), and one random
    generator per robot of the batch (indexed by robot)."""

    sigma: float
    dropout: float
    generators: Sequence[np.random.Generator]

    def for_robot(self, robot: int) -> RangeNoise:
        """The noise of robot ``robot`` alone, as robot 0 of a ring that scans for that robot only."""
        return RangeNoise(self.sigma, self.dropout, [self.generators[robot]])

    def apply(
        self,
        readings: np.ndarray,
        hits: np.ndarray,
        origins: np.ndarray,
        directions: np.ndarray,
        robots: np.ndarray,
        max_range: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Noisy copies of ``readings`` (R, K) and ``hits`` (R, K, 2) of robots ``robots`` (R,), whose sensors
        sit at ``origins`` (R, K, 2) looking along ``directions`` (R, K)."""
        count, sonars = readings.shape
        error = np.zeros((count, sonars))
        dropped = np.zeros((count, sonars), dtype=bool)
        for row, robot in enumerate(robots):  # one draw per robot: robot i draws what it would alone
            generator = self.generators[int(robot)]
            if self.sigma > 0:
                error[row] = generator.normal(0.0, self.sigma, sonars)
            if self.dropout > 0:
                dropped[row] = generator.random(sonars) < self.dropout
        echo = readings >= 0
        noisy = np.maximum(readings + error, 0.0)
        keep = echo & ~dropped & (noisy <= max_range)
        # the hit moves along its line of sight from the sensor (the beam axis when it touches the sensor)
        sight = hits - origins
        length = np.hypot(sight[..., 0], sight[..., 1])
        axis = np.stack([np.cos(directions), np.sin(directions)], axis=-1)
        safe = np.where(length > _EPS, length, 1.0)
        unit = np.where((length > _EPS)[..., None], sight / safe[..., None], axis)
        moved = origins + unit * noisy[..., None]
        return (
            np.where(keep, noisy, NO_ECHO),
            np.where(keep[..., None], moved, np.nan),
        )


@dataclass(frozen=True)
class SonarScans:
    """:class:`SonarScan` for R robots at once: row ``i`` is robot ``i``'s scan."""

    readings: np.ndarray  # (R, K)
    hits: np.ndarray  # (R, K, 2)
    directions: np.ndarray  # (R, K)
    positions: np.ndarray  # (R, 2) the robot centres
    robot_radius: float

    @property
    def echo(self) -> np.ndarray:
        """(R, K) whether each sonar of each robot has an echo."""
        return self.readings >= 0

    @property
    def origins(self) -> np.ndarray:
        """(R, K, 2) sensor positions, computed on demand (a planner rarely needs them, and their cosines
        cost as much as the rest of a scan of robots that see nothing)."""
        return _sensor_origins(self.positions, self.directions, self.robot_radius)

    def row(self, i: int) -> SonarScan:
        """Robot ``i``'s scan, as :meth:`SonarRing.scan` returns it."""
        origins = _sensor_origins(self.positions[i : i + 1], self.directions[i : i + 1], self.robot_radius)
        return SonarScan(self.readings[i], self.hits[i], origins[0], self.directions[i])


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
    _check_half_width(half_width)
    origins = np.asarray(origins, dtype=float).reshape(-1, 2)
    directions = np.asarray(directions, dtype=float).reshape(-1)
    segments = discs = None
    if len(edge_start):
        segments = (
            edge_start[:, 0][None],
            edge_start[:, 1][None],
            edge_end[:, 0][None],
            edge_end[:, 1][None],
        )
    if len(circle_radii):
        discs = (circle_centers[:, 0][None], circle_centers[:, 1][None], circle_radii[None])
    # (K, 1) columns for broadcasting against (1, pieces) rows.
    return _nearest_in_cones(
        origins[:, 0:1], origins[:, 1:2], directions[:, None], half_width, segments, discs
    )


def _check_half_width(half_width: float) -> None:
    if not 0.0 < half_width < 0.5 * math.pi:
        raise ValueError("the beam half-width must lie strictly between 0 and 90 degrees")


def _nearest_in_cones(
    sx: np.ndarray,
    sy: np.ndarray,
    directions: np.ndarray,
    half_width: float,
    segments: tuple[np.ndarray, ...] | None,
    discs: tuple[np.ndarray, ...] | None,
    segment_valid: np.ndarray | None = None,
    disc_valid: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The kernel of :func:`cone_distances` on broadcastable arrays: apexes ``sx``, ``sy`` and axis angles
    ``directions`` of shape (..., 1), pieces (segment ends ax, ay, bx, by; disc centres cx, cy and radii)
    of shape (..., P) along the last axis; ``*_valid`` masks out padding pieces. Returns distances (...)
    and points (..., 2). Every operation is element-wise, so an apex gets the same numbers whichever other
    apexes and pieces share the arrays."""
    shape = sx.shape[:-1]
    # Unit vectors of the cone's right (clockwise) and left edge rays.
    right_x, right_y = np.cos(directions - half_width), np.sin(directions - half_width)
    left_x, left_y = np.cos(directions + half_width), np.sin(directions + half_width)

    best = np.full(shape, np.inf)
    best_point = np.full((*shape, 2), np.nan)

    if segments is not None:
        ax, ay, bx, by = segments
        # Segment points a + u v, relative to the apex: w + u v. Inside the cone: cross(e_r, w + u v) >= 0
        # and cross(w + u v, e_l) >= 0, each of the form alpha + u beta >= 0.
        wx, wy = ax - sx, ay - sy  # (..., E)
        vx = np.broadcast_to(bx - ax, wx.shape)
        vy = np.broadcast_to(by - ay, wx.shape)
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
        if segment_valid is not None:
            empty |= ~segment_valid
        length2 = np.maximum(vx * vx + vy * vy, _EPS)
        u = np.minimum(np.maximum(-(wx * vx + wy * vy) / length2, u_low), u_high)
        px, py = wx + u * vx, wy + u * vy
        distance = np.where(empty, np.inf, np.hypot(px, py))
        best, best_point = _keep_nearest(distance, px, py, sx, sy, best, best_point)

    if discs is not None:
        cx, cy, circle_radii = discs
        wx, wy = cx - sx, cy - sy  # (..., C) apex -> centre
        centre_distance = np.hypot(wx, wy)
        radii = np.broadcast_to(circle_radii, wx.shape)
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
        if disc_valid is not None:
            distance = np.where(disc_valid, distance, np.inf)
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
        # Noise on every scan (module docstring); None: the exact readings.
        self.noise: RangeNoise | None = None

    def __len__(self) -> int:
        return len(self.bearings)

    def scan(self, position: np.ndarray, heading: float, t: float, robot: int = 0) -> SonarScan:
        """Every sonar's reading for the robot at ``position`` with ``heading`` (rad) at time ``t``;
        ``robot`` picks the generator of :attr:`noise`."""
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
        if self.noise is not None:
            noisy, moved = self.noise.apply(
                readings[None], hits[None], origins[None], directions[None], np.array([robot]), self.max_range
            )
            readings, hits = noisy[0], moved[0]
        return SonarScan(readings, hits, origins, directions)

    def scan_many(
        self, positions: np.ndarray, headings: np.ndarray, t: float, robots: np.ndarray | None = None
    ) -> SonarScans:
        """:meth:`scan` for R robots at ``positions`` (R, 2) with ``headings`` (R,) at time ``t``: row by row
        the same numbers, computed for blocks of robots at once. ``robots`` (R,) are the robots' indices,
        which pick the generators of :attr:`noise` (default 0..R-1).

        Each robot keeps the pieces within its reach, exactly the ones :meth:`scan` keeps, gathered in the
        same order into a padded (robots, pieces) table, so that a robot pays for what is near it, not for
        what is near any robot of the block.
        """
        positions = np.asarray(positions, dtype=float).reshape(-1, 2)
        headings = np.asarray(headings, dtype=float).reshape(-1)
        count, sonars = len(positions), len(self.bearings)
        directions = headings[:, None] + self.bearings[None]  # (R, K)
        static, moving = self.world.static, self.world.moving
        if moving.count:
            centres = np.concatenate([static.circle_centers, moving.positions(t)])
            radii = np.concatenate([static.circle_radii, moving.radii])
        else:
            centres, radii = static.circle_centers, static.circle_radii
        near_edges, near_discs = self._near_many(positions, centres, radii)
        edge_counts, disc_counts = near_edges.sum(axis=1), near_discs.sum(axis=1)
        distance = np.full((count, sonars), np.inf)
        hits = np.full((count, sonars, 2), np.nan)
        seen = np.flatnonzero((edge_counts > 0) | (disc_counts > 0))  # the others meet nothing
        pieces = int(edge_counts.max(initial=0) + disc_counts.max(initial=0))
        block = max(1, _BLOCK_ELEMENTS // (sonars * max(pieces, 1)))
        for first in range(0, len(seen), block):
            rows = seen[first : first + block]
            segments = discs = segment_valid = disc_valid = None
            # One row per apex (robot-major, as in origins): flat 2-D tables keep numpy's loops long.
            if edge_counts[rows].any():
                index, segment_valid = _gather_index(near_edges[rows], edge_counts[rows], sonars)
                start, end = self.edge_start[index], self.edge_end[index]  # (B*K, E', 2)
                segments = (start[..., 0], start[..., 1], end[..., 0], end[..., 1])
            if disc_counts[rows].any():
                index, disc_valid = _gather_index(near_discs[rows], disc_counts[rows], sonars)
                discs = (centres[index, 0], centres[index, 1], radii[index])
            apexes = _sensor_origins(positions[rows], directions[rows], self.robot_radius).reshape(-1, 2)
            block_distance, block_hits = _nearest_in_cones(
                apexes[:, 0:1],
                apexes[:, 1:2],
                directions[rows].reshape(-1, 1),
                self.half_width,
                segments,
                discs,
                segment_valid,
                disc_valid,
            )
            block_hits[~(block_distance <= self.max_range)] = np.nan
            distance[rows] = block_distance.reshape(-1, sonars)
            hits[rows] = block_hits.reshape(-1, sonars, 2)
        readings = np.where(distance <= self.max_range, distance, NO_ECHO)
        if self.noise is not None:
            robots = np.arange(count) if robots is None else np.asarray(robots)
            origins = _sensor_origins(positions, directions, self.robot_radius)
            readings, hits = self.noise.apply(readings, hits, origins, directions, robots, self.max_range)
        return SonarScans(readings, hits, directions, positions, self.robot_radius)

    def _near_many(
        self, positions: np.ndarray, centres: np.ndarray, radii: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`scan`'s within-reach masks for R robots: segments (R, E) and discs (R, C)."""
        count = len(positions)
        near_edges = np.empty((count, len(self.edge_start)), dtype=bool)
        near_discs = np.empty((count, len(radii)), dtype=bool)
        block = max(1, _BLOCK_ELEMENTS // max(1, len(self.edge_start) + len(radii)))
        for first in range(0, count, block):
            rows = slice(first, first + block)
            x, y = positions[rows, 0:1], positions[rows, 1:2]
            near_edges[rows] = (
                (self.edge_low[:, 0] <= x + self.reach)
                & (self.edge_high[:, 0] >= x - self.reach)
                & (self.edge_low[:, 1] <= y + self.reach)
                & (self.edge_high[:, 1] >= y - self.reach)
            )
            near_discs[rows] = np.hypot(centres[:, 0] - x, centres[:, 1] - y) - radii <= self.reach
        return near_edges, near_discs


def _sensor_origins(positions: np.ndarray, directions: np.ndarray, robot_radius: float) -> np.ndarray:
    """Sensor positions (R, K, 2) on the perimeter, :meth:`SonarRing.scan`'s arithmetic."""
    return positions[:, None, :] + robot_radius * np.stack([np.cos(directions), np.sin(directions)], axis=2)


def _gather_index(near: np.ndarray, counts: np.ndarray, repeat: int) -> tuple[np.ndarray, np.ndarray]:
    """Each row's selected columns in order, padded to the longest row, each row repeated ``repeat``
    times (once per sonar): indices (B*repeat, P) (padding 0) and whether each entry is a real one."""
    width = int(counts.max())
    row, column = np.nonzero(near)  # row-major: each row's columns in increasing order
    slot = np.arange(len(row)) - (np.cumsum(counts) - counts)[row]
    index = np.zeros((len(near), width), dtype=int)
    valid = np.zeros((len(near), width), dtype=bool)
    index[row, slot] = column
    valid[row, slot] = True
    return np.repeat(index, repeat, axis=0), np.repeat(valid, repeat, axis=0)


def _keep_nearest(
    distance: np.ndarray,
    px: np.ndarray,
    py: np.ndarray,
    sx: np.ndarray,
    sy: np.ndarray,
    best: np.ndarray,
    best_point: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Per apex (all axes but the last), the nearest of these candidates (the first on ties) if it beats
    the best so far, with its echo point."""
    nearest = distance.argmin(axis=-1)[..., None]
    least = np.take_along_axis(distance, nearest, axis=-1)[..., 0]
    found = least < best
    hit = np.stack(
        [
            sx[..., 0] + np.take_along_axis(px, nearest, axis=-1)[..., 0],
            sy[..., 0] + np.take_along_axis(py, nearest, axis=-1)[..., 0],
        ],
        axis=-1,
    )
    return np.where(found, least, best), np.where(found[..., None], hit, best_point)
