"""The `panels` obstacle model of the `potential-flow` planner, the default (docs/algorithms.md §6.3, §6.9).

The free space (the box shrunk by the inflation minus the union of the inflated static obstacles, concave
corners rounded by ``corner_radius``; obstacles fused with a wall become part of the outer boundary) is
bounded by constant-strength source panels (:class:`apfcli.flow.panels.PanelModel`, exact flux collocation)
with one point vortex inside each free body, a sink at the target and a compensating source at the robot's
position at the start of each leg.  The coupled system is LU-factored once at construction; a leg costs one
back-substitution (``set_target``), a step one vectorized sum over the panels.  Panels are graded along
long straight edges (``panel_length`` at corners and arcs, up to ``_GRADE`` times that in the middle of
walls), and a large scene gets longer panels (``max_panels``), so that set-up stays short, at most
:data:`MAX_COARSENING` times longer: a scene that needs more raises :class:`SceneTooLarge`, and the planner
models what is near the robot instead (docs/algorithms.md §6.8).

Every inflated boundary, walls included, is a streamline and the field is harmonic, so it has no interior
minima: every streamline leaving the robot ends at the sink or at one of finitely many saddles.  The leg's
departure direction is therefore chosen by *shooting* (:meth:`PanelField.shoot`): a symmetric start no
longer rides the dividing streamline into a stagnation point, and a door facing away is found.  Shooting
breaks the symmetric stagnation that §6.9 used circulation for, without bending every streamline, so the
planner switches a body's vortex on only where stagnation actually occurs.

A moving disc (:mod:`apfcli.flow.moving`) is the exact flow round an ellipse moving at ``U`` through a
uniform stream ``V``, with ``V`` the panel field at its centre: ``d_V - M_D d_U`` (circle theorem of the
stream plus the paper's doublet, :func:`_moving_disturbance`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from apfcli.flow import elements as fe
from apfcli.flow.bodies import Bodies
from apfcli.flow.moving import MovingEllipses

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.flow.panels import PanelModel
    from apfcli.planners.potential_flow import PotentialFlowParams, PotentialFlowPlanner

# Panels along long straight edges grow up to this many times `panel_length` (graded_ring).
_GRADE = 8.0
# Panels are never lengthened beyond this many times their small-scene length to fit max_panels.
MAX_COARSENING = 2.0


class SceneTooLarge(Exception):
    """The whole scene needs more than ``max_panels`` panels even at :data:`MAX_COARSENING` times their
    small-scene length: the planner models what is near the robot instead (:func:`working_radius`)."""

    def __init__(self, count: int, max_panels: int):
        super().__init__(f"{count} panels at {MAX_COARSENING:g} times their length, more than {max_panels}")
        self.count, self.max_panels = count, max_panels


def working_radius(scenario) -> float:
    """The radius (m) within which `panels` models the obstacles of a scene too large for ``max_panels``
    (docs/algorithms.md §6.8): 3 m, or 3 s at max_speed if that is more."""
    return max(3.0, 3.0 * scenario.robot.max_speed)


def _moving_disturbance(
    zp: np.ndarray, moving: MovingEllipses, stream: np.ndarray, params: PotentialFlowParams, depth: float
) -> np.ndarray:
    """``Σ_j (d_{V_j} - M_D d_{U_j})``: each moving ellipse in the local stream ``V_j`` (velocity vectors, the
    static field at its centre), translating at ``U_j`` (module docstring), at points (N, 1).

    ``d_X = -(r^2 X - m conj X)/(ζ^2 J)`` (minus :func:`~apfcli.flow.elements.ellipse_doublet_velocity` of
    X) is the disturbance of the fixed ellipse in a uniform stream X (circle theorem in the ζ-plane) and
    ``-d_U`` the exact translating-ellipse doublet of §2.6 eq 7; their sum is the exact flow round an
    ellipse moving through a uniform stream.  Points inside the elongated ellipse see the inflated disc (a
    circle of radius B); points inside that are left out.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta_m = fe.zhukovsky_inverse(zp - moving.centre, moving.m)
        in_ellipse = np.abs(zeta_m) < moving.r
        r_eff = np.where(in_ellipse, moving.b, moving.r)
        m_eff = np.where(in_ellipse, 0.0, moving.m)
        zeta, usable = fe.exterior_zeta(zp, moving.centre, r_eff, m_eff, depth)
        still = -fe.ellipse_doublet_velocity(zeta, r_eff, m_eff, stream)
        doublet = fe.ellipse_doublet_velocity(zeta, r_eff, m_eff, moving.velocity)
        if params.chasing_domain:
            doublet = doublet * fe.chasing_correction(
                zp, moving.centre, np.angle(moving.velocity), math.radians(params.chasing_taper)
            )
        doublet = np.where(moving.velocity != 0, doublet, 0.0)
        disturbance = np.where(usable, still + doublet, 0.0)
    return np.sum(disturbance, axis=1)


