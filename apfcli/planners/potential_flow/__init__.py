"""`potential-flow`: Hu, Li & Cao 2017, APF improved by potential-flow theory (docs/algorithms.md §2, §6).

The robot follows the streamlines of a 2-D potential flow: a **sink** at the active target, the obstacles as
bodies the flow goes round, **vortices** against stagnation ("local minima"), **doublets** for moving
obstacles.  Conventions are docs/algorithms.md §0 (conjugate velocity ``c = u - iv``, ``Gamma > 0`` clockwise) and
:mod:`apfcli.flow`.  Every planner plans for the robot centre against obstacles inflated by the robot radius
plus ``safety_margin`` (§6.1).  Under ``variant: apf`` (this paragraph to **Safety**; ``paper``: see
**Variants**) the heading is the flow direction with ``M_W = 1``, so it cannot orbit the
sink; the speed is ``max_speed * M_W``, ``M_W = 1 - exp(-k1 |z - z_e|^(1+eps))`` (§2.3, §2.9 mode B, §6.5),
so the robot brakes into each target.  The simulator then applies ``max_accel`` and ``max_turn_rate``.

**Obstacle models** (``obstacle_model``, §6.3).  ``panels`` (:mod:`apfcli.planners.potential_flow.panel_field`): source panels
on every inflated boundary, walls included, one vortex inside each body, a sink at the target and a
compensating source at the robot at the start of each leg, one linear system factored once per scenario.
Every boundary is then a streamline and the field has no interior minima, so every streamline from the
robot ends at the sink or at a saddle, and the leg departs along the shortest one that reaches the target
(*shooting*, §6.9).  ``ellipses`` (:mod:`apfcli.planners.potential_flow.ellipse_model`, the paper's own): circles and
Zhukovsky ellipses round the convex pieces of polygons (bodies that touch merged), superposed with the
weights λ of §2.8, and a short-range wall barrier (§6.2).  ``panels`` is **the default** because its
boundaries are exact: cups, rooms and corridors are solved, whereas the weighted superposition leaks into
bodies that touch, so with ``ellipses`` a room whose door faces away from the goal stays a trap.

**Moving discs** (both models, :mod:`apfcli.flow.moving`; §2.2, §2.4, §2.6): Zhukovsky ellipses elongated
along their velocity (``look_ahead``), rebuilt every step from the present state, with the doublet of a
translating ellipse times the chasing-domain correction ``M_D`` (``chasing_domain: false`` draws the robot
into the obstacle's wake, the paper's Fig. 4a).

**Vortices** (§2.7, §6.4; ``vortex: auto | always | off``; explicit ``circulations`` per obstacle index,
always on, for the paper's Fig. 3, the field ``i Gamma/(L (z - z_c))``; a merged body takes the mean of its
members' explicit Γ).  ``auto`` switches one on where stagnation threatens or occurs: ``ellipses`` by the
rear-shadow rule of §2.7, both models on a stagnation escape, ``panels`` also on the bodies that block the
line when no shot reaches the target (§6.9).  An automatic vortex is latched until the robot has passed the
body, and dropped once the robot has turned round it ``max_winding`` times (an orbit).  Sign: towards the
side with more free space (ties go left, ``Gamma > 0``); strength ``f * 2 U a`` (``U`` the sink speed at
the body, ``a`` its half-width across the line, ``f = circulation_fraction``): below ``2 U a`` the
stagnation points stay on the body and no closed streamline forms.  Stagnation (a slow flow, an oscillation
in place or a robot pinned by the guard, over ``stagnation_time``) triggers an escape: ``panels`` first
relaunches the leg from the robot (new source, new shot), then puts a vortex on the nearest body;
``ellipses`` puts one there (freer side first, then the other side, then stronger).  Modes: ``attract``, or
``vortex`` while an automatic vortex or an escape is active.

**Safety** (:mod:`apfcli.planners.flow_guard`, §2.9, §6.9): a run-time guard caps the approach to every
inflated static boundary at half the gap per step and the step at half the clearance, so a static collision
is impossible whatever the field does (best effort under acceleration or turn-rate limits); moving discs
cap the relative approach speed.

**Variants** (``variant``).  ``apf`` (the default) is everything above.  ``paper`` is Hu, Li & Cao's method
and nothing added, so that their figures, failures included, can be reproduced.  Parameter by parameter,
what the paper says, what ``apf`` does instead, and why:

* ``obstacle_model``: the paper has circles and Zhukovsky ellipses, superposed with weights (§2.6, §2.8);
  ``paper`` forces ``ellipses`` with one body per obstacle (a polygon, which the paper never has, gets the
  one minimum-area ellipse round its inflated outline) and never merges bodies.  ``apf`` defaults to
  ``panels`` (exact boundaries: cups, rooms and corridors solved) and, with ``ellipses``, splits polygons
  into convex pieces and merges bodies that touch, because the weighted superposition leaks through the
  union of touching bodies (§2.8 limitation: under ``paper`` the Fig. 3 cylinders without vortices are
  crossed at their cusp, which the simulator reports as a collision).
* ``circulations``, ``vortex_length``, ``vortex_lengths``: the paper's vortex ``i Γ_j/(L_j (z - z_cj))`` per
  fixed obstacle, Γ_j and L_j its own (§2.7; Fig. 3: Γ1 = 1.55, Γ2 = 1.74, L = 1.8).  ``paper`` keeps every
  obstacle's (Γ_j, L_j), so Fig. 3's Γ1 ≠ Γ2 stay two vortices; ``apf`` gives a merged body the mean of its
  members' Γ_j/L_j at the merged centre (a vortex off the centre would break the body's streamline).
* ``vortex``: the paper switches a vortex on "when the local minimum probably appears" with no rule;
  ``paper`` has explicit circulations only (``vortex: off``); ``apf`` adds the rear-shadow rule, stagnation
  escapes and the winding counter (§2.7, §6.4, §6.9), so that no scenario needs hand-set Γ.
* ``weighting``: eq 11's normalised λ in both variants; the paper's "generally λ_1 = 1" for the nearest
  obstacle is ``nearest`` (§2.8), an option because it is discontinuous between bodies.
* ``chasing_beta``: the paper's printed β of eq 4 under ``paper`` (§2.4), ``apf``'s scaled β, continuous for
  every ``chasing_taper``; at the default 90° they are the same ``sin^2 θ``.
* ``speed_model``, ``initial_speed``: the paper moves the robot with the flow, whose speed it sets by the
  initial velocity V (Fig. 3: 1.2 m/s, Fig. 5: 0.8 m/s): ``flow`` is the velocity ``κ conj(c)`` with
  ``κ = V/|c(start)|`` (§2.9 mode A), ``c`` eq 12 with ``M_W`` on the sink and its images, so the robot
  slows where the flow does (in front of a body) and, with ``eps > 0``, stops at the target.  ``apf``'s
  ``max_speed_mw`` steers by the field with ``M_W = 1`` and drives at ``max_speed * M_W`` (§2.3 pitfall,
  §6.5): with ``eps > 0`` the paper's field lets the other terms dominate near the target, where the robot
  can orbit.  The simulator saturates either at the robot's limits.
* ``accel_time``: the paper's ``du/dt`` in eq 8 (§2.6, ambiguity #9) is the doublet at the effective speed
  ``max(0, u + τ_a du/dt)``, ``du/dt`` from the disc's speed at the previous call; 0 (off) by default in
  both variants, because the paper gives no coefficient.  The boundary condition then holds on the ellipse
  moving at its predicted velocity ``τ_a`` ahead (tests/test_flow_elements.py).
* Safety: the paper has none beyond the flow; ``paper`` has no guard, no wall barrier (§6.2: a sink in a
  box has no exact solution, the paper ignores the walls), no mirror points, no stagnation test.  What
  remains: planning against obstacles inflated by the robot radius plus ``safety_margin`` (the paper's
  robot is a point; set it to 0 for the bare radius), a body containing the target left out of the leg,
  and the simulator, which checks every step for collisions and ends the run at the first.
* Unused under ``paper``: ``wall_range``, ``shadow_*``, ``stagnation_*``, ``circulation_fraction``,
  ``max_winding``, ``moving_guard_time`` and the panels' parameters.

Measurements (success, path quality, set-up and step cost): ``benchmarks/potential_flow_robustness.py`` and
``benchmarks/step_cost.py``.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from apfcli.flow import elements as fe
from apfcli.flow.moving import (
    MovingEllipses,
    SpeedHistory,
    effective_velocity,
    moving_ellipses,
    with_velocity,
)
from apfcli.planners.base import Command, Observation, Planner, PlannerParams
from apfcli.planners.flow_guard import Guard, StaticQuery
from apfcli.planners.potential_flow.ellipse_model import EllipseModel
from apfcli.planners.potential_flow.panel_field import (
    MAX_COARSENING,
    PanelField,
    SceneTooLarge,
    working_radius,
)
from apfcli.scenario.limits import MAX_COORDINATE, MAX_PLANNER_TIME, MAX_SPEED, MAX_WINDOW_CALLS

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.scenario import Scenario
    from apfcli.world import World


# What `variant: paper` sets when the file does not (module docstring, "Variants"); giving one of these
# another value with `paper` is an error (scenario_problems).
PAPER_SETTINGS: dict[str, str] = {
    "obstacle_model": "ellipses",
    "vortex": "off",
    "speed_model": "flow",
    "chasing_beta": "paper",
}
# Options that only the `ellipses` model implements, with the value that needs it.
ELLIPSES_ONLY: dict[str, str] = {"weighting": "nearest", "chasing_beta": "paper", "speed_model": "flow"}


# Worlds (and parameters) found too large to be modelled whole: the verdict costs several attempts at the
# whole scene's free space, and the robots of a batch share their world, so each batch pays it once.
_TOO_LARGE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class LargeSceneWarning(UserWarning):
    """potential-flow models only what is near the robot: the whole scene is too large for max_panels."""


class PotentialFlowParams(PlannerParams):
    variant: Literal["apf", "paper"] = Field(
        "apf",
        description="`apf`: apf's planner (panels or ellipses, automatic vortices, stagnation escapes, the "
        "run-time guard and the ellipses' wall barrier). `paper`: exactly Hu, Li & Cao's method (docs/"
        "algorithms.md §2): the ellipses model without merging, explicit circulations only, eq 12 with M_W "
        "on the sink, no guard, no wall barrier, no escapes (the simulator still checks every collision); "
        "it sets obstacle_model: ellipses, vortex: off, speed_model: flow and chasing_beta: paper unless "
        "given, and refuses other values of the first two.",
    )
    obstacle_model: Literal["panels", "ellipses"] = Field(
        "panels",
        description="How static obstacles enter the flow (docs/algorithms.md §6.3). `panels`: source panels "
        "on every inflated boundary, one LU per geometry, exact streamlines, no interior minima (the default: "
        "it measures best, see benchmarks/potential_flow_robustness.py). `ellipses`: the paper's circles and "
        "Zhukovsky ellipses (apf: convex pieces of polygons, touching bodies merged; paper: one per obstacle, "
        "never merged), weighted superposition (§2.8); it can stall in rooms whose door faces away from the "
        "goal. `variant: paper` needs `ellipses`.",
    )
    q_e: float = Field(
        1.0,
        ge=1e-6,
        le=1e6,
        description="Sink strength Q_e at the active target (paper: Q_e = 1); from 1e-6 to 1e6, six orders "
        "of magnitude either side of the paper's value (the flow's other terms are of order 1).",
    )
    k1: float = Field(
        1.0,
        ge=1e-6,
        le=1e6,
        description="Braking coefficient k1 (1/m) of M_W = 1 - exp(-k1 d^(1+eps)) (docs/algorithms.md §2.3): the speed is "
        "max_speed*M_W, so 1/k1 is the braking distance before each target; from 1e-6 to 1e6 /m (braking "
        "over 1e6 m, the coordinate limit, down to 1 µm).",
    )
    eps: float = Field(
        0.0,
        ge=0,
        le=10,
        description="Exponent eps of M_W (docs/algorithms.md §2.3); shapes the final approach speed. At most "
        "10: d^(1+eps) stays within floating point for every distance the format allows.",
    )
    vortex: Literal["auto", "always", "off"] = Field(
        "auto",
        description="Vortices against stagnation (docs/algorithms.md §2.7, §6.4). `auto`: switched on where stagnation threatens "
        "or occurs (ellipses: rear-shadow rule; both: stagnation escapes; panels: bodies blocking the line "
        "when no shot reaches the target), latched until the body is passed; `always`: on every static body; "
        "`off`: none (with ellipses the robot stalls where the paper says it would).",
    )
    circulations: dict[int, float] = Field(
        default_factory=dict,
        description="Explicit vortex strengths Gamma by obstacle index in the file (> 0 clockwise), always "
        "on, e.g. {0: 1.55, 1: 1.74} for the paper's Fig. 3; the field is i*Gamma_j/(L_j (z - z_cj)) "
        "(docs/algorithms.md §2.7 eq 9). `apf`: bodies merged from touching obstacles take the mean of "
        "their members' Gamma_j/L_j; `paper`: every obstacle keeps its own vortex (no merging).",
    )
    vortex_length: float = Field(
        1.8,
        ge=1e-3,
        le=MAX_COORDINATE,
        description="The paper's L_j dividing explicit Gamma, for every obstacle not in vortex_lengths (paper, "
        "Fig. 3: 1.8; docs/algorithms.md §2.7). From 1 mm to 1e6 m, as every length in vortex_lengths.",
    )
    vortex_lengths: dict[int, float] = Field(
        default_factory=dict,
        description="L_j per obstacle index, e.g. {0: 1.8, 1: 2.0}; the paper's correction factor is per "
        "obstacle and 'should be different' by the wall or on the open side (docs/algorithms.md §2.7). "
        "Others use vortex_length.",
    )
    circulation_fraction: float = Field(
        0.5,
        gt=0,
        lt=2,
        description="f of automatic vortices: strength f*2*U*a (U sink speed at the body, a its half-width "
        "across the line); below 1 the stagnation points stay on the body, no closed streamlines (docs/algorithms.md §6.9). "
        "Escapes that fail again round the same body grow it (x2, then up to x4) as a last resort.",
    )
    chasing_domain: bool = Field(
        True,
        description="Chasing-domain correction M_D on moving obstacles' doublets (docs/algorithms.md §2.4); false shows the "
        "paper's Fig. 4a, a robot drawn along behind the obstacle.",
    )
    chasing_beta: Literal["scaled", "paper"] = Field(
        "scaled",
        description="beta of M_D's taper (docs/algorithms.md §2.4 eq 4). `paper`: the printed beta = arg(z - "
        "z_c) - (alpha + pi/2), which jumps by 0.5 at the taper's end unless chasing_taper is 90 (`paper` "
        "variant's default); `scaled` (apf): beta = (pi/(2 gamma))(|theta| - pi/2), continuous for every "
        "taper. At chasing_taper 90 both are sin^2 theta. `paper` needs obstacle_model: ellipses.",
    )
    chasing_taper: float = Field(
        90.0,
        ge=1,
        le=90,
        description="Taper width gamma of M_D (deg, at least 1: pi/(2 gamma) scales an angle): M_D goes from 1 beside the obstacle to 0 behind it over "
        "this angle (continuous form of docs/algorithms.md §2.4; 90 is the paper's sin^2).",
    )
    look_ahead: float = Field(
        1.0,
        ge=0,
        le=MAX_PLANNER_TIME,
        description="Look-ahead time T_h (s) of moving obstacles' Zhukovsky ellipses: A = B + speed*T_h (docs/algorithms.md §2.6). "
        "At most 1 000 s.",
    )
    weight_floor: float = Field(
        0.01,
        ge=1e-6,
        le=MAX_COORDINATE,
        description="Distance floor delta (m) of the weights lambda_j = (1/d_j)/sum(1/d_k) (docs/algorithms.md "
        "§2.8); from 1 µm (1/delta stays finite in any sum) to 1e6 m.",
    )
    weighting: Literal["normalised", "nearest"] = Field(
        "normalised",
        description="Weights of the superposed bodies (docs/algorithms.md §2.8 eq 11-12), `ellipses` only. "
        "`normalised` (both variants' default): lambda_j = (1/d_j)/sum(1/d_k), eq 11, continuous, -> 1 at "
        "body j. `nearest`: the paper's 'generally lambda_1 = 1' read as an override, the nearest body "
        "alone (lambda = 1, the others 0): discontinuous where two bodies are equally near (chattering).",
    )
    speed_model: Literal["max_speed_mw", "flow"] = Field(
        "max_speed_mw",
        description="The commanded speed (docs/algorithms.md §2.9). `max_speed_mw` (apf): max_speed * M_W "
        "along the flow (mode B: brakes into each target, whatever the flow's magnitude). `flow` (the "
        "paper, `paper` variant's default; `ellipses` only): the velocity kappa * conj(c), the flow itself, "
        "kappa chosen so that the speed at the start is initial_speed (mode A); the simulator saturates it at "
        "max_speed. Under `apf` c is the heading field (M_W = 1), so it does not brake.",
    )
    initial_speed: float | None = Field(
        None,
        gt=0,
        le=MAX_SPEED,
        description="speed_model flow: the paper's initial velocity V (m/s, at most 1e4 as every speed) that sets kappa = V/|c(start)| "
        "(Fig. 3: 1.2, Fig. 5: 0.8; docs/algorithms.md §2.9). Default max_speed.",
    )
    accel_time: float = Field(
        0.0,
        ge=0,
        le=MAX_PLANNER_TIME,
        description="tau_a (s, at most 1 000) of the paper's du/dt term (docs/algorithms.md §2.6 eq 8, ambiguity #9): a moving "
        "disc's doublet moves at u~ = max(0, u + tau_a du/dt), du/dt its speed's change since the previous "
        "step, so the robot reacts to a disc that speeds up. 0 (default, both variants): off; the paper "
        "names the term but gives no coefficient.",
    )
    shadow_angle: float = Field(
        30.0,
        gt=0,
        lt=90,
        description="`auto` with ellipses: the rear shadow (deg) about the target-body axis behind a body in "
        "which its vortex switches on (docs/algorithms.md §2.7).",
    )
    shadow_range: float = Field(
        3.0,
        gt=0,
        le=1e6,
        description="`auto` with ellipses: the vortex switches on within this many body half-widths (docs/algorithms.md §2.7); "
        "at most 1e6.",
    )
    wall_range: float = Field(
        1.0,
        gt=0,
        le=MAX_COORDINATE,
        description="`ellipses`: range (m) of the wall barrier, which removes the flow component into a wall "
        "closer than this (docs/algorithms.md §6.2). At most 1e6 m.",
    )
    panel_length: float | None = Field(
        None,
        ge=1e-3,
        le=MAX_COORDINATE,
        description="`panels`: panel length h (m), at least 1 mm and at most max(0.1 m, the inflated radius "
        "robot.radius + safety_margin): longer chords cut across the arcs they stand for (checked against "
        "the scenario); "
        "at corners and on arcs; long straight edges are graded up "
        "to 8h. Default max(0.1, inflation/3): 0.1 m for the usual robot, the chord sag h^2/(8 rho) stays "
        "below 5 mm on the inflated corners (docs/algorithms.md §6.9).",
    )
    max_panels: int = Field(
        2000,
        ge=100,
        le=10_000,
        description="`panels`: upper bound on the panel count; a larger scene gets proportionally longer "
        "panels (the LU's set-up time grows like the cube of the count), at most twice their length: a "
        "scene that needs more is modelled near the robot (docs/algorithms.md §6.8). At most 10 000: the "
        "influence matrix then takes 800 MB.",
    )
    corner_radius: float | None = Field(
        None,
        ge=0,
        le=MAX_COORDINATE,
        description="`panels`: fillet radius (m, at most 1e6, the coordinate limit) of the concave corners of the free space (a morphological "
        "opening that keeps the topology; 0: none); constant panels misbehave at sharp inner corners (docs/algorithms.md §6.9). "
        "Default 4h (0.4 m), so that panels are at most a quarter of it.",
    )
    stagnation_ratio: float = Field(
        0.05,
        gt=0,
        lt=1,
        description="Stagnation when the flow speed falls below this fraction of the sink's own speed at the "
        "robot (docs/algorithms.md §6.9).",
    )
    stagnation_time: float = Field(
        2.0,
        gt=0,
        le=60,
        description="Window (s, at most 60: the window's states are kept and scanned at every step) of the stagnation tests: an oscillation in place (net displacement below a "
        "third of the distance travelled) or a robot pinned by the guard over it, or a slow flow for half of "
        "it, triggers an escape (panels: relaunch, then a vortex; ellipses: a vortex).",
    )
    moving_guard_time: float = Field(
        0.5,
        gt=0,
        le=MAX_PLANNER_TIME,
        description="Guard against moving discs: the relative approach speed to a disc is capped at the gap "
        "(beyond radius + inflation) over this time (s, at most 1 000).",
    )
    max_winding: float = Field(
        1.0,
        gt=0,
        le=1e6,
        description="Turns round a body with an automatic vortex after which that vortex is dropped for the "
        "leg (winding counter against orbits, docs/algorithms.md §6.9); at most 1e6.",
    )
    shooting_directions: int = Field(
        36,
        ge=0,
        le=360,
        description="`panels`: departure directions (at most 360, one per degree; each integrates a streamline) tried from the compensating source at the start of each "
        "leg (streamlines integrated to the sink; the shortest clear one is taken, docs/algorithms.md §6.9 'shooting'); 0: depart "
        "along the field's regular part.",
    )

    @model_validator(mode="before")
    @classmethod
    def _paper_settings(cls, data: Any) -> Any:
        """`variant: paper` fills in the paper's settings the file leaves out (PAPER_SETTINGS)."""
        if isinstance(data, dict) and data.get("variant") == "paper":
            data = {**PAPER_SETTINGS, **data}
        return data

    @field_validator("vortex_lengths")
    @classmethod
    def _positive_lengths(cls, lengths: dict[int, float]) -> dict[int, float]:
        for index, length in lengths.items():
            if not math.isfinite(length):
                raise ValueError(f"vortex length of obstacle {index} must be a finite number, got {length}")
            if not length > 0:
                raise ValueError(f"vortex length of obstacle {index} must be > 0, got {length}")
            if not 1e-3 <= length <= MAX_COORDINATE:
                raise ValueError(f"vortex length of obstacle {index} must lie in [1e-3, 1e6] m, got {length}")
        return lengths

    @field_validator("circulations")
    @classmethod
    def _bounded_circulations(cls, circulations: dict[int, float]) -> dict[int, float]:
        # |Gamma| beyond 1e6 m^2/s swamps the sink (of order 1) by six orders of magnitude
        for index, gamma in circulations.items():
            if not math.isfinite(gamma):
                raise ValueError(f"circulation of obstacle {index} must be a finite number, got {gamma}")
            if not abs(gamma) <= 1e6:
                raise ValueError(f"circulation of obstacle {index} must lie within ±1e6 m²/s, got {gamma}")
        return circulations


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
    history: list = field(default_factory=list)  # (position, commanded, allowed travel) over the window
    slow_steps: int = 0
    relaunches: int = 0
    escape_steps: int = 0  # steps left in the escape mode after a relaunch


