"""`potential-flow` with ``sensing_range``: the flow round what is near (docs/algorithms.md §6.8).

With a range the planner models only the static obstacles within it of the robot centre (and the walls
within it): :class:`LocalFlow` keeps one inner planner per *seen set* (the sorted file indices of the seen
obstacles, plus the seen walls), builds a new one when that set changes, and keeps the last
:data:`CACHE_SIZE` in an LRU, so that a robot on the edge of an obstacle's range, which sees it appear and
vanish, factorizes each panel system once. An inner planner is the ordinary planner on the scenario cut
down to the seen obstacles, started where the robot is; moving discs beyond the range are taken out of
each step's observation.

With `panels` the inner model is :class:`LocalPanelField`: the seen bodies as holes in *unbounded* fluid
(no outer box: the panels of a 100 m box alone would cost more than the bodies), each seen wall a slab
outside the workspace whose inflated face is the wall's (a stretch of about four ranges centred on the
robot, snapped to a grid of one range so that it belongs to the seen set), and the sink at the target
however far. Panels keep the length they would have in a small scene (``panel_length``, default
max(0.1, inflation/3)); to fit ``max_panels`` they are lengthened at most :data:`MAX_COARSENING` times,
never more (a longer panel merges neighbouring bodies and leaks): a seen set that still needs more panels
gets them, and costs more to factorize. The robot inside a pocket of a seen body has that pocket as its
outer boundary.

Costs are recorded in :attr:`LocalFlow.rebuilds` (``benchmarks/large_worlds.py`` prints them).
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import replace

import numpy as np

from apfcli.planners.base import Command, Observation, robot_scenario
from apfcli.planners.potential_flow import PotentialFlowPlanner
from apfcli.planners.potential_flow.panel_field import _GRADE, MAX_COARSENING, PanelField

# Inner planners (one factorized panel system each) kept for seen sets met before.
CACHE_SIZE = 4
# Thickness (m) of a seen wall's slab outside the workspace.
_SLAB = 1.0


class LocalPanelField(PanelField):
    """The `panels` model of the seen bodies in unbounded fluid (module docstring)."""

    def __init__(self, planner: PotentialFlowPlanner):  # noqa: D107 - the parent's set-up, reshaped
        from shapely import STRtree, box
        from shapely.geometry import Point
        from shapely.geometry import Polygon as ShapelyPolygon

        from apfcli.flow.bodies import Bodies
        from apfcli.flow.panels import Boundary, PanelModel, free_space, graded_ring, round_concave_corners

        self.planner = planner
        params = planner.params
        world, inflation = planner.world, planner.inflation
        static = world.static
        polygons = [ShapelyPolygon(p) for p in static.polygons]
        slabs = [ShapelyPolygon(s) for s in planner.wall_slabs]
        circles = [
            (float(c[0]), float(c[1]), float(r))
            for c, r in zip(static.circle_centers, static.circle_radii, strict=True)
        ]
        start = complex(*planner.start)
        small = params.panel_length if params.panel_length is not None else max(0.1, inflation / 3.0)
        h = small
        # A window round everything seen, clear of it by more than the inflation: its box is only the frame
        # the free-space tools need, and is dropped (the fluid is unbounded).
        pieces = [g.bounds for g in polygons + slabs] + [(x - r, y - r, x + r, y + r) for x, y, r in circles]
        pieces.append((start.real, start.imag, start.real, start.imag))
        low = np.min([p[:2] for p in pieces], axis=0) - inflation - 2.0
        high = np.max([p[2:] for p in pieces], axis=0) + inflation + 2.0
        window = (float(low[0]), float(low[1]), float(high[0]), float(high[1]))
        frame = box(*window).buffer(-inflation)
        while True:
            space = free_space(window, polygons + slabs, inflation, circles, panel_length=h)
            keep = [
                p
                for p in [start] + [complex(*t) for t in planner.targets]
                if space.covers(Point(p.real, p.imag))
            ]
            radius = 4.0 * h if params.corner_radius is None else params.corner_radius
            rounded, self.corner_radius = round_concave_corners(space, radius, keep, panel_length=h)
            component = self._component(rounded, start)
            # The frame's ring is no boundary; a pocket the robot is in is (its outer boundary).
            pocket = component.exterior.distance(frame.exterior) > 1.0
            rings = ([np.asarray(component.exterior.coords)] if pocket else []) + [
                np.asarray(i.coords) for i in component.interiors
            ]
            graded = [graded_ring(ring, h, _GRADE * h) for ring in rings]
            count = sum(len(g) for g in graded)
            if count <= params.max_panels or h >= MAX_COARSENING * small * (1 - 1e-9):
                break
            h = min(h * math.sqrt(count / params.max_panels) * 1.05, MAX_COARSENING * small)
        self.panel_length = h
        self.space = component
        self.pocket = pocket
        boundaries = [Boundary(g, outer=pocket and k == 0) for k, g in enumerate(graded)]
        self.model = PanelModel(boundaries, panel_length=_GRADE * h * 1.0001) if boundaries else _OpenFluid()
        shapes = {int(static.polygon_sources[k]): polygon for k, polygon in enumerate(polygons)}
        for k, (x, y, r) in enumerate(circles):
            shapes[int(static.circle_sources[k])] = Point(x, y).buffer(r)
        keys = list(shapes)
        tree = STRtree([shapes[k] for k in keys]) if keys else None
        members = []
        for ring in self.model.body_rings:
            hole = ShapelyPolygon(ring).buffer(1e-6)
            found = tree.query(hole, predicate="intersects") if tree is not None else []
            members.append(sorted(keys[i] for i in found))  # a slab alone: no member
        self.bodies = Bodies(
            self.model.vortex_points.copy(), list(self.model.body_rings), members, planner.column_of
        )
        self.sinks = [self.fluid_point(complex(*t)) for t in planner.targets]
        self._leg_key = None

    def shoot_horizon(self, source: complex) -> float | None:
        """Past the farthest panel (plus a metre) from ``source`` the open fluid holds only the sink: a shot
        streamline that gets there is through (in a pocket, only the sink counts)."""
        if self.pocket:
            return None
        if not self.model.n_panels:
            return 0.0
        return float(np.abs(self.model.z1 - source).max()) + 1.0


class _OpenFluid:
    """The model when nothing is seen: the sink and the compensating source in open fluid, no panels (the
    part of :class:`apfcli.flow.panels.PanelModel`'s interface the planner uses)."""

    n_panels = 0
    n_bodies = 0
    has_outer = False

    def __init__(self) -> None:
        self.body_rings: list[np.ndarray] = []
        self.vortex_points = np.empty(0, dtype=complex)
        self.setup_seconds: dict[str, float] = {}
        self.target: complex | None = None

    def set_target(self, z_e: complex, q_e: float = 1.0, z_source: complex | None = None) -> None:
        self.target, self.sink_strength = complex(z_e), float(q_e)
        self.source_point = None if z_source is None else complex(z_source)

    def conjugate_velocity(self, z, gammas=None, include_source: bool = True) -> np.ndarray:
        """``c = -q/(z - z_e) (+ q/(z - z_s))``, as the panel model's point terms."""
        z = np.asarray(z, dtype=np.complex128)
        with np.errstate(divide="ignore", invalid="ignore"):
            c = -self.sink_strength / (z - self.target)
            if include_source and self.source_point is not None:
                c = c + self.sink_strength / (z - self.source_point)
        return c

    def contains(self, z) -> np.ndarray:
        return np.ones(np.shape(z), dtype=bool)


def wall_slabs(bounds: np.ndarray, position: np.ndarray, reach: float) -> tuple[tuple[int, int], ...]:
    """The walls within ``reach`` of ``position``: (wall 0..3 as xmin, xmax, ymin, ymax; the stretch's grid
    index along it), the part of the seen set that the walls make."""
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    x, y = float(position[0]), float(position[1])
    gaps = (x - xmin, xmax - x, y - ymin, ymax - y)
    along = (y, y, x, x)
    return tuple((wall, round(along[wall] / reach)) for wall in range(4) if gaps[wall] <= reach)


def slab_polygons(bounds: np.ndarray, walls: tuple[tuple[int, int], ...], reach: float) -> list[np.ndarray]:
    """A slab ``_SLAB`` thick outside each seen wall, along 2 ranges either side of its stretch's centre
    (the robot stays at least 1.5 ranges from its ends while the stretch holds)."""
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    out = []
    for wall, index in walls:
        lo, hi = (index - 2) * reach, (index + 2) * reach
        if wall == 0:
            x0, x1, y0, y1 = xmin - _SLAB, xmin, lo, hi
        elif wall == 1:
            x0, x1, y0, y1 = xmax, xmax + _SLAB, lo, hi
        elif wall == 2:
            x0, x1, y0, y1 = lo, hi, ymin - _SLAB, ymin
        else:
            x0, x1, y0, y1 = lo, hi, ymax, ymax + _SLAB
        out.append(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
    return out


class LocalFlow:
    """The planner's commands through inner planners of the seen sets (module docstring)."""

    def __init__(self, planner: PotentialFlowPlanner, reach: float | None = None):
        # reach: sensing_range, or the working radius of a scene too large to model whole (moving discs
        # are then all seen)
        self.planner = planner
        self.reach = float(planner.params.sensing_range if reach is None else reach)
        self.cache: OrderedDict[tuple, PotentialFlowPlanner] = OrderedDict()
        self.active: tuple | None = None
        self.built = False  # whether the last ``inner`` call built its planner
        # per rebuild: seconds of the inner planner's construction (wall clock, then process CPU), of which
        # the panel model's set-up (wall clock), and its panel count
        self.rebuilds: list[tuple[float, float, float, int]] = []
        self.switches = 0

    def seen_set(self, position: np.ndarray) -> tuple:
        planner = self.planner
        walls = wall_slabs(planner.world.bounds, position, self.reach) if self._panels else ()
        return planner.seen_obstacles(position, self.reach), walls

    @property
    def _panels(self) -> bool:
        return self.planner.params.obstacle_model == "panels" and self.planner.params.variant == "apf"

    def inner(self, position: np.ndarray, heading: float) -> PotentialFlowPlanner:
        """The inner planner of what is seen from ``position`` (built, or from the cache)."""
        key = self.seen_set(position)
        inner = self.cache.get(key)
        self.built = inner is None
        if inner is not None:
            self.cache.move_to_end(key)
        else:
            inner = self._build(key, position, heading)
            self.cache[key] = inner
            if len(self.cache) > CACHE_SIZE:
                self.cache.popitem(last=False)
        if key != self.active:
            self.switches += 1
        self.active = key
        return inner

    def _build(self, key: tuple, position: np.ndarray, heading: float) -> PotentialFlowPlanner:
        from apfcli.engine.world import World

        obstacles, walls = key
        planner = self.planner
        seen = robot_scenario(planner.seen_scenario(obstacles), np.asarray(position, dtype=float), heading)
        local = {original: k for k, original in enumerate(obstacles)}
        params = planner.params.model_copy(
            update={
                "sensing_range": None,
                "circulations": {local[i]: g for i, g in planner.params.circulations.items() if i in local},
                "vortex_lengths": {
                    local[i]: v for i, v in planner.params.vortex_lengths.items() if i in local
                },
            }
        )
        began, cpu = time.perf_counter(), time.process_time()
        inner = _SeenPotentialFlow(
            World(seen), seen, params, slab_polygons(planner.world.bounds, walls, self.reach)
        )
        elapsed, cpu = time.perf_counter() - began, time.process_time() - cpu
        panels = inner.panels
        setup = sum(panels.model.setup_seconds.values()) if panels is not None else 0.0
        self.rebuilds.append((elapsed, cpu, setup, panels.model.n_panels if panels is not None else 0))
        return inner

    def command(self, obs: Observation) -> Command:
        planner = self.planner
        position = np.asarray(obs.position, dtype=float)
        before = self.active
        inner = self.inner(position, float(obs.heading))
        if self.active != before and inner.leg is not None and inner.leg.index == obs.target_index:
            previous = self.cache.get(before) if before is not None else None
            # a model met before: a new source here and a new shot (a new one has just launched from here)
            fresh = inner.leg if self.built else inner._new_leg(obs.target_index, position)
            if previous is not None and previous.leg is not None and previous.leg.index == obs.target_index:
                # the stagnation detectors follow the robot from model to model
                old = previous.leg
                fresh.history, fresh.slow_steps = old.history, old.slow_steps
                fresh.relaunches, fresh.escape_steps = old.relaunches, old.escape_steps
            inner.leg = fresh
        seen = planner.seen_moving(position, obs.moving_positions)
        if not seen.all():
            obs = replace(
                obs,
                moving_positions=obs.moving_positions[seen],
                moving_velocities=obs.moving_velocities[seen],
            )
        radii = planner.world.moving.radii[seen]
        if len(inner._radii) != len(radii) or not np.array_equal(inner._radii, radii):
            inner._radii = radii
            inner._guard = replace(inner._guard, moving_radii=radii)
        return inner.command(obs)

    def field(self, points: np.ndarray, t: float, target_index: int) -> np.ndarray:
        """The field as the robot sees it from its start (for plots)."""
        return self.inner(self.planner.start, 0.0).field(points, t, target_index)

    def flow_velocity(self, points: np.ndarray, t: float, target_index: int) -> np.ndarray:
        return self.inner(self.planner.start, 0.0).flow_velocity(points, t, target_index)

    def model_outlines(self) -> list[np.ndarray]:
        return self.inner(self.planner.start, 0.0).model_outlines()


class _SeenPotentialFlow(PotentialFlowPlanner):
    """The ordinary planner on a seen set, with :class:`LocalPanelField` for `panels`."""

    panel_field_class = LocalPanelField

    def __init__(self, world, scenario, params, slabs: list[np.ndarray]):
        self.wall_slabs = slabs
        super().__init__(world, scenario, params)

    def model_outlines(self) -> list[np.ndarray]:
        outlines = [np.asarray(ring, dtype=float) for ring in self.bodies.rings]
        if self.panels is not None and self.panels.pocket:
            outlines.insert(0, np.asarray(self.panels.space.exterior.coords, dtype=float))
        return outlines