class PanelField:
    """The `panels` model of §6.3/§6.9 built once for the scenario; legs set the sink and the source."""

    def __init__(self, planner: PotentialFlowPlanner):
        from shapely.geometry import Point
        from shapely.geometry import Polygon as ShapelyPolygon

        from apfcli.flow.panels import Boundary, PanelModel, free_space, graded_ring, round_concave_corners

        self.planner = planner
        params = planner.params
        world, inflation = planner.world, planner.inflation
        static = world.static
        polygons = [ShapelyPolygon(p) for p in static.polygons]
        circles = [
            (float(c[0]), float(c[1]), float(r))
            for c, r in zip(static.circle_centers, static.circle_radii, strict=True)
        ]
        bounds = tuple(float(b) for b in world.bounds)
        start = complex(*planner.start)
        h = params.panel_length if params.panel_length is not None else max(0.1, inflation / 3.0)
        small = h
        for _attempt in range(6):
            space = free_space(bounds, polygons, inflation, circles, panel_length=h)
            keep = [start] + [complex(*t) for t in planner.targets]
            keep = [p for p in keep if space.covers(Point(p.real, p.imag))]
            radius = 4.0 * h if params.corner_radius is None else params.corner_radius
            rounded, self.corner_radius = round_concave_corners(space, radius, keep, panel_length=h)
            component = self._component(rounded, start)
            rings = [np.asarray(component.exterior.coords)] + [
                np.asarray(i.coords) for i in component.interiors
            ]
            graded = [graded_ring(ring, h, _GRADE * h) for ring in rings]
            count = sum(len(g) for g in graded)
            if count <= params.max_panels:
                break
            if h >= MAX_COARSENING * small * (1 - 1e-9):
                raise SceneTooLarge(count, params.max_panels)
            # coarser panels for a large scene, never past the bound (a larger one is modelled near the
            # robot only: automatic_working_radius)
            h = min(h * math.sqrt(count / params.max_panels) * 1.05, MAX_COARSENING * small)
        self.panel_length = h
        self.space = component
        boundaries = [Boundary(graded[0], outer=True)] + [Boundary(g) for g in graded[1:]]
        self.model: PanelModel = PanelModel(boundaries, panel_length=_GRADE * h * 1.0001)
        # which obstacles each free body (hole) stands for
        shapes = {int(static.polygon_sources[k]): polygon for k, polygon in enumerate(polygons)}
        for k, (x, y, radius) in enumerate(circles):
            shapes[int(static.circle_sources[k])] = Point(x, y).buffer(radius)
        from shapely import STRtree

        keys = list(shapes)
        tree = STRtree([shapes[k] for k in keys])
        members = []
        for ring in self.model.body_rings:
            hole = ShapelyPolygon(ring).buffer(1e-6)
            members.append(sorted(keys[i] for i in tree.query(hole, predicate="intersects")))
        self.bodies = Bodies(
            self.model.vortex_points.copy(), list(self.model.body_rings), members, planner.column_of
        )
        self.sinks = [self.fluid_point(complex(*t)) for t in planner.targets]
        self._leg_key: tuple[complex, complex | None] | None = None

    @staticmethod
    def _component(space, start: complex):
        from shapely.geometry import Point

        parts = [p for p in getattr(space, "geoms", [space]) if not p.is_empty and p.area > 0]
        point = Point(start.real, start.imag)
        return min(parts, key=lambda p: p.distance(point))

    def fluid_point(self, z: complex) -> complex:
        """``z`` if it lies in the model's fluid, else the nearest fluid point a panel length inside (a
        target or a start closer to an obstacle than the inflation). A point on (or a hair from) a panel
        counts as outside: a point source there would be singular."""
        from shapely.geometry import Point
        from shapely.ops import nearest_points

        clear = self.space.boundary.distance(Point(z.real, z.imag)) > 1e-3 * self.panel_length
        if clear and self.model.contains(np.array([z]))[0]:
            return z

        # Strictly inside: a panel length in, or less where the fluid is thinner than that (a small pocket).
        for depth in (1.0, 0.1, 0.01):
            inner = self.space.buffer(-depth * self.panel_length)
            if not inner.is_empty:
                _, nearest = nearest_points(Point(z.real, z.imag), inner)
                return complex(nearest.x, nearest.y)
        centre = self.space.representative_point()
        return complex(centre.x, centre.y)

    def set_leg(self, sink: complex, source: complex | None) -> None:
        """The sink and compensating source of a leg: one back-substitution, only when they change."""
        key = (sink, source)
        if key != self._leg_key:
            self.model.set_target(sink, self.planner.params.q_e, source)
            self._leg_key = key

    def conjugate_velocity(
        self, z: np.ndarray, gammas: np.ndarray, moving: MovingEllipses, include_source: bool = True
    ) -> np.ndarray:
        """Panel field plus the moving ellipses' disturbances (:func:`_moving_disturbance`)."""
        flat = z.reshape(-1)
        if len(moving) and flat.size <= 4:
            # the disturbance of a disc decays like its size squared over the distance squared: at the robot
            # (one point) only discs within 8 semi-major axes (+2 m) are worth a panel evaluation at their
            # centre; field plots (many points) take them all
            semi_major = moving.r + np.abs(moving.m) / moving.r
            reach = np.min(np.abs(flat[:, None] - moving.centre[None, :]), axis=0)
            near = reach < 8.0 * semi_major + 2.0
            if not near.all():
                moving = MovingEllipses(
                    *(a[near] for a in (moving.centre, moving.velocity, moving.r, moving.m, moving.b))
                )
        count = len(moving)
        points = np.concatenate([flat, moving.centre]) if count else flat
        base = self.model.conjugate_velocity(points, gammas, include_source)
        c = base[: flat.size]
        if count:
            stream = np.conj(base[flat.size :])  # velocity vectors of the static flow at the discs' centres
            stream = np.where(np.isfinite(stream), stream, 0.0)
            c = c + _moving_disturbance(
                flat[:, None], moving, stream, self.planner.params, 0.5 * self.planner.inflation
            )
        return c.reshape(z.shape)

    def shoot_horizon(self, source: complex) -> float | None:
        """How far from ``source`` a shot streamline counts as through (None: only at the sink)."""
        return None

    def shoot(self, source: complex, sink: complex, gammas: np.ndarray, tolerance: float) -> complex | None:
        """§6.9 "shooting": the departure direction from the compensating source whose streamline reaches
        the sink soonest, or None when none does.

        Every streamline leaving the source ends at the sink or at a saddle, so the direction chosen at the
        source picks the streamline.  ``shooting_directions`` streamlines of the static field (moving discs
        are transient) are integrated at once (midpoint rule, steps of half the inflated clearance between
        0.1 and 1 m for the usual robot, so the cost is a few dozen vectorized evaluations); a streamline
        fails when it turns back on itself (a saddle, where the robot would oscillate), crosses a boundary or
        grows longer than the best so far.  Among the successes, those whose two neighbours also succeed are
        preferred, so that the robot is not sent along a streamline next to a dividing one.
        """
        return self.shoot_many([(source, sink, gammas, tolerance)])[0]

    def shoot_many(self, requests: list[tuple]) -> list[complex | None]:
        """:meth:`shoot` for several legs ``(source, sink, gammas, tolerance)`` of this model at once (robots
        of a batch): their streamlines are stepped in lockstep, each leg getting the departure it gets alone
        (:mod:`apfcli.planners.potential_flow.shooting`).  The model is left set to the last leg."""
        from apfcli.planners.potential_flow.shooting import shoot_many

        return shoot_many(self, requests)


