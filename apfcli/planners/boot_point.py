"""`boot-point`: Ge & Cui's goal-aware repulsion, trap detection and boot points (Gao, Li & Liu; docs/algorithms.md §4).

**Field.** With ``ρ_o`` the clearance to an obstacle (inflated by robot radius + safety margin, §6.1),
``ρ_g = ||q − q_goal||`` and ``η' = η / ρ_ref^n``::

    U_att = ½ ξ ρ_g²                                  F_att = −ξ (q − q_goal)
    U_rep = ½ η' (1/ρ_o − 1/ρ_0)² ρ_g^n   (ρ_o ≤ ρ_0)  F_rep = F_rep1 n_OR + F_rep2 n_RG
    F_rep1 = η' (1/ρ_o − 1/ρ_0) ρ_g^n / ρ_o²           F_rep2 = (n/2) η' (1/ρ_o − 1/ρ_0)² ρ_g^{n−1}

(the corrected forms: the boot-point paper's printed ones have 1/r for 1/ρ_0, ρ_g² for ρ_o² and ρ_g^n for ρ_g^{n−1}).
``F = −∇U`` exactly; the repulsion vanishes at the goal for n > 1, so a goal beside an obstacle (GNRON) is
the potential's global minimum. The walls repel like obstacles. ``ρ_ref`` defaults to each leg's length
(at least ρ_0), so along a leg the goal-aware repulsion never exceeds Khatib's (with a fixed ``ρ_ref`` it
grows like ρ_g^n far from the target and shuts the robot out of corridors that Khatib's field passes).
Moving discs, at their present positions, keep Khatib's plain repulsion: a disc near the goal does not
make the goal unreachable, and scaling its repulsion down near a target would let a fast disc run the
robot down.

**Motion.** The paper's discrete APF ``q_{k+1} = q_k + s_k F/|F|``, the step ``s_k`` (one planner call;
the robot asks for speed ``s_k/dt``, at most ``max_speed``) adapted as in §4: it grows with the clearance
from ``s_min`` to ``s_max = max_speed·dt``, never exceeds half the true clearance (no tunnelling), halves
after a turn of more than 90° (oscillation) and grows back by 1.2 per call otherwise.

**Traps.** Each leg (towards the goal or a boot point) counts its calls; it is trapped after more than
``trap_factor`` (the paper's 3) times the straight-line count ``⌈|q_0 − T|/s_max⌉`` while still more than a
step from T. Beyond the paper, stagnation (over a window, net displacement and progress towards T both
below 30 % of the distance travelled) detects a trap earlier, before the simulator's own stuck timer ends
the run. At a trap the planner takes the boot points listed for the current target (the paper's M, N), or
else finds some: an A* search over tangent points of the inflated obstacle clusters that block the way
(§4: tangent points pushed outward by ρ_0 + margin, and the clusters' hull vertices), every hop free in a
straight line with clearance, every point outside the tabu discs (radius ρ_0) left round earlier traps;
if that finds nothing, rings of radius 2^k ρ_0 round the trap (16 angles). A hop through a passage
narrower than 2ρ_0 (a door) gets the passage's middle as an extra boot point: both sides repel, but aimed
at the middle the goal-aware repulsion vanishes there. When nothing is left the planner stops, in mode
``failed``, and the simulator ends the run ``stuck``.

**Rollout and doors** (§4 step 5, beyond the paper). A chain of automatic boot points is accepted only if
the planner's own discrete APF, run from the trap through the chain (static obstacles, the step rule of
``command``, each leg within ``trap_factor`` times its straight-line steps), arrives without re-entering a
tabu disc. When the tangent chain fails, the search runs again with the doors of the blocking clusters as
candidates: gaps narrower than 2(ρ_0 + margin) between two clusters, or between a cluster and a workspace
wall, each giving a point ρ_0 + margin in front of the door on either side; a hop through such a door gets
its middle (half-way along its narrowest stretch) and its far end as boot points, so that the robot meets
the door head on and is drawn out of it towards a near point (aimed at a point far beyond, the jambs'
goal-aware repulsion, which grows with the distance to the target, pushes it back). Then the ring points
are tried, each with its rollout; if no chain arrives the first is used anyway: the rollout is a model of
the robot, and giving up on its word alone would end runs that the real robot finishes.

**Variants.** ``robust`` (default) is all of the above. ``paper`` is the paper's trap rule alone: no
stagnation test, no rollout (and so no door search); the manual boot points and the tangent search stay,
as the paper's method needs some boot points and gives no rule for finding them.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from apfcli.engine.geometry import EPS, segment_point_distance
from apfcli.planners.base import Command, Observation, Planner, PlannerParams
from apfcli.scenario import Point
from apfcli.scenario.limits import MAX_COORDINATE, MAX_GAIN, MAX_WINDOW_CALLS
from apfcli.world import segment_segment_distance

_RHO_FLOOR = 1e-3  # clearance (m) below which the repulsion is evaluated as if at this clearance
_TINY = 1e-9
_RING_ANGLES = 16
_MAX_EXPANSIONS = 200
_MAX_ROLLOUTS = 12  # chains whose rollout is tried at one trap before the first one is taken unverified
# Local queries look at the circles within their reach plus this much (m): far more than any rounding of a
# distance at the coordinate limit (1e6 m, an ulp of 1e-10 m), so a circle left out is surely out of reach.
_REACH_SLACK = 1e-3
# A local comparison whose value lies within this of its threshold is redone over every obstacle: the
# subset's segment distances (a BLAS product whose rounding depends on the array's length) may differ from
# the whole world's in the last bits, which only matters this close to the threshold.
_BAND = 1e-6
# From this many static circles on, the field and the search's clearance and visibility tests look only at
# the circles near them: a k-d tree query costs some 50-100 µs of fixed overhead, a vectorized pass over
# every circle some 0.05-0.1 µs per circle, so below a few thousand circles the pass is faster.
LOCAL_QUERIES_FROM = 3000


class _NearCircles:
    """The static circles near a point or a segment (a k-d tree of their centres, built once), and the
    polygons and walls alone (a :class:`StaticGeometry` without circles): queries that depend only on what
    lies within some reach look at those, not at every obstacle (docs/algorithms.md §4)."""

    def __init__(self, world, scenario):
        from scipy.spatial import cKDTree

        from apfcli.engine.world import StaticGeometry
        from apfcli.scenario import Circle

        static = world.static
        self.static = static
        self.local = static.n_circles >= LOCAL_QUERIES_FROM
        self.centres = static.circle_centers
        self.radii = static.circle_radii
        self.largest = float(self.radii.max()) if len(self.radii) else 0.0
        self.tree = cKDTree(self.centres) if len(self.radii) else None
        others = [o for o in scenario.obstacles if not isinstance(o, Circle)]
        self.rest = StaticGeometry(scenario.model_copy(update={"obstacles": others}))

    def near_points(self, points: np.ndarray, reach: float | np.ndarray) -> np.ndarray:
        """Sorted indices of the circles whose surface may lie within ``reach`` (a number or one per
        point) of one of ``points`` (N, 2): every other circle's centre is more than reach + the largest
        radius + the slack from each point, so its surface is more than reach away."""
        if self.tree is None or len(points) == 0:
            return np.empty(0, dtype=int)
        radius = np.broadcast_to(reach, (len(points),)) + self.largest + _REACH_SLACK
        if len(points) == 1:
            return np.array(self.tree.query_ball_point(points[0], radius[0], return_sorted=True), dtype=int)
        lists = self.tree.query_ball_point(points, radius)
        return np.unique(np.fromiter(itertools.chain.from_iterable(lists), dtype=int))

    def with_nearest(self, points: np.ndarray, nearest: np.ndarray, reach: float) -> np.ndarray:
        """The circles to look at too for the rows whose least distance so far (``nearest``, over the
        circles within ``reach`` and the rest) is above ``reach``: their nearest circle may lie further.
        With D the distance to a row's nearest centre, its nearest surface is at most D away, so that
        circle's centre lies within D + the largest radius."""
        far = nearest > reach
        if self.tree is None or not far.any():
            return np.empty(0, dtype=int)
        return self.near_points(points[far], np.maximum(self.tree.query(points[far])[0], reach))

    def near_segment(self, a: np.ndarray, b: np.ndarray, reach: float) -> np.ndarray:
        """Sorted indices of the circles whose surface may lie within ``reach`` of the segment a-b: every
        point of the segment lies within half a spacing of one of the samples, so a circle within reach
        of the segment has its centre within half a spacing + reach + its radius of a sample."""
        length = float(np.hypot(*(b - a)))
        spacing = max(reach + self.largest, 0.5)
        count = max(int(math.ceil(length / spacing)), 1)
        samples = a[None] + np.linspace(0.0, 1.0, count + 1)[:, None] * (b - a)[None]
        return self.near_points(samples, 0.5 * length / count + reach)

    def distances(self, points: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`StaticGeometry.distances` restricted to some columns: the circles within ``reach`` of a
        point and each point's nearest circle, then the polygons and walls. The distances (N, C), unit
        gradients (N, C, 2) and the columns (C,), ascending, in the world's numbering; each value has the
        world's bits (the same element-wise arithmetic), and the least of each row is the world's. With
        few circles, all the columns."""
        if not self.local:
            return (*self.static.distances(points), np.arange(self.static.n_columns))
        rest_distance, rest_gradient = self.rest.distances(points)
        near = self.near_points(points, reach)
        circle_distance, circle_gradient = self._circle_columns(points, near)
        least = np.minimum(rest_distance.min(axis=1), circle_distance.min(axis=1, initial=np.inf))
        extra = self.with_nearest(points, least, reach)
        if len(extra):
            near = np.union1d(near, extra)
            circle_distance, circle_gradient = self._circle_columns(points, near)
        columns = np.concatenate([near, self.static.n_circles + np.arange(rest_distance.shape[1])])
        distance = np.concatenate([circle_distance, rest_distance], axis=1)
        return distance, np.concatenate([circle_gradient, rest_gradient], axis=1), columns

    def _circle_columns(self, points: np.ndarray, near: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The columns of the circles ``near`` as :meth:`StaticGeometry.distances` computes them."""
        x, y = points[:, 0:1], points[:, 1:2]
        dx, dy = x - self.centres[near, 0], y - self.centres[near, 1]
        norm = np.sqrt(dx * dx + dy * dy)
        safe = np.maximum(norm, EPS)
        return norm - self.radii[near], np.stack([dx / safe, dy / safe], axis=-1)

    def min_distance(self, points: np.ndarray) -> np.ndarray:
        """:meth:`StaticGeometry.min_distance` (N,), the same bits: each point's nearest circle is among
        those looked at, and the arithmetic is element-wise."""
        if not self.local:
            return self.static.min_distance(points)
        nearest = self.rest.min_distance(points)
        reach = self.largest  # first the circles within a radius, then the nearest of the rows beyond
        for near in (self.near_points(points, reach), None):
            if near is None:
                near = self.with_nearest(points, nearest, reach)
            if len(near):
                x, y = points[:, 0], points[:, 1]
                gaps = np.hypot(x[:, None] - self.centres[near, 0], y[:, None] - self.centres[near, 1])
                nearest = np.minimum(nearest, (gaps - self.radii[near]).min(axis=1))
        return nearest


class BootPointParams(PlannerParams):
    variant: Literal["robust", "paper"] = Field(
        "robust",
        description="`robust`: the paper's trap rule plus a stagnation trigger, and automatic boot points "
        "checked by a rollout (docs/algorithms.md §4, §6.7). `paper`: only the paper's trap rule (more than "
        "trap_factor times the straight-line steps per leg), no stagnation trigger, no rollout: "
        "stagnation_window is null and rollout false.",
    )
    k: float = Field(
        1.0,
        gt=0,
        le=MAX_GAIN,
        description="Attractive gain ξ (1/s): F_att = -ξ (q - q_goal). At most 1e6 /s.",
    )
    eta: float = Field(
        1.0,
        gt=0,
        le=MAX_GAIN,
        description="Repulsive gain η (divided by rho_ref^n): scales U_rep = ½η(1/ρ - 1/ρ0)² ρ_g^n. At most 1e6.",
    )
    rho0: float = Field(
        2.0,
        gt=0,
        le=MAX_COORDINATE,
        description="Influence distance ρ0 (m): obstacles further away do not repel. At most 1e6 m.",
    )
    n: float = Field(
        2.0,
        gt=0,
        le=10,
        description="Ge & Cui's exponent n on the goal distance; n > 1: the repulsion vanishes at the goal. "
        "At most 10: ρ_g^n and rho_ref^n then stay within floating point for every goal distance and "
        "rho_ref the format allows (1e-3 to 1e6 m); the paper uses 2.",
    )
    rho_ref: float | None = Field(
        None,
        ge=1e-3,
        le=MAX_COORDINATE,
        description="Reference goal distance (m), from 1 mm to 1e6 m (the coordinate limit; below a "
        "millimetre rho_ref^n underflows): η is divided by rho_ref^n, so the repulsion at this goal "
        "distance equals Khatib's (it grows like ρ_g^n further out). Default: each leg's length (from where "
        "the leg starts to its target) but at least rho0, so that along a leg it never exceeds Khatib's.",
    )
    adaptive_step: bool = Field(
        True, description="Adapt the step to the clearance and to oscillation (§4); off: always s_max."
    )
    min_step_fraction: float = Field(
        0.2, gt=0, le=1, description="s_min as a fraction of s_max = max_speed*dt."
    )
    boot_points: list[Point] | list[list[Point]] = Field(
        default_factory=list,
        description="Manual boot points (the paper's M, N), taken in order when the robot is trapped: a list "
        "of points for the first target, or one list of points per target index.",
    )
    auto_boot: bool = Field(
        True, description="Find boot points automatically at a trap when no manual ones are left."
    )
    boot_tolerance: float | None = Field(
        None,
        gt=0,
        le=MAX_COORDINATE,
        description="A boot point is reached within this distance (m); default max(2*s_max, robot radius). "
        "At most 1e6 m.",
    )
    trap_factor: float = Field(
        3.0,
        gt=1,
        le=100,
        description="A leg is trapped after more than this many times its straight-line step count (the "
        "paper's 3). At most 100: a rollout simulates up to this many times a leg's straight-line steps.",
    )
    stagnation_window: int | None = Field(
        40,
        ge=5,
        le=MAX_WINDOW_CALLS,
        description="Calls (at most 100 000) over which stagnation (net displacement and progress both under 30 % of the "
        "distance travelled) also declares a trap, beyond the paper (docs/algorithms.md §4); null: the "
        "paper's count rule only. Default 40, null in variant `paper`.",
    )
    rollout: bool = Field(
        True,
        description="Accept an automatic boot-point chain only if the planner's own discrete APF, run from "
        "the trap through the chain to the target (each leg at most trap_factor times its straight-line "
        "steps, static obstacles), arrives without re-entering a tabu disc (docs/algorithms.md §4, step 5); "
        "else the next chain is tried: the search with door candidates, then the ring points. When none "
        "passes, the first is used. Default true, false in variant `paper`.",
    )
    tabu_radius: float | None = Field(
        None,
        gt=0,
        le=MAX_COORDINATE,
        description="Radius (m) of the tabu disc left round each trap; default rho0. At most 1e6 m.",
    )
    max_traps: int = Field(
        10,
        ge=1,
        le=1000,
        description="After this many traps on one target the planner gives up. At most 1 000 (each trap "
        "searches boot points and tries up to 12 rollouts).",
    )

    @model_validator(mode="before")
    @classmethod
    def _paper_variant(cls, data: Any) -> Any:
        """Variant `paper` is the paper's trap rule alone: no stagnation trigger, no rollout."""
        if not isinstance(data, dict) or data.get("variant") != "paper":
            return data
        for name, paper_value in (("stagnation_window", None), ("rollout", False)):
            if data.get(name, paper_value) != paper_value:
                shown = "null" if paper_value is None else "false"
                raise ValueError(
                    f"variant 'paper' uses the paper's trap rule only: {name} must be {shown} (or left "
                    "out); use variant 'robust' for it"
                )
        return {**data, "stagnation_window": None, "rollout": False}

    @field_validator("boot_points")
    @classmethod
    def _per_target(cls, value: list) -> list:
        """Store one list per target: a flat list of points is the first target's."""
        flat = bool(value) and all(len(p) == 2 and all(isinstance(v, (int, float)) for v in p) for p in value)
        return [value] if flat else value


@dataclass(frozen=True)
class _Cluster:
    """A connected union of inflated static obstacles, as rings seen by the tangent search."""

    ring: np.ndarray  # (V, 2) exterior ring, not closed
    hull: np.ndarray  # (H, 2) convex hull vertices, not closed
    centroid: np.ndarray  # (2,)


@dataclass(frozen=True)
class Rollout:
    """A rollout's outcome (``arrived``, ``tabu``: back in a tabu disc, ``trapped``: a leg ran out of
    steps, ``stalled``: the force vanished) and the positions it went through."""

    outcome: str
    path: np.ndarray  # (P, 2)


class BootPointPlanner(Planner):
    """Gao, Li & Liu's boot-point paper: a goal-aware APF that leaves traps through boot points, given or found."""

    name = "boot-point"
    straighten_by_default = True  # the paper's "line theory" straightening is part of the method
    summary = (
        "Ge & Cui goal-aware repulsion with trap detection and boot points (Gao, Li & Liu), manual or automatic; "
        "`robust` or `paper` variant."
    )
    Params = BootPointParams
    params: BootPointParams
    escape_modes = frozenset({"boot_point"})

    @property
    def default_safety_filter(self) -> bool:
        """apf's robust variant filters its commands (a robot that cannot stop at once does not run into
        what it steers round); the paper's variant is the paper's method alone."""
        return self.params.variant == "robust"

    def __init__(self, world, scenario, params: BootPointParams):
        super().__init__(world, scenario, params)
        self.dt = scenario.sim.dt
        self.robot_radius = scenario.robot.radius
        self.step_max = self.max_speed * self.dt
        self.step_min = params.min_step_fraction * self.step_max
        self.boot_tolerance = params.boot_tolerance or max(2 * self.step_max, self.robot_radius)
        self.tabu_radius = params.tabu_radius or params.rho0
        self.push = params.rho0 + params.safety_margin
        self.manual = [[np.array(p, dtype=float) for p in points] for points in params.boot_points]
        self._clusters: list[_Cluster] | None = None
        self._cluster_edges: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._cluster_discs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._doors: list[np.ndarray] | None = None
        self._near_circles: _NearCircles | None = None
        self.tabu: list[np.ndarray] = []
        self.failed = False
        self.target_index = -1
        self.step = self.step_max
        self.last_direction: np.ndarray | None = None
        self._new_target(0, None)

    # -- the potential and its force ----------------------------------------------------------------------

    def scaled_eta(self, leg_length: float) -> float:
        """η' = η / ρ_ref^n, ρ_ref the parameter or else the leg's length, at least ρ0.

        At least ρ0: a short leg (a boot point just beyond a door) would otherwise start at Khatib's full
        repulsion from both jambs, a few decimetres from them, which is exactly what stalls an APF there.
        """
        reference = self.params.rho_ref or max(leg_length, self.params.rho0)
        return self.params.eta / reference**self.params.n

    def _terms(self, points: np.ndarray, t: float, goal: np.ndarray, eta: float, moving: bool = True):
        """Per obstacle column: clearance ρ_o, unit n_OR, (1/ρ_o − 1/ρ_0)₊ and the gain on U_rep's square.

        Static obstacles and walls carry Ge & Cui's goal-aware gain η' ρ_g^n. Moving discs keep Khatib's
        plain η: a disc passing near the goal does not make it unreachable, and scaling its repulsion down
        as the robot nears a target would let a fast disc run the robot down.

        Only some of the world's K columns (``columns``, ascending): the circles within ρ0 + inflation of
        a point and each point's nearest circle, the polygons, walls and moving discs. A circle further
        away has a planning clearance above ρ0, so all its terms are exactly 0: the callers' sums, over
        all K columns with zeros put in for the others (``_spread``), add the same numbers in the same
        places as over the whole world. The nearest circle keeps the nearest static distance exact.
        """
        distance, gradient, columns = self._near.distances(points, self.params.rho0 + self.inflation)
        width = self.world.n_static
        if moving and self.world.moving.count:
            distance, gradient = self.world.with_moving(
                points, distance, gradient, self.world.moving.positions(t)
            )
            columns = np.concatenate([columns, width + np.arange(self.world.moving.count)])
            width += self.world.moving.count
        reach = self.params.sensing_range
        if reach is not None:  # unseen_as_far on these columns: beyond the range no repulsion, no clearance
            static = self.world.static
            wall = (columns >= static.n_circles + static.n_polygons) & (columns < static.n_columns)
            distance = np.where((distance > reach) & ~wall, np.inf, distance)
        rho = np.maximum(distance - self.inflation, _RHO_FLOOR)
        offset = goal[None] - points  # (N, 2) robot -> goal
        rho_goal = np.maximum(np.hypot(offset[:, 0], offset[:, 1]), _TINY)
        excess = np.where(rho <= self.params.rho0, 1.0 / rho - 1.0 / self.params.rho0, 0.0)  # (N, C)
        goal_aware = columns < self.world.n_static  # (C,)
        gain = np.where(goal_aware[None], eta * rho_goal[:, None] ** self.params.n, self.params.eta)
        return distance, rho, gradient, offset, rho_goal, excess, goal_aware, gain, columns, width

    @staticmethod
    def _spread(values: np.ndarray, columns: np.ndarray, width: int) -> np.ndarray:
        """Per-column values (N, C, ...) put in their columns of a zero table (N, width, ...)."""
        if len(columns) == width:
            return values  # every column (few circles: see LOCAL_QUERIES_FROM)
        out = np.zeros((values.shape[0], width, *values.shape[2:]))
        out[:, columns] = values
        return out

    @property
    def _near(self) -> _NearCircles:
        if self._near_circles is None:
            self._near_circles = _NearCircles(self.world, self.scenario)
        return self._near_circles

    def potential(self, points: np.ndarray, t: float, goal: np.ndarray, eta: float) -> np.ndarray:
        """U_att + Σ U_rep (N,) at many points, for the goal ``goal`` and the scaled gain ``eta`` (η')."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        terms = self._terms(points, t, np.asarray(goal, dtype=float), eta)
        rho_goal, excess, gain, columns, width = terms[4], terms[5], terms[7], terms[8], terms[9]
        return 0.5 * self.params.k * rho_goal**2 + 0.5 * self._spread(gain * excess**2, columns, width).sum(
            axis=1
        )

    def force(self, points: np.ndarray, t: float, goal: np.ndarray, eta: float) -> np.ndarray:
        """F = F_att + Σ (F_rep1 n_OR + F_rep2 n_RG) (N, 2), which is −∇ of ``potential``."""
        return self._force_and_nearest(points, t, goal, eta)[0]

    def _force_and_nearest(
        self, points: np.ndarray, t: float, goal: np.ndarray, eta: float, moving: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """The force (N, 2) and the distance (N,) to the nearest static obstacle or wall surface (moving
        discs left out of the force when ``moving`` is false)."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        goal = np.asarray(goal, dtype=float)
        distance, rho, gradient, offset, rho_goal, excess, goal_aware, gain, columns, width = self._terms(
            points, t, goal, eta, moving
        )
        along_normal = gain * excess / rho**2  # F_rep1 per obstacle (N, C)
        # Σ F_rep2 = (n/2) η' ρ_g^{n-1} Σ (1/ρ_o − 1/ρ_0)², over the goal-aware columns, along n_RG.
        squares = self._spread((gain * excess**2)[:, goal_aware], columns[goal_aware], self.world.n_static)
        towards_goal = 0.5 * self.params.n * squares.sum(axis=1) / rho_goal
        repulsion = np.einsum(
            "nk,nkj->nj", self._spread(along_normal, columns, width), self._spread(gradient, columns, width)
        )
        repulsion += (towards_goal / rho_goal)[:, None] * offset
        nearest_static = distance[:, goal_aware].min(axis=1)
        return self.params.k * offset + repulsion, nearest_static

    def field(self, points: np.ndarray, t: float, target_index: int = 0) -> np.ndarray:
        """The velocity the planner asks for at each point on a leg to target ``target_index``: the force's
        direction at the clearance-limited step (without the oscillation state of one robot)."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        goal = self.targets[target_index]
        leg_start = (
            self.targets[target_index - 1] if target_index > 0 else np.array(self.scenario.robot.start)
        )
        eta = self.scaled_eta(float(np.hypot(*(goal - leg_start))))
        force, nearest = self._force_and_nearest(points, t, goal, eta)
        norm = np.hypot(force[:, 0], force[:, 1])
        steps = self._clearance_steps(nearest, np.hypot(*(goal[None] - points).T))
        unit = np.where(norm[:, None] > _TINY, force / np.maximum(norm, _TINY)[:, None], 0.0)
        return unit * (steps / self.dt)[:, None]

    def _clearance_steps(self, nearest: np.ndarray, goal_distance: np.ndarray) -> np.ndarray:
        """Step lengths allowed by the static clearance (§4's s_k without the oscillation halving).

        Moving discs do not shorten the step: slowing down beside a disc that is coming at the robot is
        the wrong answer, and the repulsion already turns the robot away from it.
        """
        if not self.params.adaptive_step:
            return np.minimum(self.step_max, goal_distance)
        planning = nearest - self.inflation
        grown = self.step_min + (self.step_max - self.step_min) * planning / self.params.rho0
        steps = np.clip(grown, self.step_min, self.step_max)
        steps = np.minimum(steps, np.maximum(0.5 * (nearest - self.robot_radius), 0.0))  # no tunnelling
        return np.minimum(steps, goal_distance)

    # -- legs and traps -----------------------------------------------------------------------------------

    def _new_target(self, index: int, position: np.ndarray | None) -> None:
        """The simulator moved on to target ``index``: no boot points yet, fresh trap count."""
        self.target_index = index
        self.queue: deque[np.ndarray] = deque()
        self.manual_used = False
        self.traps = 0
        self.leg_start: np.ndarray | None = None
        if position is not None:
            self._start_leg(position)

    @property
    def leg_target(self) -> np.ndarray:
        """What the robot is driving to: the next boot point, else the simulator's active target."""
        return self.queue[0] if self.queue else self.targets[self.target_index]

    def _start_leg(self, position: np.ndarray) -> None:
        """A new leg from ``position`` to ``leg_target``: its own step count and straight-line count."""
        self.leg_start = position.copy()
        self.leg_length = float(np.hypot(*(self.leg_target - position)))
        self.line_steps = max(math.ceil(self.leg_length / self.step_max), 1)  # the paper's N_line
        self.leg_steps = 0
        self.history: deque[np.ndarray] = deque(maxlen=(self.params.stagnation_window or 1) + 1)
        self.recent: deque[np.ndarray] = deque(maxlen=self.line_steps)  # the trap location averages these

    def _trapped(self, position: np.ndarray, leg_target: np.ndarray) -> bool:
        to_target = float(np.hypot(*(leg_target - position)))
        if to_target <= self.step_max:
            return False
        if self.leg_steps > self.params.trap_factor * self.line_steps:
            self.trap_location = np.mean(self.recent, axis=0)  # the paper's: the last N_line positions
            return True
        window = self.params.stagnation_window
        if window is None or len(self.history) <= window:
            return False
        points = np.array(self.history)
        travelled = float(np.hypot(*np.diff(points, axis=0).T).sum())
        displacement = float(np.hypot(*(points[-1] - points[0])))
        progress = float(np.hypot(*(leg_target - points[0]))) - to_target
        if displacement <= 0.3 * travelled + _TINY and progress <= 0.3 * travelled + _TINY:
            self.trap_location = points.mean(axis=0)  # where it stagnated, not the whole approach
            return True
        return False

    def _on_trap(self, position: np.ndarray, goal: np.ndarray) -> None:
        """Leave a tabu disc at the trap and queue the next boot points, or fail."""
        self.traps += 1
        self.tabu.append(self.trap_location)
        if self.traps > self.params.max_traps:
            self.failed = True
            return
        manual = self.manual[self.target_index] if self.target_index < len(self.manual) else []
        if manual and not self.manual_used:
            self.manual_used = True
            self.queue = deque(p.copy() for p in manual)
        elif self.params.auto_boot:
            self.queue = deque(self._seen_search(position).find_boot_points(position, goal))
            if not self.queue:
                self.failed = True
        else:
            self.failed = True
        self._start_leg(position)

    # -- one step -----------------------------------------------------------------------------------------

    def command(self, obs: Observation) -> Command:
        position = obs.position
        if obs.target_index != self.target_index:
            self._new_target(obs.target_index, position)
        if self.leg_start is None:
            self._start_leg(position)
        if self.failed:
            return Command(np.zeros(2), "failed")
        goal = obs.target
        while self.queue and np.hypot(*(self.queue[0] - position)) < self.boot_tolerance:
            self.queue.popleft()  # boot point reached: the next leg starts here
            self._start_leg(position)

        self.leg_steps += 1
        self.history.append(position.copy())
        self.recent.append(position.copy())
        if self._trapped(position, self.leg_target):
            self._on_trap(position, goal)
            if self.failed:
                return Command(np.zeros(2), "failed")
        leg_target = self.leg_target

        eta = self.scaled_eta(self.leg_length)
        forces, nearest = self._force_and_nearest(position[None], obs.t, leg_target, eta)
        force = forces[0]
        norm = math.hypot(force[0], force[1])
        mode = "boot_point" if self.queue else "attract"
        if norm <= _TINY:
            return Command(np.zeros(2), mode)
        direction = force / norm
        to_target = float(np.hypot(*(leg_target - position)))
        allowed = float(self._clearance_steps(nearest, np.array([to_target]))[0])
        if self.params.adaptive_step:
            turned_back = self.last_direction is not None and float(direction @ self.last_direction) < 0
            self.step = (
                max(self.step_min, 0.5 * self.step) if turned_back else min(1.2 * self.step, self.step_max)
            )
            step = min(self.step, allowed)
        else:
            step = allowed
        self.last_direction = direction
        return Command(direction * (step / self.dt), mode)

    # -- automatic boot points ----------------------------------------------------------------------------

    def _seen_search(self, position: np.ndarray) -> BootPointPlanner:
        """The planner that searches for boot points: this one, or with ``sensing_range`` one that knows
        only the static obstacles within range of ``position`` (its clusters, doors and rollout see
        nothing else; it shares the tabu discs)."""
        if self.params.sensing_range is None:
            return self
        from apfcli.engine.world import World

        seen = self.seen_scenario(self.seen_obstacles(position))
        search = type(self)(World(seen), seen, self.params)
        search.tabu = self.tabu
        return search

    def _ensure_clusters(self) -> None:
        """Union the inflated static obstacles once (shapely, off the hot path: only at the first trap)."""
        if self._clusters is not None:
            return
        import shapely
        from shapely.geometry import Point as ShapelyPoint
        from shapely.geometry import Polygon as ShapelyPolygon

        shapes = [
            ShapelyPoint(c.center).buffer(c.radius + self.inflation, quad_segs=8)
            for _, c in self.scenario.static_circles()
        ]
        shapes += [
            ShapelyPolygon(points).buffer(self.inflation, quad_segs=8)
            for _, points in self.scenario.static_polygons()
        ]
        clusters: list[_Cluster] = []
        if shapes:
            union = shapely.union_all(shapes)
            for polygon in getattr(union, "geoms", [union]):
                if polygon.geom_type != "Polygon" or polygon.is_empty:
                    continue
                ring = np.asarray(polygon.exterior.coords)[:-1]
                hull = np.asarray(polygon.convex_hull.simplify(0.25 * self.inflation).exterior.coords)[:-1]
                centroid = np.asarray(polygon.centroid.coords)[0]
                clusters.append(_Cluster(ring, hull, centroid))
        self._clusters = clusters
        if clusters:
            starts = np.concatenate([c.ring for c in clusters])
            ends = np.concatenate([np.roll(c.ring, -1, axis=0) for c in clusters])
            owner = np.concatenate([np.full(len(c.ring), i) for i, c in enumerate(clusters)])
            self._cluster_edges = (starts, ends, owner)
            lows = np.array([c.ring.min(axis=0) for c in clusters])
            highs = np.array([c.ring.max(axis=0) for c in clusters])
            centres = 0.5 * (lows + highs)
            radii = np.array(
                [np.hypot(*(c.ring - m).T).max() for c, m in zip(clusters, centres, strict=True)]
            )
            count = np.array([len(c.ring) for c in clusters])
            self._cluster_discs = (centres, radii, np.cumsum(count) - count, count)

    def _clusters_around(self, *points: np.ndarray) -> list[_Cluster]:
        """The clusters whose bounding disc holds one of ``points``: a ring winds round no point outside
        its bounding disc (each edge subtends less than π there, and the turns sum to 0 up to rounding,
        far from the π that ``_enclosed`` tests), so the other clusters enclose none of them."""
        if not self._clusters:
            return []
        centres, radii, _, _ = self._cluster_discs
        around = np.zeros(len(centres), dtype=bool)
        for point in points:
            around |= np.hypot(*(centres - point).T) <= radii + _REACH_SLACK
        return [self._clusters[i] for i in np.flatnonzero(around)]

    def _visible(self, a: np.ndarray, b: np.ndarray) -> bool:
        """The straight hop a -> b keeps the robot centre outside every inflated static obstacle.

        Only the circles within the inflation (+ the band) of the hop are looked at, with the walls and
        polygons: a circle further away cannot bring the hop's clearance below the inflation. Their
        segment distances may round otherwise than the whole world's in the last bits, so a clearance in
        the band round the threshold is computed again over every obstacle.
        """
        near = self._near
        if not near.local:
            clearance, _ = self.world.static.sweep(a, b)
            return clearance - self.inflation >= -_TINY
        clearance, _ = near.rest.sweep(a, b)
        circles = near.near_segment(a, b, self.inflation + _BAND)
        if len(circles):
            gaps = segment_point_distance(a, b, near.centres[circles]) - near.radii[circles]
            clearance = min(clearance, float(gaps.min()))
        if abs(clearance - self.inflation + _TINY) < _BAND:
            clearance, _ = self.world.static.sweep(a, b)
        return clearance - self.inflation >= -_TINY

    def _blocking(self, a: np.ndarray, b: np.ndarray) -> list[int]:
        """Clusters whose inflated boundary the segment a -> b crosses."""
        if self._cluster_edges is None:
            return []
        starts, ends, owner = self._cluster_edges
        # A cluster's ring lies in its bounding disc: a cluster whose disc is further than the slack from
        # the hop has no edge within _TINY of it, and is left out.
        centres, radii, first, count = self._cluster_discs
        reached = np.flatnonzero(segment_point_distance(a, b, centres) - radii <= _REACH_SLACK)
        if not len(reached):
            return []
        lengths = count[reached]
        edges = np.repeat(first[reached] - np.cumsum(lengths) + lengths, lengths) + np.arange(lengths.sum())
        gaps = segment_segment_distance(a, b, starts[edges], ends[edges])
        if ((gaps > 0) & (gaps < _TINY + _BAND)).any():  # rounding of the subset could matter: all edges
            edges = np.arange(len(starts))
            gaps = segment_segment_distance(a, b, starts, ends)
        return sorted({int(i) for i in owner[edges[gaps <= _TINY]]})

    def _free(self, points: np.ndarray) -> np.ndarray:
        """Points inside the walls with a planning clearance of at least the safety margin, off tabu discs."""
        if len(points) == 0:
            return np.zeros(0, dtype=bool)
        clearance = self._near.min_distance(points) - self.inflation
        ok = clearance >= self.params.safety_margin
        for centre in self.tabu:
            # The disc is open: a point on its edge (the first fallback ring) is outside.
            ok &= np.hypot(points[:, 0] - centre[0], points[:, 1] - centre[1]) >= self.tabu_radius - _TINY
        return ok

    @staticmethod
    def _turns(ring: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bearings of the ring's vertices from ``origin`` and the signed angle each edge subtends."""
        relative = ring - origin
        angles = np.arctan2(relative[:, 1], relative[:, 0])
        return angles, (np.diff(np.append(angles, angles[0])) + math.pi) % (2 * math.pi) - math.pi

    def _enclosed(self, point: np.ndarray, cluster: _Cluster) -> bool:
        """Whether the cluster's outer ring winds round ``point`` (a free point: then it is in a hole)."""
        return abs(self._turns(cluster.ring, point)[1].sum()) > math.pi

    def _tangent_candidates(self, origin: np.ndarray, cluster: _Cluster) -> np.ndarray:
        """The cluster's extreme tangent points seen from ``origin``, pushed outward; its hull vertices."""
        angles, turns = self._turns(cluster.ring, origin)
        if abs(turns.sum()) > math.pi:
            return np.empty((0, 2))  # the cluster winds round the origin: no tangent leaves it
        unwrapped = angles[0] + np.concatenate([[0.0], np.cumsum(turns[:-1])])
        extremes = ((int(unwrapped.argmax()), 1.0), (int(unwrapped.argmin()), -1.0))
        # Between the two tangent points: the middle of a cup's mouth or of a door, where a goal-aware
        # repulsion (n > 1) lets the robot in although both sides repel (Ge & Cui's GNRON property).
        out = [0.5 * (cluster.ring[extremes[0][0]] + cluster.ring[extremes[1][0]])]
        for index, side in extremes:
            tangent_point = cluster.ring[index]
            ray = tangent_point - origin
            ray /= max(float(np.hypot(*ray)), _TINY)
            outward = side * np.array([-ray[1], ray[0]])  # away from the cluster's side of the tangent ray
            for along, across in ((0.0, 1.0), (1.0, 1.0), (0.5, 0.5), (0.0, 0.5)):
                out.append(tangent_point + self.push * (across * outward + along * ray))
        away = cluster.hull - cluster.centroid
        away /= np.maximum(np.hypot(away[:, 0], away[:, 1]), _TINY)[:, None]
        out.extend(cluster.hull + self.push * away)
        return np.array(out)

    def find_boot_points(self, start: np.ndarray, goal: np.ndarray) -> list[np.ndarray]:
        """Boot points leading from ``start`` to a place that sees ``goal``; [] when nothing qualifies.

        The chains, in order: A* over tangent points of the clusters in the way (§4 steps 1-4), with the
        rollout on the same search with the doors of those clusters added, then the ring fallback's
        points (step 6). Without the rollout the first chain is taken (the paper has no rollout); with it,
        the first whose rollout arrives (step 5), else the first after all: the rollout is a short-sighted
        model of the robot, and giving up on its word alone would end runs that the real one finishes.
        """
        self._ensure_clusters()
        start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        if any(
            self._enclosed(goal, c) != self._enclosed(start, c) for c in self._clusters_around(start, goal)
        ):
            return []  # a wall ring separates the robot from the goal: no boot point can help
        first: list[np.ndarray] | None = None
        for tried, chain in enumerate(self._chains(start, goal)):
            if not self.params.rollout:
                return chain
            if first is None:
                first = chain
            if tried >= _MAX_ROLLOUTS:
                break
            if self.rollout_arrives(start, chain, goal):
                return chain
        return first or []

    def _chains(self, start: np.ndarray, goal: np.ndarray) -> Iterator[list[np.ndarray]]:
        """Candidate boot-point chains, best first (see ``find_boot_points``)."""
        tangents = self._search(start, goal, doors=False)
        if tangents is not None:
            yield tangents
        if self.params.rollout:
            with_doors = self._search(start, goal, doors=True)
            if with_doors is not None and not _same_chain(with_doors, tangents):
                yield with_doors
            yield from ([point] for point in self._ring_points(start, goal))
        elif tangents is None:
            yield from ([point] for point in self._ring_points(start, goal, best_only=True))

    def _search(self, start: np.ndarray, goal: np.ndarray, doors: bool) -> list[np.ndarray] | None:
        """A* from ``start`` over candidate points to one that sees ``goal``: every hop free in a straight
        line, every point free and off the tabu discs; the chain with its door middles, or None."""
        counter = 0
        frontier: list[tuple[float, int, float, np.ndarray, tuple]] = [
            (float(np.hypot(*(goal - start))), counter, 0.0, start, ())
        ]
        expanded: list[np.ndarray] = []
        while frontier and len(expanded) < _MAX_EXPANSIONS:
            _, _, cost, point, chain = heapq.heappop(frontier)
            if any(np.hypot(*(point - seen)) < 0.25 * self.push for seen in expanded):
                continue
            expanded.append(point)
            if chain and self._visible(point, goal):
                chain = self._pruned([np.array(p) for p in chain], start)
                return self._through_gaps(chain, start, goal, exits=doors)
            blocking = self._blocking(point, goal)
            if not blocking:
                continue  # no cluster in the way, yet not visible: a wall or a grazing segment
            candidates = [self._tangent_candidates(point, self._clusters[i]) for i in blocking]
            if doors:
                candidates.append(self._door_candidates(blocking))
            candidates = np.concatenate(candidates)
            candidates = candidates[self._free(candidates)]
            for candidate in candidates:
                if not self._visible(point, candidate):
                    continue
                hop = float(np.hypot(*(candidate - point)))
                counter += 1
                total = cost + hop
                heapq.heappush(
                    frontier,
                    (
                        total + float(np.hypot(*(goal - candidate))),
                        counter,
                        total,
                        candidate,
                        (*chain, tuple(candidate)),
                    ),
                )
        return None

    # -- doors --------------------------------------------------------------------------------------------

    def _door_candidates(self, clusters: list[int]) -> np.ndarray:
        """Points in front of the doors of ``clusters``: ρ0 + margin from each door's middle on either side,
        along the way through (so that the robot meets the door head on)."""
        doors = self._ensure_doors()
        rows = [doors[i] for i in clusters if len(doors[i])]
        return np.concatenate(rows) if rows else np.empty((0, 2))

    def _ensure_doors(self) -> list[np.ndarray]:
        """Per cluster, the candidates of its doors: gaps narrower than 2(ρ0 + margin) between it and
        another cluster or a workspace wall (wider gaps leave room for the pushed tangent points)."""
        if self._doors is not None:
            return self._doors
        import shapely
        from shapely.geometry import Polygon as ShapelyPolygon
        from shapely.ops import nearest_points

        clusters = self._clusters or []
        per_cluster: list[list[np.ndarray]] = [[] for _ in clusters]
        widest = 2 * self.push
        polygons = [ShapelyPolygon(c.ring) for c in clusters]

        def add(owners: tuple[int, ...], near: np.ndarray, far: np.ndarray) -> None:
            width = float(np.hypot(*(far - near)))
            if not 0.0 < width < widest:
                return
            across = (far - near) / width
            through = np.array([-across[1], across[0]])
            middle = 0.5 * (near + far)
            if self._near.min_distance(middle[None])[0] - self.inflation < 0.45 * width:
                return  # something else lies in the gap (a wall's end beside another cluster)
            # Not the middle itself: a hop through the door gets it, and the door's far end, from
            # ``_through_gaps``.
            points = np.array([middle + self.push * through, middle - self.push * through])
            for owner in owners:
                per_cluster[owner].append(points)

        # The pairs closer than ``widest``: an STR tree gives those within it (+ the slack), the exact
        # distance keeps those closer than it; every other pair is further than widest.
        shapes = np.array(polygons, dtype=object)
        close: list[list[int]] = [[] for _ in polygons]
        if len(shapes):
            first, second = shapely.STRtree(shapes).query(shapes, "dwithin", widest + _REACH_SLACK)
            keep = second > first
            first, second = first[keep], second[keep]
            keep = shapely.distance(shapes[first], shapes[second]) < widest
            for i, j in sorted(zip(first[keep].tolist(), second[keep].tolist(), strict=True)):
                close[i].append(j)
        for i in range(len(polygons)):
            for j in close[i]:
                near, far = nearest_points(polygons[i], polygons[j])
                add((i, j), np.array(near.coords[0]), np.array(far.coords[0]))
            # The walls: the box the robot centre can reach (the workspace shrunk by the inflation).
            ring = clusters[i].ring
            xmin, ymin, xmax, ymax = self.world.bounds + self.inflation * np.array([1, 1, -1, -1])
            for axis, extreme, wall in (
                (0, ring[:, 0].argmin(), xmin),
                (0, ring[:, 0].argmax(), xmax),
                (1, ring[:, 1].argmin(), ymin),
                (1, ring[:, 1].argmax(), ymax),
            ):
                near = ring[extreme].copy()
                far = near.copy()
                far[axis] = wall
                if (wall - near[axis]) * (near[axis] - ring[:, axis].mean()) > 0:  # the wall lies outside
                    add((i,), near, far)
        self._doors = [np.concatenate(rows) if rows else np.empty((0, 2)) for rows in per_cluster]
        return self._doors

    # -- the rollout --------------------------------------------------------------------------------------

    def rollout_arrives(self, start: np.ndarray, chain: list[np.ndarray], goal: np.ndarray) -> bool:
        """Whether the rollout from ``start`` through ``chain`` arrives at ``goal`` (see ``rollout``)."""
        return self.rollout(start, chain, goal).outcome == "arrived"

    def rollout(self, start: np.ndarray, chain: list[np.ndarray], goal: np.ndarray) -> Rollout:
        """The planner's own discrete APF run from ``start`` through ``chain`` to ``goal`` (§4 step 5).

        The field and §4's step rule of ``command`` (the clearance-limited step, halved after a turn of
        more than 90°), against the static obstacles only: a moving disc frozen where it is now says
        nothing about later. Each leg must come within the boot tolerance of its end within
        ``trap_factor`` times its straight-line steps (else the count rule would declare a trap), and the
        robot must not enter a tabu disc that it has been out of (it starts in the newest one).
        """
        position = np.asarray(start, dtype=float).copy()
        path = [position.copy()]
        tabu = np.array(self.tabu).reshape(-1, 2)
        been_out = np.zeros(len(tabu), dtype=bool)
        step, last = self.step_max, None
        for target in [*chain, goal]:
            target = np.asarray(target, dtype=float)
            length = float(np.hypot(*(target - position)))
            eta = self.scaled_eta(length)
            limit = int(self.params.trap_factor * max(math.ceil(length / self.step_max), 1))
            for _ in range(limit + 1):
                to_target = float(np.hypot(*(target - position)))
                if to_target < self.boot_tolerance:
                    break
                inside = np.hypot(tabu[:, 0] - position[0], tabu[:, 1] - position[1]) < self.tabu_radius
                if (inside & been_out).any():
                    return Rollout("tabu", np.array(path))  # back into a trap it had left
                been_out |= ~inside
                forces, nearest = self._force_and_nearest(position[None], 0.0, target, eta, moving=False)
                norm = math.hypot(*forces[0])
                if norm <= _TINY:
                    return Rollout("stalled", np.array(path))  # a stationary point of the field
                direction = forces[0] / norm
                allowed = float(self._clearance_steps(nearest, np.array([to_target]))[0])
                if self.params.adaptive_step:
                    turned_back = last is not None and float(direction @ last) < 0
                    step = max(self.step_min, 0.5 * step) if turned_back else min(1.2 * step, self.step_max)
                    allowed = min(step, allowed)
                last = direction
                position = position + allowed * direction
                path.append(position.copy())
            else:
                return Rollout("trapped", np.array(path))  # the leg's count rule would fire
        return Rollout("arrived", np.array(path))

    def _pruned(self, chain: list[np.ndarray], start: np.ndarray) -> list[np.ndarray]:
        """Drop boot points that lie within half a push of the previous one: they add a leg, not a way."""
        out: list[np.ndarray] = []
        previous = start
        for point in chain:
            if np.hypot(*(point - previous)) >= 0.5 * self.push or point is chain[-1]:
                out.append(point)
                previous = point
        return out

    def _through_gaps(
        self, chain: list[np.ndarray], start: np.ndarray, goal: np.ndarray, exits: bool = False
    ) -> list[np.ndarray]:
        """Add the middle of every passage narrower than 2ρ0 that a hop goes through as a boot point, and
        with ``exits`` the point where the passage ends on the far side too.

        Both sides of a door repel the robot, and with the target beyond the door the repulsion grows with
        the distance to it (ρ_g^n): an APF stalls in front of a door that a straight hop passes. Aimed at
        the door's middle, the goal-aware repulsion vanishes there (n > 1) and the robot goes through. Out
        of a narrow door's middle towards a point ρ0 beyond it, the jambs' repulsion (now at ρ_g ≈ ρ0)
        pushes the robot back into the middle: aimed at the door's far end instead, it stays weak.
        """
        out: list[np.ndarray] = []
        previous = start
        for point in [*chain, goal]:
            middle = self._gap_middle(previous, point, centred=exits)
            if middle is not None:
                out.append(middle)
                exit_point = self._gap_exit(middle, point) if exits else None
                if exit_point is not None:
                    out.append(exit_point)
            if point is not goal:
                out.append(point)
            previous = point
        return out

    def _gap_middle(self, a: np.ndarray, b: np.ndarray, centred: bool = False) -> np.ndarray | None:
        """The middle of the narrowest passage on the hop a -> b, if both its sides lie within ρ0; with
        ``centred``, half-way along the passage's narrowest stretch too (a door in a thick wall is as
        narrow all through it, and its first narrowest point is where the jambs push the robot back)."""
        hop = b - a
        length = float(np.hypot(*hop))
        if length <= 2 * self.boot_tolerance:
            return None
        fractions = np.linspace(0.0, 1.0, max(int(length / (0.5 * self.inflation)), 2) + 1)
        samples = a[None] + fractions[:, None] * hop
        clearance = self._near.min_distance(samples) - self.inflation
        narrowest = int(clearance.argmin())
        if clearance[narrowest] >= self.params.rho0:
            return None
        if centred:
            level = clearance[narrowest] + 0.1 * self.inflation
            last = narrowest
            while last + 1 < len(clearance) and clearance[last + 1] <= level:
                last += 1
            samples[narrowest] = 0.5 * (samples[narrowest] + samples[last])
        across = np.array([-hop[1], hop[0]]) / length
        offsets = np.linspace(0.0, self.params.rho0, 33)
        ends = []
        for side in (1.0, -1.0):
            line = samples[narrowest][None] + side * offsets[:, None] * across
            blocked = np.flatnonzero(self._near.min_distance(line) - self.inflation <= 0)
            if len(blocked) == 0:
                return None  # open on this side: not a passage
            ends.append(side * offsets[blocked[0]])
        middle = samples[narrowest] + 0.5 * (ends[0] + ends[1]) * across
        near_end = min(np.hypot(*(middle - a)), np.hypot(*(middle - b))) < 2 * self.boot_tolerance
        return None if near_end else middle

    def _gap_exit(self, middle: np.ndarray, towards: np.ndarray) -> np.ndarray | None:
        """Where the passage round ``middle`` ends on the way to ``towards``: the first point along the
        line with a clearance of at least the door's half-width plus the inflation (clear of the jambs'
        rounded corners), if it lies more than a boot tolerance before ``towards``."""
        ahead = towards - middle
        length = float(np.hypot(*ahead))
        if length <= 2 * self.boot_tolerance:
            return None
        half_width = float(self._near.min_distance(middle[None])[0]) - self.inflation
        distances = np.arange(self.boot_tolerance, length - self.boot_tolerance, 0.25 * self.inflation)
        samples = middle[None] + distances[:, None] * (ahead / length)
        clearance = self._near.min_distance(samples) - self.inflation
        beyond = np.flatnonzero(clearance >= half_width + self.inflation)
        return samples[beyond[0]] if len(beyond) else None

    def _ring_fallback(self, start: np.ndarray, goal: np.ndarray) -> list[np.ndarray]:
        """The best ring point (step 6), as a chain of one, or []."""
        best = next(self._ring_points(start, goal, best_only=True), None)
        return [] if best is None else [best]

    def _ring_points(
        self, start: np.ndarray, goal: np.ndarray, best_only: bool = False
    ) -> Iterator[np.ndarray]:
        """Free points visible from ``start`` on rings of radius 2^k ρ0 round the last trap (16 angles),
        ring by ring, each ring's best first (least |q − B| + |B − goal|)."""
        centre = self.tabu[-1] if self.tabu else start
        angles = np.linspace(0.0, 2 * math.pi, _RING_ANGLES, endpoint=False)
        unit = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        xmin, ymin, xmax, ymax = self.world.bounds
        largest = max(xmax - xmin, ymax - ymin)
        radius = self.params.rho0
        while radius <= largest:
            ring = centre[None] + radius * unit
            ring = ring[self._free(ring)]
            visible = [p for p in ring if self._visible(start, p)]
            scores = [float(np.hypot(*(p - start)) + np.hypot(*(goal - p))) for p in visible]
            for index in np.argsort(scores, kind="stable"):
                yield visible[int(index)]
                if best_only:
                    return
            radius *= 2


def _same_chain(a: list[np.ndarray] | None, b: list[np.ndarray] | None) -> bool:
    return (
        a is not None
        and b is not None
        and len(a) == len(b)
        and all(np.array_equal(p, q) for p, q in zip(a, b, strict=True))
    )
