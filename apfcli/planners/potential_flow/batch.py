"""`potential-flow` for a batch of robots: :meth:`PotentialFlowPlanner.command` for every active robot at once.

The rules are the scalar planner's (:mod:`apfcli.planners.potential_flow`, docs/algorithms.md §2, §6.9); this
module changes where the work is done and where the state lives.

* **Shared once.** The `panels` model (free space, panels, the LU of the influence matrix, the bodies) is
  built once per *geometry*: the panel model depends on the start only through the corner rounding (the
  start must stay inside the opened free space) and the free-space component the start is in, so robots
  are grouped by that key (:meth:`PotentialFlowBatch._geometry_key`, usually one group) and each group
  shares one planner, the *template*. A leg's sink/source solution (one back-substitution) is kept per
  (sink, source), so switching robots never solves again.
* **Per-robot state in arrays**: the leg's sink, source, departure direction and radius, the slow-flow
  counter, the escape countdown, the stagnation window as a ring buffer per robot, and each robot's panel
  coefficients ``sigma_j e^{-i theta_j}`` (P,), their expansions in the tree (about 112 KB a robot with
  its coefficients at 1 800 panels) and point singularities, rebuilt only when its leg changes (every
  robot's first leg at set-up).
* **Vectorized step** for the robots whose leg has no vortex switched on (the common case): the panel
  field at every robot, and at the centres of the moving discs near it (robots grouped by which discs are
  near them, as the scalar planner selects them), by the panel tree with each robot's own coefficients and
  expansions (:mod:`apfcli.flow.panel_tree`, one compiled call on every core for all robots), the guard's
  constraint pieces, its cyclic projections masked over the robots for a fixed number of sweeps, the
  half-clearance cap, and the stagnation tests over the ring buffers.
* **New legs together**: the shooting (§6.9) of every robot that starts a leg in the same step (all of
  them at set-up) is one lockstep integration (:mod:`apfcli.planners.potential_flow.shooting`), each
  robot getting the departure it gets alone.
* **One by one, with the scalar code**: the moving discs' disturbance terms (about 40 small numpy calls a
  robot near a disc: numpy's complex product rounds differently when an operand is broadcast, as in the
  scalar call, than on whole arrays, so a vectorized form changed the last bit), a stagnation escape
  (its relaunch included), the robots with a vortex on (the winding counter, releases), the guard's fan search (a disc pushing the robot against a
  wall) and its turn-rate/acceleration check. Those robots are stepped by the template planner itself with
  the robot's own leg swapped in, so they are exactly the scalar planner.

``variant: paper`` has its own small batch (:class:`PaperBatch`: no state but the speed scale kappa, one
evaluation of eq 12 for every robot on the same target). ``variant: apf`` with ``obstacle_model:
ellipses`` (the rear-shadow rule and its escapes are per robot and branchy), a safety filter on top, and a
batch of one robot (so that `apf run` is the scalar planner itself) use the per-robot adapter.

**The same numbers as one robot alone, to the last bit** (tests/test_potential_flow_batch.py). Every
element-wise numpy operation gives the same bits for one element as for many, and so does the panel tree,
which evaluates each point by the same compiled loop; numpy's matrix products give the same bits for each
slice of a stacked product as for that matrix alone (the point singularities' ``(1 + discs, S) @ (S, 1)``
per robot, as the scalar planner computes them), whereas ``einsum`` or one product over all robots would
not, nor would an ``lu_solve`` with R right-hand sides; so the legs are solved one by one (at leg changes
only) and the products are stacked. Python's ``math.hypot`` and ``math.expm1`` differ from numpy's in the last bit
for some inputs, so the values the scalar planner takes from ``math`` (the braking speed, the guard's
speed, the stagnation window's travel) are computed with ``math`` element by element; numpy's ``hypot``
equals Python's complex ``abs``.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import TYPE_CHECKING

import numpy as np

from apfcli.engine.geometry import EPS, point_segment_distance
from apfcli.engine.world import WALL_NORMALS
from apfcli.flow import elements as fe
from apfcli.flow.moving import MovingEllipses, SpeedHistory
from apfcli.planners.base import (
    BatchCommand,
    BatchObservation,
    BatchPlanner,
    PerRobotPlanners,
    robot_scenario,
)
from apfcli.planners.flow_guard import _fan_search
from apfcli.planners.potential_flow.panel_field import _GRADE, SceneTooLarge, _moving_disturbance

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.engine.world import World
    from apfcli.planners.potential_flow import Leg, PotentialFlowParams, PotentialFlowPlanner
    from apfcli.scenario import Scenario


def batch_planner(
    cls: type[PotentialFlowPlanner],
    world: World,
    scenario: Scenario,
    params: PotentialFlowParams,
    starts: np.ndarray,
    headings: np.ndarray,
) -> BatchPlanner:
    """The vectorized batch where it applies (module docstring), else the per-robot adapter."""
    from apfcli.planners.potential_flow import PotentialFlowPlanner

    supported = (
        len(starts) > 1
        and not params.safety_filter
        and getattr(params, "sensing_range", None) is None
        and cls.command is PotentialFlowPlanner.command
    )
    if supported and params.variant == "paper":
        return PaperBatch(cls, world, scenario, params, starts, headings)
    if supported and params.obstacle_model == "panels":
        try:
            return PotentialFlowBatch(cls, world, scenario, params, starts, headings)
        except SceneTooLarge:  # modelled near each robot (a panel model per seen set): robot by robot
            pass
    return PerRobotPlanners(cls, world, scenario, params, starts, headings)


class PaperBatch(BatchPlanner):
    """`variant: paper` for a batch: the paper's method has no per-robot state beyond the speed scale
    kappa (its leg, the sink at the target with the explicit vortices, is the same for every robot on the
    same target, and its ellipses do not depend on the start), so one evaluation of eq 12 at every robot on
    a target commands them all (:meth:`PotentialFlowPlanner._paper_command`)."""

    def __init__(self, cls, world, scenario, params, starts, headings):
        self.params = params
        self.escape_modes = cls.escape_modes
        self.reading_names = ()
        starts = np.asarray(starts, dtype=float)
        template = cls(world, robot_scenario(scenario, starts[0], float(headings[0])), params)
        self.template = template
        self.legs = {}
        self.kappa = np.ones(len(starts))
        for r, start in enumerate(starts):
            first = 0
            while (
                first < len(template.targets) - 1
                and np.hypot(*(start - template.targets[first])) <= template.tolerances[first]
            ):
                first += 1
            if params.speed_model == "flow":  # kappa from the robot's own start (PotentialFlowPlanner)
                template.start = start
                template.leg = self._leg(first)
                self.kappa[r] = template._flow_scale()
        self._speeds = SpeedHistory()

    def _leg(self, index: int):
        if index not in self.legs:
            self.legs[index] = self.template._new_leg(index, self.template.targets[index])
        return self.legs[index]

    def _field(self, z: np.ndarray, leg, moving: MovingEllipses) -> np.ndarray:
        """Eq 12 at every robot: in one call when there are at least two bodies (static and moving), else
        robot by robot. With one body the scalar call's (1, 1) arrays meet (1,) ones, and numpy's complex
        product then takes another loop than on a column of R robots, which rounds differently."""
        ellipses = self.template.ellipses
        if len(ellipses.centre) + len(moving) >= 2:
            return ellipses.conjugate_velocity(z, leg.sink, leg.strengths, leg.usable, moving)
        return np.array(
            [
                ellipses.conjugate_velocity(z[i : i + 1], leg.sink, leg.strengths, leg.usable, moving)[0]
                for i in range(len(z))
            ],
            dtype=complex,
        ).reshape(len(z))

    def command_many(self, obs: BatchObservation) -> BatchCommand:
        template, params = self.template, self.params
        count = len(obs)
        velocities = np.zeros((count, 2))
        rate = self._speeds.rate(obs.t, np.asarray(obs.moving_velocities, dtype=float).reshape(-1, 2))
        moving = template._moving(obs.moving_positions, obs.moving_velocities, rate)
        positions = np.asarray(obs.positions, dtype=float)
        for index in np.unique(obs.target_indices):
            rows = np.flatnonzero(obs.target_indices == index)
            leg = self._leg(int(index))
            z = positions[rows, 0] + 1j * positions[rows, 1]
            c = self._field(z, leg, moving)
            size = np.hypot(c.real, c.imag)
            ok = np.isfinite(size) & (size > fe.TINY)
            re, im = np.where(ok, c.real, 0.0), np.where(ok, -c.imag, 0.0)
            if params.speed_model == "flow":
                kappa = self.kappa[obs.robots[rows]]
                vx, vy = kappa * re, kappa * im
            else:
                gap = z - leg.target
                distance = np.hypot(gap.real, gap.imag).tolist()
                exponent = 1.0 + params.eps
                scale = np.fromiter(
                    (template.max_speed * -math.expm1(-params.k1 * d**exponent) for d in distance),
                    dtype=float,
                    count=len(rows),
                )
                safe = np.where(ok, size, 1.0)
                vx, vy = re / safe * scale, im / safe * scale
            velocities[rows, 0] = np.where(ok, vx, 0.0)
            velocities[rows, 1] = np.where(ok, vy, 0.0)
        return BatchCommand(velocities, ["attract"] * count)


# Legs whose tree expansions a template keeps for the robots it steps itself (_memoize_legs): about 110 KB
# each at 1 800 panels.
_KEPT_EXPANSIONS = 256


class _FixedRate:
    """Stands in for a template's SpeedHistory while robots are stepped one by one: every robot of a step
    gets the rate that step's first call computed (each robot alone calls it once per step)."""

    def __init__(self) -> None:
        self.value = np.zeros(0)

    def rate(self, t: float, velocities: np.ndarray) -> np.ndarray:
        return self.value


