"""The lockstep simulator: R independent robots in one scene, stepped together; one robot is the batch of
one.

Each step has named phases over the active robots' arrays (:meth:`Lockstep.step`):

    observe -> command -> limits -> sweep -> contact -> targets -> record -> stuck / timeout

The simulator, not the planner, enforces the robots' limits (:mod:`apfcli.engine.kinematics`), follows
the targets in order (several in one step if need be, and only before a contact), checks every step
continuously for collisions (the swept segment against the static geometry, the exact closest approach to
every moving disc) and decides how each robot's run ends: ``reached`` (the last target), ``collision``
(the first contact, found by bisection along the step), ``timeout`` (``sim.max_time``) or ``stuck`` (the
centre stayed within ``stuck_radius`` of the window's centre for ``stuck_time`` seconds).

Robot i of a batch gives the same result as a run of robot i alone: every array operation is row-wise
(tests/test_engine.py checks it for every planner).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from apfcli.engine.kinematics import Limits, limit_velocities
from apfcli.engine.recorders import (
    Collision,
    OutcomeRecorder,
    Outcomes,
    Run,
    StepRecord,
    TrajectoryRecorder,
)
from apfcli.engine.world import World
from apfcli.planners import load_planner_class
from apfcli.planners.base import BatchObservation, BatchPlanner, Planner
from apfcli.scenario import PlannerSpec, Scenario

# Slack (m) of the filter that picks the robots which may reach their target in a step (see step()).
REACH_MARGIN = 1e-6
# Slack (m) of the bound below which a step's static sweep may matter to an outcome (_static_sweep_is_moot):
# far above the rounding of distances at coordinates up to 1e6 m, far below any clearance worth recording.
SWEEP_MARGIN = 1e-6
STUCK_CHECK_EVERY = 5  # steps between stuck checks (the window moves by this much between checks)
# How a robot's run stands, as small integers in the engine's arrays; the names are the statuses.
RUNNING, REACHED, COLLISION, STUCK, TIMEOUT = range(5)
STATUS_NAMES = np.array(["", "reached", "collision", "stuck", "timeout"], dtype=object)


class PlannerFailure(RuntimeError):
    """A planner returned something the simulator cannot use (a bug in the planner, reported as such)."""


def make_planner(scenario: Scenario, world: World, spec: PlannerSpec | None = None) -> Planner:
    """One robot's planner for ``scenario`` (the file's planner unless ``spec`` says otherwise)."""
    spec = spec or scenario.planner_spec
    planner_class = load_planner_class(spec.name)
    return planner_class.from_spec(world, scenario, spec.params)


def _resolve(scenario: Scenario, planner: PlannerSpec | str | None) -> PlannerSpec:
    if isinstance(planner, str):
        return scenario.planner_spec_for(planner)
    return planner or scenario.planner_spec


def default_headings(scenario: Scenario, starts: np.ndarray) -> np.ndarray:
    """The file's heading for every robot, else each robot facing the first target (rad)."""
    if scenario.robot.heading is not None:
        return np.full(len(starts), math.radians(scenario.robot.heading))
    first = np.asarray(scenario.targets[0].position, dtype=float)
    return np.array([math.atan2(first[1] - y, first[0] - x) for x, y in starts], dtype=float)


def _first_within_many(
    start: np.ndarray, direction: np.ndarray, tolerance: np.ndarray, s_min: np.ndarray, s_max: np.ndarray
) -> np.ndarray:
    """Per row, the least s in [s_min, s_max] at which ``start + s direction`` is within ``tolerance`` of
    the origin (start: the step's start relative to the target), or NaN."""
    point = start + s_min[:, None] * direction
    inside = np.einsum("ij,ij->i", point, point) <= tolerance**2
    a = np.einsum("ij,ij->i", direction, direction)
    b = 2.0 * np.einsum("ij,ij->i", start, direction)
    c = np.einsum("ij,ij->i", start, start) - tolerance**2
    discriminant = b * b - 4 * a * c
    ok = (a > 0) & (discriminant >= 0)
    entry = np.where(ok, (-b - np.sqrt(np.where(ok, discriminant, 0.0))) / np.where(ok, 2 * a, 1.0), np.nan)
    entry = np.where(ok & (entry >= s_min) & (entry <= s_max), entry, np.nan)
    return np.where(inside, s_min, entry)


