"""`follow-wall` for a batch of robots: :meth:`FollowWallPlanner.command` for every active robot at once.

The rules are the scalar planner's (``apfcli.planners.follow_wall``, docs/algorithms.md §3, §6.6); this
module only changes where the state lives. Each robot's mode, side, hit point, stagnation history and hit
memory are rows of arrays indexed by robot, and one call scans, remembers and steers all active robots:

* the sonars of every robot in one :meth:`SonarRing.scan_many`;
* the hit memory as an (N, width, 2) array of ring buffers with per-robot fill counters and write
  positions (width grows up to the scalar capacity as the fullest robot needs it; unused slots are +inf,
  so a minimum over a row ignores them), this call's moving-disc echoes beside it as (R, K, 2);
* the stagnation history as an (N, W+1) ring per robot;
* the attract step (the classic force from the step's shared distance table, the ``L > l`` filter and the
  nearest feasible fan direction) with masks over the robots in attract mode.

The robots in follow_wall mode (a few, near walls) are stepped one by one with the scalar planner's own
arithmetic on their rows, and so are the rare robots whose activation falls to the stagnation rule (a mean
over the sonars of one side): both are short and branchy, and a masked version would have to reproduce
numpy's summation order to stay equal to the last bit.

**The same numbers as one robot alone.** Every element-wise operation is the scalar one (numpy's
``cos``/``sin``/``hypot`` give the same bits for one element as for many, and as ``math.cos``/``math.sin``).
``np.arctan2`` differs from ``math.atan2`` in the last bit for a few per cent of inputs, enough to make a
chaotic run diverge: the motion direction and the APF direction, which the robot steers by, use
``math.atan2`` element by element; the goal bearing, which rules (6')-(8) only compare with ±3π/4, uses
numpy and falls back to ``math`` within 1e-9 of a threshold or of the wrap at ±π. Likewise the
``|v| > 1e-9`` tests use ``np.hypot`` with ``math.hypot`` near the threshold. Means and sums over a
variable subset of sonars or candidates (numpy's summation order depends on the count) are taken row by
row, as in the scalar planner. Tables over (robots x remembered hit points) are built for blocks of
robots, so that a full memory (4000 points a robot by default) keeps the temporaries bounded.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from apfcli.engine.geometry import wrap_angle, wrap_angles
from apfcli.planners.base import BatchCommand, BatchObservation, BatchPlanner

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.planners.follow_wall import FollowWallPlanner

ATTRACT, FOLLOW_WALL, FAILED = 0, 1, 2
MODE_NAMES = ("attract", "follow_wall", "failed")
_TINY = 1e-9
# Tables over (robots x remembered hit points) are built for blocks of robots of at most this many entries.
_BLOCK_ELEMENTS = 1_000_000


def _atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``math.atan2`` element-wise (the scalar planner's function, to the last bit)."""
    return np.fromiter(map(math.atan2, y.tolist(), x.tolist()), dtype=float, count=len(y))


def _hypot_above(x: np.ndarray, y: np.ndarray, threshold: float) -> np.ndarray:
    """``math.hypot(x, y) > threshold`` element-wise, to the last bit: ``np.hypot`` and ``math.hypot``
    differ by an ulp at most, so only values within a relative 1e-12 of the threshold need ``math``."""
    norm = np.hypot(x, y)
    above = norm > threshold
    close = np.flatnonzero(np.abs(norm - threshold) <= 1e-12 * threshold)
    for i in close:
        above[i] = math.hypot(float(x[i]), float(y[i])) > threshold
    return above


