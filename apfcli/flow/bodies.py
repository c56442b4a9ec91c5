"""The static bodies of the `potential-flow` planner's obstacle models: the shapes that can carry a vortex.

Both models (:mod:`apfcli.planners.potential_flow.panel_field`, :mod:`apfcli.planners.potential_flow.ellipse_model`) describe their static bodies
this way, so the planner's vortex logic (strength, freer side, rear shadow) works on either.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Bodies:
    """Static bodies of an obstacle model: centre (vortex point), boundary ring, obstacle indices.

    ``column_of`` maps the bodies' obstacles to columns of the per-obstacle distances of
    :meth:`apfcli.planners.flow_guard.StaticQuery.pieces`, so a body's distance is that of its nearest
    member in the real geometry.
    """

    centres: np.ndarray  # (B,) complex
    rings: list[np.ndarray]  # (K, 2) each
    members: list[list[int]]  # obstacle indices in the file
    column_of: dict[int, int]  # obstacle index -> per-obstacle distance column
    axes: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # ellipses: semi-axes and orientation
    table: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        columns = [[self.column_of[i] for i in m if i in self.column_of] for m in self.members]
        width = max((len(c) for c in columns), default=0)
        pad = len(self.column_of)  # an extra +inf column
        self.table = np.full((len(columns), max(width, 1)), pad, dtype=int)
        for b, c in enumerate(columns):
            self.table[b, : len(c)] = c

    def __len__(self) -> int:
        return len(self.rings)

    def distance(self, per_obstacle: np.ndarray) -> np.ndarray:
        """Distance (B,) of each body's nearest member obstacle, from per-obstacle distances."""
        if not len(self):
            return np.empty(0)
        return np.append(per_obstacle, np.inf)[self.table].min(axis=1)

    def half_width(self, index: int, direction: complex) -> float:
        """Half the extent of body ``index`` across the unit ``direction``."""
        ring = self.rings[index]
        w = (ring[:, 0] + 1j * ring[:, 1]) * np.conj(direction)
        return 0.5 * float(np.ptp(w.imag))

    def half_widths(self, indices: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """:meth:`half_width` of several ellipse bodies, each across its own unit direction, by the support
        function ``sqrt((A n.u1)^2 + (B n.u2)^2)`` with ``n`` across the direction (needs ``axes``: only the
        `ellipses` model's rear-shadow rule asks)."""
        semi_major, semi_minor, orientation = (a[indices] for a in self.axes)
        across = 1j * directions * np.exp(-1j * orientation)  # the normal in the ellipse's own frame
        return np.hypot(semi_major * across.real, semi_minor * across.imag)

    def extents(self, index: int, origin: complex, direction: complex) -> tuple[float, float, float, float]:
        """Extent of the body in the frame (along, left) of ``direction`` at ``origin``."""
        ring = self.rings[index]
        w = ((ring[:, 0] + 1j * ring[:, 1]) - origin) * np.conj(direction)
        return float(w.real.min()), float(w.real.max()), float(w.imag.min()), float(w.imag.max())
