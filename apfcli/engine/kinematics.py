"""The robot's kinematic limits: what velocity it can actually take for the one it is asked to take.

Below both the planners (a planner that predicts the robot's response, such as potential-flow's guard,
calls :func:`apply_limits`) and the simulator (which applies :func:`apply_limits_many` to every robot of
a batch at once). Both implement the same law:

* the speed is clipped to ``max_speed``;
* with a turn-rate limit the heading turns at most ``max_turn_rate*dt`` towards the desired direction and
  the robot drives along the new heading at the desired speed times the cosine of the remaining error
  (it slows while misaligned and turns in place when facing away);
* with an acceleration limit the change of the velocity vector is clipped to ``max_accel*dt``; since the
  result lies between the previous and the turn-limited velocity, the turn limit still holds;
* the heading follows the velocity whenever the robot moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from apfcli.engine.geometry import wrap_angle, wrap_angles

# Below this speed (m/s) the robot is at rest: it keeps its heading.
REST_SPEED = 1e-12


@dataclass(frozen=True)
class Limits:
    """A robot's kinematic limits and the time step they act over."""

    dt: float
    max_speed: float
    max_accel: float | None = None  # m/s^2; None: unlimited
    max_turn: float | None = None  # rad/s; None: turns at once


def apply_limits(
    desired: np.ndarray,
    previous: np.ndarray,
    heading: float,
    dt: float,
    max_speed: float,
    max_accel: float | None,
    max_turn_rate: float | None,
) -> tuple[np.ndarray, float]:
    """The velocity one robot can actually take, and its new heading (the module's law, scalar math).

    ``max_turn_rate`` is in rad/s. For one robot this is cheaper than :func:`apply_limits_many`; the two
    agree to rounding (numpy's and Python's transcendental functions differ in the last bit).
    """
    velocity = np.asarray(desired, dtype=float)
    speed = math.hypot(velocity[0], velocity[1])
    if speed > max_speed:
        velocity = velocity * (max_speed / speed)
        speed = max_speed
    new_heading = heading
    if max_turn_rate is not None:
        if speed > REST_SPEED:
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
    if speed > REST_SPEED:
        new_heading = math.atan2(velocity[1], velocity[0])
    return velocity, new_heading


def apply_limits_many(
    desired: np.ndarray, previous: np.ndarray, heading: np.ndarray, limits: Limits
) -> tuple[np.ndarray, np.ndarray]:
    """The module's law for R robots at once: velocities (R, 2) and headings (R,) from desired velocities
    (R, 2), previous velocities (R, 2) and headings (R,). Each row depends on its own inputs only."""
    velocity, new_heading, _ = limit_velocities(desired, previous, heading, limits)
    return velocity, new_heading


def limit_velocities(
    desired: np.ndarray, previous: np.ndarray, heading: np.ndarray, limits: Limits
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`apply_limits_many` and, computed on the way, the speeds (R,) of the velocities it returns
    (``np.hypot`` of them: the simulator needs them for the step's length and its record)."""
    dt = limits.dt
    vx, vy = desired[:, 0], desired[:, 1]
    speed = np.hypot(vx, vy)
    # max_speed / speed where the speed is over the limit, else max_speed / max_speed = 1 exactly
    scale = limits.max_speed / np.maximum(speed, limits.max_speed)
    if limits.max_turn is None and limits.max_accel is None:
        # the common case: the clipped command is the velocity (desired * 1.0 is desired to the bit)
        velocity = desired * scale[:, None]
        vx, vy = velocity[:, 0], velocity[:, 1]
        speed = np.hypot(vx, vy)
        return velocity, np.where(speed > REST_SPEED, np.arctan2(vy, vx), heading), speed
    vx, vy = vx * scale, vy * scale
    speed = np.minimum(speed, limits.max_speed)
    new_heading = heading
    if limits.max_turn is not None:
        moving = speed > REST_SPEED
        wanted = np.arctan2(vy, vx)
        max_turn = limits.max_turn * dt
        turned = wrap_angles(
            heading + np.minimum(np.maximum(wrap_angles(wanted - heading), -max_turn), max_turn)
        )
        new_heading = np.where(moving, turned, heading)
        aligned = np.where(moving, speed * np.maximum(np.cos(wrap_angles(wanted - turned)), 0.0), 0.0)
        vx, vy = aligned * np.cos(new_heading), aligned * np.sin(new_heading)
    if limits.max_accel is not None:
        cx, cy = vx - previous[:, 0], vy - previous[:, 1]
        size = np.hypot(cx, cy)
        allowed = limits.max_accel * dt
        over = size > allowed
        factor = np.where(over, allowed / np.where(over, size, 1.0), 1.0)
        vx = np.where(over, previous[:, 0] + cx * factor, vx)
        vy = np.where(over, previous[:, 1] + cy * factor, vy)
    speed = np.hypot(vx, vy)
    new_heading = np.where(speed > REST_SPEED, np.arctan2(vy, vx), new_heading)
    velocity = np.empty((len(vx), 2))
    velocity[:, 0], velocity[:, 1] = vx, vy
    return velocity, new_heading, speed
