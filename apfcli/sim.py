"""The simulation loop: observation -> planner -> kinematic limits -> continuous collision check -> record.

The simulator, not the planner, enforces the robot's limits (speed, acceleration, turn rate), follows the
targets in order, and decides how a run ends: ``reached`` (the last target), ``collision`` (the first
contact, found continuously along the step), ``timeout`` (``sim.max_time``) or ``stuck`` (the centre stayed
within ``stuck_radius`` of its mean for ``stuck_time`` seconds).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from apfcli.planners import load_planner_class
from apfcli.planners.base import Observation, Planner, wrap_angle
from apfcli.scenario import PlannerSpec, Scenario
from apfcli.world import World


class PlannerFailure(RuntimeError):
    """A planner returned something the simulator cannot use (a bug in the planner, reported as such)."""


@dataclass(frozen=True)
class Collision:
    t: float
    position: tuple[float, float]
    obstacle: str  # e.g. "obstacles[2] (circle)" or "wall xmax"


@dataclass
class Run:
    """Everything one simulation produced. Arrays have one entry per recorded state (steps + 1)."""

    scenario: Scenario
    planner_name: str  # the planner's display name: its compare label, else its registered name
    planner_params: dict
    status: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray  # rad
    speed: np.ndarray
    target: np.ndarray  # active target index at each state
    mode: list[str]  # what the planner was doing at each state
    clearance: np.ndarray  # clearance at each recorded state
    swept_static: np.ndarray  # minimum static clearance over each step (steps,)
    swept_moving: np.ndarray  # minimum moving-disc clearance over each step (steps,), inf without discs
    targets_reached: int
    collision: Collision | None
    planner_time: float  # s spent in planner.command
    sim_time: float  # s spent in limits, collision checks and recording
    wall_time: float
    escape_modes: frozenset[str]
    readings: np.ndarray | None = None  # (states, sensors) when the planner used range sensors
    planner_type: str = ""  # the registered planner name (differs from planner_name for labelled entries)
    reading_names: tuple[str, ...] = ()

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    @property
    def reached(self) -> bool:
        return self.status == "reached"

    @property
    def positions(self) -> np.ndarray:
        return np.stack([self.x, self.y], axis=1)


def apply_limits(
    desired: np.ndarray,
    previous: np.ndarray,
    heading: float,
    dt: float,
    max_speed: float,
    max_accel: float | None,
    max_turn_rate: float | None,
) -> tuple[np.ndarray, float]:
    """The velocity the robot can actually take, and its new heading.

    Speed is clipped to ``max_speed``. With a turn-rate limit the heading turns at most ``max_turn_rate*dt``
    towards the desired direction and the robot drives along the new heading at the desired speed times
    the cosine of the remaining error (it slows while misaligned and turns in place when facing away).
    With an acceleration limit the change of the velocity vector is clipped to ``max_accel*dt``; since the
    result lies between the previous and the turn-limited velocity, the turn limit still holds.
    """
    velocity = np.asarray(desired, dtype=float)
    speed = math.hypot(velocity[0], velocity[1])
    if speed > max_speed:
        velocity = velocity * (max_speed / speed)
        speed = max_speed
    new_heading = heading
    if max_turn_rate is not None:
        if speed > 1e-12:
            wanted = math.atan2(velocity[1], velocity[0])
            max_turn = max_turn_rate * dt
            new_heading = wrap_angle(heading + min(max(wrap_angle(wanted - heading), -max_turn), max_turn))
            aligned_speed = speed * max(math.cos(wrap_angle(wanted - new_heading)), 0.0)
            velocity = aligned_speed * np.array([math.cos(new_heading), math.sin(new_heading)])
        else:
            velocity = np.zeros(2)
    if max_accel is not None:
        change = velocity - previous
        size = math.hypot(change[0], change[1])
        if size > max_accel * dt:
            velocity = previous + change * (max_accel * dt / size)
    speed = math.hypot(velocity[0], velocity[1])
    if speed > 1e-12:
        new_heading = math.atan2(velocity[1], velocity[0])
    return velocity, new_heading


def _first_within(
    p0: np.ndarray, p1: np.ndarray, target: np.ndarray, tolerance: float, s_min: float, s_max: float
) -> float | None:
    """The least s in [s_min, s_max] at which p0 + s (p1 - p0) is within ``tolerance`` of ``target``."""
    start = p0 - target
    direction = p1 - p0

    def distance2(s: float) -> float:
        point = start + s * direction
        return float(point @ point)

    if distance2(s_min) <= tolerance**2:
        return s_min
    a = float(direction @ direction)
    if a == 0.0:
        return None
    b = 2.0 * float(start @ direction)
    c = float(start @ start) - tolerance**2
    discriminant = b * b - 4 * a * c
    if discriminant < 0:
        return None
    entry = (-b - math.sqrt(discriminant)) / (2 * a)  # where the segment's line enters the disc
    return entry if s_min <= entry <= s_max else None


def _within_circle(points: np.ndarray, radius: float) -> bool:
    """Whether the points fit in a circle of ``radius``: tried about their mean and their bounding-box
    centre (exact enclosing circles need not be computed: either centre fitting proves the points fit)."""
    for centre in (points.mean(axis=0), 0.5 * (points.min(axis=0) + points.max(axis=0))):
        gaps = points - centre
        if float(np.einsum("ij,ij->i", gaps, gaps).max()) <= radius * radius:
            return True
    return False


def make_planner(scenario: Scenario, world: World, spec: PlannerSpec | None = None) -> Planner:
    spec = spec or scenario.planner_spec
    planner_class = load_planner_class(spec.name)
    return planner_class.from_spec(world, scenario, spec.params)


def simulate(
    scenario: Scenario,
    planner: PlannerSpec | str | None = None,
    *,
    progress: Callable[[float, float], None] | None = None,
) -> Run:
    """Simulate ``scenario`` with ``planner`` (a name, a spec, or the scenario's own planner)."""
    wall_start = time.perf_counter()
    if isinstance(planner, str):
        planner = scenario.planner_spec_for(planner)
    spec = planner or scenario.planner_spec
    world = World(scenario)
    instance = make_planner(scenario, world, spec)

    robot, sim = scenario.robot, scenario.sim
    dt = sim.dt
    max_steps = max(1, int(math.ceil(sim.max_time / dt - 1e-9)))
    max_turn = math.radians(robot.max_turn_rate) if robot.max_turn_rate is not None else None
    targets = np.array([t.position for t in scenario.targets], dtype=float)
    tolerances = [scenario.target_tolerance(i) for i in range(len(targets))]
    stuck_window = max(1, int(math.ceil(sim.stuck_time / dt - 1e-9))) if sim.stuck_time is not None else None
    stuck_radius = scenario.stuck_radius

    size = max_steps + 1
    ts = np.zeros(size)
    xy = np.zeros((size, 2))
    headings = np.zeros(size)
    speeds = np.zeros(size)
    target_idx = np.zeros(size, dtype=int)
    clearances = np.zeros(size)
    swept_static = np.zeros(max_steps)
    swept_moving = np.zeros(max_steps)
    modes: list[str] = []
    readings: list[np.ndarray] = []

    position = np.array(robot.start, dtype=float)
    start_heading = (
        math.radians(robot.heading)
        if robot.heading is not None
        else math.atan2(targets[0][1] - position[1], targets[0][0] - position[0])
    )
    heading = wrap_angle(start_heading)
    velocity = np.zeros(2)
    t = 0.0
    target = 0
    while target < len(targets) and np.linalg.norm(position - targets[target]) <= tolerances[target]:
        target += 1

    ts[0], xy[0], headings[0], target_idx[0] = t, position, heading, min(target, len(targets) - 1)
    clearances[0] = world.clearance(position[None], t)[0]

    planner_time = 0.0
    sim_time = 0.0
    status = "reached" if target >= len(targets) else ""
    collision: Collision | None = None
    n = 0  # index of the last recorded state
    report_every = max(1, int(round(1.0 / dt)))

    while not status:
        moving_positions, moving_velocities = world.moving.state(t)
        obs = Observation(
            t=t,
            position=position.copy(),
            velocity=velocity.copy(),
            heading=heading,
            target_index=target,
            target=targets[target],
            moving_positions=moving_positions,
            moving_velocities=moving_velocities,
        )
        clock = time.perf_counter()
        command = instance.command(obs)
        now = time.perf_counter()
        planner_time += now - clock
        clock = now
        desired = np.asarray(command.velocity, dtype=float)
        if desired.shape != (2,) or not np.all(np.isfinite(desired)):
            raise PlannerFailure(
                f"planner {spec.name!r} returned the velocity {command.velocity!r} at t = {t:.3f} s, "
                f"position {position.round(4).tolist()}"
            )
        modes.append(command.mode)
        if command.readings is not None:
            readings.append(np.asarray(command.readings, dtype=float))

        velocity, heading = apply_limits(
            desired, velocity, heading, dt, robot.max_speed, robot.max_accel, max_turn
        )
        new_position = position + velocity * dt
        sweep = world.sweep(position, new_position, t, t + dt)
        step_t = dt
        contact = world.first_contact(position, new_position, t, t + dt) if sweep.clearance < 0 else None

        # Targets count as reached when the centre comes within their tolerance during the step, in order,
        # several in one step if need be, and only before a contact.
        fraction = 0.0
        while target < len(targets):
            reached_at = _first_within(
                position, new_position, targets[target], tolerances[target], fraction, contact or 1.0
            )
            if reached_at is None:
                break
            fraction = reached_at
            target += 1
        if target >= len(targets):
            # The run ends where the goal was reached (before any contact later in the step).
            status = "reached"
            new_position = position + fraction * (new_position - position)
            step_t = fraction * dt
            sweep = world.sweep(position, new_position, t, t + step_t)
        elif contact is not None:
            fraction = contact
            new_position = position + fraction * (new_position - position)
            step_t = fraction * dt
            sweep_to_contact = world.sweep(position, new_position, t, t + step_t)
            # Name what was touched first: the obstacle nearest along the step up to the contact, not the
            # one the full planned step would have gone deepest into.
            column = (
                sweep_to_contact.static_column
                if sweep_to_contact.static_clearance <= sweep_to_contact.moving_clearance
                else world.n_static + sweep_to_contact.moving_index
            )
            collision = Collision(
                t + step_t, (float(new_position[0]), float(new_position[1])), world.column_label(column)
            )
            status = "collision"
            sweep = (
                sweep_to_contact  # the run ends at the contact: record what happened, not the planned step
            )

        n += 1
        t = t + step_t
        position = new_position
        ts[n], xy[n], headings[n], speeds[n] = t, position, heading, math.hypot(velocity[0], velocity[1])
        target_idx[n] = min(target, len(targets) - 1)
        # The sweep measured the end point on the way; after a contact, measure it properly (it may be inside).
        clearances[n] = sweep.end_clearance if collision is None else world.clearance(position[None], t)[0]
        swept_static[n - 1], swept_moving[n - 1] = sweep.static_clearance, sweep.moving_clearance

        stuck_check = not status and stuck_window is not None and n >= stuck_window and n % 5 == 0
        if stuck_check and _within_circle(xy[n - stuck_window : n + 1], stuck_radius):
            status = "stuck"
        if not status and n >= max_steps:
            status = "timeout"
        sim_time += time.perf_counter() - clock
        if progress is not None and n % report_every == 0:
            progress(t, sim.max_time)

    if modes:
        modes.append(modes[-1])
    else:
        modes.append("attract")
    recorded_readings = None
    if readings:
        readings.append(readings[-1])
        recorded_readings = np.stack(readings)
    return Run(
        scenario=scenario,
        planner_name=spec.display_name,
        planner_type=spec.name,
        planner_params=instance.params.model_dump(mode="json"),
        status=status,
        t=ts[: n + 1].copy(),
        x=xy[: n + 1, 0].copy(),
        y=xy[: n + 1, 1].copy(),
        heading=headings[: n + 1].copy(),
        speed=speeds[: n + 1].copy(),
        target=target_idx[: n + 1].copy(),
        mode=modes,
        clearance=clearances[: n + 1].copy(),
        swept_static=swept_static[:n].copy(),
        swept_moving=swept_moving[:n].copy(),
        targets_reached=min(target, len(targets)),
        collision=collision,
        planner_time=planner_time,
        sim_time=sim_time,
        wall_time=time.perf_counter() - wall_start,
        escape_modes=instance.escape_modes,
        readings=recorded_readings,
        reading_names=tuple(instance.reading_names) if recorded_readings is not None else (),
    )