def _goal_bearings(dy: np.ndarray, dx: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """``wrap_angle(math.atan2(dy, dx) - heading)`` element-wise, as the rules compare it: with numpy's
    arctan2 (an ulp from math's at most), recomputed with math where that ulp could matter, within 1e-9 of
    a threshold of rules (6')-(8) (±3π/4) or of the wrap at ±π (which flips the sign)."""
    delta = wrap_angles(np.arctan2(dy, dx) - heading)
    size = np.abs(delta)
    close = np.flatnonzero((np.abs(size - 0.75 * math.pi) < 1e-9) | (size > math.pi - 1e-9))
    for i in close:
        delta[i] = wrap_angle(math.atan2(float(dy[i]), float(dx[i])) - float(heading[i]))
    return delta


def _blocks(count: int, per_row: int) -> list[slice]:
    """Row slices of ``count`` rows with at most about ``_BLOCK_ELEMENTS`` table entries each."""
    size = max(1, _BLOCK_ELEMENTS // max(per_row, 1))
    return [slice(first, first + size) for first in range(0, count, size)]


class FollowWallBatch(BatchPlanner):
    """Every robot of a batch driven by the follow-wall rules, per-robot state in arrays."""

    def __init__(self, planner: FollowWallPlanner, count: int):
        # The scalar planner holds the constants (step, fan, sonar ring, radii) and the safety filter; its
        # own per-robot state is never used.
        self.planner = planner
        self.world = planner.world
        self.params = planner.params
        self.escape_modes = planner.escape_modes
        self.reading_names = planner.reading_names
        self.count = count
        self.capacity = len(planner.memory)
        self.target_index = np.full(count, -1)
        self.heading = np.zeros(count)
        self.has_heading = np.zeros(count, dtype=bool)
        self.mode = np.full(count, ATTRACT, dtype=np.int8)
        self.side = np.full(count, -1)
        self.hit_point = np.full((count, 2), np.nan)
        self.has_hit_point = np.zeros(count, dtype=bool)
        self.hit_distance = np.full(count, np.inf)
        self.left_hit_point = np.zeros(count, dtype=bool)
        self.turned_in_place = np.zeros(count, dtype=int)
        ring = planner.window + 1
        self.history_position = np.zeros((count, ring, 2))
        self.history_goal = np.zeros((count, ring))
        self.history_length = np.zeros(count, dtype=int)
        self.history_next = np.zeros(count, dtype=int)
        self.memory = np.full((count, 0, 2), np.inf)
        self.memory_next = np.zeros(count, dtype=int)
        self.memory_used = np.zeros(count, dtype=int)

    # -- state --------------------------------------------------------------------------------------------

    def _reset_mode(self, robots: np.ndarray) -> None:
        self.mode[robots] = ATTRACT
        self.side[robots] = -1
        self.has_hit_point[robots] = False
        self.hit_distance[robots] = np.inf
        self.left_hit_point[robots] = False
        self.turned_in_place[robots] = 0
        self.history_length[robots] = 0

    def _reserve(self, width: int) -> None:
        """Room for ``width`` hit points per robot (doubling, up to the scalar planner's capacity)."""
        present = self.memory.shape[1]
        if width <= present:
            return
        grown = np.full((self.count, min(self.capacity, max(width, 2 * present, 16)), 2), np.inf)
        grown[:, :present] = self.memory
        self.memory = grown

    def _remember(self, robots: np.ndarray, hits: np.ndarray, static_echo: np.ndarray) -> None:
        """Append each robot's static echoes (sonar order) to its ring buffer, as the scalar planner does."""
        counts = static_echo.sum(axis=1)
        if not counts.any():
            return
        used = self.memory_used[robots]
        self._reserve(int(min(self.capacity, (used + counts).max())))
        row, sonar = np.nonzero(static_echo)
        offset = np.cumsum(static_echo, axis=1)[row, sonar] - 1
        owner = robots[row]
        self.memory[owner, (self.memory_next[owner] + offset) % self.capacity] = hits[row, sonar]
        self.memory_next[robots] = (self.memory_next[robots] + counts) % self.capacity
        self.memory_used[robots] = np.minimum(used + counts, self.capacity)

    def _append_history(self, robots: np.ndarray, positions: np.ndarray, goal_distance: np.ndarray) -> None:
        ring = self.history_goal.shape[1]
        slot = self.history_next[robots]
        self.history_position[robots, slot] = positions
        self.history_goal[robots, slot] = goal_distance
        self.history_next[robots] = (slot + 1) % ring
        self.history_length[robots] = np.minimum(self.history_length[robots] + 1, ring)

    def _stagnant(self, robots: np.ndarray) -> np.ndarray:
        """:meth:`FollowWallPlanner._stagnant` for ``robots``."""
        p = self.planner
        ring = self.history_goal.shape[1]
        newest = (self.history_next[robots] - 1) % ring
        oldest = (self.history_next[robots] - self.history_length[robots]) % ring
        first, last = self.history_position[robots, oldest], self.history_position[robots, newest]
        moved = np.hypot(last[:, 0] - first[:, 0], last[:, 1] - first[:, 1])
        dropped = self.history_goal[robots, oldest] - self.history_goal[robots, newest]
        return (
            (self.history_length[robots] > p.window)
            & (moved < 0.3 * p.window * p.step)
            & (dropped <= p.step * (1 + 1e-6))
        )

    # -- one step -----------------------------------------------------------------------------------------

    def add_range_noise(self, noise) -> None:
        # every robot scans through the one ring of the scalar planner, each with its own generator
        self.planner.sonar.noise = noise

    def command_many(self, obs: BatchObservation) -> BatchCommand:
        p = self.planner
        robots = np.asarray(obs.robots, dtype=int)
        count = len(robots)
        positions, goals = obs.positions, obs.targets

        new_leg = self.target_index[robots] != obs.target_indices
        if new_leg.any():  # a new leg: start it in attract mode
            self.target_index[robots[new_leg]] = obs.target_indices[new_leg]
            self._reset_mode(robots[new_leg])
        # The motion direction: the velocity, or while standing still the last one (or the start heading).
        velocities = obs.velocities
        moving = _hypot_above(velocities[:, 0], velocities[:, 1], _TINY)
        heading = np.where(self.has_heading[robots], self.heading[robots], obs.headings)
        if moving.any():
            heading[moving] = _atan2(velocities[moving, 1], velocities[moving, 0])
        self.heading[robots] = heading
        self.has_heading[robots] = True

        scan = p.sonar.scan_many(positions, heading, obs.t, robots)
        echo = scan.echo
        moving_echo = np.zeros_like(echo)
        discs = self.world.moving
        if discs.count and len(obs.moving_positions) == discs.count:
            centres = obs.moving_positions
            gaps = np.hypot(scan.hits[..., 0:1] - centres[:, 0], scan.hits[..., 1:2] - centres[:, 1])
            moving_echo = echo & (gaps <= discs.radii * (1 + 1e-9) + 1e-9).any(axis=2)
        self._remember(robots, scan.hits, echo & ~moving_echo)
        moving_hits = np.where(moving_echo[..., None], scan.hits, np.inf)  # this call's disc echoes

        # Distances from each robot to its remembered hit points (+inf in unused slots) and disc echoes.
        used = self.memory_used[robots]
        width = int(used.max()) if count else 0
        x, y = positions[:, 0:1], positions[:, 1:2]
        static_gaps = np.empty((count, width))
        for rows in _blocks(count, width):  # bounded temporaries: the memory may hold 4000 points a robot
            memory = self.memory[robots[rows], :width]
            static_gaps[rows] = np.hypot(memory[..., 0] - x[rows], memory[..., 1] - y[rows])
        moving_gaps = np.hypot(moving_hits[..., 0] - x, moving_hits[..., 1] - y)
        nearest = moving_gaps.min(axis=1)
        if width:
            nearest = np.minimum(static_gaps.min(axis=1), nearest)
        # The hit points that can be nearest to a point within s of the robot (_relevant_memory).
        reach = nearest + 2 * p.step + _TINY
        relevant_static = static_gaps <= reach[:, None]
        relevant_moving = moving_gaps <= reach[:, None]

        goal_distance = np.hypot(goals[:, 0] - positions[:, 0], goals[:, 1] - positions[:, 1])
        self._append_history(robots, positions, goal_distance)
        delta = _goal_bearings(goals[:, 1] - positions[:, 1], goals[:, 0] - positions[:, 0], heading)

        mode = self.mode[robots]
        attract = np.flatnonzero(mode == ATTRACT)
        if len(attract):
            self._activation(robots, attract, echo, scan.readings, delta)
        following = np.flatnonzero(mode == FOLLOW_WALL)
        if len(following):
            if p.robust:
                for i in following:
                    self._robust_transitions(
                        int(robots[i]),
                        positions[i],
                        goals[i],
                        float(goal_distance[i]),
                        static_gaps[i, : used[i]],
                    )
            else:  # (8): the goal is not behind and the front is clear
                leave = (np.abs(delta[following]) < 0.75 * math.pi) & ~echo[following][:, p.front_pair].any(
                    axis=1
                )
                self.mode[robots[following[leave]]] = ATTRACT
                self.history_length[robots[following[leave]]] = 0

        direction = np.full(count, np.nan)
        mode = self.mode[robots]
        for i in np.flatnonzero(mode == FOLLOW_WALL):
            robot = int(robots[i])
            relevant = np.concatenate(
                [
                    self.memory[robot, : used[i]][relevant_static[i, : used[i]]],
                    moving_hits[i][relevant_moving[i]],
                ]
            )
            step = self._follow_step(
                robot, positions[i], float(heading[i]), relevant, static_gaps[i, : used[i]]
            )
            if step is not None:
                direction[i] = step
        attract = np.flatnonzero(mode == ATTRACT)
        if len(attract):
            direction[attract] = self._attract_steps(
                obs, attract, width, moving_hits, relevant_static, relevant_moving
            )

        mode = self.mode[robots]
        steer = np.isfinite(direction) & (mode != FAILED)
        speed = np.where(mode == FOLLOW_WALL, p.speed, np.minimum(p.speed, goal_distance / p.dt))
        velocity = np.zeros((count, 2))
        velocity[steer, 0] = speed[steer] * np.cos(direction[steer])
        velocity[steer, 1] = speed[steer] * np.sin(direction[steer])
        if p.uses_safety_filter:
            velocity = p.filtered_many(obs, velocity)
        names = [MODE_NAMES[m] for m in mode.tolist()]
        return BatchCommand(velocity, names, scan.readings)

    # -- activation and exit ------------------------------------------------------------------------------

    def _activation(
        self, robots: np.ndarray, rows: np.ndarray, echo: np.ndarray, readings: np.ndarray, delta: np.ndarray
    ) -> None:
        """:meth:`FollowWallPlanner._activation` for the robots in attract mode (``rows`` of the call)."""
        p = self.planner
        seen = echo[rows]
        side = np.zeros(len(rows), dtype=int)
        side[(delta[rows] < -0.75 * math.pi) & seen[:, p.right_pair].all(axis=1)] = -1  # (6')
        side[(side == 0) & (delta[rows] > 0.75 * math.pi) & seen[:, p.left_pair].all(axis=1)] = +1  # (7)
        if p.robust:
            candidates = np.flatnonzero((side == 0) & seen.any(axis=1))
            if len(candidates):
                candidates = candidates[self._stagnant(robots[rows[candidates]])]
            for j in candidates:  # the rare stagnation case: the scalar planner's means, to the last bit
                i = rows[j]
                right = readings[i][p.right_side & echo[i]]
                left = readings[i][p.left_side & echo[i]]
                if len(left) == 0:
                    side[j] = -1
                elif len(right) == 0:
                    side[j] = +1
                else:
                    side[j] = -1 if right.mean() <= left.mean() else +1
        start = np.flatnonzero(side)
        if len(start):
            entering = robots[rows[start]]
            self.mode[entering] = FOLLOW_WALL
            self.side[entering] = side[start]
            self.has_hit_point[entering] = False
            self.hit_distance[entering] = np.inf
            self.left_hit_point[entering] = False
            self.turned_in_place[entering] = 0

    def _robust_transitions(
        self,
        robot: int,
        position: np.ndarray,
        goal: np.ndarray,
        goal_distance: float,
        static_gaps: np.ndarray,
    ) -> None:
        """:meth:`FollowWallPlanner._robust_transitions` for one robot."""
        p = self.planner
        if not self.has_hit_point[robot]:
            if len(static_gaps) and static_gaps.min() - p.inflation <= p.target_clearance + p.step:
                self.hit_point[robot] = position
                self.hit_distance[robot] = goal_distance
                self.has_hit_point[robot] = True
            return
        hit_point = self.hit_point[robot]
        from_hit = float(np.hypot(*(position - hit_point)))
        if from_hit > p.away_radius:
            self.left_hit_point[robot] = True
        elif self.left_hit_point[robot] and from_hit < p.return_radius:
            self.mode[robot] = FAILED  # round the whole obstacle without a way towards the goal
            return
        line = goal - hit_point
        line_length = float(np.hypot(*line))
        if line_length <= _TINY:
            return
        offset = position - hit_point
        off_line = abs(line[0] * offset[1] - line[1] * offset[0]) / line_length
        if (
            off_line < p.step
            and goal_distance < float(self.hit_distance[robot]) - p.step
            and self._corridor_free(robot, position, goal, goal_distance)
        ):
            self.mode[robot] = ATTRACT
            self.history_length[robot] = 0

    def _corridor_free(
        self, robot: int, position: np.ndarray, goal: np.ndarray, goal_distance: float
    ) -> bool:
        """:meth:`FollowWallPlanner._corridor_free` for one robot."""
        p = self.planner
        used = int(self.memory_used[robot])
        if used == 0:
            return True
        length = min(goal_distance, p.sonar.max_range + p.robot_radius)
        direction = (goal - position) / max(goal_distance, _TINY)
        relative = self.memory[robot, :used] - position
        along = np.clip(relative @ direction, 0.0, length)
        gap = relative - along[:, None] * direction
        return bool(np.hypot(gap[:, 0], gap[:, 1]).min() > p.inflation + p.l)

    # -- motion -------------------------------------------------------------------------------------------

    def _follow_step(
        self, robot: int, position: np.ndarray, heading: float, relevant: np.ndarray, static_gaps: np.ndarray
    ) -> float | None:
        """:meth:`FollowWallPlanner._follow_step` for one robot; ``relevant`` its relevant hit points."""
        p = self.planner
        angles = heading + p.fan
        points = position[None] + p.step * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        clearance = p._clearances(points, relevant)
        feasible = clearance > p.l
        if not p.robust:
            if not feasible.any():
                return None  # the paper: the robot remains fixed
            return float(angles[np.where(feasible, clearance, np.inf).argmin()])
        if not feasible.any():
            # Turn in place 20° towards the freer side; after a full turn there is no way on.
            self.turned_in_place[robot] += 1
            if self.turned_in_place[robot] * 20 >= 360:
                self.mode[robot] = FAILED
                return None
            freer = 1.0 if clearance[p.fan > 0].mean() >= clearance[p.fan < 0].mean() else -1.0
            self.heading[robot] = wrap_angle(heading + freer * math.radians(20.0))
            return None
        self.turned_in_place[robot] = 0
        desired = self._wall_heading(robot, position, heading, static_gaps)
        error = np.abs((angles - desired + math.pi) % (2 * math.pi) - math.pi)
        best = int(np.where(feasible, error, np.inf).argmin())
        return float(angles[best])

    def _wall_heading(
        self, robot: int, position: np.ndarray, heading: float, static_gaps: np.ndarray
    ) -> float:
        """:meth:`FollowWallPlanner._wall_heading` for one robot."""
        p = self.planner
        side = int(self.side[robot])
        if len(static_gaps) == 0:
            return heading + side * math.radians(60.0)  # lost the wall: turn towards its side
        nearest = int(static_gaps.argmin())
        away = position - self.memory[robot, nearest]
        normal = math.atan2(away[1], away[0])
        tangent = normal + side * 0.5 * math.pi
        error = (static_gaps[nearest] - p.inflation - p.target_clearance) / max(p.target_clearance, _TINY)
        return tangent + side * math.radians(60.0) * float(np.clip(error, -1.0, 1.0))

    def _attract_steps(
        self,
        obs: BatchObservation,
        rows: np.ndarray,
        width: int,
        moving_hits: np.ndarray,
        relevant_static: np.ndarray,
        relevant_moving: np.ndarray,
    ) -> np.ndarray:
        """:meth:`FollowWallPlanner._attract_step` for the robots ``rows`` of the call: directions, NaN
        where the robot stays put."""
        p = self.planner
        positions = obs.positions[rows]
        distance, gradient = obs.static_distances()
        distance, gradient = distance[rows], gradient[rows]
        if len(obs.moving_positions):
            distance, gradient = self.world.with_moving(positions, distance, gradient, obs.moving_positions)
        force = -p.params.k * (positions - obs.targets[rows]) + p._repulsion(distance, gradient)
        direction = np.full(len(rows), np.nan)
        pulled = np.flatnonzero(_hypot_above(force[:, 0], force[:, 1], _TINY))
        if not len(pulled):
            return direction
        angle = _atan2(force[pulled, 1], force[pulled, 0])
        direction[pulled] = angle
        if not p.robust:
            return direction
        # The L > l test filters the APF step too: the nearest feasible direction, or none.
        sub = rows[pulled]
        origin = positions[pulled]
        point = origin + p.step * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        blocked = ~(
            self._clearances(
                point[:, None],
                obs.robots[sub],
                width,
                moving_hits[sub],
                relevant_static[sub],
                relevant_moving[sub],
            )[:, 0]
            > p.l
        )
        if not blocked.any():
            return direction
        b = np.flatnonzero(blocked)
        angles = angle[b, None] + p.fan  # (B, F)
        points = origin[b, None] + p.step * np.stack([np.cos(angles), np.sin(angles)], axis=2)
        clearance = self._clearances(
            points,
            obs.robots[sub[b]],
            width,
            moving_hits[sub[b]],
            relevant_static[sub[b]],
            relevant_moving[sub[b]],
        )
        feasible = (clearance > p.l)[:, p.fan_order]
        first = feasible.argmax(axis=1)
        best = p.fan_order[first]
        chosen = np.where(feasible.any(axis=1), angles[np.arange(len(b)), best], np.nan)
        direction[pulled[b]] = chosen
        return direction

    def _clearances(
        self,
        points: np.ndarray,
        robots: np.ndarray,
        width: int,
        moving_hits: np.ndarray,
        relevant_static: np.ndarray,
        relevant_moving: np.ndarray,
    ) -> np.ndarray:
        """:meth:`FollowWallPlanner._clearances` of points (B, F, 2) from the relevant hit points of
        ``robots`` (B,) (their first ``width`` remembered ones and this call's disc echoes): (B, F), +inf
        with none."""
        p = self.planner
        least = np.full(points.shape[:2], np.inf)
        fan = points.shape[1]
        for rows in _blocks(len(points), fan * max(width, moving_hits.shape[1])):
            block = [(moving_hits[rows], relevant_moving[rows])]
            if width:
                block.append((self.memory[robots[rows], :width], relevant_static[rows]))
            for hits, relevant in block:
                dx = points[rows, :, 0:1] - hits[:, None, :, 0]
                dy = points[rows, :, 1:2] - hits[:, None, :, 1]
                squared = np.where(relevant[:, None, :], dx * dx + dy * dy, np.inf)
                least[rows] = np.minimum(least[rows], squared.min(axis=2))
        return np.sqrt(least) - p.inflation
