"""`follow-wall`: Khatib's APF plus the follow_wall behaviour of the follow-wall paper (docs/algorithms.md §3, §6.6).

Attract mode is the paper's discrete APF, ``X_{k+1} = X_k + s F/|F|`` with the classic force of §1 (the
robot moves at a constant step, which is what makes it oscillate at a local minimum). Wall-following reads
a ring of simulated sonars (``apfcli.sensors``), keeps a memory of the points they hit, and picks each step
from a fan of candidates ``D[m] = P + s e^{i(θ+Δ_m)}`` whose clearance ``L[m] = min_h |D[m] − h| − R'``
(``R'`` = robot radius + safety margin, §6.1) must exceed the minimum distance ``l``.

**Steps and time.** The paper moves a step ``s`` per iteration; the simulator moves the robot at a desired
velocity for ``dt``. One planner call is one paper iteration, and ``s`` (the ``step`` parameter, default
``max_speed·dt``) is the distance the robot covers in it: the planner asks for speed ``s/dt``. The fan,
the clearance test and every threshold below that the paper states in steps (stagnation window, "within
``s`` of the M-line", "within ``2s`` of the hit point") are therefore in metres, in the scene's own units:
a paper scenario with step 2 is ``max_speed: 2``, ``dt: 1``; a metre-scale scene with ``dt = 0.05`` and
1 m/s has ``s = 5 cm``. Thresholds that must not shrink with ``dt`` (the return-to-hit-point radius) are
also floored by the robot radius.

**Variants.**

* ``paper``: activation (6') ``δ < −3π/4 ∧ d1>0 ∧ d2>0`` (wall on the right) or (7) ``δ > 3π/4 ∧ d9>0 ∧
  d10>0`` (wall on the left), ``δ`` the goal bearing relative to the motion; the step goes to
  ``argmin_{L[m] > l} L[m]`` (the robot stays put when nothing is feasible); exit (8) ``|δ| < 3π/4 ∧ d5<0 ∧
  d6<0``; a hit memory of 30 scans. It reproduces the paper's flaws, the endless cycling first.
* ``robust`` (default): activation also on stagnation (the robot has neither moved nor got closer to the
  goal over a window while some sonar sees something), the side then being the one whose sonars read
  nearer; the side is latched, and the step steers along the wall tangent at a target clearance (the
  tangent taken from the nearest remembered hit point, so a convex corner is rounded, not clipped), among
  the feasible candidates; it leaves Bug2-style (on the M-line from the hit point to the goal, closer to the
  goal than the hit point by a step, with a corridor of width ``2(R'+l)`` towards the goal free of
  remembered hits), and declares failure when it comes back to its hit point without having left: it then
  stops (mode ``failed``), so that the simulator ends the run ``stuck``. The ``L > l`` test also filters
  the APF step, and the hit memory is long (400 scans) so that the flanks and the corners behind stay known.

Sensor pairs for the paper's conditions are taken by position in the ring, whatever its layout: ``d1, d2``
are the two rightmost sonars, ``d9, d10`` the two leftmost, ``d5, d6`` the two nearest the front.

**Moving discs.** The sonars echo off moving discs as off walls (the readings and rules (6)-(8) use both),
but the hit memory keeps only static echoes: an echo whose point lies on a moving disc at scan time (within
its radius of its present centre) would stay behind as a phantom wall once the disc has moved on, and the
robot would follow it or stop in front of it. A disc's echoes count in the clearance ``L`` of the call in
which they are seen; the followed wall, the hit point and the leave corridor come from static echoes only.

**Many robots.** The simulator drives every robot, a single one included, through
:class:`apfcli.planners.follow_wall_batch.FollowWallBatch` (:meth:`FollowWallPlanner.for_batch`): the
rules of :meth:`FollowWallPlanner.command`, per-robot state in arrays, the same numbers to the last bit.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from apfcli.planners.base import BatchPlanner, Command, Observation, PerRobotPlanners, wrap_angle
from apfcli.planners.classic import ClassicParams, ClassicPlanner
from apfcli.scenario.limits import MAX_COORDINATE, MAX_WINDOW_CALLS
from apfcli.sensors import DEFAULT_BEARINGS_DEG, DEFAULT_HALF_WIDTH_DEG, SonarRing, SonarScan

_TINY = 1e-9


class FollowWallParams(ClassicParams):
    variant: Literal["robust", "paper"] = Field(
        "robust",
        description="`robust`: stagnation trigger, latched side, Bug2 leave condition, failure when back at "
        "the hit point, long hit memory. `paper`: the follow-wall paper's rules (6)-(8) as reconstructed, flaws included.",
    )
    min_distance: float = Field(
        0.1,
        gt=0,
        le=MAX_COORDINATE,
        description="The paper's minimum distance l (m): a candidate step is feasible when its clearance "
        "from every remembered hit point, beyond robot radius + safety margin, exceeds l. At most 1e6 m, the "
        "coordinate limit.",
    )
    step: float | None = Field(
        None,
        gt=0,
        le=MAX_COORDINATE,
        description="The paper's step s (m per planner call); the robot asks for speed s/dt. Default "
        "max_speed*dt (a larger value is capped there). At most 1e6 m.",
    )
    sonar_bearings_deg: list[float] = Field(
        default_factory=lambda: list(DEFAULT_BEARINGS_DEG),
        min_length=4,
        max_length=360,
        description="Sonar bearings relative to the heading (deg, counter-clockwise), one per sonar; the "
        "paper's ring is ten from -90 to +90 in 20 degree steps. At most 360 sonars (one per degree): each "
        "is an exact cone against every obstacle at every step, and remembered hit points grow with them.",
    )
    sonar_half_width_deg: float = Field(
        DEFAULT_HALF_WIDTH_DEG, gt=0, lt=90, description="Half-width of each sonar's cone (deg)."
    )
    sonar_range: float = Field(
        5.0,
        gt=0,
        le=MAX_COORDINATE,
        description="Maximum sonar range (m), measured from the robot's perimeter; beyond it a sonar reads "
        "-1. 5 m is a common ultrasonic range for metre-scale scenes; the paper's scene uses 20. At most "
        "1e6 m, the coordinate limit.",
    )
    fan_half_angle_deg: float = Field(
        90.0,
        gt=0,
        le=180,
        description="Candidate directions span +-this angle around the heading (deg); the paper's 90 keeps "
        "the robot moving forwards.",
    )
    fan_step_deg: float = Field(
        10.0,
        ge=1,
        le=90,
        description="Angle between candidate directions (deg), at least 1: a finer fan (at most 361 "
        "candidates) is below what ten sonars resolve, and each candidate is checked against every "
        "remembered hit point at every step.",
    )
    memory_scans: int | None = Field(
        None,
        ge=1,
        le=10_000,
        description="How many past scans of hit points the clearance L is computed from. Default: 30 for "
        "`paper`, 400 for `robust` (the front sonars cannot see flanks and corners the robot has passed). At "
        "most 10 000 (500 s of scans at dt 0.05; the memory is allocated at the start and every candidate is "
        "checked against all of it at every step).",
    )
    follow_clearance: float | None = Field(
        None,
        gt=0,
        le=MAX_COORDINATE,
        description="`robust`: the clearance (m, beyond radius + safety margin) kept from the followed "
        "wall. Default min_distance + step. At most 1e6 m.",
    )
    stagnation_window: int = Field(
        15,
        ge=2,
        le=MAX_WINDOW_CALLS,
        description="`robust`: the stagnation test's window W (planner calls): stagnant when the robot moved "
        "less than 0.3*W*s and got no closer to the goal than s over the last W calls. At most 100 000 "
        "calls (the window is kept per robot).",
    )

    @field_validator("sonar_bearings_deg")
    @classmethod
    def _distinct_bearings(cls, bearings: list[float]) -> list[float]:
        if len(set(bearings)) != len(bearings):
            raise ValueError("sonar bearings must be distinct")
        if any(abs(b) > 180 for b in bearings):
            raise ValueError("sonar bearings must lie within [-180, 180] degrees")
        return bearings

    @model_validator(mode="after")
    def _fan_has_sideways_candidates(self) -> FollowWallParams:
        if self.fan_step_deg > self.fan_half_angle_deg:
            raise ValueError(
                "fan_step_deg must not exceed fan_half_angle_deg (the fan would be straight ahead only)"
            )
        return self


class FollowWallPlanner(ClassicPlanner):
    """The follow-wall paper: an APF that switches to following the nearest wall when it is trapped."""

    name = "follow-wall"
    summary = (
        "Khatib's APF plus sonar-based wall following (the follow-wall paper), `robust` or `paper` variant."
    )
    Params = FollowWallParams
    params: FollowWallParams
    escape_modes = frozenset({"follow_wall"})

    @property
    def default_safety_filter(self) -> bool:
        """apf's robust variant filters its commands (a robot that cannot stop at once does not run into
        the wall it follows); the paper's variant is the paper's method alone."""
        return self.params.variant == "robust"

    def __init__(self, world, scenario, params: FollowWallParams):
        super().__init__(world, scenario, params)
        dt = scenario.sim.dt
        self.step = min(params.step or math.inf, self.max_speed * dt)
        self.speed = self.step / dt
        self.dt = dt
        self.robot_radius = scenario.robot.radius
        self.robust = params.variant == "robust"
        self.sonar = SonarRing(
            world,
            self.robot_radius,
            params.sonar_bearings_deg,
            params.sonar_half_width_deg,
            self.sonar_reach(params, self.robot_radius),
        )
        self.reading_names = self.sonar.names
        order = np.argsort(self.sonar.bearings)
        self.right_pair = order[:2]
        self.left_pair = order[-2:]
        self.front_pair = np.argsort(np.abs(self.sonar.bearings))[:2]
        self.right_side = self.sonar.bearings < 0
        self.left_side = self.sonar.bearings > 0
        half = math.radians(params.fan_half_angle_deg)
        count = int(math.floor(half / math.radians(params.fan_step_deg) + 1e-9))
        self.fan = math.radians(params.fan_step_deg) * np.arange(-count, count + 1)
        self.fan_order = np.argsort(np.abs(self.fan), kind="stable")  # ties broken by the smaller turn
        self.l = params.min_distance
        self.target_clearance = params.follow_clearance or (self.l + self.step)
        scans = params.memory_scans or (400 if self.robust else 30)
        self.memory = np.full((scans * len(self.sonar), 2), np.inf)  # ring buffer of hit points
        self.memory_next = 0
        self.memory_used = 0
        # Return-to-hit-point radii: the paper's 2s and 4s, floored by the robot radius so that they do not
        # vanish at small time steps (the loop never retraces its path to within a few centimetres).
        self.return_radius = max(2 * self.step, self.robot_radius)
        self.away_radius = max(4 * self.step, 2 * self.return_radius)
        self.window = params.stagnation_window
        self._reset_mode()
        self._target_index = -1
        self._heading: float | None = None
        self._gaps = np.empty(0)
        self._moving_hits = np.empty((0, 2))

    @staticmethod
    def sonar_reach(params: FollowWallParams, robot_radius: float) -> float:
        """The sonars' maximum range (m, from the perimeter): ``sonar_range``, clipped so that nothing
        beyond ``sensing_range`` of the robot centre echoes (a sonar sits ``robot_radius`` off the centre)."""
        if params.sensing_range is None:
            return params.sonar_range
        return min(params.sonar_range, max(params.sensing_range - robot_radius, 0.0))

    @classmethod
    def for_batch(cls, world, scenario, params, starts, headings) -> BatchPlanner:
        """Every robot through :class:`apfcli.planners.follow_wall_batch.FollowWallBatch` (the rules of
        :meth:`command`, per-robot state in arrays); a subclass with its own ``command`` gets the per-robot
        adapter."""
        if cls.command is not FollowWallPlanner.command:
            return PerRobotPlanners(cls, world, scenario, params, starts, headings)
        from apfcli.planners.follow_wall_batch import FollowWallBatch

        return FollowWallBatch(cls(world, scenario, params), len(starts))

    # -- state --------------------------------------------------------------------------------------------

    def _reset_mode(self) -> None:
        self.mode = "attract"
        self.side = -1  # -1: wall on the right, +1: wall on the left
        self.hit_point: np.ndarray | None = None
        self.hit_distance = math.inf
        self.left_hit_point = False
        self.turned_in_place = 0
        self.history: deque[tuple[np.ndarray, float]] = deque(maxlen=self.window + 1)

    def _remember(self, scan: SonarScan, moving_positions: np.ndarray) -> None:
        """Store the scan's echoes of static geometry; keep those of moving discs for this call only.

        The ring reports static and moving echoes alike. An echo of a moving disc lies on that disc's
        boundary at scan time (within the disc's radius of its present centre): remembered, it would stay
        behind as a phantom wall once the disc has moved on, and the robot would follow or stop at it.
        """
        hits = scan.hits[scan.echo]
        self._moving_hits = hits[:0]
        if len(hits) and self.world.moving.count and len(moving_positions) == self.world.moving.count:
            gaps = np.hypot(
                hits[:, 0:1] - moving_positions[:, 0], hits[:, 1:2] - moving_positions[:, 1]
            )  # (hits, discs)
            moving = (gaps <= self.world.moving.radii * (1 + 1e-9) + 1e-9).any(axis=1)
            self._moving_hits = hits[moving]
            hits = hits[~moving]
        n = len(hits)
        if n == 0:
            return
        capacity = len(self.memory)
        index = (self.memory_next + np.arange(n)) % capacity
        self.memory[index] = hits
        self.memory_next = int((self.memory_next + n) % capacity)
        self.memory_used = min(self.memory_used + n, capacity)

    def _clearances(self, points: np.ndarray, memory: np.ndarray) -> np.ndarray:
        """Clearance L (N,) of robot positions from hit points ``memory`` (+inf with none)."""
        if len(memory) == 0:
            return np.full(len(points), np.inf)
        dx = points[:, 0:1] - memory[:, 0]
        dy = points[:, 1:2] - memory[:, 1]
        return np.sqrt((dx * dx + dy * dy).min(axis=1)) - self.inflation

    # -- the field (attract mode) -------------------------------------------------------------------------

    def field(self, points: np.ndarray, t: float, target_index: int = 0) -> np.ndarray:
        """The attract-mode velocity: the classic force's direction at the constant speed s/dt."""
        force = super().field(points, t, target_index)
        norm = np.hypot(force[:, 0], force[:, 1])
        return np.where(norm[:, None] > _TINY, force / np.maximum(norm, _TINY)[:, None] * self.speed, 0.0)

    # -- one step -----------------------------------------------------------------------------------------

    def command(self, obs: Observation) -> Command:
        if obs.target_index != self._target_index:  # a new leg: start it in attract mode
            self._target_index = obs.target_index
            self._reset_mode()
        # The motion direction D: the robot's velocity, or while it stands still the last direction (which
        # a turn in place changes).
        if math.hypot(obs.velocity[0], obs.velocity[1]) > _TINY:
            self._heading = math.atan2(obs.velocity[1], obs.velocity[0])
        elif self._heading is None:
            self._heading = obs.heading
        position, goal = obs.position, obs.target
        heading = self._heading
        scan = self.sonar.scan(position, heading, obs.t)
        self._remember(scan, obs.moving_positions)
        memory = self._memory()
        # Distances from the robot to every remembered hit point, once per call: the queries below use them.
        self._gaps = np.hypot(memory[:, 0] - position[0], memory[:, 1] - position[1])
        goal_distance = float(np.hypot(*(goal - position)))
        self.history.append((position.copy(), goal_distance))
        delta = wrap_angle(math.atan2(goal[1] - position[1], goal[0] - position[0]) - heading)

        if self.mode == "attract":
            side = self._activation(scan, delta)
            if side:
                self.mode, self.side = "follow_wall", side
                self.hit_point, self.hit_distance = None, math.inf
                self.left_hit_point = False
                self.turned_in_place = 0
        elif self.mode == "follow_wall":
            if self.robust:
                self._robust_transitions(position, goal, goal_distance)
            elif abs(delta) < 0.75 * math.pi and not scan.echo[self.front_pair].any():
                self.mode = "attract"  # (8): the goal is not behind and the front is clear
                self.history.clear()

        if self.mode == "failed":
            return Command(np.zeros(2), "failed", scan.readings)
        if self.mode == "follow_wall":
            direction = self._follow_step(position, heading)
        else:
            direction = self._attract_step(position, obs)
        if direction is None:
            return Command(np.zeros(2), self.mode, scan.readings)
        speed = self.speed if self.mode == "follow_wall" else min(self.speed, goal_distance / self.dt)
        return Command(speed * np.array([math.cos(direction), math.sin(direction)]), self.mode, scan.readings)

    # -- activation and exit ------------------------------------------------------------------------------

    def _activation(self, scan: SonarScan, delta: float) -> int:
        """The side to follow (-1 right, +1 left) if follow_wall should start now, else 0."""
        echo = scan.echo
        if delta < -0.75 * math.pi and echo[self.right_pair].all():
            return -1  # (6'): the goal behind on the right, a wall on the right
        if delta > 0.75 * math.pi and echo[self.left_pair].all():
            return +1  # (7)
        if self.robust and echo.any() and self._stagnant():
            right = scan.readings[self.right_side & echo]
            left = scan.readings[self.left_side & echo]
            if len(left) == 0:
                return -1
            if len(right) == 0:
                return +1
            return -1 if right.mean() <= left.mean() else +1
        return 0

    def _stagnant(self) -> bool:
        """Over the last W calls the robot neither moved 0.3·W·s nor got closer to the goal by s."""
        if len(self.history) <= self.window:
            return False
        (first, first_goal), (last, last_goal) = self.history[0], self.history[-1]
        moved = float(np.hypot(*(last - first)))
        # "Not dropped by more than s": an oscillation of amplitude s drops by exactly s over an odd window.
        return moved < 0.3 * self.window * self.step and first_goal - last_goal <= self.step * (1 + 1e-6)

    def _robust_transitions(self, position: np.ndarray, goal: np.ndarray, goal_distance: float) -> None:
        """Bug2 leave condition, or failure back at the hit point (robust variant)."""
        if self.hit_point is None:
            # The hit point proper is where the robot first reaches the wall band, not where it stagnated:
            # the loop round the obstacle passes there again, the stagnation point may lie further out.
            static_gaps = self._gaps[: self.memory_used]
            if len(static_gaps) and static_gaps.min() - self.inflation <= self.target_clearance + self.step:
                self.hit_point = position.copy()
                self.hit_distance = goal_distance
            return
        from_hit = float(np.hypot(*(position - self.hit_point)))
        if from_hit > self.away_radius:
            self.left_hit_point = True
        elif self.left_hit_point and from_hit < self.return_radius:
            self.mode = "failed"  # round the whole obstacle without a way towards the goal
            return
        line = goal - self.hit_point
        line_length = float(np.hypot(*line))
        if line_length <= _TINY:
            return
        offset = position - self.hit_point
        off_line = abs(line[0] * offset[1] - line[1] * offset[0]) / line_length
        if (
            off_line < self.step
            and goal_distance < self.hit_distance - self.step
            and self._corridor_free(position, goal, goal_distance)
        ):
            self.mode = "attract"
            self.history.clear()

    def _corridor_free(self, position: np.ndarray, goal: np.ndarray, goal_distance: float) -> bool:
        """Whether a corridor of half-width R' + l towards the goal, min(|G − P|, range + R) long, is free of
        every remembered hit point.

        The memory, not the present scan: on the far face of an obstacle the goal often lies behind the
        sonars' 200° arc, and what blocks the way there is the wall just followed, which the memory holds.
        An obstacle never seen stays possible; the APF then meets it and a new, nearer hit point follows.
        """
        if self.memory_used == 0:
            return True
        length = min(goal_distance, self.sonar.max_range + self.robot_radius)
        direction = (goal - position) / max(goal_distance, _TINY)
        relative = self.memory[: self.memory_used] - position
        along = np.clip(relative @ direction, 0.0, length)
        gap = relative - along[:, None] * direction
        return bool(np.hypot(gap[:, 0], gap[:, 1]).min() > self.inflation + self.l)

    # -- motion -------------------------------------------------------------------------------------------

    def _candidates(self, position: np.ndarray, heading: float) -> tuple[np.ndarray, np.ndarray]:
        """Fan directions (world angles) and the clearance L of each candidate D[m] = P + s e^{iθ_m}."""
        angles = heading + self.fan
        points = position[None] + self.step * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        return angles, self._clearances(points, self._relevant_memory())

    def _relevant_memory(self) -> np.ndarray:
        """The hit points that can be nearest to some point within s of the robot: those no further than
        the nearest one plus 2s (triangle inequality), which keeps the (candidates x memory) table small."""
        memory = self._memory()
        if len(memory) == 0:
            return memory
        return memory[self._gaps <= self._gaps.min() + 2 * self.step + _TINY]

    def _memory(self) -> np.ndarray:
        """The remembered static hit points, then this call's echoes of moving discs (the clearance of a
        step counts a disc where it is now; the wall, the hit point and the leave corridor do not)."""
        static = self.memory[: self.memory_used]
        if len(self._moving_hits) == 0:
            return static
        return np.concatenate([static, self._moving_hits])

    def _attract_step(self, position: np.ndarray, obs: Observation) -> float | None:
        force = ClassicPlanner.field(self, position[None], obs.t, obs.target_index)[0]
        if math.hypot(*force) <= _TINY:
            return None
        direction = math.atan2(force[1], force[0])
        if not self.robust:
            return direction
        # The L > l test filters the APF step too: the nearest feasible direction, or none.
        point = position + self.step * np.array([math.cos(direction), math.sin(direction)])
        if self._clearances(point[None], self._relevant_memory())[0] > self.l:
            return direction
        angles, clearance = self._candidates(position, direction)
        feasible = clearance > self.l
        if not feasible.any():
            return None
        best = self.fan_order[feasible[self.fan_order]][0]
        return float(angles[best])

    def _follow_step(self, position: np.ndarray, heading: float) -> float | None:
        angles, clearance = self._candidates(position, heading)
        feasible = clearance > self.l
        if not self.robust:
            if not feasible.any():
                return None  # the paper: the robot remains fixed
            return float(angles[np.where(feasible, clearance, np.inf).argmin()])

        if not feasible.any():
            # Turn in place 20° towards the freer side; after a full turn there is no way on.
            self.turned_in_place += 1
            if self.turned_in_place * 20 >= 360:
                self.mode = "failed"
                return None
            freer = 1.0 if clearance[self.fan > 0].mean() >= clearance[self.fan < 0].mean() else -1.0
            self._heading = wrap_angle(heading + freer * math.radians(20.0))
            return None
        self.turned_in_place = 0
        desired = self._wall_heading(position, heading)
        error = np.abs((angles - desired + math.pi) % (2 * math.pi) - math.pi)
        best = int(np.where(feasible, error, np.inf).argmin())
        return float(angles[best])

    def _wall_heading(self, position: np.ndarray, heading: float) -> float:
        """Along the nearest remembered wall point's tangent, the wall on the latched side, steered towards
        or away from it in proportion to the clearance error (at most 60°)."""
        if self.memory_used == 0:
            return heading + self.side * math.radians(60.0)  # lost the wall: turn towards its side
        nearest = int(self._gaps[: self.memory_used].argmin())  # the wall, not a disc passing by
        away = position - self.memory[nearest]
        normal = math.atan2(away[1], away[0])
        tangent = normal + self.side * 0.5 * math.pi  # wall on the left: tangent = normal rotated +90°
        error = (self._gaps[nearest] - self.inflation - self.target_clearance) / max(
            self.target_clearance, _TINY
        )
        return tangent + self.side * math.radians(60.0) * float(np.clip(error, -1.0, 1.0))
