"""`potential-flow`: paper 000 (Hu, Li & Cao 2017), APF improved by potential-flow theory (ALGORITHMS §2, §6).

The robot follows the streamlines of a 2-D potential flow: a **sink** at the active target, the obstacles as
bodies the flow goes round, **vortices** against stagnation ("local minima"), **doublets** for moving
obstacles.  Conventions are ALGORITHMS §0 (conjugate velocity ``c = u - iv``, ``Gamma > 0`` clockwise) and
:mod:`apfcli.flow`.  Every planner plans for the robot centre against obstacles inflated by the robot radius
plus ``safety_margin`` (§6.1).

**Heading and speed** (§2.9 mode B, §6.5): the heading is the flow direction with ``M_W = 1``; the speed is
``max_speed * M_W``, ``M_W = 1 - exp(-k1 |z - z_e|^(1+eps))`` (§2.3): the robot brakes into each target (its
sink) and the heading cannot orbit the sink.  The simulator then applies ``max_accel`` and ``max_turn_rate``.

**Obstacle models** (``obstacle_model``, §6.3):

* ``panels`` (**the default**, measured below): the free space (the box shrunk by the inflation minus the
  union of the inflated static obstacles, concave corners rounded by ``corner_radius``; obstacles fused with
  a wall become part of the outer boundary, §6.9) is bounded by constant-strength source panels
  (:class:`apfcli.flow.panels.PanelModel`, exact flux collocation) with one point vortex inside each free
  body, a sink at the target and a compensating source at the robot's position at the start of each leg.
  The coupled system is LU-factored once at construction; a leg costs one back-substitution
  (``set_target``), a step one vectorized sum over the panels.  Every inflated boundary, walls included, is
  a streamline and the field is harmonic, so it has no interior minima: every streamline leaving the robot
  ends at the sink or at one of finitely many saddles.  The leg's departure direction is chosen by
  *shooting* (§6.9): ``shooting_directions`` streamlines are integrated from the source at once and the
  robot leaves along the shortest one that reaches the target (a symmetric start no longer rides the
  dividing streamline into a stagnation point, and a door facing away is found).  Panels are graded along
  long straight edges (``panel_length`` at corners and arcs, up to 8x in the middle of walls), and a large
  scene gets longer panels (``max_panels``), so that set-up stays below a second.
* ``ellipses`` (the paper's own model): circles stay cylinders (circle theorem, §2.1); a static polygon is
  split into convex pieces (Hertel-Mehlhorn, :mod:`apfcli.flow.decompose`), each inflated piece gets its
  minimum-area enclosing ellipse (§2.6, a Zhukovsky ellipse); model ellipses whose real shapes touch once
  inflated (no passage between them) are merged into one enclosing ellipse (§2.8 limitation: otherwise the
  flow leaks through the union) unless the merge would swallow the start or a target; ellipses with a real
  passage between them stay apart, so the passage stays open.  The pieces of one polygon always touch, so
  in practice a polygon ends up as one ellipse, and stays in pieces only where that ellipse would swallow
  the start or a target (a cup round the robot): the split is what makes that exception possible.  The bodies are superposed with the weights
  λ of §2.8 eq 11-12 (the sink counted once).  Walls (§6.2): a short-range barrier removes the flow's
  component towards a wall within ``wall_range`` of it (the sink alone always points into the box, so only
  obstacle and vortex terms are ever cut; images of the sink would change nothing at a plain wall and leak
  where obstacles touch it).  A point just inside a body (a discrete step) sees the flow of its mirror
  point outside; deeper points leave that body out.

**Moving discs**, both models (§2.2, §2.4, §2.6): a Zhukovsky ellipse with ``B = r_j + robot radius +
margin`` and ``A = B + u_j T_h`` along the disc's velocity, rebuilt every step from the present state only
(a point inside the look-ahead ellipse but outside the inflated disc sees the disc as a circle of radius
B).  In ``ellipses`` it is one more body of the weighted superposition, with the sink's image and the exact
translating-ellipse doublet of eq 7-8 times the chasing-domain correction ``M_D`` (continuous γ taper).
In ``panels`` it is the exact flow round an ellipse moving at ``U`` through a uniform stream ``V``, with
``V`` the panel field at its centre: ``d_V - M_D d_U`` (circle theorem of the stream plus the paper's
doublet).  ``chasing_domain: false`` drops ``M_D``: the robot is drawn into the obstacle's wake (Fig. 4a).

**Vortices** (§2.7, §6.4; ``vortex: auto | always | off``; explicit ``circulations`` per obstacle index,
always on, for the paper's Fig. 3; the field is ``i Gamma/(L (z - z_c))``).  ``auto``: in ``ellipses`` the
rear-shadow rule of §2.7 (robot within ``shadow_angle`` of a body's rear axis and closer than
``shadow_range`` half-widths, or the flow stagnating); in ``panels`` a body's circulation (the vortex of
§6.3) is switched on where stagnation actually occurs (escapes, below) or, on the rare leg whose shooting
finds no streamline to the target, §6.9's rule (the bodies that block the straight line); shooting breaks
the symmetric stagnation that §6.9 used circulation for, without bending every streamline.  Automatic
vortices are latched until the robot has passed the body.  Sign: towards the side with more free space
(sphere-traced gaps in the real geometry; ties go left, ``Gamma > 0``).  Strength ``f * 2 U a`` (``U`` the
sink speed at the body, ``a`` its half-width across the line, ``f = circulation_fraction``): below ``2 U a``
the stagnation points stay on the body and no closed streamline forms.  A merged body takes the mean of its
members' explicit Γ (the λ-weighted sum of §2.8 gives touching bodies about that effective strength).

**Safety at run time** (§2.9 overshoot, §6.9): a guard acts on the desired velocity against the real static
geometry (every circle, polygon edge and wall): the approach towards each inflated boundary is capped at
half the remaining gap per step (with ``max_accel``, also at the braking speed), so the robot slides along
the boundary instead of crossing it; moving discs cap the relative approach speed at the gap over
``moving_guard_time`` (when a disc pushes the robot against a wall, a fan search finds the velocity that
slips out sideways); the static constraints always win, and the step is capped at half the true
clearance, so the swept step keeps half of it: a static collision is impossible by construction, whatever
the field does.  With turn-rate or acceleration limits the guard checks the velocity the simulator's
limits will actually produce (the robot's known kinematics) and scales the wish down until that keeps the
constraints.  Stagnation (flow speed below ``stagnation_ratio`` of the sink's own for half of
``stagnation_time``, or over that window an oscillation in place or a robot pinned by the guard) triggers
an escape, mode ``vortex``: ``panels`` first relaunches the leg from the robot (new source, new shot), then
puts a vortex on the nearest body; ``ellipses`` puts a vortex on the nearest body (freer side first, then
the other side, then stronger).  A winding counter drops an automatic vortex round which the robot has
turned more than ``max_winding`` times (an orbit).  Modes: ``attract``, or ``vortex`` while a vortex or an
escape is active.

**Default model, by measurement.**  On the 48 bundled scenarios (each with its own parameters, the model
switched): ``panels`` reaches 48, median path-length ratio 1.05 (mean 1.07), no collision, never inside an
inflated obstacle; ``ellipses`` reaches 46, median 1.065 (mean 1.09), no collision: both rooms whose door
faces away from the goal stay stuck (their touching walls could only merge into one ellipse round the
robot, so they stay apart, and the weighted superposition leaks into the walls).  On the random scenes of
``benchmarks/potential_flow_robustness.py`` (seed 0): 200 static scenes, ``panels`` 100 % reached, median
ratio 1.045, ``ellipses`` 95 %, 1.047; 100 scenes with 3-7 moving discs, ``panels`` 100 %, 1.054,
``ellipses`` 100 %, 1.044; no collision of either kind.  Set-up (panels) is at most ~0.7 s on the bundled
scenes (mostly the LU of up to ~2000 panels, plus the first leg's shooting, ~0.1 s); a step is a few
vectorized operations over the panels (~40 µs at 1000 panels) and the guard.  With acceleration or
turn-rate limits the guard is best effort (the robot cannot always brake or turn in time): on 60 limited
random runs no static collision, at worst 1.3 cm into the 0.1 m margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field

from apfcli.flow import elements as fe
from apfcli.planners.base import Command, Observation, Planner, PlannerParams
from apfcli.world import point_segment_distance

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.flow.panels import PanelModel
    from apfcli.scenario import Scenario
    from apfcli.world import World

_TINY = 1e-12
_WALL_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])  # into the workspace
# Panels along long straight edges grow up to this many times `panel_length` (graded_ring).
_GRADE = 8.0
# Segments per quarter circle when inflated pieces are drawn for their ellipses (vertices on the arcs are
# pushed out by 1/cos(pi/(4*_QUAD)), 2 % of the inflation, so the chords lie outside the true rounded shape).
_QUAD = 4


class PotentialFlowParams(PlannerParams):
    obstacle_model: Literal["panels", "ellipses"] = Field(
        "panels",
        description="How static obstacles enter the flow (ALGORITHMS 6.3). `panels`: source panels on every "
        "inflated boundary, one LU per geometry, exact streamlines, no interior minima (default, measured: "
        "every bundled scenario and all 300 random ones of the robustness benchmark reached). `ellipses`: the "
        "paper's circles and Zhukovsky ellipses (convex pieces of polygons), weighted superposition (2.8); "
        "stuck in rooms whose door faces away, 95 % of the random static scenes.",
    )
    q_e: float = Field(1.0, gt=0, description="Sink strength Q_e at the active target (paper: Q_e = 1).")
    k1: float = Field(
        1.0,
        gt=0,
        description="Braking coefficient k1 (1/m) of M_W = 1 - exp(-k1 d^(1+eps)) (2.3): the speed is "
        "max_speed*M_W, so 1/k1 is the braking distance before each target.",
    )
    eps: float = Field(0.0, ge=0, description="Exponent eps of M_W (2.3); shapes the final approach speed.")
    vortex: Literal["auto", "always", "off"] = Field(
        "auto",
        description="Vortices against stagnation (2.7, 6.4). `auto`: switched on where stagnation threatens "
        "or occurs (ellipses: rear-shadow rule; both: stagnation escapes; panels: bodies blocking the line "
        "when no shot reaches the target), latched until the body is passed; `always`: on every static body; "
        "`off`: none (with ellipses the robot stalls where the paper says it would).",
    )
    circulations: dict[int, float] = Field(
        default_factory=dict,
        description="Explicit vortex strengths Gamma by obstacle index in the file (> 0 clockwise), always "
        "on, e.g. {0: 1.55, 1: 1.74} for the paper's Fig. 3; the field is i*Gamma/(L (z - z_c)).",
    )
    vortex_length: float = Field(
        1.8, gt=0, description="The paper's L_j dividing explicit Gamma (paper: 1.8)."
    )
    circulation_fraction: float = Field(
        0.5,
        gt=0,
        lt=2,
        description="f of automatic vortices: strength f*2*U*a (U sink speed at the body, a its half-width "
        "across the line); below 1 the stagnation points stay on the body, no closed streamlines (6.9). "
        "Escapes that fail again round the same body grow it (x2, then up to x4) as a last resort.",
    )
    chasing_domain: bool = Field(
        True,
        description="Chasing-domain correction M_D on moving obstacles' doublets (2.4); false shows the "
        "paper's Fig. 4a, a robot drawn along behind the obstacle.",
    )
    chasing_taper: float = Field(
        90.0,
        gt=0,
        le=90,
        description="Taper width gamma of M_D (deg): M_D goes from 1 beside the obstacle to 0 behind it over "
        "this angle (continuous form of 2.4; 90 is the paper's sin^2).",
    )
    look_ahead: float = Field(
        1.0,
        ge=0,
        description="Look-ahead time T_h (s) of moving obstacles' Zhukovsky ellipses: A = B + speed*T_h (2.6).",
    )
    weight_floor: float = Field(
        0.01, gt=0, description="Distance floor delta (m) of the weights lambda_j = (1/d_j)/sum(1/d_k) (2.8)."
    )
    shadow_angle: float = Field(
        30.0,
        gt=0,
        lt=90,
        description="`auto` with ellipses: the rear shadow (deg) about the target-body axis behind a body in "
        "which its vortex switches on (2.7).",
    )
    shadow_range: float = Field(
        3.0,
        gt=0,
        description="`auto` with ellipses: the vortex switches on within this many body half-widths (2.7).",
    )
    wall_range: float = Field(
        1.0,
        gt=0,
        description="`ellipses`: range (m) of the wall barrier, which removes the flow component into a wall "
        "closer than this (6.2).",
    )
    panel_length: float | None = Field(
        None,
        gt=0,
        description="`panels`: panel length h (m) at corners and on arcs; long straight edges are graded up "
        "to 8h. Default max(0.1, inflation/3): 0.1 m for the usual robot, the chord sag h^2/(8 rho) stays "
        "below 5 mm on the inflated corners (6.9).",
    )
    max_panels: int = Field(
        2000,
        ge=100,
        description="`panels`: upper bound on the panel count; a larger scene gets proportionally longer "
        "panels (set-up time grows like the cube of the count: ~0.4 s at 2000).",
    )
    corner_radius: float | None = Field(
        None,
        ge=0,
        description="`panels`: fillet radius (m) of the concave corners of the free space (a morphological "
        "opening that keeps the topology; 0: none); constant panels misbehave at sharp inner corners (6.9). "
        "Default 4h (0.4 m), so that panels are at most a quarter of it.",
    )
    stagnation_ratio: float = Field(
        0.05,
        gt=0,
        lt=1,
        description="Stagnation when the flow speed falls below this fraction of the sink's own speed at the "
        "robot (6.9).",
    )
    stagnation_time: float = Field(
        2.0,
        gt=0,
        description="Window (s) of the stagnation tests: an oscillation in place (net displacement below a "
        "third of the distance travelled) or a robot pinned by the guard over it, or a slow flow for half of "
        "it, triggers an escape (panels: relaunch, then a vortex; ellipses: a vortex).",
    )
    moving_guard_time: float = Field(
        0.5,
        gt=0,
        description="Guard against moving discs: the relative approach speed to a disc is capped at the gap "
        "(beyond radius + inflation) over this time (s).",
    )
    max_winding: float = Field(
        1.0,
        gt=0,
        description="Turns round a body with an automatic vortex after which that vortex is dropped for the "
        "leg (winding counter against orbits, 6.9).",
    )
    shooting_directions: int = Field(
        36,
        ge=0,
        description="`panels`: departure directions tried from the compensating source at the start of each "
        "leg (streamlines integrated to the sink; the shortest clear one is taken, 6.9 'shooting'); 0: depart "
        "along the field's regular part.",
    )


def _project(
    v: np.ndarray, normals: np.ndarray, bounds: np.ndarray, sweeps: int, hard: bool = False
) -> np.ndarray:
    """Cyclic projection of ``v`` onto ``{v : n_k . v >= b_k}``, most violated constraint first.

    ``hard``: if the constraints are still violated after ``sweeps`` projections (they conflict, e.g. in a
    concave corner being pushed into), stop: ``v = 0`` satisfies every constraint with ``b <= 0``, i.e.
    every boundary the robot is not already inside.
    """
    for _ in range(sweeps):
        excess = bounds - normals @ v
        k = int(np.argmax(excess))
        if excess[k] <= 1e-12:
            return v
        v = v + excess[k] * normals[k]
    if hard and np.max(bounds - normals @ v) > 1e-9:
        return np.zeros(2)
    return v


def _fan_search(
    desired: np.ndarray,
    static_n: np.ndarray,
    static_b: np.ndarray,
    moving_n: np.ndarray,
    moving_b: np.ndarray,
    max_speed: float,
    directions: int = 48,
) -> np.ndarray:
    """Best velocity among a fan of candidates (48 directions x 4 speeds, the desired one, rest): first the
    static constraints (hard), then the least violation of the moving-disc ones, then the nearest to the
    desired velocity.  A disc pushing the robot against a wall then makes it slip out sideways instead
    of stopping (where the cyclic projection, static constraints winning, would stop it)."""
    angles = 2.0 * np.pi * np.arange(directions) / directions
    ring = np.column_stack([np.cos(angles), np.sin(angles)])
    speeds = max_speed * np.array([1.0, 0.6, 0.3, 0.1])
    candidates = np.concatenate(
        [(ring[None] * speeds[:, None, None]).reshape(-1, 2), desired[None], np.zeros((1, 2))]
    )
    static_ok = np.all(candidates @ static_n.T >= static_b - 1e-9, axis=1)
    violation = np.maximum(moving_b[None, :] - candidates @ moving_n.T, 0.0).sum(axis=1)
    distance = np.hypot(*(candidates - desired).T)
    score = np.where(static_ok, 0.0, 1e6) + 1e3 * np.round(violation, 6) + distance
    return candidates[int(np.argmin(score))]


def _unit(c: np.ndarray) -> np.ndarray:
    """Unit velocity vectors (complex ``u + iv``) of conjugate velocities ``c``; 0 where undefined."""
    flow = np.conj(c)
    size = np.abs(flow)
    good = np.isfinite(size) & (size > _TINY)
    return np.where(good, flow / np.where(good, size, 1.0), 0.0)


# ------------------------------------------------------------------------------------------------------------
# static geometry queries shared by the guard, the bodies and the shooting
# ------------------------------------------------------------------------------------------------------------


class StaticQuery:
    """The real static geometry (circles, polygon edges, walls) as constraint pieces, vectorized.

    One call per step gives every piece's distance and outward unit normal at the robot; the per-obstacle
    distances (columns: circles then polygons, the world's order) follow by a reduction.
    """

    def __init__(self, world: World):
        static = world.static
        self.centres = static.circle_centers
        self.radii = static.circle_radii
        self.edge_start = static.edge_start
        self.edge_end = static.edge_end
        self.polygon_first = static.polygon_edges[:, 0] if static.n_polygons else np.empty(0, dtype=int)
        self.n_circles = static.n_circles
        self.n_polygons = static.n_polygons
        self.bounds = world.bounds
        self.static = static

    def pieces(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Distances (K,), outward normals (K, 2) of every circle, edge and wall, and per-obstacle
        distances (C + P,) at one point."""
        gaps, normals = [], []
        per_obstacle = []
        if self.n_circles:
            diff = position - self.centres
            norm = np.hypot(diff[:, 0], diff[:, 1])
            gap = norm - self.radii
            gaps.append(gap)
            normals.append(diff / np.maximum(norm, _TINY)[:, None])
            per_obstacle.append(gap)
        if len(self.edge_start):
            d, closest = point_segment_distance(position[None], self.edge_start, self.edge_end)
            diff = position - closest[0]
            gaps.append(d[0])
            normals.append(diff / np.maximum(d[0], _TINY)[:, None])
            per_obstacle.append(np.minimum.reduceat(d[0], self.polygon_first))
        xmin, ymin, xmax, ymax = self.bounds
        x, y = position
        gaps.append(np.array([x - xmin, xmax - x, y - ymin, ymax - y]))
        normals.append(_WALL_NORMALS)
        obstacles = np.concatenate(per_obstacle) if per_obstacle else np.empty(0)
        return np.concatenate(gaps), np.concatenate(normals), obstacles

    def min_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (N,) from points to the nearest static obstacle or wall."""
        return self.static.min_distance(points)


# ------------------------------------------------------------------------------------------------------------
# bodies: the static model shapes that can carry a vortex
# ------------------------------------------------------------------------------------------------------------


@dataclass
class Bodies:
    """Static bodies of an obstacle model: centre (vortex point), boundary ring, obstacle indices.

    ``columns`` are the bodies' obstacles as columns of :meth:`StaticQuery.pieces`'s per-obstacle
    distances, so a body's distance is that of its nearest member in the real geometry.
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
        """:meth:`half_width` of several bodies, each across its own unit direction (analytic for
        ellipses: the support function ``sqrt((A n.u1)^2 + (B n.u2)^2)`` with ``n`` across the direction)."""
        if self.axes is not None:
            semi_major, semi_minor, orientation = (a[indices] for a in self.axes)
            across = 1j * directions * np.exp(-1j * orientation)  # the normal in the ellipse's own frame
            return np.hypot(semi_major * across.real, semi_minor * across.imag)
        return np.array(
            [self.half_width(int(b), complex(d)) for b, d in zip(indices, directions, strict=True)]
        )

    def extents(self, index: int, origin: complex, direction: complex) -> tuple[float, float, float, float]:
        """Extent of the body in the frame (along, left) of ``direction`` at ``origin``."""
        ring = self.rings[index]
        w = ((ring[:, 0] + 1j * ring[:, 1]) - origin) * np.conj(direction)
        return float(w.real.min()), float(w.real.max()), float(w.imag.min()), float(w.imag.max())


# ------------------------------------------------------------------------------------------------------------
# moving obstacles (both models)
# ------------------------------------------------------------------------------------------------------------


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


def _exterior_zeta(
    zp: np.ndarray, centre: np.ndarray, r: np.ndarray, m: np.ndarray, depth_limit: float
) -> tuple[np.ndarray, np.ndarray]:
    """ζ of points ``zp`` (N, 1) for bodies (M,), and which (point, body) pairs are usable.

    A point slightly inside a body (by less than ``depth_limit``, first-order distance) is evaluated at its
    mirror image in the ζ-plane circle, ``r^2/conj(ζ)``, just outside: a robot that a discrete step took
    just inside sees the flow of the nearby exterior, which near the front stagnation point leaves the
    body (evaluating on the boundary itself would keep only the tangential flow and pin the robot there).
    Deeper points are marked unusable (the caller drops that body for them): inside a body the images are
    in the fluid.
    """
    zeta = fe.zhukovsky_inverse(zp - centre, m)
    modulus = np.abs(zeta)
    inside = modulus < r
    depth = (r - modulus) * np.abs(fe.zhukovsky_jacobian(zeta, m))
    shallow = inside & (depth <= depth_limit) & (modulus > _TINY)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(shallow, r * r / np.conj(np.where(shallow, zeta, 1.0)), zeta)
    usable = ~inside | shallow
    return zeta, usable


def _moving_disturbance(
    zp: np.ndarray, moving: MovingEllipses, stream: np.ndarray, params: PotentialFlowParams, depth: float
) -> np.ndarray:
    """``Σ_j (d_{V_j} - M_D d_{U_j})``: each moving ellipse in the local stream ``V_j`` (velocity vectors, the
    static field at its centre), translating at ``U_j`` (module docstring, ``panels``), at points (N, 1).

    ``d_X = -(r^2 X - m conj X)/(ζ^2 J)`` is the disturbance of the fixed ellipse in a uniform stream X
    (circle theorem in the ζ-plane) and ``-d_U`` the exact translating-ellipse doublet of §2.6 eq 7; their
    sum is the exact flow round an ellipse moving through a uniform stream.  Points inside the elongated
    ellipse see the inflated disc (a circle of radius B); points inside that are left out.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta_m = fe.zhukovsky_inverse(zp - moving.centre, moving.m)
        in_ellipse = np.abs(zeta_m) < moving.r
        r_eff = np.where(in_ellipse, moving.b, moving.r)
        m_eff = np.where(in_ellipse, 0.0, moving.m)
        zeta, usable = _exterior_zeta(zp, moving.centre, r_eff, m_eff, depth)
        denominator = zeta * zeta * fe.zhukovsky_jacobian(zeta, m_eff)
        still = -(r_eff**2 * stream - m_eff * np.conj(stream)) / denominator
        doublet = (r_eff**2 * moving.velocity - m_eff * np.conj(moving.velocity)) / denominator
        if params.chasing_domain:
            doublet = doublet * fe.chasing_correction(
                zp, moving.centre, np.angle(moving.velocity), math.radians(params.chasing_taper)
            )
        doublet = np.where(moving.velocity != 0, doublet, 0.0)
        disturbance = np.where(usable, still + doublet, 0.0)
    return np.sum(disturbance, axis=1)


# ------------------------------------------------------------------------------------------------------------
# the `ellipses` model
# ------------------------------------------------------------------------------------------------------------


class EllipseModel:
    """The paper's model: static circles/ellipses + moving ellipses, weighted superposition (§2.8 eq 12)."""

    def __init__(self, planner: PotentialFlowPlanner):
        from shapely.geometry import Point
        from shapely.geometry import Polygon as ShapelyPolygon

        from apfcli.flow.decompose import MERGE_TOLERANCE, convex_pieces, ellipse_contains, merge_ellipses

        self.planner = planner
        self.params = planner.params
        world, inflation = planner.world, planner.inflation
        static = world.static
        ellipses: list[fe.Ellipse] = []
        members: list[list[int]] = []
        for k in range(static.n_circles):
            c = static.circle_centers[k]
            radius = float(static.circle_radii[k]) + inflation
            ellipses.append(fe.Ellipse(complex(c[0], c[1]), radius, radius, 0.0))
            members.append([int(static.circle_sources[k])])
        grow = inflation / math.cos(math.pi / (4 * _QUAD))  # chords of the buffered arcs outside the arcs
        for k, polygon in enumerate(static.polygons):
            for piece in convex_pieces(polygon):
                outline = ShapelyPolygon(piece).buffer(grow, quad_segs=_QUAD)
                ellipses.append(fe.fit_ellipse(np.asarray(outline.exterior.coords)[:-1], tol=MERGE_TOLERANCE))
                members.append([int(static.polygon_sources[k])])
        keep_out = np.vstack([planner.start[None], planner.targets])

        def swallows(candidate: fe.Ellipse) -> bool:
            return bool(ellipse_contains(candidate, keep_out).any())

        # real shapes that touch once inflated leave no passage: those bodies are merged (§2.8 limitation)
        shapes = {
            int(static.circle_sources[k]): Point(*static.circle_centers[k]).buffer(static.circle_radii[k])
            for k in range(static.n_circles)
        }
        shapes.update(
            {int(static.polygon_sources[k]): ShapelyPolygon(p) for k, p in enumerate(static.polygons)}
        )

        def touching(first: list[int], second: list[int]) -> bool:
            return any(
                a == b or shapes[a].distance(shapes[b]) < 2.0 * inflation for a in first for b in second
            )

        ellipses, members = merge_ellipses(ellipses, members, refuse=swallows, touching=touching)
        self.ellipses = ellipses
        count = len(ellipses)
        self.centre = np.array([e.centre for e in ellipses], dtype=np.complex128).reshape(count)
        rm = [e.zhukovsky() for e in ellipses]
        self.r = np.array([v[0] for v in rm], dtype=float).reshape(count)
        self.m = np.array([v[1] for v in rm], dtype=np.complex128).reshape(count)
        rings = [fe.ellipse_polygon(e, 64, circumscribed=False) for e in ellipses]
        axes = tuple(
            np.array([getattr(e, name) for e in ellipses], dtype=float).reshape(count)
            for name in ("semi_major", "semi_minor", "orientation")
        )
        self.bodies = Bodies(
            self.centre.copy(), rings, [sorted(set(m)) for m in members], planner.column_of, axes
        )
        self.bounds = world.bounds
        self.depth_limit = 0.5 * inflation

    def target_mask(self, z_e: complex) -> np.ndarray:
        """Static bodies usable for a leg to ``z_e``: those that do not contain it (§2.1 requirement)."""
        if not len(self.centre):
            return np.zeros(0, dtype=bool)
        zeta_e = fe.zhukovsky_inverse(z_e - self.centre, self.m)
        return np.abs(zeta_e) > self.r

    def conjugate_velocity(
        self,
        z: np.ndarray,
        z_e: complex,
        strengths: np.ndarray,
        usable_static: np.ndarray,
        moving: MovingEllipses,
    ) -> np.ndarray:
        """``c(z)`` of §2.8 eq 12 with ``M_W = 1`` (the heading field, §6.5), walls' barrier applied.

        ``c = S' + Σ_j λ_j [I_j' + M_D,j D_j' + i G_j/(ζ_j J_j)]`` over the static and moving ellipses, with
        the ζ-plane forms of :mod:`apfcli.flow.elements` (:func:`~apfcli.flow.elements.superposed_velocity`
        is the same sum; here points inside a body or a target inside one are handled, see
        :func:`_exterior_zeta`).
        """
        params = self.params
        q = params.q_e
        zp = z.reshape(-1, 1)
        n_static = len(self.centre)
        centre = np.concatenate([self.centre, moving.centre])
        r = np.concatenate([self.r, moving.r])
        m = np.concatenate([self.m, moving.m])
        velocity = np.concatenate([np.zeros(n_static, dtype=np.complex128), moving.velocity])
        strength = np.concatenate([strengths, np.zeros(len(moving))])
        with np.errstate(divide="ignore", invalid="ignore"):
            delta_e = zp[:, 0] - z_e
            at_target = delta_e == 0
            sink = -q / np.where(at_target, 1.0, delta_e)
            if len(centre) == 0:
                c = sink
            else:
                # Moving ellipses: points inside the elongated ellipse but outside its inflated disc see the disc
                # as a plain circle of radius B (the ellipse is a look-ahead, not a body).
                n = zp.shape[0]
                r_eff = np.broadcast_to(r, (n, len(r))).copy()
                m_eff = np.broadcast_to(m, (n, len(m))).copy()
                if len(moving):
                    zeta_m = fe.zhukovsky_inverse(zp - moving.centre, moving.m)
                    in_ellipse = np.abs(zeta_m) < moving.r
                    r_eff[:, n_static:] = np.where(in_ellipse, moving.b, moving.r)
                    m_eff[:, n_static:] = np.where(in_ellipse, 0.0, moving.m)
                zeta, usable = _exterior_zeta(zp, centre, r_eff, m_eff, self.depth_limit)
                zeta_e = fe.zhukovsky_inverse(z_e - centre, m_eff)
                usable &= np.abs(zeta_e) > r_eff  # a target inside a body breaks its image system
                usable[:, :n_static] &= usable_static
                jac = fe.zhukovsky_jacobian(zeta, m_eff)
                distance = np.where(usable, fe.ellipse_distance(zeta, r_eff, m_eff), np.inf)
                lam = np.nan_to_num(np.where(usable, fe.obstacle_weights(distance, params.weight_floor), 0.0))
                terms = fe.ellipse_induced_velocity(zeta, zeta_e, r_eff, m_eff, q)
                if len(moving):
                    doublet = (r_eff**2 * velocity - m_eff * np.conj(velocity)) / (zeta * zeta * jac)
                    if params.chasing_domain:
                        doublet = doublet * fe.chasing_correction(
                            zp, centre, np.angle(velocity), math.radians(params.chasing_taper)
                        )
                    terms = terms + np.where(velocity != 0, doublet, 0.0)
                if np.any(strength != 0):
                    terms = terms + 1j * strength / (zeta * jac)
                terms = np.where(usable, terms, 0.0)
                c = sink + np.sum(lam * terms, axis=1)
            c = np.where(at_target, 0.0, c)
        return self._wall_barrier(zp[:, 0], c)

    def _wall_barrier(self, z: np.ndarray, c: np.ndarray) -> np.ndarray:
        """§6.2, short-range barrier: within ``wall_range`` of a wall (inflated), the flow's component into
        that wall is scaled by ``(gap/range)^2`` (0 at the wall, so the robot slides along it)."""
        inflation = self.planner.inflation
        xmin, ymin, xmax, ymax = self.bounds
        reach = self.params.wall_range
        u, v = c.real.copy(), -c.imag
        for gap, sign, axis in (
            (z.real - (xmin + inflation), -1.0, 0),
            ((xmax - inflation) - z.real, 1.0, 0),
            (z.imag - (ymin + inflation), -1.0, 1),
            ((ymax - inflation) - z.imag, 1.0, 1),
        ):
            keep = np.clip(gap / reach, 0.0, 1.0) ** 2
            component = u if axis == 0 else v
            scaled = np.where(component * sign > 0, component * keep, component)
            if axis == 0:
                u = scaled
            else:
                v = scaled
        return u - 1j * v


# ------------------------------------------------------------------------------------------------------------
# the `panels` model
# ------------------------------------------------------------------------------------------------------------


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
            h *= math.sqrt(count / params.max_panels) * 1.05  # coarser panels for a large scene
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

    def shoot(self, source: complex, sink: complex, gammas: np.ndarray, tolerance: float) -> complex | None:
        """§6.9 "shooting": the departure direction from the compensating source whose streamline reaches
        the sink soonest, or None when none does.

        Every streamline leaving the source ends at the sink or at a saddle, so the direction chosen at the
        source picks the streamline.  ``shooting_directions`` streamlines of the static field (moving discs
        are transient) are integrated at once (midpoint rule, steps of half the inflated clearance between
        0.1 and 1 m for the usual robot, so the cost is a few dozen vectorized evaluations); a streamline fails when it turns
        back on itself (a saddle, where the robot would oscillate), crosses a boundary or grows longer than
        the best so far.  Among the successes, those whose two neighbours also succeed are preferred, so
        that the robot is not sent along a streamline next to a dividing one.
        """
        planner = self.planner
        count = planner.params.shooting_directions
        if count <= 0:
            return None
        angles = 2.0 * np.pi * np.arange(count) / count
        radius = max(self.panel_length, 0.05)
        departure = np.exp(1j * angles)
        z = source + radius * departure
        inflation = planner.inflation

        def gap(points: np.ndarray) -> np.ndarray:
            return planner.query.min_distance(np.column_stack([points.real, points.imag])) - inflation

        h_min, h_max = max(0.1, inflation / 3.0), max(1.0, 4.0 * inflation)

        alive = gap(z) > -1e-9
        length = np.full(count, radius)
        result = np.full(count, np.inf)
        previous = departure.copy()
        xmin, ymin, xmax, ymax = planner.world.bounds
        limit = 3.0 * (xmax - xmin + ymax - ymin)
        best = np.inf
        model = self.model
        for _ in range(800):
            index = np.flatnonzero(alive)
            if not len(index):
                break
            zi = z[index]
            clearance = gap(zi)
            to_sink = np.abs(zi - sink)
            h = np.clip(0.5 * clearance, h_min, h_max)
            h = np.minimum(h, np.maximum(0.5 * to_sink, 0.02))
            d1 = _unit(model.conjugate_velocity(zi, gammas))
            d2 = _unit(model.conjugate_velocity(zi + 0.5 * h * d1, gammas))
            step = h * d2
            new = zi + step
            length[index] += h
            # success: the step passes within the tolerance of the sink
            along = np.clip(
                np.real((sink - zi) * np.conj(step)) / np.maximum(np.abs(step) ** 2, _TINY), 0.0, 1.0
            )
            reached = np.abs(zi + along * step - sink) <= tolerance
            turned = np.real(d2 * np.conj(previous[index])) < -0.2
            failed = (
                ~np.isfinite(new)
                | (np.abs(d2) < 0.5)
                | turned
                | (gap(new) < -0.02)
                | (length[index] > min(limit, best))
            )
            result[index[reached]] = length[index[reached]]
            if reached.any():
                best = min(best, float(result.min()))
            alive[index[reached | failed]] = False
            z[index] = new
            previous[index] = d2
        ok = np.isfinite(result)
        if not ok.any():
            return None
        safe = ok & np.roll(ok, 1) & np.roll(ok, -1)
        pool = safe if safe.any() else ok
        choice = int(np.argmin(np.where(pool, result, np.inf)))
        return complex(departure[choice])


# ------------------------------------------------------------------------------------------------------------
# leg state
# ------------------------------------------------------------------------------------------------------------


@dataclass
class Leg:
    """What the planner keeps for one leg (one active target): sink, source, vortices, detectors."""

    index: int
    target: complex  # the target itself
    sink: complex  # where the sink sits (the target, or the nearest model-fluid point)
    source: complex | None  # compensating source (panels)
    strengths: np.ndarray  # (B,) vortex strengths G (i G / (z - z_c)), 0 = off
    fixed: np.ndarray  # (B,) explicit or `always`, never released
    banned: np.ndarray  # (B,) dropped by the winding counter for this leg
    escapes: np.ndarray  # (B,) escape count
    winding: np.ndarray  # (B,) accumulated turns (rad) while a vortex is on
    bearing: np.ndarray  # (B,) last bearing of the robot from each body
    usable: np.ndarray  # (B,) bodies usable for this target (ellipses: not containing it)
    departure: complex | None = None  # unit direction of the leg's first steps (panels' shooting)
    departure_radius: float = 0.0  # the departure direction holds until the robot is this far from the source
    history: list = field(default_factory=list)  # (position, commanded travel) over the progress window
    slow_steps: int = 0
    relaunches: int = 0
    escape_steps: int = 0  # steps left in the escape mode after a relaunch


class PotentialFlowPlanner(Planner):
    name = "potential-flow"
    summary = (
        "Potential flow (paper 000): sink at the target, obstacles as bodies (panels or the paper's "
        "ellipses), doublets for moving discs, vortices against stagnation, a slide guard."
    )
    Params = PotentialFlowParams
    params: PotentialFlowParams

    def __init__(self, world: World, scenario: Scenario, params: PotentialFlowParams):
        super().__init__(world, scenario, params)
        self._check_circulations(scenario, params)
        self.start = np.array(scenario.robot.start, dtype=float)
        self.tolerances = [scenario.target_tolerance(i) for i in range(len(scenario.targets))]
        self.dt = scenario.sim.dt
        self.max_accel = scenario.robot.max_accel
        turn = scenario.robot.max_turn_rate
        self.max_turn = math.radians(turn) if turn is not None else None
        self.robot_radius = scenario.robot.radius
        self.query = StaticQuery(world)
        static = world.static
        # obstacle file index -> per-obstacle distance column (circles, then polygons)
        self.column_of = {int(s): k for k, s in enumerate(static.circle_sources)}
        self.column_of.update({int(s): static.n_circles + k for k, s in enumerate(static.polygon_sources)})
        self._radii = world.moving.radii
        if params.obstacle_model == "panels":
            self.panels: PanelField | None = PanelField(self)
            self.ellipses: EllipseModel | None = None
            self.bodies = self.panels.bodies
        else:
            self.panels = None
            self.ellipses = EllipseModel(self)
            self.bodies = self.ellipses.bodies
        # explicit circulations per body: the mean of its members' Γ, divided by L (module docstring)
        self.explicit = np.zeros(len(self.bodies))
        self.has_explicit = np.zeros(len(self.bodies), dtype=bool)
        for b, members in enumerate(self.bodies.members):
            values = [params.circulations[i] for i in members if i in params.circulations]
            if values:
                self.explicit[b] = float(np.mean(values)) / params.vortex_length
                self.has_explicit[b] = True
        # The first leg is known now (the start is the compensating source): prepare it with the model, so
        # that its shooting is part of the set-up rather than of the first step.
        first = 0
        while (
            first < len(self.targets) - 1
            and np.hypot(*(self.start - self.targets[first])) <= self.tolerances[first]
        ):
            first += 1
        self.leg: Leg | None = self._new_leg(first, self.start)

    @classmethod
    def scenario_problems(cls, scenario: Scenario, params: PotentialFlowParams) -> list[tuple[tuple, str]]:
        """Problems of ``params`` that only the scenario reveals, as (path under ``params``, message): a hook
        for validators (``apf validate`` could report them located, exit 2); construction raises ValueError
        on the first."""
        count = len(scenario.obstacles)
        problems: list[tuple[tuple, str]] = []
        for index in params.circulations:
            where = ("circulations", index)
            if not 0 <= index < count:
                problems.append(
                    (
                        where,
                        f"obstacle index {index} does not exist; the scenario has {count} obstacles (indices 0 to {count - 1})",
                    )
                )
            elif scenario.obstacles[index].type == "moving_disc":
                problems.append(
                    (where, f"obstacles[{index}] is a moving_disc; only static obstacles carry a vortex")
                )
        return problems

    @classmethod
    def _check_circulations(cls, scenario: Scenario, params: PotentialFlowParams) -> None:
        problems = cls.scenario_problems(scenario, params)
        if problems:
            (field_name, _), message = problems[0]
            raise ValueError(f"{field_name}: {message}")

    # --------------------------------------------------------------------------------------------------------
    # the field
    # --------------------------------------------------------------------------------------------------------

    def _moving(self, positions: np.ndarray, velocities: np.ndarray) -> MovingEllipses:
        if not len(self._radii):
            return _NO_MOVING
        return moving_ellipses(
            np.asarray(positions, dtype=float).reshape(-1, 2),
            np.asarray(velocities, dtype=float).reshape(-1, 2),
            self._radii,
            self.inflation,
            self.params.look_ahead,
        )

    def _new_leg(self, index: int, position: np.ndarray, shoot: bool = True) -> Leg:
        target = complex(*self.targets[index])
        z = complex(position[0], position[1])
        count = len(self.bodies)
        if self.panels is not None:
            sink = self.panels.sinks[index]
            source = self.panels.fluid_point(z)
            usable = np.ones(count, dtype=bool)
        else:
            sink, source = target, None
            usable = self.ellipses.target_mask(target)
        leg = Leg(
            index=index,
            target=target,
            sink=sink,
            source=source,
            strengths=np.zeros(count),
            fixed=self.has_explicit.copy(),
            banned=np.zeros(count, dtype=bool),
            escapes=np.zeros(count, dtype=int),
            winding=np.zeros(count),
            bearing=np.angle(z - self.bodies.centres) if count else np.zeros(0),
            usable=usable,
        )
        leg.strengths[self.has_explicit] = self.explicit[self.has_explicit]
        if self.params.vortex == "always":
            for b in range(count):
                if not leg.fixed[b] and usable[b]:
                    leg.strengths[b] = self._auto_strength(b, z, sink)
                    leg.fixed[b] = True
        if self.panels is not None and shoot:
            self._launch(leg, z)
        return leg

    def _launch(self, leg: Leg, z: complex) -> None:
        """Panels: the compensating source at the robot and the departure by shooting (§6.9); if no
        streamline reaches the target, `auto` adds §6.9's circulations on the blocking bodies and retries."""
        leg.source = self.panels.fluid_point(z)
        self.panels.set_leg(leg.sink, leg.source)
        tolerance = self.tolerances[leg.index]
        leg.departure = self.panels.shoot(leg.source, leg.sink, leg.strengths, tolerance)
        if leg.departure is None and self.params.vortex == "auto" and len(self.bodies):
            from apfcli.flow.panels import suggest_circulations

            suggested = suggest_circulations(
                self.panels.model, leg.source, leg.sink, self.params.q_e, self.params.circulation_fraction
            )
            free = ~leg.fixed & ~leg.banned & (suggested != 0) & (leg.strengths == 0)
            if free.any():
                leg.strengths[free] = suggested[free]
                leg.departure = self.panels.shoot(leg.source, leg.sink, leg.strengths, tolerance)
        radius = max(self.panels.panel_length, 0.05)
        leg.departure_radius = radius
        if leg.departure is not None and abs(z - leg.source) > 1e-9:
            start = leg.source + radius * leg.departure
            leg.departure = (start - z) / abs(start - z)

    def _conjugate(self, z: np.ndarray, leg: Leg, moving: MovingEllipses) -> np.ndarray:
        if self.panels is not None:
            self.panels.set_leg(leg.sink, leg.source)
            return self.panels.conjugate_velocity(z, leg.strengths, moving)
        return self.ellipses.conjugate_velocity(z, leg.sink, leg.strengths, leg.usable, moving)

    def field(self, points: np.ndarray, t: float, target_index: int = 0) -> np.ndarray:
        """Desired velocity (N, 2) before the run-time guard: the flow's heading at ``max_speed * M_W``.

        Uses the planner's current leg (its vortices) when it is for ``target_index``; otherwise a fresh
        leg starting at the robot's start (first target) or at the previous target.
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        z = points[:, 0] + 1j * points[:, 1]
        if self.leg is not None and self.leg.index == target_index:
            leg = self.leg
        else:
            origin = self.start if target_index == 0 else self.targets[target_index - 1]
            leg = self._new_leg(target_index, origin, shoot=False)
        positions, velocities = self.world.moving.state(t)
        c = self._conjugate(z, leg, self._moving(positions, velocities))
        if self.leg is not None and self.panels is not None:
            self.panels.set_leg(self.leg.sink, self.leg.source)  # restore the running leg's solution
        speed = self.max_speed * fe.speed_correction(z, leg.target, self.params.k1, self.params.eps)
        velocity = _unit(c) * speed
        return np.column_stack([velocity.real, velocity.imag])

    # --------------------------------------------------------------------------------------------------------
    # vortices
    # --------------------------------------------------------------------------------------------------------

    def _auto_strength(self, body: int, z: complex, sink: complex, sign: float | None = None) -> float:
        """``f * 2 U a`` with the sign towards the freer side (module docstring)."""
        centre = self.bodies.centres[body]
        travel = sink - z
        direction = travel / abs(travel) if abs(travel) > _TINY else 1.0 + 0j
        speed = self.params.q_e / max(abs(centre - sink), _TINY)
        magnitude = self.params.circulation_fraction * 2.0 * speed * self.bodies.half_width(body, direction)
        if sign is None:
            sign = self._freer_side(body, z, direction)
        return sign * magnitude

    def _freer_side(self, body: int, z: complex, direction: complex) -> float:
        """+1 (clockwise, pass on the left of the travel) if the left side of the body has at least as much
        free space as the right, else -1.  Free space: the least gap, over five lines across the body's
        extent along the travel, from the body to the next inflated obstacle or wall of the real geometry
        (the body's own obstacles left out), found by sphere tracing: each point advances by its distance
        to the nearest other obstacle, so a few dozen vectorized distance queries suffice."""
        along_min, along_max, left_min, left_max = self.bodies.extents(body, z, direction)
        bounds = self.world.bounds
        reach = float(np.hypot(bounds[2] - bounds[0], bounds[3] - bounds[1]))
        exclude = [self.column_of[i] for i in self.bodies.members[body] if i in self.column_of]
        along = np.tile(np.linspace(along_min, along_max, 5), 2)
        side = np.repeat([1.0, -1.0], 5)
        edge = np.where(side > 0, left_max, left_min)
        travelled = np.zeros(10)
        active = np.ones(10, dtype=bool)
        for _ in range(64):
            w = along + 1j * (edge + side * travelled)
            points = z + w * direction
            distance, _ = self.world.static.distances(np.column_stack([points.real, points.imag]))
            if exclude:
                distance[:, exclude] = np.inf
            free = distance.min(axis=1) - self.inflation
            active &= (free > 1e-3) & (travelled < reach)
            if not active.any():
                break
            travelled = np.where(active, travelled + np.maximum(free, 1e-3), travelled)
        gaps = np.minimum(travelled, reach)
        left_gap, right_gap = float(gaps[:5].min()), float(gaps[5:].min())
        return 1.0 if left_gap >= right_gap - 1e-9 else -1.0

    def _update_vortices(self, leg: Leg, z: complex, distances: np.ndarray, flow_ratio: float) -> bool:
        """§2.7 rear-shadow rule (ellipses, `auto`), release when passed, winding counter (§6.9).

        Returns whether any strength changed.
        """
        count = len(self.bodies)
        if not count:
            return False
        on = leg.strengths != 0
        rear_rule = self.params.vortex == "auto" and self.ellipses is not None
        if not on.any() and not rear_rule:
            return False
        before = leg.strengths.copy()
        centres = self.bodies.centres
        rel = z - centres
        axis = centres - leg.sink
        passed = np.real(rel * np.conj(-axis)) > 0  # on the target's side of the body
        bearing = np.angle(rel)
        leg.winding = np.where(on, leg.winding + fe.wrap_angle(bearing - leg.bearing), 0.0)
        leg.bearing = bearing
        orbit = on & ~leg.fixed & (np.abs(leg.winding) > 2 * math.pi * self.params.max_winding)
        leg.strengths[orbit] = 0.0
        leg.banned |= orbit
        leg.strengths[on & ~leg.fixed & passed] = 0.0  # released once the robot has passed the body
        if rear_rule:
            direction = axis / np.maximum(np.abs(axis), _TINY)
            shadow = np.abs(fe.wrap_angle(bearing - np.angle(direction))) < math.radians(
                self.params.shadow_angle
            )
            candidates = np.flatnonzero(shadow & (leg.strengths == 0) & ~leg.banned & leg.usable & ~passed)
            if len(candidates):
                widths = self.bodies.half_widths(candidates, direction[candidates])
                near = distances[candidates] - self.inflation < self.params.shadow_range * widths
                for b in candidates[near | (flow_ratio < self.params.stagnation_ratio)]:
                    leg.strengths[b] = self._auto_strength(int(b), z, leg.sink)
                    leg.winding[b] = 0.0
        return bool(np.any(before != leg.strengths))

    def _escape(self, leg: Leg, z: complex, distances: np.ndarray) -> bool:
        """Stagnation escape: panels relaunch first (a new source here and a new shot), then a vortex on the
        nearest body, alternating sides, then stronger.  Returns whether anything changed."""
        if self.params.vortex == "off" and self.panels is None:
            return False
        if self.panels is not None and (
            leg.relaunches == 0 or self.params.vortex == "off" or not len(self.bodies)
        ):
            leg.relaunches += 1
            self._launch(leg, z)
            leg.escape_steps = max(int(round(self.params.stagnation_time / self.dt)), 1)
            return True
        candidates = np.flatnonzero(leg.usable & ~leg.fixed & ~leg.banned) if len(self.bodies) else []
        if not len(candidates):
            return False
        b = int(candidates[np.argmin(distances[candidates])])
        travel = leg.sink - z
        direction = travel / abs(travel) if abs(travel) > _TINY else 1.0 + 0j
        first = self._freer_side(b, z, direction)
        count = int(leg.escapes[b])
        sign = first if count % 2 == 0 else -first
        if leg.strengths[b] != 0 and count == 0:
            sign = -math.copysign(1.0, leg.strengths[b])  # the side it was sent to is blocked
        # Repeated escapes round the same body grow stronger (x2 after two tries, up to x4). Past f = 1 the
        # stagnation points merge and closed streamlines appear (§6.9), which the first tries avoid; as a last
        # resort they are accepted, because the winding counter ends any orbit (capping the growth at f < 1
        # left a slow-turning robot stuck behind a cylinder: tests/test_potential_flow.py).
        leg.strengths[b] = self._auto_strength(b, z, leg.sink, sign) * (1.0 + count // 2)
        leg.winding[b] = 0.0
        leg.escapes[b] += 1
        if leg.escapes[b] > 6:
            leg.banned[b] = True
        if self.panels is not None:
            leg.relaunches += 1
            self._launch(leg, z)
        return True

    # --------------------------------------------------------------------------------------------------------
    # the guard
    # --------------------------------------------------------------------------------------------------------

    def _guard(
        self,
        position: np.ndarray,
        velocity: np.ndarray,
        pieces: tuple[np.ndarray, np.ndarray],
        moving_positions: np.ndarray,
        moving_velocities: np.ndarray,
        state: tuple[np.ndarray, float] | None = None,
    ) -> np.ndarray:
        """Slide along inflated boundaries and cap the step at half the clearance (§2.9, §6.9).

        Constraints ``n_k . v >= b_k`` (``n_k`` the unit normal from the nearest point of obstacle piece
        ``k`` to the robot): for every static circle, polygon edge and wall, the approach speed is at most
        half the remaining gap to its inflated boundary per step, ``b = -gap/(2 dt)``; for every moving disc
        the *relative* approach speed is at most the gap over ``moving_guard_time``, ``b = n.U - gap/τ``
        (earlier, because a disc can close in faster than one step reveals).  They are enforced by cyclic
        projection onto the most violated one, moving discs first and the static ones last and hard (the
        static constraints win a conflict), then the step is capped at half the static clearance, which
        alone makes a static collision impossible (the swept step keeps at least half of the clearance).  ``state`` (the robot's velocity and
        heading) lets the check account for turn-rate and acceleration limits (:meth:`_within_kinematics`).
        """
        distance, normal = pieces
        clearance = float(distance.min()) - self.robot_radius
        dt = self.dt
        gap = distance - self.inflation
        bound = -gap / (2.0 * dt)
        if self.max_accel is not None:
            # approach no faster than the robot can still stop before the boundary, one step of latency
            # included: v dt + v^2/(2a) <= gap
            a = self.max_accel
            braking = a * (np.sqrt(dt * dt + 2.0 * np.maximum(gap, 0.0) / a) - dt)
            bound = np.maximum(bound, -braking)
        v = velocity
        if len(moving_positions):
            diff = position - moving_positions
            norm = np.hypot(diff[:, 0], diff[:, 1])
            n_moving = diff / np.maximum(norm, _TINY)[:, None]
            gap_moving = norm - self._radii - self.inflation
            horizon = max(self.params.moving_guard_time, 2.0 * dt)
            b_moving = np.einsum("ij,ij->i", n_moving, moving_velocities) - gap_moving / horizon
            all_n, all_b = np.concatenate([n_moving, normal]), np.concatenate([b_moving, bound])
            projected = _project(v, all_n, all_b, 12)
            if np.max(all_b - all_n @ projected) > 1e-9 or math.hypot(*projected) > self.max_speed:
                # the projection fails (a disc pushing the robot against a wall) or asks for more than the
                # robot can do: search the feasible velocities instead
                projected = _fan_search(v, normal, bound, n_moving, b_moving, self.max_speed)
            v = projected
        v = _project(v, normal, bound, 8, hard=True)
        cap = max(clearance, 0.0) / (2.0 * dt)
        if self.max_accel is not None:
            cap = min(cap, math.sqrt(self.max_accel * max(clearance, 0.0)))
        speed = math.hypot(v[0], v[1])
        if speed > cap:
            v = v * (cap / speed)
        if state is not None and (self.max_turn is not None or self.max_accel is not None):
            v = self._within_kinematics(v, state, normal, bound, cap)
        return v

    def _within_kinematics(
        self,
        v: np.ndarray,
        state: tuple[np.ndarray, float],
        normal: np.ndarray,
        bound: np.ndarray,
        cap: float,
    ) -> np.ndarray:
        """With a turn-rate or acceleration limit the robot does not take the desired velocity but what
        the simulator's limits make of it (``apfcli.sim.apply_limits``, the robot's known kinematics); the
        desired velocity is scaled down (bisection) until that velocity also keeps the static constraints
        and the clearance cap.  Best effort with an acceleration limit (a robot cannot stop at once; the
        ``sqrt(a c)`` cap above keeps it able to brake in time)."""
        from apfcli.sim import apply_limits

        previous, heading = state
        dt = self.dt

        def feasible(scale: float) -> bool:
            actual, _ = apply_limits(
                v * scale, previous, heading, dt, self.max_speed, self.max_accel, self.max_turn
            )
            return bool(np.all(normal @ actual >= bound - 1e-9)) and math.hypot(*actual) <= cap + 1e-12

        if feasible(1.0):
            return v
        if not feasible(0.0):
            # no scaling of the wish works (the robot cannot brake or turn enough): ask for the least change of
            # the present velocity that meets the constraints, so the limited acceleration goes into braking
            # along the boundary normals rather than into a turn
            fallback = _project(previous.copy(), normal, bound, 8)
            speed = math.hypot(fallback[0], fallback[1])
            return fallback * (cap / speed) if speed > cap else fallback
        low, high = 0.0, 1.0
        for _ in range(12):
            middle = 0.5 * (low + high)
            if feasible(middle):
                low = middle
            else:
                high = middle
        if low == 0.0:
            # Not even a little of the wish is feasible now: the heading points into the boundary. Ask for the
            # wish's direction at a negligible speed, so that the simulator turns the robot towards it
            # (it turns only while some speed is asked for) instead of leaving it frozen there for good.
            speed = math.hypot(v[0], v[1])
            return v * (1e-9 / speed) if speed > 0 else v
        return v * low

    # --------------------------------------------------------------------------------------------------------
    # one step
    # --------------------------------------------------------------------------------------------------------

    def _desired(self, leg: Leg, z: complex, moving: MovingEllipses) -> tuple[np.ndarray, float]:
        """The field's desired velocity at the robot and the flow-speed ratio to the sink's own speed."""
        target_distance = abs(z - leg.target)
        speed = self.max_speed * -math.expm1(-self.params.k1 * target_distance ** (1.0 + self.params.eps))
        if leg.departure is not None and abs(z - leg.source) < leg.departure_radius:
            # leaving the compensating source (singular there): along the chosen streamline (shooting),
            # also while a turn-rate limit holds the robot turning in place
            direction, ratio = leg.departure, 1.0
        else:
            leg.departure = None
            c = complex(self._conjugate(np.array([z]), leg, moving)[0])
            flow = c.conjugate()
            size = abs(flow)
            ratio = size * abs(z - leg.sink) / self.params.q_e if math.isfinite(size) else 0.0
            direction = flow / size if math.isfinite(size) and size > _TINY else 0j
        return np.array([direction.real * speed, direction.imag * speed]), ratio

    def command(self, obs: Observation) -> Command:
        position = np.asarray(obs.position, dtype=float)
        z = complex(position[0], position[1])
        if self.leg is None or self.leg.index != obs.target_index:
            self.leg = self._new_leg(obs.target_index, position)
        leg = self.leg
        moving = self._moving(obs.moving_positions, obs.moving_velocities)
        state = (np.asarray(obs.velocity, dtype=float), float(obs.heading))
        distance, normal, per_obstacle = self.query.pieces(position)
        distances = self.bodies.distance(per_obstacle)

        first = leg.departure is not None
        desired, ratio = self._desired(leg, z, moving)
        if self._update_vortices(leg, z, distances, ratio) and not first:
            desired, ratio = self._desired(leg, z, moving)
        velocity = self._guard(
            position, desired, (distance, normal), obs.moving_positions, obs.moving_velocities, state
        )

        # stagnation: flow far below the sink's own speed for half the window, or, over the window, an
        # oscillation (net displacement below a third of the distance travelled) or a robot pinned by the
        # guard (allowed travel below a third of the commanded one); a turn in place is neither
        window = max(int(round(self.params.stagnation_time / self.dt)), 2)
        commanded = math.hypot(desired[0], desired[1]) * self.dt
        allowed = math.hypot(velocity[0], velocity[1]) * self.dt
        leg.history.append((position.copy(), commanded, allowed))
        if len(leg.history) > window:
            leg.history.pop(0)
        leg.slow_steps = leg.slow_steps + 1 if ratio < self.params.stagnation_ratio else 0
        stalled = leg.slow_steps >= window // 2
        far = abs(z - leg.target) > max(0.5, 2.0 * self.tolerances[leg.index])
        if len(leg.history) == window and not stalled:
            points = np.array([entry[0] for entry in leg.history])
            path = float(np.hypot(*np.diff(points, axis=0).T).sum())
            net = math.hypot(*(points[-1] - points[0]))
            total_commanded = sum(entry[1] for entry in leg.history)
            total_allowed = sum(entry[2] for entry in leg.history)
            oscillating = path > 0.2 * total_allowed and net < path / 3.0
            pinned = total_allowed < total_commanded / 3.0
            stalled = total_commanded > 1e-6 and (oscillating or pinned)
        if stalled and far and self._escape(leg, z, distances):
            leg.history.clear()
            leg.slow_steps = 0
            desired, _ = self._desired(leg, z, moving)
            velocity = self._guard(
                position, desired, (distance, normal), obs.moving_positions, obs.moving_velocities, state
            )
        if leg.escape_steps > 0:
            leg.escape_steps -= 1
        # `vortex` names an escape: a vortex switched on against a stall or a shadow, not the vortices the
        # scenario fixes from the start (explicit circulations, `vortex: always`), which are part of the field.
        escaping = leg.escape_steps > 0 or bool((leg.strengths[~leg.fixed] != 0).any())
        mode = "vortex" if escaping else "attract"
        return Command(velocity, mode)
