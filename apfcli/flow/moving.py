"""The moving discs of a `potential-flow` step as Zhukovsky ellipses (docs/algorithms.md §2.2, §2.6, §6.3).

Each disc becomes an ellipse with ``B = r_j + inflation`` and ``A = B + |u_j| T_h`` along its velocity,
rebuilt every step from the present state only.  Under the `apf` variant a point inside the look-ahead
ellipse but outside the inflated disc sees the disc as a circle of radius ``B``; the `paper` variant
evaluates the ellipse's own flow there.  Both obstacle models take them:
:class:`apfcli.planners.potential_flow.ellipse_model.EllipseModel` as more bodies of its weighted superposition,
:class:`apfcli.planners.potential_flow.panel_field.PanelField` as disturbances of the panel field.

The paper's ``du/dt`` term of the moving ellipse (§2.6 eq 8, ambiguity #9) is :func:`effective_velocity`:
the doublet is that of the ellipse translating at the effective speed ``ũ = max(0, u + τ_a du/dt)`` along
its present direction, the shape stays that of the present speed.  :class:`SpeedHistory` estimates
``du/dt`` from the speeds seen at the previous planner call (a planner sees the present state only).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from apfcli.flow import elements as fe


@dataclass
class MovingEllipses:
    """Zhukovsky ellipses of the moving discs at one instant (§2.6), with the circle fallback radius."""

    centre: np.ndarray  # (M,) complex
    velocity: np.ndarray  # (M,) complex: the doublet's velocity (the disc's, or the effective one)
    r: np.ndarray  # (M,) ζ-plane radius of the ellipse
    m: np.ndarray  # (M,) complex
    b: np.ndarray  # (M,) inflated radius B (the circle inside the ellipse)

    def __len__(self) -> int:
        return int(self.centre.shape[0])


_NO_MOVING = MovingEllipses(
    *(np.zeros(0, dtype=np.complex128),) * 2, np.zeros(0), np.zeros(0, dtype=np.complex128), np.zeros(0)
)


def moving_ellipses(
    positions: np.ndarray, velocities: np.ndarray, radii: np.ndarray, inflation: float, horizon: float
) -> MovingEllipses:
    """§2.6 / §6.3: ``B = r_j + inflation``, ``A = B + |u_j| T_h`` along the velocity, centred on the disc."""
    if not len(radii):
        return _NO_MOVING
    centre = positions[:, 0] + 1j * positions[:, 1]
    velocity = velocities[:, 0] + 1j * velocities[:, 1]
    r, m = fe.moving_disc_ellipse(radii, inflation, velocity, horizon)
    return MovingEllipses(centre, velocity, np.atleast_1d(r), np.atleast_1d(m), radii + inflation)


def effective_velocity(velocity: np.ndarray, speed_rate: np.ndarray, accel_time: float) -> np.ndarray:
    """``ũ e^{iα}`` with ``ũ = max(0, u + τ_a du/dt)`` (§2.6 eq 8, ambiguity #9), complex (M,).

    ``u e^{iα}`` is the disc's velocity, ``du/dt`` the rate of change of its speed.  To first order in
    ``τ_a``, ``u + τ_a du/dt`` is the speed the disc will have ``τ_a`` from now, so the doublet becomes the
    exact flow of the ellipse moving at that velocity: the robot reacts to a disc that speeds up before
    it has.  A disc at rest has no direction, so it stays at rest.
    """
    speed = np.abs(velocity)
    effective = np.maximum(speed + accel_time * speed_rate, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(speed > 0, velocity * (effective / np.where(speed > 0, speed, 1.0)), 0.0)


def with_velocity(moving: MovingEllipses, velocity: np.ndarray) -> MovingEllipses:
    """The same ellipses (shape, position) with their doublets moving at ``velocity``."""
    return replace(moving, velocity=np.asarray(velocity, dtype=np.complex128))


class SpeedHistory:
    """``du/dt`` of the moving discs' speeds from the previous planner call (the planner's memory).

    The first call, a call at the same or an earlier time (a new run, a plot), gives 0.
    """

    def __init__(self) -> None:
        self._time: float | None = None
        self._speeds: np.ndarray | None = None

    def rate(self, t: float, velocities: np.ndarray) -> np.ndarray:
        """``(|u(t)| - |u(t_prev)|)/(t - t_prev)`` per disc, and remember ``(t, |u(t)|)``."""
        speeds = np.hypot(velocities[:, 0], velocities[:, 1]) if len(velocities) else np.zeros(0)
        rate = np.zeros_like(speeds)
        known = self._time is not None and self._speeds is not None and self._speeds.shape == speeds.shape
        if known and t > self._time:
            rate = (speeds - self._speeds) / (t - self._time)
        self._time, self._speeds = t, speeds
        return rate