def _may_be_stuck(window: np.ndarray, newest: int, oldest: int, radius: float) -> bool:
    """Whether some robot's window of points (R, 2, W) may fit in a circle of ``radius``: only if its
    newest and oldest points are within 2 radius of each other (with 1e-9 for the rounding of the fit's
    test, :func:`_within_circles`), a test in a few numpy calls that spares the fit on most checks."""
    span = window[:, :, newest] - window[:, :, oldest]
    return bool((np.hypot(span[:, 0], span[:, 1]) <= 2.0 * radius * (1.0 + 1e-9) + 1e-9).any())


def _within_circles(window: np.ndarray, radius: float) -> np.ndarray:
    """Per robot, whether its window of points (R, 2, W) fits in a circle of ``radius``: tried about the
    points' mean and their bounding-box centre (either fitting proves the points fit)."""
    fits = np.zeros(len(window), dtype=bool)
    for centre in (window.mean(axis=2), 0.5 * (window.min(axis=2) + window.max(axis=2))):
        gaps = window - centre[:, :, None]
        fits |= (gaps[:, 0] ** 2 + gaps[:, 1] ** 2).max(axis=1) <= radius * radius
    return fits


@dataclass
class _Timers:
    planner: float = 0.0
    sim: float = 0.0


class Lockstep:
    """R robots of one scenario with one planner, stepped together until every robot's run has ended."""

    def __init__(
        self,
        scenario: Scenario,
        spec: PlannerSpec,
        starts: np.ndarray,
        headings: np.ndarray | None = None,
        world: World | None = None,
        actuation_noise: float = 0.0,
        generators: list[np.random.Generator] | None = None,
        sensor_sigma: float = 0.0,
        sensor_dropout: float = 0.0,
    ):
        self.scenario = scenario
        self.spec = spec
        self.world = world or World(scenario)
        starts = np.atleast_2d(np.asarray(starts, dtype=float))
        self.count = len(starts)
        robot, sim = scenario.robot, scenario.sim
        self.limits = Limits(
            dt=sim.dt,
            max_speed=robot.max_speed,
            max_accel=robot.max_accel,
            max_turn=math.radians(robot.max_turn_rate) if robot.max_turn_rate is not None else None,
        )
        self.dt = sim.dt
        self.max_steps = max(1, int(math.ceil(sim.max_time / sim.dt - 1e-9)))
        self.targets = np.array([t.position for t in scenario.targets], dtype=float)
        self.tolerances = np.array([scenario.target_tolerance(i) for i in range(len(self.targets))])
        self.stuck_window = (
            max(1, int(math.ceil(sim.stuck_time / sim.dt - 1e-9))) if sim.stuck_time is not None else None
        )
        self.stuck_radius = scenario.stuck_radius

        headings = default_headings(scenario, starts) if headings is None else np.asarray(headings, float)
        planner_class = load_planner_class(spec.name)
        params = planner_class.Params.model_validate(spec.params or {})
        self.planner_class = planner_class
        self.planner: BatchPlanner = planner_class.for_batch(self.world, scenario, params, starts, headings)

        self.position = starts.copy()
        self.velocity = np.zeros((self.count, 2))
        self.heading = np.mod(headings + math.pi, 2 * math.pi) - math.pi
        self.target = np.zeros(self.count, dtype=int)
        for index in range(len(self.targets)):  # targets the robots start within are reached at once
            gap = self.position - self.targets[index]
            within = (self.target == index) & (np.hypot(gap[:, 0], gap[:, 1]) <= self.tolerances[index])
            self.target[within] = index + 1
        self.status = np.where(self.target >= len(self.targets), REACHED, RUNNING).astype(np.int8)
        # exact arrival time at each target (NaN: not reached); targets the robots start within: 0
        self.arrivals = np.where(np.arange(len(self.targets))[None, :] < self.target[:, None], 0.0, np.nan)
        noisy = actuation_noise > 0 or sensor_sigma > 0 or sensor_dropout > 0
        if noisy and (generators is None or len(generators) != self.count):
            raise ValueError("actuation and sensor noise need one random generator per robot")
        if sensor_sigma > 0 or sensor_dropout > 0:
            from apfcli.sensors import RangeNoise

            self.planner.add_range_noise(RangeNoise(float(sensor_sigma), float(sensor_dropout), generators))
        self.actuation_noise = float(actuation_noise)
        self.generators = generators
        self.end_time = np.zeros(self.count)
        self.collisions: list[Collision | None] = [None] * self.count
        self.t = 0.0
        self.n = 0
        self.timers = _Timers()
        window = self.stuck_window or 0
        self._history = np.zeros((self.count, 2, window + 1)) if window else None
        if self._history is not None:
            self._history[:, :, 0] = self.position
        # The active robots' rows (None: not yet known); recomputed only when some robot's run ended.
        self._rows: np.ndarray | None = None
        # The rows' active targets (R, 2) and tolerances plus the reach check's margin (R,), kept until a
        # target or the rows change (they are handed to the planners, and never written into).
        self._goals: tuple[np.ndarray, np.ndarray] | None = None
        # The first step at which some robot may come within reach of its active target. A step is at most
        # step_bound long (the limits keep every speed at max_speed, to rounding), so a robot that is
        # D - tolerance away cannot reach within the next (D - tolerance) / step_bound - 1 steps; before
        # that step the reach check has nothing to do (most steps of a run).
        self._step_bound = self.limits.max_speed * self.dt * (1.0 + 1e-6) + 1e-9
        self._sweep_margin = self.world.robot_radius + SWEEP_MARGIN  # see _static_sweep_is_moot
        self._next_reach_check = 0
        # Whether the state arrays (position, velocity, heading, target) were handed out whole, as a step's
        # observation of every robot: then they must be copied before any row of them is written.
        self._state_shared = False

    # ------------------------------------------------------------------------------------------------------
    # running

    def run(self, recorder, progress: Callable[[float, float], None] | None = None) -> None:
        recorder.start(
            self.position,
            self.heading,
            np.minimum(self.target, len(self.targets) - 1),
            self.world.clearance(self.position, 0.0),
        )
        report_every = max(1, int(round(1.0 / self.dt)))
        while True:
            if self._rows is None:
                self._rows = np.flatnonzero(self.status == RUNNING)
                self._goals = None
            if not len(self._rows):
                break
            if self.step(self._rows, recorder):  # some robot's run ended: the rows change
                self._rows = None
            if progress is not None and self.n % report_every == 0:
                progress(self.t, self.scenario.sim.max_time)

    def _goals_for(self, rows: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._goals is None:
            # reach margin: see the targets phase of step()
            self._goals = (self.targets[target], self.tolerances[target] + REACH_MARGIN)
        return self._goals

    def _may_reach(
        self, p0: np.ndarray, goals: np.ndarray, reach_tolerance: np.ndarray, step_length: np.ndarray
    ) -> np.ndarray | None:
        """(R,) bool, the robots that may reach their target in this step (the filter of step()'s targets
        phase), or None when none may; then also the step from which one may (``_next_reach_check``)."""
        gap = p0 - goals
        slack = np.hypot(gap[:, 0], gap[:, 1]) - reach_tolerance  # (R,) <= step length: may reach now
        may = slack <= step_length
        if may.any():
            return may
        # Robot i cannot reach during steps n .. n + k - 1 while k * step_bound < slack_i (each step at most
        # step_bound long, the step of the check itself included); one step less covers the rounding.
        self._next_reach_check = self.n + max(1, int(float(slack.min()) / self._step_bound) - 1)
        return None

    def _static_sweep_is_moot(self, nearest: np.ndarray, step_length: np.ndarray, floor: np.ndarray) -> bool:
        """Whether the step's static sweep can change nothing an outcome recorder keeps: its least static
        clearance ``floor`` (A,) so far, and no contact. Distances are 1-Lipschitz, so a robot's static
        clearance over the step is at least its nearest static distance ``nearest`` (A,) at the start less
        the step's length ``step_length`` (A,) less the robot radius; where that bound, less SWEEP_MARGIN,
        is above both the floor and 0 for every robot, the swept minimum is neither a new minimum nor a
        contact (tests/test_engine.py checks every outcome against a sweep done every step)."""
        # min over the rows of (bound - floor) > radius + margin: the all() of a comparison in fewer calls
        gap = nearest - step_length - np.maximum(floor, 0.0)
        return bool(np.minimum.reduce(gap, axis=None, initial=np.inf) > self._sweep_margin)

    def step(self, rows: np.ndarray, recorder) -> bool:
        """One step of the robots ``rows`` (sorted, all RUNNING): the phases of the module docstring.
        Returns whether some robot's run ended in it."""
        world, dt, t = self.world, self.dt, self.t
        n_targets = len(self.targets)
        every = len(rows) == self.count  # every robot active: the state arrays themselves, no gathers
        if every:
            p0, velocity0, heading0, target = self.position, self.velocity, self.heading, self.target
            self._state_shared = True
        else:
            p0, velocity0 = self.position[rows], self.velocity[rows]
            heading0, target = self.heading[rows], self.target[rows]
        moving_positions, moving_velocities = world.moving.state(t)
        table: list[tuple[np.ndarray, np.ndarray]] = []

        def static_distances() -> tuple[np.ndarray, np.ndarray]:
            if not table:
                table.append(world.static.distances(p0))
            return table[0]

        # observe, command
        goals, reach_tolerance = self._goals_for(rows, target)
        obs = BatchObservation(
            t=t,
            robots=rows,
            positions=p0,
            velocities=velocity0,
            headings=heading0,
            target_indices=target,
            targets=goals,
            moving_positions=moving_positions,
            moving_velocities=moving_velocities,
            _static_distances=static_distances,
        )
        clock = time.perf_counter()
        command = self.planner.command_many(obs)
        now = time.perf_counter()
        self.timers.planner += now - clock
        clock = now
        desired = np.asarray(command.velocities, dtype=float)
        self._check_command(desired, rows, p0)
        executed = desired
        if self.actuation_noise > 0:
            # actuation noise: the robot executes the command with a Gaussian error (each robot its own
            # stream, so robot i of a batch draws what it would alone); the limits still hold after it
            error = np.array([self.generators[robot].normal(0.0, self.actuation_noise, 2) for robot in rows])
            executed = desired + error

        # limits
        velocity, heading, speed = limit_velocities(executed, velocity0, heading0, self.limits)
        p1 = p0 + velocity * dt

        # sweep: only obstacles that can be nearest to some point of the step matter
        # (World.near_columns); the walls' distances at the start come from the same table. A recorder of
        # outcomes only needs no end clearance, and no static sweep where it provably changes nothing
        # (_static_sweep_is_moot): then static_clearance is None, and so is end_clearance
        start_distances = table[0][0] if table else world.static.column_distances(p0)
        step_length = speed * dt
        states = recorder.keeps_states
        nearest = None if states else np.minimum.reduce(start_distances, axis=1)
        static = states or not self._static_sweep_is_moot(nearest, step_length, recorder.static_floor(rows))
        near = world.near_columns(start_distances, step_length, nearest) if static else None
        # end clearances with every real sweep (nearly free then): a step in which a run ends needs them,
        # and in a large batch (a basin) some run ends in most steps
        sweep = world.sweep_many(
            p0,
            p1,
            t,
            t + dt,
            near,
            start_distances,
            with_column=False,
            with_end=states or static,
            static=static,
        )
        clearance = sweep.end_clearance
        swept_static, swept_moving = sweep.static_clearance, sweep.moving_clearance
        if not (states or world.moving.count):  # +inf: nothing for an outcome to keep
            swept_moving = None

        # contact: where the step first touches something (bisection, only for the robots that touch)
        contact = None
        touching = ()
        if not static:  # the static geometry provably out of reach of every step
            least = swept_moving if world.moving.count else None
        else:
            least = swept_static if not world.moving.count else np.minimum(swept_static, swept_moving)
        if least is not None and not least.min() >= 0:  # (also for a NaN, which flatnonzero leaves out)
            touching = np.flatnonzero(least < 0)
            contact = np.ones(len(rows))
            for k in touching:
                contact[k] = world.first_contact(p0[k], p1[k], t, t + dt)

        # targets: reached when the centre comes within tolerance during the step, in order, several in
        # one step if need be, and only before a contact. Only robots whose active target is within
        # reach of this step can reach it (most steps: none); every row's target is open (< n_targets).
        # A conservative filter, |p0 - goal| <= tolerance + REACH_MARGIN + step length: the margin covers
        # |p1 - p0| against the step's length and the rounding (every robot it passes is checked exactly,
        # so a looser filter changes no result), and no work at all before _next_reach_check.
        advanced = False
        advancing = None
        if self.n >= self._next_reach_check:
            advancing = self._may_reach(p0, goals, reach_tolerance, step_length)
        if advancing is not None:
            fraction = np.zeros(len(rows))
            direction = p1 - p0
            if contact is None:
                contact = np.ones(len(rows))
            target = target.copy()  # the observation's array stays as the planner saw it
            while True:
                candidates = np.flatnonzero(advancing & (target < n_targets))
                if not len(candidates):
                    break
                if not advanced:  # a new target for some robot: its goal and reach change
                    advanced = True
                    self._goals = None
                goal = target[candidates]
                reached_at = _first_within_many(
                    p0[candidates] - self.targets[goal],
                    direction[candidates],
                    self.tolerances[goal],
                    fraction[candidates],
                    contact[candidates],
                )
                hit = ~np.isnan(reached_at)
                advancing[candidates[~hit]] = False
                fraction[candidates[hit]] = reached_at[hit]
                self.arrivals[rows[candidates[hit]], target[candidates[hit]]] = t + reached_at[hit] * dt
                target[candidates[hit]] += 1
                if not advancing.any():
                    break

        # the steps cut short: the goal reached, a contact (written into copies of the step's arrays)
        status = None
        end_t = np.full(len(rows), t + dt) if states else None
        finished_goal = np.flatnonzero(target >= n_targets) if advanced else ()
        if len(finished_goal) or len(touching):
            status = np.zeros(len(rows), dtype=np.int8)
            if end_t is None:
                end_t = np.full(len(rows), t + dt)
            if clearance is None:  # a run ends in this step: the whole sweep after all, as if kept
                sweep = world.sweep_many(p0, p1, t, t + dt, None, start_distances, with_column=False)
                clearance, swept_static, swept_moving = (
                    sweep.end_clearance,
                    sweep.static_clearance,
                    sweep.moving_clearance,
                )
            if swept_moving is None:  # no discs: the sweep's +inf, as the recorders expect for a run's end
                swept_moving = sweep.moving_clearance
            clearance, swept_static, swept_moving = clearance.copy(), swept_static.copy(), swept_moving.copy()
        for k in finished_goal:  # the run ends where the goal was reached, before any later contact
            status[k] = REACHED
            p1[k] = p0[k] + fraction[k] * (p1[k] - p0[k])
            step_t = fraction[k] * dt
            end_t[k] = t + step_t
            part = world.sweep(p0[k], p1[k], t, t + step_t)
            clearance[k], swept_static[k], swept_moving[k] = (
                part.end_clearance,
                part.static_clearance,
                part.moving_clearance,
            )
        for k in touching:
            if status[k]:
                continue
            p1[k] = p0[k] + contact[k] * (p1[k] - p0[k])
            step_t = contact[k] * dt
            end_t[k] = t + step_t
            part = world.sweep(p0[k], p1[k], t, t + step_t)
            # Name what was touched first: the obstacle nearest along the step up to the contact, not the
            # one the full planned step would have gone deepest into.
            column = (
                part.static_column
                if part.static_clearance <= part.moving_clearance
                else world.n_static + part.moving_index
            )
            robot = int(rows[k])
            self.collisions[robot] = Collision(
                t + step_t, (float(p1[k][0]), float(p1[k][1])), world.column_label(column)
            )
            status[k] = COLLISION
            # the run ends at the contact: record what happened, not the planned step, and the end point's
            # clearance measured properly (it may be inside)
            swept_static[k], swept_moving[k] = part.static_clearance, part.moving_clearance
            clearance[k] = world.clearance(p1[k][None], t + step_t)[0]

        # record
        self.n += 1
        self.t = t + dt
        if every:
            self.position, self.velocity, self.heading, self.target = p1, velocity, heading, target
        else:
            if self._state_shared:  # a planner may keep the arrays it observed: write into new ones
                self.position, self.velocity = self.position.copy(), self.velocity.copy()
                self.heading, self.target = self.heading.copy(), self.target.copy()
                self._state_shared = False
            self.position[rows] = p1
            self.velocity[rows] = velocity
            self.heading[rows] = heading
            self.target[rows] = target
        recorder.record(
            StepRecord(
                rows=rows,
                t=end_t,
                positions=p1,
                headings=heading,
                speeds=speed,
                commanded=desired,
                targets=np.minimum(target, n_targets - 1) if advanced else target,
                clearances=clearance,
                swept_static=swept_static,
                swept_moving=swept_moving,
                modes=list(command.modes),
                readings=None if command.readings is None else np.asarray(command.readings, dtype=float),
                discs_at_start=(
                    np.hstack([moving_positions, moving_velocities])
                    if world.moving.count and states
                    else None
                ),
            )
        )

        # stuck, timeout
        n = self.n
        if self._history is not None:
            window = self.stuck_window
            self._history[slice(None) if every else rows, :, n % (window + 1)] = p1
            if n >= window and n % STUCK_CHECK_EVERY == 0:
                if status is None:  # no run ended yet in this step: every row is open
                    history = self._history if every else self._history[rows]
                    if _may_be_stuck(history, n % (window + 1), (n + 1) % (window + 1), self.stuck_radius):
                        stuck = _within_circles(history, self.stuck_radius)
                        if stuck.any():
                            status = np.where(stuck, STUCK, RUNNING).astype(np.int8)
                else:
                    open_rows = np.flatnonzero(status == RUNNING)
                    if len(open_rows):
                        stuck = _within_circles(self._history[rows[open_rows]], self.stuck_radius)
                        status[open_rows[stuck]] = STUCK
        if n >= self.max_steps:
            if status is None:
                status = np.zeros(len(rows), dtype=np.int8)
            status[status == RUNNING] = TIMEOUT
        ended = False
        if status is not None:
            finished = status != RUNNING
            if finished.any():
                ended = True
                if end_t is None:
                    end_t = np.full(len(rows), t + dt)
                self.status[rows[finished]] = status[finished]
                self.end_time[rows[finished]] = end_t[finished]
        self.timers.sim += time.perf_counter() - clock
        return ended

    def _check_command(self, desired: np.ndarray, rows: np.ndarray, positions: np.ndarray) -> None:
        # A finite sum says every entry is finite in one numpy call; only an overflowing sum of finite
        # entries is looked at entry by entry.
        if desired.shape != (len(rows), 2) or (
            not math.isfinite(np.add.reduce(desired, axis=None)) and not np.isfinite(desired).all()
        ):
            bad = 0
            if desired.shape == (len(rows), 2):
                bad = int(np.flatnonzero(~np.all(np.isfinite(desired), axis=1))[0])
            shown = desired[bad].tolist() if desired.ndim == 2 and len(desired) > bad else desired.tolist()
            robot = f" for robot {int(rows[bad])}" if self.count > 1 else ""
            raise PlannerFailure(
                f"planner {self.spec.name!r} returned the velocity {shown!r}{robot} at t = {self.t:.3f} s, "
                f"position {positions[bad].round(4).tolist()}"
            )


# ----------------------------------------------------------------------------------------------------------
# entry points


def simulate(
    scenario: Scenario,
    planner: PlannerSpec | str | None = None,
    *,
    progress: Callable[[float, float], None] | None = None,
) -> Run:
    """Simulate ``scenario`` with ``planner`` (a name, a spec, or the scenario's own planner): the batch of
    one robot, from the scenario's start, with its full trajectory."""
    return simulate_many(scenario, None, planner, record="full", progress=progress)[0]


def simulate_many(
    scenario: Scenario,
    starts: np.ndarray | None = None,
    planner: PlannerSpec | str | None = None,
    *,
    headings: np.ndarray | None = None,
    record: str = "outcome",
    progress: Callable[[float, float], None] | None = None,
    world: World | None = None,
    actuation_noise: float = 0.0,
    generators: list[np.random.Generator] | None = None,
    sensor_sigma: float = 0.0,
    sensor_dropout: float = 0.0,
) -> Outcomes | list[Run]:
    """Simulate robots from ``starts`` (R, 2) (default: the scenario's start) in lockstep.

    ``record="outcome"`` returns :class:`Outcomes` (arrays over the robots); ``record="full"`` returns
    one :class:`Run` per robot. ``headings`` (R,) in rad; default the file's heading, else facing the
    first target. ``actuation_noise`` (m/s, the standard deviation of a Gaussian error added to each
    command before the limits) needs ``generators``, one per robot, and so do ``sensor_sigma`` (m) and
    ``sensor_dropout`` (probability), the noise on the planner's range sensors (apfcli.sensors).
    """
    if record not in ("outcome", "full"):
        raise ValueError(f"record must be 'outcome' or 'full', not {record!r}")
    import scipy.linalg  # noqa: F401  (loads scipy's own BLAS now, so that the limit below reaches it)
    from threadpoolctl import threadpool_limits

    wall_start = time.perf_counter()
    spec = _resolve(scenario, planner)
    if starts is None:
        starts = np.array([scenario.robot.start], dtype=float)
    # One BLAS thread: a multi-threaded LU or matrix product (potential-flow's panels) rounds differently
    # from a single-threaded one, and a batch's workers run single-threaded, so every backend and every
    # -j must compute the same way to give the same bytes.
    with threadpool_limits(limits=1, user_api="blas"):
        engine = Lockstep(
            scenario, spec, starts, headings, world, actuation_noise, generators, sensor_sigma, sensor_dropout
        )
        count = engine.count
        if record == "full":
            recorder = TrajectoryRecorder(count, len(engine.planner.reading_names) or None)
        else:
            recorder = OutcomeRecorder(count, engine.planner.escape_modes)
        engine.run(recorder, progress)
    wall_time = time.perf_counter() - wall_start
    targets_reached = np.minimum(engine.target, len(engine.targets))
    if record == "outcome":
        return Outcomes(
            starts=engine.position[:0].copy()
            if count == 0
            else np.atleast_2d(np.asarray(starts, float)).copy(),
            status=STATUS_NAMES[engine.status].astype(str),
            time=engine.end_time.copy(),
            targets_reached=targets_reached,
            path_length=recorder.path_length,
            min_clearance_static=recorder.min_clearance_static(),
            min_clearance_moving=recorder.min_moving,
            escapes=recorder.escapes,
            steps=recorder.steps,
            arrivals=engine.arrivals,
            collisions=engine.collisions,
            planner_time=engine.timers.planner,
            sim_time=engine.timers.sim,
            wall_time=wall_time,
        )
    params = engine.planner.params.model_dump(mode="json")
    runs = []
    for robot in range(count):
        arrays = recorder.robot_arrays(robot)
        readings = arrays.pop("readings")
        final_discs = None
        if engine.world.moving.count:  # the discs at the run's last recorded time (a step's end)
            final_discs = np.hstack(engine.world.moving.state(float(arrays["t"][-1])))
        runs.append(
            Run(
                scenario=scenario,
                planner_name=spec.display_name,
                planner_type=spec.name,
                planner_params=params,
                status=str(STATUS_NAMES[engine.status[robot]]),
                targets_reached=int(targets_reached[robot]),
                collision=engine.collisions[robot],
                planner_time=engine.timers.planner / count,
                sim_time=engine.timers.sim / count,
                wall_time=wall_time / count,
                escape_modes=engine.planner.escape_modes,
                readings=readings,
                reading_names=tuple(engine.planner.reading_names) if readings is not None else (),
                arrivals=engine.arrivals[robot].copy(),
                discs=recorder.disc_states(robot, final_discs),
                **arrays,
            )
        )
    return runs