def _memoize_legs(panels, capacity: int) -> None:
    """Make ``panels.set_leg`` remember each (sink, source) solution (one back-substitution per leg, not one
    per switch between robots); the restored state is what ``set_target`` computed, so the same bits."""
    model = panels.model
    q_e = panels.planner.params.q_e
    memo: OrderedDict = OrderedDict()
    # the tree expansions of the legs of the robots the template steps (a vortex on, an escape): kept per
    # leg, or every switch between two such robots would compute them again (about 1 ms at 1 800 panels)
    expansions: OrderedDict = OrderedDict()

    def set_leg(sink: complex, source: complex | None) -> None:
        key = (sink, source)
        if key == panels._leg_key:
            return
        if panels._leg_key is not None and model._expansion_cache is not None:
            expansions[panels._leg_key] = model._expansion_cache
            expansions.move_to_end(panels._leg_key)
            if len(expansions) > _KEPT_EXPANSIONS:
                expansions.popitem(last=False)
        state = memo.get(key)
        if state is None:
            model.set_target(sink, q_e, source)
            state = (
                model.target,
                model.sink_strength,
                model.source_point,
                None,  # the right-hand side only serves checks (PanelModel.right_hand_side recomputes it)
                model._target_solution,
            )
            memo[key] = state
            if len(memo) > capacity:
                memo.popitem(last=False)
        else:
            memo.move_to_end(key)
            model.target, model.sink_strength, model.source_point = state[:3]
            model._target_rhs, model._target_solution = state[3:]
            model.forget_coefficients()
        model._expansion_cache = expansions.get(key)  # the same solution, so the same expansions
        panels._leg_key = key

    panels.set_leg = set_leg


