"""The run-time guard of the `potential-flow` planner (docs/algorithms.md §2.9 overshoot, §6.9).

The guard acts on the field's desired velocity against the real static geometry (every circle, polygon edge
and wall, :class:`StaticQuery`) and the moving discs, whatever the field does: the approach towards each
inflated boundary is capped at half the remaining gap per step (with ``max_accel``, also at the braking
speed), so the robot slides along the boundary instead of crossing it; moving discs cap the relative
approach speed at the gap over ``moving_guard_time`` (when a disc pushes the robot against a wall, a fan
search finds the velocity that slips out sideways); the static constraints always win, and the step is
capped at half the true clearance, so the swept step keeps half of it: a static collision is impossible by
construction.  With turn-rate or acceleration limits the guard checks the velocity the simulator's limits
will actually produce (the robot's known kinematics) and scales the wish down until that keeps the
constraints; there it is best effort (the robot cannot always brake or turn in time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from apfcli.engine.geometry import EPS, point_segment_distance
from apfcli.engine.kinematics import apply_limits
from apfcli.engine.world import WALL_NORMALS

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.engine.world import World


class StaticQuery:
    """The real static geometry (circles, polygon edges, walls) as constraint pieces, vectorized.

    One call per step gives every piece's distance and outward unit normal at the robot; the per-obstacle
    distances (columns: circles then polygons, the world's order) follow by a reduction.
    """

    def __init__(self, world: World):
        static = world.static
        self.centres = static.circle_centers
        self.radii = static.circle_radii
        self.edge_start = static.edge_start
        self.edge_end = static.edge_end
        self.polygon_first = static.polygon_edges[:, 0] if static.n_polygons else np.empty(0, dtype=int)
        self.n_circles = static.n_circles
        self.n_polygons = static.n_polygons
        self.bounds = world.bounds

    def pieces(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Distances (K,), outward normals (K, 2) of every circle, edge and wall, and per-obstacle
        distances (C + P,) at one point."""
        gaps, normals = [], []
        per_obstacle = []
        if self.n_circles:
            diff = position - self.centres
            norm = np.hypot(diff[:, 0], diff[:, 1])
            gap = norm - self.radii
            gaps.append(gap)
            normals.append(diff / np.maximum(norm, EPS)[:, None])
            per_obstacle.append(gap)
        if len(self.edge_start):
            d, closest = point_segment_distance(position[None], self.edge_start, self.edge_end)
            diff = position - closest[0]
            gaps.append(d[0])
            normals.append(diff / np.maximum(d[0], EPS)[:, None])
            per_obstacle.append(np.minimum.reduceat(d[0], self.polygon_first))
        xmin, ymin, xmax, ymax = self.bounds
        x, y = position
        gaps.append(np.array([x - xmin, xmax - x, y - ymin, ymax - y]))
        normals.append(WALL_NORMALS)
        obstacles = np.concatenate(per_obstacle) if per_obstacle else np.empty(0)
        return np.concatenate(gaps), np.concatenate(normals), obstacles


def _project(
    v: np.ndarray, normals: np.ndarray, bounds: np.ndarray, sweeps: int, hard: bool = False
) -> np.ndarray:
    """Cyclic projection of ``v`` onto ``{v : n_k . v >= b_k}``, most violated constraint first.

    ``hard``: if the constraints are still violated after ``sweeps`` projections (they conflict, e.g. in a
    concave corner being pushed into), stop: ``v = 0`` satisfies every constraint with ``b <= 0``, i.e.
    every boundary the robot is not already inside.
    """
    for _ in range(sweeps):
        excess = bounds - normals @ v
        k = int(np.argmax(excess))
        if excess[k] <= 1e-12:
            return v
        v = v + excess[k] * normals[k]
    if hard and np.max(bounds - normals @ v) > 1e-9:
        return np.zeros(2)
    return v


def _fan_search(
    desired: np.ndarray,
    static_n: np.ndarray,
    static_b: np.ndarray,
    moving_n: np.ndarray,
    moving_b: np.ndarray,
    max_speed: float,
    directions: int = 48,
) -> np.ndarray:
    """Best velocity among a fan of candidates (48 directions x 4 speeds, the desired one, rest): first the
    static constraints (hard), then the least violation of the moving-disc ones, then the nearest to the
    desired velocity.  A disc pushing the robot against a wall then makes it slip out sideways instead
    of stopping (where the cyclic projection, static constraints winning, would stop it)."""
    angles = 2.0 * np.pi * np.arange(directions) / directions
    ring = np.column_stack([np.cos(angles), np.sin(angles)])
    speeds = max_speed * np.array([1.0, 0.6, 0.3, 0.1])
    candidates = np.concatenate(
        [(ring[None] * speeds[:, None, None]).reshape(-1, 2), desired[None], np.zeros((1, 2))]
    )
    static_ok = np.all(candidates @ static_n.T >= static_b - 1e-9, axis=1)
    violation = np.maximum(moving_b[None, :] - candidates @ moving_n.T, 0.0).sum(axis=1)
    distance = np.hypot(*(candidates - desired).T)
    score = np.where(static_ok, 0.0, 1e6) + 1e3 * np.round(violation, 6) + distance
    return candidates[int(np.argmin(score))]


@dataclass(frozen=True, eq=False)
class Guard:
    """The guard of one robot (module docstring): its time step, inflation and kinematic limits.

    Called once per step with the desired velocity and the static constraint pieces of
    :meth:`StaticQuery.pieces`; returns the velocity to command.
    """

    dt: float
    inflation: float
    robot_radius: float
    max_speed: float
    max_accel: float | None
    max_turn: float | None  # rad/s
    moving_radii: np.ndarray  # (M,) radii of the moving discs
    moving_guard_time: float

    def __call__(
        self,
        position: np.ndarray,
        velocity: np.ndarray,
        pieces: tuple[np.ndarray, np.ndarray],
        moving_positions: np.ndarray,
        moving_velocities: np.ndarray,
        state: tuple[np.ndarray, float] | None = None,
    ) -> np.ndarray:
        """Slide along inflated boundaries and cap the step at half the clearance (§2.9, §6.9).

        Constraints ``n_k . v >= b_k`` (``n_k`` the unit normal from the nearest point of obstacle piece
        ``k`` to the robot): for every static circle, polygon edge and wall, the approach speed is at most
        half the remaining gap to its inflated boundary per step, ``b = -gap/(2 dt)``; for every moving disc
        the *relative* approach speed is at most the gap over ``moving_guard_time``, ``b = n.U - gap/τ``
        (earlier, because a disc can close in faster than one step reveals).  They are enforced by cyclic
        projection onto the most violated one, moving discs first and the static ones last and hard (the
        static constraints win a conflict), then the step is capped at half the static clearance, which
        alone makes a static collision impossible (the swept step keeps at least half of the clearance).
        ``state`` (the robot's velocity and heading) lets the check account for turn-rate and acceleration
        limits (:meth:`_within_kinematics`).
        """
        distance, normal = pieces
        clearance = float(distance.min()) - self.robot_radius
        dt = self.dt
        gap = distance - self.inflation
        bound = -gap / (2.0 * dt)
        if self.max_accel is not None:
            # approach no faster than the robot can still stop before the boundary, one step of latency
            # included: v dt + v^2/(2a) <= gap
            a = self.max_accel
            braking = a * (np.sqrt(dt * dt + 2.0 * np.maximum(gap, 0.0) / a) - dt)
            bound = np.maximum(bound, -braking)
        v = velocity
        if len(moving_positions):
            diff = position - moving_positions
            norm = np.hypot(diff[:, 0], diff[:, 1])
            n_moving = diff / np.maximum(norm, EPS)[:, None]
            gap_moving = norm - self.moving_radii - self.inflation
            horizon = max(self.moving_guard_time, 2.0 * dt)
            b_moving = np.einsum("ij,ij->i", n_moving, moving_velocities) - gap_moving / horizon
            all_n, all_b = np.concatenate([n_moving, normal]), np.concatenate([b_moving, bound])
            projected = _project(v, all_n, all_b, 12)
            if np.max(all_b - all_n @ projected) > 1e-9 or math.hypot(*projected) > self.max_speed:
                # the projection fails (a disc pushing the robot against a wall) or asks for more than the
                # robot can do: search the feasible velocities instead
                projected = _fan_search(v, normal, bound, n_moving, b_moving, self.max_speed)
            v = projected
        v = _project(v, normal, bound, 8, hard=True)
        cap = max(clearance, 0.0) / (2.0 * dt)
        if self.max_accel is not None:
            cap = min(cap, math.sqrt(self.max_accel * max(clearance, 0.0)))
        speed = math.hypot(v[0], v[1])
        if speed > cap:
            v = v * (cap / speed)
        if state is not None and (self.max_turn is not None or self.max_accel is not None):
            v = self._within_kinematics(v, state, normal, bound, cap)
        return v

    def _within_kinematics(
        self,
        v: np.ndarray,
        state: tuple[np.ndarray, float],
        normal: np.ndarray,
        bound: np.ndarray,
        cap: float,
    ) -> np.ndarray:
        """With a turn-rate or acceleration limit the robot does not take the desired velocity but what
        the simulator's limits make of it (:func:`apfcli.engine.kinematics.apply_limits`, the robot's known kinematics); the
        desired velocity is scaled down (bisection) until that velocity also keeps the static constraints
        and the clearance cap.  Best effort with an acceleration limit (a robot cannot stop at once; the
        ``sqrt(a c)`` cap above keeps it able to brake in time)."""
        previous, heading = state
        dt = self.dt

        def feasible(scale: float) -> bool:
            actual, _ = apply_limits(
                v * scale, previous, heading, dt, self.max_speed, self.max_accel, self.max_turn
            )
            return bool(np.all(normal @ actual >= bound - 1e-9)) and math.hypot(*actual) <= cap + 1e-12

        if feasible(1.0):
            return v
        if not feasible(0.0):
            # no scaling of the wish works (the robot cannot brake or turn enough): ask for the least change
            # of the present velocity that meets the constraints, so the limited acceleration goes into
            # braking along the boundary normals rather than into a turn
            fallback = _project(previous.copy(), normal, bound, 8)
            speed = math.hypot(fallback[0], fallback[1])
            return fallback * (cap / speed) if speed > cap else fallback
        low, high = 0.0, 1.0
        for _ in range(12):
            middle = 0.5 * (low + high)
            if feasible(middle):
                low = middle
            else:
                high = middle
        if low == 0.0:
            # Not even a little of the wish is feasible now: the heading points into the boundary. Ask for the
            # wish's direction at a negligible speed, so that the simulator turns the robot towards it
            # (it turns only while some speed is asked for) instead of leaving it frozen there for good.
            speed = math.hypot(v[0], v[1])
            return v * (1e-9 / speed) if speed > 0 else v
        return v * low


class SafetyFilter:
    """The guard as a safety filter on any planner's command (the planner parameter ``safety_filter``).

    Static constraints from the real geometry (:class:`StaticQuery`), the robot's kinematic limits, and the
    moving discs' present states: the filtered command never lets a step come closer to a static
    obstacle than half the clearance it had (a static collision is impossible without acceleration or
    turn-rate limits, best effort with them), and approaches moving discs no faster than the gap over
    ``moving_guard_time``. With ``sensing_range`` it sees only the static pieces (circles, edges) and the
    moving discs within that range of the robot centre, and the walls (docs/algorithms.md §6.8).
    """

    def __init__(
        self,
        world: World,
        inflation: float,
        moving_guard_time: float = 0.5,
        sensing_range: float | None = None,
    ):
        scenario = world.scenario
        self.sensing_range = sensing_range
        robot = scenario.robot
        self.world = world
        self.query = StaticQuery(world)
        self.guard = Guard(
            dt=scenario.sim.dt,
            inflation=inflation,
            robot_radius=robot.radius,
            max_speed=robot.max_speed,
            max_accel=robot.max_accel,
            max_turn=math.radians(robot.max_turn_rate) if robot.max_turn_rate is not None else None,
            moving_radii=world.moving.radii,
            moving_guard_time=moving_guard_time,
        )

    def __call__(
        self,
        position: np.ndarray,
        desired: np.ndarray,
        velocity: np.ndarray,
        heading: float,
        moving_positions: np.ndarray,
        moving_velocities: np.ndarray,
    ) -> np.ndarray:
        distance, normal, _ = self.query.pieces(position)
        guard = self.guard
        reach = self.sensing_range
        if reach is not None:  # the pieces and discs beyond the range are not there for the filter
            seen = distance <= reach
            seen[-4:] = True  # the walls
            distance, normal = distance[seen], normal[seen]
            if len(moving_positions):
                gaps = np.hypot(*(np.asarray(moving_positions) - position).T) - guard.moving_radii
                near = gaps <= reach
                moving_positions, moving_velocities = moving_positions[near], moving_velocities[near]
                guard = replace(guard, moving_radii=guard.moving_radii[near])
        return guard(
            position,
            np.asarray(desired, dtype=float),
            (distance, normal),
            moving_positions,
            moving_velocities,
            (np.asarray(velocity, dtype=float), float(heading)),
        )

    def unchanged(
        self,
        positions: np.ndarray,
        desired: np.ndarray,
        velocities: np.ndarray,
        moving_positions: np.ndarray,
        moving_velocities: np.ndarray,
    ) -> np.ndarray:
        """(R,) whether the filter would return each robot's command exactly as it is, found for all robots
        at once, so that only the others need :meth:`__call__` (the common case is a robot far from
        everything it approaches).

        Sufficient conditions, from the guard's constraints: a speed ``s`` no faster than every static
        bound (``s <= gap_min / (2 dt)``, ``gap_min`` the least gap to an inflated boundary) and the cap
        (``s <= clearance / (2 dt)``, and ``sqrt(a clearance)`` with an acceleration limit), where ``s`` is
        the command's speed or, with turn-rate or acceleration limits, the larger of it and the present
        speed (what the limits make of the command is never faster than both); and for every moving disc
        ``|v| + |U_j| <= gap_j / horizon`` with ``|v| <= max_speed``. A 0.1 % margin keeps rounding on the
        safe side.
        """
        g = self.guard
        distance = self.world.static.min_distance(positions)
        gap = distance - g.inflation
        clearance = np.maximum(distance - g.robot_radius, 0.0)
        speed = np.hypot(desired[:, 0], desired[:, 1])
        limited = g.max_turn is not None or g.max_accel is not None
        reach = np.maximum(speed, np.hypot(velocities[:, 0], velocities[:, 1])) if limited else speed
        allowed = np.minimum(gap, clearance) / (2.0 * g.dt)
        if g.max_accel is not None:
            allowed = np.minimum(allowed, np.sqrt(g.max_accel * clearance))
        ok = reach <= 0.999 * allowed
        if len(moving_positions):
            gaps = (
                np.hypot(
                    positions[:, 0:1] - moving_positions[:, 0], positions[:, 1:2] - moving_positions[:, 1]
                )
                - g.moving_radii
                - g.inflation
            )
            horizon = max(g.moving_guard_time, 2.0 * g.dt)
            disc_speed = np.hypot(moving_velocities[:, 0], moving_velocities[:, 1])
            ok &= ((speed[:, None] + disc_speed) <= 0.999 * gaps / horizon).all(axis=1)
            ok &= speed <= g.max_speed
        return ok