def _boundary_panels(scenario, params: PotentialFlowParams) -> int:
    """Every inflated boundary of the whole scene (circles, polygons, the box) cut at the small-scene panel
    length, as if nothing merged and nothing were graded: the panel count before any coarsening."""
    inflation = scenario.robot.radius + params.safety_margin
    h = params.panel_length if params.panel_length is not None else max(0.1, inflation / 3.0)
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    perimeter = 2.0 * (xmax - xmin + ymax - ymin)
    perimeter += sum(2.0 * math.pi * (c.radius + inflation) for _, c in scenario.static_circles())
    for _, points in scenario.static_polygons():
        ring = np.asarray(points, dtype=float)
        perimeter += float(np.hypot(*(np.roll(ring, -1, axis=0) - ring).T).sum()) + 2.0 * math.pi * inflation
    return math.ceil(perimeter / h)


def panel_count_bound(scenario, params: PotentialFlowParams) -> int:
    """An upper estimate of the `panels` model's panel count for the whole scene, before any geometry
    (:func:`_boundary_panels`), capped at ``max_panels``."""
    return min(params.max_panels, _boundary_panels(scenario, params))


def machine_memory_bytes() -> int | None:
    """The machine's physical memory (bytes), None where the system does not say."""
    import os

    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):  # pragma: no cover - not POSIX
        return None


def panel_memory_problem(scenario, params: PotentialFlowParams) -> str | None:
    """Why the whole-scene `panels` model would not fit in this machine's memory, or None: its system is
    one dense (P+1) x (P+1) matrix of doubles, factorized in place (:class:`apfcli.flow.panels.PanelModel`),
    so it needs about 8 P² bytes, and may take half the machine's memory (the rest is the process's and
    the machine's); the message names the estimate and the settings that fit."""
    memory = machine_memory_bytes()
    if memory is None or params.sensing_range is not None or params.obstacle_model != "panels":
        return None
    panels = panel_count_bound(scenario, params)
    need = 8.0 * (panels + 1) ** 2
    budget = 0.5 * memory
    if need <= budget:
        return None
    fits = int(math.sqrt(budget / 8.0)) - 1
    return (
        f"the panel model may need about {panels} panels, a {need / 1e9:.3g} GB linear system, more than "
        f"half of this machine's {memory / 1e9:.3g} GB of memory; set max_panels to at most {fits}, or "
        "sensing_range (e.g. 5) to model only the obstacles near the robot (docs/algorithms.md §6.8)"
    )