def _hypots(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``math.hypot`` element-wise (the scalar planner's function, to the last bit)."""
    return np.fromiter(map(math.hypot, x.tolist(), y.tolist()), dtype=float, count=len(x))


def _project_many(
    v: np.ndarray, normals: np.ndarray, bounds: np.ndarray, sweeps: int, hard: bool
) -> np.ndarray:
    """:func:`apfcli.planners.flow_guard._project` for R robots: v (R, 2), normals (R, K, 2), bounds (R, K),
    masked over the robots for ``sweeps`` sweeps (a robot stops where the scalar loop returns)."""
    v = v.copy()
    active = np.ones(len(v), dtype=bool)
    rows = np.arange(len(v))
    for _ in range(sweeps):
        index = np.flatnonzero(active)
        if not len(index):
            return v
        excess = bounds[index] - np.matmul(normals[index], v[index][:, :, None])[:, :, 0]
        k = np.argmax(excess, axis=1)
        worst = excess[rows[: len(index)], k]
        done = worst <= 1e-12
        active[index[done]] = False
        move = index[~done]
        v[move] = v[move] + worst[~done][:, None] * normals[move, k[~done]]
    index = np.flatnonzero(active)  # every sweep used: the scalar loop's end
    if hard and len(index):
        left = np.max(bounds[index] - np.matmul(normals[index], v[index][:, :, None])[:, :, 0], axis=1)
        v[index[left > 1e-9]] = 0.0
    return v


class PotentialFlowBatch(BatchPlanner):
    """Every robot of a batch commanded as :meth:`PotentialFlowPlanner.command` would (module docstring)."""

    def __init__(
        self,
        cls: type[PotentialFlowPlanner],
        world: World,
        scenario: Scenario,
        params: PotentialFlowParams,
        starts: np.ndarray,
        headings: np.ndarray,
    ):
        self.params = params
        self.world = world
        self.escape_modes = cls.escape_modes
        self.reading_names = ()
        starts = np.asarray(starts, dtype=float)
        headings = np.asarray(headings, dtype=float)
        count = len(starts)
        self.count = count
        self.rate = _FixedRate()
        self._geometry_cache: dict = {}

        # one template planner per geometry key; robot r uses templates[group[r]]
        keys: dict = {}
        self.templates: list[PotentialFlowPlanner] = []
        self.group = np.zeros(count, dtype=int)
        self.legs: list[Leg] = [None] * count  # type: ignore[list-item]
        launches: dict[int, list[int]] = {}  # per template, the robots whose first leg is still to shoot
        for r in range(count):
            key = self._geometry_key(starts[r], params, scenario)
            if key not in keys:
                template = cls(world, robot_scenario(scenario, starts[r], headings[r]), params)
                if template.local is not None:  # the scene is too large to be modelled whole
                    raise SceneTooLarge(0, params.max_panels)
                keys[key] = len(self.templates)
                self.templates.append(template)
                _memoize_legs(template.panels, 2 * count + 16)
                template.speeds = self.rate  # type: ignore[assignment]
                self.legs[r] = template.leg
            else:
                template = self.templates[keys[key]]
                first = 0
                while (
                    first < len(template.targets) - 1
                    and np.hypot(*(starts[r] - template.targets[first])) <= template.tolerances[first]
                ):
                    first += 1
                self.legs[r] = template._new_leg(first, starts[r], shoot=False)
                launches.setdefault(keys[key], []).append(r)
            self.group[r] = keys[key]
        for g, robots in launches.items():  # the shots of a template's robots stepped together
            self.templates[g]._launch_many(
                [self.legs[r] for r in robots], [complex(starts[r][0], starts[r][1]) for r in robots]
            )
        self._speeds = SpeedHistory()  # du/dt of the discs, once per step for every robot
        t0 = self.templates[0]
        self.dt = t0.dt
        self.window = max(int(round(params.stagnation_time / self.dt)), 2)
        self.exact = t0.max_accel is not None or t0.max_turn is not None  # guard's kinematics check
        models = [t.panels.model for t in self.templates]
        self.n_panels = [m.n_panels for m in models]
        # sink, source and one vortex per body (templates of other free-space components may have other bodies)
        singular = max(2 + len(t.bodies) for t in self.templates)
        width = max(self.n_panels)
        # per-robot arrays (module docstring)
        self.leg_index = np.full(count, -1)
        self.target = np.zeros(count, dtype=complex)
        self.sink = np.zeros(count, dtype=complex)
        self.source = np.zeros(count, dtype=complex)
        self.departure = np.zeros(count, dtype=complex)
        self.has_departure = np.zeros(count, dtype=bool)
        self.departure_radius = np.zeros(count)
        self.far_limit = np.zeros(count)
        self.slow_steps = np.zeros(count, dtype=int)
        self.escape_steps = np.zeros(count, dtype=int)
        self.vortex_on = np.zeros(count, dtype=bool)  # some vortex on: stepped by the template
        self.fixed_on = np.zeros(count, dtype=bool)
        from apfcli.flow.panel_tree import ORDER

        nodes = max(m.tree.n_nodes for m in models)
        # each robot's panel coefficients (tree order) and the tree's expansions of them (panel_tree)
        self.kappa = np.zeros((count, width), dtype=complex)
        self.multipoles = np.zeros((count, nodes, ORDER), dtype=complex)
        self.singular_at = np.zeros((count, singular), dtype=complex)
        self.singular_strength = np.zeros((count, singular), dtype=complex)
        self.dirty = np.ones(count, dtype=bool)
        w = self.window
        self.ring_position = np.zeros((count, w, 2))
        self.ring_commanded = np.zeros((count, w))
        self.ring_allowed = np.zeros((count, w))
        self.ring_count = np.zeros(count, dtype=int)
        self.ring_head = np.zeros(count, dtype=int)  # next slot written
        self.in_leg = np.zeros(count, dtype=bool)  # the stagnation window lives in the Leg's list
        for r in range(count):
            self._import(r)
        self._refresh_many(np.arange(count))  # every robot's first leg: set-up, not a step

    # ------------------------------------------------------------------------------------------------------
    # geometry key (the start-dependent choices of PanelField.__init__, replayed with cached geometry)

    def _geometry_key(self, start: np.ndarray, params, scenario) -> tuple:
        from shapely.geometry import Point
        from shapely.geometry import Polygon as ShapelyPolygon

        from apfcli.flow.panels import _topology, free_space, graded_ring

        world = self.world
        cache = self._geometry_cache
        inflation = scenario.robot.radius + params.safety_margin
        static = world.static
        if "shapes" not in cache:
            cache["polygons"] = [ShapelyPolygon(p) for p in static.polygons]
            cache["circles"] = [
                (float(c[0]), float(c[1]), float(r))
                for c, r in zip(static.circle_centers, static.circle_radii, strict=True)
            ]
            cache["shapes"] = True
        bounds = tuple(float(b) for b in world.bounds)
        targets = [complex(*t.position) for t in scenario.targets]
        start_point = Point(float(start[0]), float(start[1]))
        start_z = complex(float(start[0]), float(start[1]))
        h = params.panel_length if params.panel_length is not None else max(0.1, inflation / 3.0)
        key: tuple = ()
        for _attempt in range(6):
            space_key = ("space", h)
            if space_key not in cache:
                space = free_space(bounds, cache["polygons"], inflation, cache["circles"], panel_length=h)
                covered = [space.covers(Point(p.real, p.imag)) for p in targets]
                cache[space_key] = (space, covered, _topology(space))
            space, covered, reference = cache[space_key]
            keep = [p for p, ok in zip(targets, covered, strict=True) if ok]
            if space.covers(start_point):
                keep = [start_z] + keep
            radius = 4.0 * h if params.corner_radius is None else params.corner_radius
            # round_concave_corners, its start-independent part cached per radius
            floor, current, rounded, used = radius / 8.0, radius, space, 0.0
            while current >= floor and current > 0:
                open_key = ("open", h, current)
                if open_key not in cache:
                    segments = max(2, math.ceil(0.5 * math.pi * current / h)) if h else 8
                    opened = space.buffer(-current, quad_segs=segments).buffer(current, quad_segs=segments)
                    cache[open_key] = (opened, not opened.is_empty and _topology(opened) == reference)
                opened, ok = cache[open_key]
                if ok and all(opened.contains(Point(p.real, p.imag)) for p in keep):
                    rounded, used = opened, current
                    break
                current /= 2.0
            parts = [p for p in getattr(rounded, "geoms", [rounded]) if not p.is_empty and p.area > 0]
            component = min(range(len(parts)), key=lambda i: parts[i].distance(start_point))
            count_key = ("count", h, used, component)
            if count_key not in cache:
                part = parts[component]
                rings = [np.asarray(part.exterior.coords)] + [np.asarray(i.coords) for i in part.interiors]
                cache[count_key] = sum(len(graded_ring(ring, h, _GRADE * h)) for ring in rings)
            key = (h, used, component)
            count = cache[count_key]
            if count <= params.max_panels:
                break
            h *= math.sqrt(count / params.max_panels) * 1.05
        return key

    # ------------------------------------------------------------------------------------------------------
    # moving a robot's state between its Leg (the scalar planner's) and the arrays

    def _import(self, r: int) -> None:
        """The arrays from robot r's Leg (after the scalar code changed it)."""
        leg = self.legs[r]
        template = self.templates[self.group[r]]
        self.leg_index[r] = leg.index
        self.target[r] = leg.target
        self.sink[r] = leg.sink
        self.source[r] = leg.source
        self.has_departure[r] = leg.departure is not None
        self.departure[r] = leg.departure if leg.departure is not None else 0j
        self.departure_radius[r] = leg.departure_radius
        self.far_limit[r] = max(0.5, 2.0 * template.tolerances[leg.index])
        self.slow_steps[r] = leg.slow_steps
        self.escape_steps[r] = leg.escape_steps
        self.vortex_on[r] = bool(np.any(leg.strengths != 0))
        self.fixed_on[r] = bool(np.any(leg.strengths[~leg.fixed] != 0))
        self.dirty[r] = True
        history = leg.history
        self.ring_count[r] = len(history)
        self.ring_head[r] = len(history) % self.window
        for j, (position, commanded, allowed) in enumerate(history):
            self.ring_position[r, j] = position
            self.ring_commanded[r, j] = commanded
            self.ring_allowed[r, j] = allowed
        history.clear()
        self.in_leg[r] = False

    def _export(self, r: int) -> Leg:
        """Robot r's Leg, brought up to date from the arrays (before the scalar code acts on it)."""
        leg = self.legs[r]
        if not self.in_leg[r]:
            leg.departure = complex(self.departure[r]) if self.has_departure[r] else None
            leg.slow_steps = int(self.slow_steps[r])
            leg.escape_steps = int(self.escape_steps[r])
            w, n = self.window, int(self.ring_count[r])
            first = (int(self.ring_head[r]) - n) % w
            leg.history = [
                (
                    self.ring_position[r, (first + j) % w].copy(),
                    float(self.ring_commanded[r, (first + j) % w]),
                    float(self.ring_allowed[r, (first + j) % w]),
                )
                for j in range(n)
            ]
            self.in_leg[r] = True
        return leg

    def _refresh_many(self, robots: np.ndarray) -> None:
        """The robots' kernel coefficients from their legs, as the model computes its own
        (:meth:`PanelModel.expansions`): the expansions of a template's robots in one call, each robot's set
        computed alone."""
        for g, template in enumerate(self.templates):
            mine = [int(r) for r in robots if self.group[r] == g]
            if not mine:
                continue
            model = template.panels.model
            p = model.n_panels
            for r in mine:
                leg = self.legs[r]
                template.panels.set_leg(leg.sink, leg.source)
                _, positions, strengths = model._coefficients(leg.strengths, True)
                self.kappa[r, :p] = model.tree_coefficients(leg.strengths)[0]
                self.singular_at[r, : len(positions)] = positions
                self.singular_strength[r, : len(strengths)] = strengths
            for lo in range(0, len(mine), 1024):  # bounded temporaries
                part = mine[lo : lo + 1024]
                multipoles = model.tree.multipoles(self.kappa[part, :p])
                self.multipoles[part, : multipoles.shape[1]] = multipoles
            self.dirty[mine] = False

    # ------------------------------------------------------------------------------------------------------
    # one step

    def command_many(self, obs: BatchObservation) -> BatchCommand:
        count = len(obs)
        velocities = np.zeros((count, 2))
        modes = ["attract"] * count
        if not count:
            return BatchCommand(velocities, modes)
        moving_positions = np.asarray(obs.moving_positions, dtype=float).reshape(-1, 2)
        moving_velocities = np.asarray(obs.moving_velocities, dtype=float).reshape(-1, 2)
        self.rate.value = self._speeds.rate(obs.t, moving_velocities)
        robots = obs.robots
        positions = obs.positions
        # new legs, their shots stepped together per template
        launches: dict[int, list[tuple[int, complex]]] = {}
        for k in np.flatnonzero(self.leg_index[robots] != obs.target_indices):
            r = int(robots[k])
            position = np.asarray(positions[k], dtype=float)
            self.legs[r] = self.templates[self.group[r]]._new_leg(
                int(obs.target_indices[k]), position, shoot=False
            )
            launches.setdefault(int(self.group[r]), []).append((r, complex(position[0], position[1])))
        for g, pending in launches.items():
            self.templates[g]._launch_many([self.legs[r] for r, _ in pending], [z for _, z in pending])
            for r, _ in pending:
                self._import(r)
        one_by_one = self.vortex_on[robots]
        for k in np.flatnonzero(one_by_one):
            velocities[k], modes[k] = self._scalar_command(obs, k)
        fast = np.flatnonzero(~one_by_one)
        for g in range(len(self.templates)):
            rows = fast[self.group[robots[fast]] == g]
            if len(rows):
                self._fast(obs, rows, g, moving_positions, moving_velocities, velocities, modes)
        return BatchCommand(velocities, modes)

    def _scalar_command(self, obs: BatchObservation, k: int) -> tuple[np.ndarray, str]:
        """Row k by the template planner itself, with robot r's leg (exactly the scalar planner)."""
        r = int(obs.robots[k])
        template = self.templates[self.group[r]]
        template.leg = self._export(r)
        command = template.command(obs.row(k))
        leg = template.leg
        self.legs[r] = leg
        if not np.any(leg.strengths != 0):  # back to the arrays
            self._import(r)
        else:
            self.vortex_on[r] = True
            self.leg_index[r] = leg.index
        return np.asarray(command.velocity, dtype=float), command.mode

    def _field(self, template, rows_r: np.ndarray, z: np.ndarray, moving: MovingEllipses) -> np.ndarray:
        """``PanelField.conjugate_velocity`` at each robot's own point with its own leg, for all robots."""
        out = np.empty(len(z), dtype=complex)
        if len(moving):
            # the scalar planner keeps only the discs near the robot (panel_field): group the robots by
            # which discs they keep, so each group's product has the scalar planner's shape
            semi_major = moving.r + np.abs(moving.m) / moving.r
            near = np.abs(z[:, None] - moving.centre[None, :]) < 8.0 * semi_major + 2.0
            patterns, which = np.unique(near, axis=0, return_inverse=True)
            which = np.asarray(which).reshape(-1)
            for p, pattern in enumerate(patterns):
                members = np.flatnonzero(which == p)
                subset = (
                    moving
                    if pattern.all()
                    else MovingEllipses(
                        *(a[pattern] for a in (moving.centre, moving.velocity, moving.r, moving.m, moving.b))
                    )
                )
                out[members] = self._field_group(template, rows_r[members], z[members], subset)
            return out
        return self._field_group(template, rows_r, z, moving)

    def _field_group(self, template, robots: np.ndarray, z: np.ndarray, moving: MovingEllipses) -> np.ndarray:
        """The panel field (each robot's own sets in the tree) and the point singularities at each robot
        and at the centres of the discs it keeps, then the discs' disturbances robot by robot."""
        model = template.panels.model
        extra = len(moving)
        points = (
            z[:, None]
            if not extra
            else np.concatenate([z[:, None], np.broadcast_to(moving.centre, (len(z), extra))], axis=1)
        )
        which = np.repeat(robots, 1 + extra)
        out = np.empty(len(z), dtype=complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            c = model.tree.evaluate(points.reshape(-1), which, self.kappa, self.multipoles)
            c = c.reshape(len(z), 1 + extra)
            singular = 2 + len(template.bodies)
            # one (1 + extra, S) @ (S, 1) product per robot, the scalar call's shape
            c += np.matmul(
                1.0 / (points[:, :, None] - self.singular_at[robots, :singular][:, None, :]),
                self.singular_strength[robots, :singular][:, :, None],
            )[:, :, 0]
            if extra:
                stream = np.conj(c[:, 1:])
                stream = np.where(np.isfinite(stream), stream, 0.0)
                # robot by robot, with the scalar planner's shapes: numpy's complex product takes
                # another loop (and rounding) when an operand is broadcast, as the scalar call's are
                depth = 0.5 * template.inflation
                for i in range(len(z)):
                    out[i] = (
                        c[i, 0]
                        + _moving_disturbance(z[i : i + 1, None], moving, stream[i], template.params, depth)[
                            0
                        ]
                    )
            else:
                out[:] = c[:, 0]
        return out

    def _pieces(self, template, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`StaticQuery.pieces` for R robots: distances (R, K) and normals (R, K, 2)."""
        query = template.query
        gaps, normals = [], []
        if query.n_circles:
            diff = positions[:, None, :] - query.centres[None]
            norm = np.hypot(diff[..., 0], diff[..., 1])
            gaps.append(norm - query.radii)
            normals.append(diff / np.maximum(norm, EPS)[..., None])
        if len(query.edge_start):
            d, closest = point_segment_distance(positions, query.edge_start, query.edge_end)
            diff = positions[:, None, :] - closest
            gaps.append(d)
            normals.append(diff / np.maximum(d, EPS)[..., None])
        xmin, ymin, xmax, ymax = query.bounds
        x, y = positions[:, 0], positions[:, 1]
        gaps.append(np.column_stack([x - xmin, xmax - x, y - ymin, ymax - y]))
        normals.append(np.broadcast_to(WALL_NORMALS, (len(positions), 4, 2)))
        return np.concatenate(gaps, axis=1), np.concatenate(normals, axis=1)

    def _guard_many(self, template, obs, rows, positions, desired, moving_positions, moving_velocities):
        """:class:`apfcli.planners.flow_guard.Guard` for the rows (its docstring), masked over the robots;
        the fan search and the kinematics check one by one with the scalar code."""
        guard = template._guard
        distance, normal = self._pieces(template, positions)
        clearance = distance.min(axis=1) - guard.robot_radius
        dt = guard.dt
        gap = distance - guard.inflation
        bound = -gap / (2.0 * dt)
        if guard.max_accel is not None:
            a = guard.max_accel
            braking = a * (np.sqrt(dt * dt + 2.0 * np.maximum(gap, 0.0) / a) - dt)
            bound = np.maximum(bound, -braking)
        v = desired
        if len(moving_positions):
            diff = positions[:, None, :] - moving_positions[None]
            norm = np.hypot(diff[..., 0], diff[..., 1])
            n_moving = diff / np.maximum(norm, EPS)[..., None]
            gap_moving = norm - guard.moving_radii - guard.inflation
            horizon = max(guard.moving_guard_time, 2.0 * dt)
            b_moving = np.einsum("rij,ij->ri", n_moving, moving_velocities) - gap_moving / horizon
            all_n = np.concatenate([n_moving, normal], axis=1)
            all_b = np.concatenate([b_moving, bound], axis=1)
            projected = _project_many(v, all_n, all_b, 12, hard=False)
            left = np.max(all_b - np.matmul(all_n, projected[:, :, None])[:, :, 0], axis=1)
            speed = _hypots(projected[:, 0], projected[:, 1])
            for i in np.flatnonzero((left > 1e-9) | (speed > guard.max_speed)):
                projected[i] = _fan_search(
                    v[i], normal[i], bound[i], n_moving[i], b_moving[i], guard.max_speed
                )
            v = projected
        v = _project_many(v, normal, bound, 8, hard=True)
        cap = np.maximum(clearance, 0.0) / (2.0 * dt)
        if guard.max_accel is not None:
            cap = np.minimum(cap, np.sqrt(guard.max_accel * np.maximum(clearance, 0.0)))  # sqrt: exact
        speed = _hypots(v[:, 0], v[:, 1])
        over = speed > cap
        if over.any():
            v = v.copy()
            v[over] = v[over] * (cap[over] / speed[over])[:, None]
        if self.exact:
            for i in range(len(v)):
                k = rows[i]
                state = (np.asarray(obs.velocities[k], dtype=float), float(obs.headings[k]))
                v[i] = guard._within_kinematics(v[i], state, normal[i], bound[i], float(cap[i]))
        return v, distance, normal

    def _fast(self, obs, rows, g, moving_positions, moving_velocities, velocities, modes) -> None:
        """The rows of group g whose leg has no vortex on: :meth:`PotentialFlowPlanner.command`, vectorized."""
        template = self.templates[g]
        params = template.params
        robots = obs.robots[rows]
        dirty = robots[self.dirty[robots]]
        if len(dirty):
            self._refresh_many(dirty)
        positions = np.asarray(obs.positions[rows], dtype=float)
        z = positions[:, 0] + 1j * positions[:, 1]
        moving = template._moving(moving_positions, moving_velocities, self.rate.value)

        # _desired: M_W with math.expm1 (the scalar planner's scalar math)
        to_target = z - self.target[robots]
        target_distance = np.hypot(to_target.real, to_target.imag)
        exponent = 1.0 + params.eps
        powered = (
            target_distance.tolist() if exponent == 1.0 else [d**exponent for d in target_distance.tolist()]
        )
        k1, max_speed = params.k1, template.max_speed
        speed = np.fromiter((max_speed * -math.expm1(-k1 * d) for d in powered), dtype=float, count=len(rows))
        from_source = z - self.source[robots]
        departing = self.has_departure[robots] & (
            np.hypot(from_source.real, from_source.imag) < self.departure_radius[robots]
        )
        self.has_departure[robots[~departing]] = False
        direction = np.where(departing, self.departure[robots], 0j)
        ratio = np.ones(len(rows))
        flowing = np.flatnonzero(~departing)
        if len(flowing):
            c = self._field(template, robots[flowing], z[flowing], moving)
            size = np.hypot(c.real, c.imag)
            finite = np.isfinite(size)
            to_sink = z[flowing] - self.sink[robots[flowing]]
            with np.errstate(invalid="ignore"):
                ratio[flowing] = np.where(
                    finite, size * np.hypot(to_sink.real, to_sink.imag) / params.q_e, 0.0
                )
                usable = finite & (size > fe.TINY)
                safe = np.where(usable, size, 1.0)
                direction[flowing] = np.where(usable, (c.real / safe) + 1j * (-c.imag / safe), 0j)
        desired = np.column_stack([direction.real * speed, direction.imag * speed])

        velocity, distance, normal = self._guard_many(
            template, obs, rows, positions, desired, moving_positions, moving_velocities
        )

        # stagnation (PotentialFlowPlanner.command): the window as a ring buffer per robot
        w, dt = self.window, self.dt
        commanded = _hypots(desired[:, 0], desired[:, 1]) * dt
        allowed = _hypots(velocity[:, 0], velocity[:, 1]) * dt
        head = self.ring_head[robots]
        self.ring_position[robots, head] = positions
        self.ring_commanded[robots, head] = commanded
        self.ring_allowed[robots, head] = allowed
        self.ring_head[robots] = (head + 1) % w
        self.ring_count[robots] = np.minimum(self.ring_count[robots] + 1, w)
        slow = np.where(ratio < params.stagnation_ratio, self.slow_steps[robots] + 1, 0)
        self.slow_steps[robots] = slow
        stalled = slow >= w // 2
        far = target_distance > self.far_limit[robots]
        full = np.flatnonzero((self.ring_count[robots] == w) & ~stalled)
        if len(full):
            rf = robots[full]
            order = (self.ring_head[rf][:, None] + np.arange(w)[None, :]) % w  # oldest first
            points = self.ring_position[rf[:, None], order]
            step = np.diff(points, axis=1)
            path = np.hypot(step[..., 0], step[..., 1]).sum(axis=1)
            net = _hypots(points[:, -1, 0] - points[:, 0, 0], points[:, -1, 1] - points[:, 0, 1])
            cmd = self.ring_commanded[rf[:, None], order]
            alw = self.ring_allowed[rf[:, None], order]
            total_commanded = np.zeros(len(full))
            total_allowed = np.zeros(len(full))
            for j in range(w):  # Python's sum(): left to right
                total_commanded = total_commanded + cmd[:, j]
                total_allowed = total_allowed + alw[:, j]
            oscillating = (path > 0.2 * total_allowed) & (net < path / 3.0)
            pinned = total_allowed < total_commanded / 3.0
            stalled[full] = (total_commanded > 1e-6) & (oscillating | pinned)
        for i in np.flatnonzero(stalled & far):
            k, r = int(rows[i]), int(robots[i])
            velocity[i] = self._escape(
                obs, k, r, template, moving, moving_positions, moving_velocities, velocity[i]
            )
        left = self.escape_steps[robots] > 0
        self.escape_steps[robots] = np.where(left, self.escape_steps[robots] - 1, 0)
        escaping = (self.escape_steps[robots] > 0) | self.fixed_on[robots]
        velocities[rows] = velocity
        for i in np.flatnonzero(escaping):
            modes[rows[i]] = "vortex"

    def _escape(self, obs, k, r, template, moving, moving_positions, moving_velocities, velocity):
        """A stagnation escape of robot r by the scalar code (`_escape`, then the field and guard again)."""
        position = np.asarray(obs.positions[k], dtype=float)
        z = complex(position[0], position[1])
        leg = self._export(r)
        distance, normal, per_obstacle = template.query.pieces(position)
        distances = template.bodies.distance(per_obstacle)
        if not template._escape(leg, z, distances):
            self._import(r)
            return velocity
        leg.history.clear()
        leg.slow_steps = 0
        state = (np.asarray(obs.velocities[k], dtype=float), float(obs.headings[k]))
        desired, _ = template._desired(leg, z, moving)
        velocity = template._guard(
            position, desired, (distance, normal), moving_positions, moving_velocities, state
        )
        self._import(r)
        if np.any(leg.strengths != 0):
            self.vortex_on[r] = True
        return velocity