class PotentialFlowPlanner(Planner):
    name = "potential-flow"
    summary = (
        "Potential flow (Hu, Li & Cao 2017): sink at the target, obstacles as bodies (panels or the paper's "
        "ellipses), doublets for moving discs, vortices against stagnation, a slide guard; `variant: paper` "
        "is the paper's method alone."
    )
    Params = PotentialFlowParams
    params: PotentialFlowParams
    panel_field_class: type[PanelField] = PanelField

    def __init__(self, world: World, scenario: Scenario, params: PotentialFlowParams):
        super().__init__(world, scenario, params)
        self._check_circulations(scenario, params)
        self.local = None
        if params.sensing_range is not None:  # the flow round what is near (docs/algorithms.md §6.8)
            from apfcli.planners.potential_flow.local_field import LocalFlow

            self.start = np.array(scenario.robot.start, dtype=float)
            self.local = LocalFlow(self)
            return
        self.paper = params.variant == "paper"
        self.speeds = SpeedHistory()  # du/dt of the moving discs (accel_time)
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
        self._guard = Guard(
            dt=self.dt,
            inflation=self.inflation,
            robot_radius=self.robot_radius,
            max_speed=self.max_speed,
            max_accel=self.max_accel,
            max_turn=self.max_turn,
            moving_radii=self._radii,
            moving_guard_time=params.moving_guard_time,
        )
        if params.obstacle_model == "panels":
            try:
                known = _TOO_LARGE.get(world, {}).get(params.model_dump_json())
                if known is not None:  # a robot of the same batch found it already
                    raise known
                self.panels: PanelField | None = self.panel_field_class(self)
            except SceneTooLarge as too_large:
                _TOO_LARGE.setdefault(world, {})[params.model_dump_json()] = too_large
                self._model_what_is_near(scenario, too_large)
                return
            self.ellipses: EllipseModel | None = None
            self.bodies = self.panels.bodies
        else:
            self.panels = None
            self.ellipses = EllipseModel(self)
            self.bodies = self.ellipses.bodies
        # explicit circulations per body: Γ_j/L_j, the mean over the members of a merged body (`apf` only;
        # under `paper` every body is one obstacle, module docstring)
        self.explicit = np.zeros(len(self.bodies))
        self.has_explicit = np.zeros(len(self.bodies), dtype=bool)
        for b, members in enumerate(self.bodies.members):
            given = [i for i in members if i in params.circulations]
            if given:
                lengths = [params.vortex_lengths.get(i, params.vortex_length) for i in given]
                gammas = [params.circulations[i] for i in given]
                if len(set(lengths)) == 1:  # one L: mean Γ over L (the form that recorded runs used)
                    self.explicit[b] = float(np.mean(gammas)) / lengths[0]
                else:
                    self.explicit[b] = float(np.mean(np.divide(gammas, lengths)))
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
        self.kappa = self._flow_scale() if params.speed_model == "flow" else 1.0

    def _flow_scale(self) -> float:
        """``kappa = V/|c(start)|`` of speed_model flow (§2.9 mode A), at t = 0 on the first leg; where the flow
        vanishes at the start (a stagnation point), the sink's own speed there stands in for ``|c|``."""
        positions, velocities = self.world.moving.state(0.0)
        z = complex(self.start[0], self.start[1])
        size = abs(complex(self._conjugate(np.array([z]), self.leg, self._moving(positions, velocities))[0]))
        if not (math.isfinite(size) and size > fe.TINY):
            size = self.params.q_e / max(abs(z - self.leg.target), fe.TINY)
        speed = self.params.initial_speed if self.params.initial_speed is not None else self.max_speed
        return speed / size

    @classmethod
    def scenario_problems(cls, scenario: Scenario, params: PotentialFlowParams) -> list[tuple[tuple, str]]:
        """Problems of ``params`` that only the scenario reveals, as (path under ``params``, message): a hook
        for validators (``apf validate`` could report them located, exit 2); construction raises ValueError
        on the first."""
        count = len(scenario.obstacles)
        problems: list[tuple[tuple, str]] = []
        for name in ("circulations", "vortex_lengths"):
            for index in getattr(params, name):
                where = (name, index)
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
        if params.variant == "paper":
            why = {
                "obstacle_model": "the paper's circles and ellipses",
                "vortex": "no automatic vortices; explicit circulations are the paper's vortices",
            }
            for name, reason in why.items():
                if getattr(params, name) != PAPER_SETTINGS[name]:
                    problems.append(
                        (
                            (name,),
                            f"variant paper is the paper's method ({reason}): {name} must be "
                            f"{PAPER_SETTINGS[name]!r}, or left out",
                        )
                    )
        elif params.obstacle_model == "panels":
            for name, value in ELLIPSES_ONLY.items():
                if getattr(params, name) == value:
                    problems.append(((name,), f"{name}: {value} needs obstacle_model: ellipses"))
        if params.initial_speed is not None and params.speed_model != "flow":
            problems.append((("initial_speed",), "initial_speed only applies with speed_model: flow"))
        inflation = scenario.robot.radius + params.safety_margin
        if params.obstacle_model == "panels" and params.panel_length is not None:
            h, longest = params.panel_length, max(0.1, inflation)
            if h > longest:
                # arcs are drawn with chords about h long and their sag (2h)^2/(8 rho) is added to the
                # inflation (docs/algorithms.md §6.9): beyond rho the chords cut across the arcs
                problems.append(
                    (
                        ("panel_length",),
                        f"{h:g} m is longer than the inflated radius {inflation:g} m (robot.radius + "
                        f"safety_margin): its chords would add {(2 * h) ** 2 / (8 * inflation):.3g} m to the "
                        f"inflation; at most {longest:g} m (the inflated radius, or 0.1 m)",
                    )
                )
        window = params.stagnation_time / scenario.sim.dt
        if window > MAX_WINDOW_CALLS:
            problems.append(
                (
                    ("stagnation_time",),
                    f"{params.stagnation_time:g} s at dt {scenario.sim.dt:g} s gives a window of {window:.1e} "
                    f"steps, kept and scanned at every step; at most {MAX_WINDOW_CALLS:.0e}",
                )
            )
        from apfcli.planners.potential_flow.panel_field import panel_memory_problem

        if (too_large := panel_memory_problem(scenario, params)) is not None:
            problems.append((("max_panels",), too_large))
        return problems

    @classmethod
    def _check_circulations(cls, scenario: Scenario, params: PotentialFlowParams) -> None:
        problems = cls.scenario_problems(scenario, params)
        if problems:
            where, message = problems[0]
            raise ValueError(f"{where[0]}: {message}")

    # --------------------------------------------------------------------------------------------------------
    # the field
    # --------------------------------------------------------------------------------------------------------

    def _moving(
        self, positions: np.ndarray, velocities: np.ndarray, speed_rate: np.ndarray | None = None
    ) -> MovingEllipses:
        """The moving ellipses; with ``speed_rate`` (du/dt per disc) and accel_time > 0 their doublets move
        at the effective speed of the paper's du/dt term (:func:`apfcli.flow.moving.effective_velocity`)."""
        velocities = np.asarray(velocities, dtype=float).reshape(-1, 2)
        moving = moving_ellipses(
            np.asarray(positions, dtype=float).reshape(-1, 2),
            velocities,
            self._radii,
            self.inflation,
            self.params.look_ahead,
        )
        if self.params.accel_time > 0 and speed_rate is not None and len(moving):
            effective = effective_velocity(moving.velocity, speed_rate, self.params.accel_time)
            moving = with_velocity(moving, effective)
        return moving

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
        self._launch_many([leg], [z])

    def _launch_many(self, legs: list[Leg], positions: list[complex]) -> None:
        """:meth:`_launch` for several legs (robots of a batch at ``positions``), their shots taken together
        (:meth:`PanelField.shoot_many`: each leg gets the departure it gets alone)."""
        panels = self.panels
        for leg, z in zip(legs, positions, strict=True):
            leg.source = panels.fluid_point(z)
        shots = [(leg.source, leg.sink, leg.strengths, self.tolerances[leg.index]) for leg in legs]
        for leg, departure in zip(legs, panels.shoot_many(shots), strict=True):
            leg.departure = departure
        retry = []
        if self.params.vortex == "auto" and len(self.bodies):
            from apfcli.flow.panels import suggest_circulations

            for k, leg in enumerate(legs):
                if leg.departure is not None:
                    continue
                suggested = suggest_circulations(
                    panels.model, leg.source, leg.sink, self.params.q_e, self.params.circulation_fraction
                )
                free = ~leg.fixed & ~leg.banned & (suggested != 0) & (leg.strengths == 0)
                if free.any():
                    leg.strengths[free] = suggested[free]
                    retry.append(k)
        if retry:
            shots = [
                (legs[k].source, legs[k].sink, legs[k].strengths, self.tolerances[legs[k].index])
                for k in retry
            ]
            for k, departure in zip(retry, panels.shoot_many(shots), strict=True):
                legs[k].departure = departure
        for leg in legs:
            if leg.departure is None:  # no shooting, or no streamline through: the field's regular part
                leg.departure = self._regular_departure(leg)
        panels.set_leg(legs[-1].sink, legs[-1].source)  # as one launch after another leaves the model
        radius = max(panels.panel_length, 0.05)
        for leg, z in zip(legs, positions, strict=True):
            leg.departure_radius = radius
            if leg.departure is not None and abs(z - leg.source) > 1e-9:
                start = leg.source + radius * leg.departure
                leg.departure = (start - z) / abs(start - z)

    def _regular_departure(self, leg: Leg) -> complex | None:
        """The direction of the static field's regular part at the leg's compensating source (the field
        without the source's own term, which is singular there), or None where it vanishes: where the robot
        departs when no shot chose a streamline (docs/algorithms.md §6.9).  Summed over every panel: one point
        once a leg costs less so than the tree's expansions of the leg (panel_tree)."""
        self.panels.set_leg(leg.sink, leg.source)
        model = self.panels.model
        c = complex(model.exact_conjugate_velocity(np.array([leg.source]), leg.strengths, False)[0])
        size = abs(c)
        if not (math.isfinite(size) and size > fe.TINY):
            return None
        return c.conjugate() / size

    def _conjugate(self, z: np.ndarray, leg: Leg, moving: MovingEllipses) -> np.ndarray:
        if self.panels is not None:
            self.panels.set_leg(leg.sink, leg.source)
            return self.panels.conjugate_velocity(z, leg.strengths, moving)
        return self.ellipses.conjugate_velocity(z, leg.sink, leg.strengths, leg.usable, moving)

    def _field_conjugate(
        self, points: np.ndarray, t: float, target_index: int
    ) -> tuple[np.ndarray, Leg, np.ndarray]:
        """Points as complex numbers, the leg used and the conjugate velocity c of the flow there."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        z = points[:, 0] + 1j * points[:, 1]
        if self.leg is not None and self.leg.index == target_index:
            leg = self.leg
        else:
            origin = self.start if target_index == 0 else self.targets[target_index - 1]
            leg = self._new_leg(target_index, origin, shoot=False)
        positions, velocities = self.world.moving.state(t)
        rate = None
        if self.params.accel_time > 0 and t >= self.dt and len(velocities):
            # du/dt as the planner would have estimated it, from the state one step earlier
            _, before = self.world.moving.state(t - self.dt)
            rate = (np.hypot(*np.asarray(velocities).T) - np.hypot(*np.asarray(before).T)) / self.dt
        c = self._conjugate(z, leg, self._moving(positions, velocities, rate))
        if self.leg is not None and self.panels is not None:
            self.panels.set_leg(self.leg.sink, self.leg.source)  # restore the running leg's solution
        return z, leg, c

    def flow_velocity(self, points: np.ndarray, t: float, target_index: int = 0) -> np.ndarray:
        """The fluid's velocity conj(c) (N, 2) itself, unsaturated: its speed spans decades (0 at the
        stagnation points, large near the sink), which is what `apf field` colours by."""
        if self.local is not None:
            return self.local.flow_velocity(points, t, target_index)
        _, _, c = self._field_conjugate(points, t, target_index)
        with np.errstate(invalid="ignore"):
            velocity = np.where(np.isfinite(c), np.conj(c), np.nan)
        return np.column_stack([velocity.real, velocity.imag])

    def model_outlines(self) -> list[np.ndarray]:
        """The bodies the flow goes round: the panel rings (the fluid's boundary, walls included) or the
        circles and ellipses of the paper's model (merged bodies as one)."""
        if self.local is not None:
            return self.local.model_outlines()
        outlines = [np.asarray(ring, dtype=float) for ring in self.bodies.rings]
        if self.panels is not None:
            outlines.insert(0, np.asarray(self.panels.space.exterior.coords, dtype=float))
        return outlines

    def field(self, points: np.ndarray, t: float, target_index: int = 0) -> np.ndarray:
        """Desired velocity (N, 2) before the run-time guard: the flow's heading at ``max_speed * M_W``.

        Uses the planner's current leg (its vortices) when it is for ``target_index``; otherwise a fresh
        leg starting at the robot's start (first target) or at the previous target.
        """
        if self.local is not None:
            return self.local.field(points, t, target_index)
        z, leg, c = self._field_conjugate(points, t, target_index)
        if self.params.speed_model == "flow":
            with np.errstate(invalid="ignore"):
                velocity = np.where(np.isfinite(c), self.kappa * np.conj(c), 0.0)
        else:
            speed = self.max_speed * fe.speed_correction(z, leg.target, self.params.k1, self.params.eps)
            velocity = fe.unit_velocity(c) * speed
        return np.column_stack([velocity.real, velocity.imag])

    # --------------------------------------------------------------------------------------------------------
    # vortices
    # --------------------------------------------------------------------------------------------------------

    def _auto_strength(self, body: int, z: complex, sink: complex, sign: float | None = None) -> float:
        """``f * 2 U a`` with the sign towards the freer side (module docstring)."""
        centre = self.bodies.centres[body]
        travel = sink - z
        direction = travel / abs(travel) if abs(travel) > fe.TINY else 1.0 + 0j
        speed = self.params.q_e / max(abs(centre - sink), fe.TINY)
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
            direction = axis / np.maximum(np.abs(axis), fe.TINY)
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
        direction = travel / abs(travel) if abs(travel) > fe.TINY else 1.0 + 0j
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
    # one step
    # --------------------------------------------------------------------------------------------------------

    def _desired(self, leg: Leg, z: complex, moving: MovingEllipses) -> tuple[np.ndarray, float]:
        """The field's desired velocity at the robot and the flow-speed ratio to the sink's own speed."""
        # M_W of fe.speed_correction in scalar math (one point): numpy's complex abs and expm1 round
        # differently from Python's in the last bit for some inputs, so calling it would change recorded runs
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
            direction = flow / size if math.isfinite(size) and size > fe.TINY else 0j
            if self.params.speed_model == "flow":  # the flow itself, kappa * conj(c) (§2.9 mode A)
                speed = self.kappa * size if math.isfinite(size) else 0.0
        return np.array([direction.real * speed, direction.imag * speed]), ratio

    def _paper_command(self, leg: Leg, z: complex, moving: MovingEllipses) -> np.ndarray:
        """`paper`: the field of eq 12 at the robot, as the velocity (flow) or its heading at max_speed*M_W;
        no guard, no stagnation test, no escape (module docstring, "Variants")."""
        c = complex(self._conjugate(np.array([z]), leg, moving)[0])
        flow = c.conjugate()
        size = abs(flow)
        if not (math.isfinite(size) and size > fe.TINY):
            return np.zeros(2)
        if self.params.speed_model == "flow":
            velocity = self.kappa * flow
        else:
            braking = -math.expm1(-self.params.k1 * abs(z - leg.target) ** (1.0 + self.params.eps))
            velocity = flow / size * (self.max_speed * braking)
        return np.array([velocity.real, velocity.imag])

    @classmethod
    def for_batch(cls, world, scenario, params, starts, headings):
        """The vectorized batch (:mod:`apfcli.planners.potential_flow.batch`) where it applies, else the
        per-robot adapter."""
        from apfcli.planners.potential_flow.batch import batch_planner

        return batch_planner(cls, world, scenario, params, starts, headings)

    def _model_what_is_near(self, scenario: Scenario, too_large: SceneTooLarge) -> None:
        """The whole scene is too large for max_panels without coarsening panels past their bound: the flow
        round the obstacles within a working radius of the robot instead, as with sensing_range but seeing
        every moving disc (docs/algorithms.md §6.8)."""
        import warnings

        from apfcli.planners.potential_flow.local_field import LocalFlow

        reach = working_radius(scenario)
        warnings.warn(
            f"potential-flow on {scenario.name}: the whole scene would need {too_large.count} panels even with "
            f"panels {MAX_COARSENING:g} times their small-scene length, more than max_panels "
            f"({too_large.max_panels}); it models the obstacles within {reach:g} m of the robot instead (set "
            "sensing_range to choose the radius; docs/algorithms.md §6.8)",
            LargeSceneWarning,
            stacklevel=2,
        )
        self.panels = None
        self.local = LocalFlow(self, reach)

    def command(self, obs: Observation) -> Command:
        if self.local is not None:
            return self.local.command(obs)
        position = np.asarray(obs.position, dtype=float)
        z = complex(position[0], position[1])
        if self.leg is None or self.leg.index != obs.target_index:
            self.leg = self._new_leg(obs.target_index, position)
        leg = self.leg
        rate = self.speeds.rate(obs.t, np.asarray(obs.moving_velocities, dtype=float).reshape(-1, 2))
        moving = self._moving(obs.moving_positions, obs.moving_velocities, rate)
        if self.paper:
            return Command(self._paper_command(leg, z, moving), "attract")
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
