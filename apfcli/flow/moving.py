"""The moving discs of a `potential-flow` step as Zhukovsky ellipses (ALGORITHMS §2.2, §2.6, §6.3).

Each disc becomes an ellipse with ``B = r_j + inflation`` and ``A = B + |u_j| T_h`` along its velocity,
rebuilt every step from the present state only; a point inside the look-ahead ellipse but outside the
inflated disc sees the disc as a circle of radius ``B``.  Both obstacle models take them:
:class:`apfcli.flow.ellipse_model.EllipseModel` as more bodies of its weighted superposition,
:class:`apfcli.flow.panel_field.PanelField` as disturbances of the panel field.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from apfcli.flow import elements as fe


@dataclass
class MovingEllipses:
    """Zhukovsky ellipses of the moving discs at one instant (§2.6), with the circle fallback radius."""

    centre: np.ndarray  # (M,) complex
    velocity: np.ndarray  # (M,) complex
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
