"""An independent collision oracle: re-checks a finished run from the scenario and the recorded trajectory
only, with shapely and exact circle geometry, and none of apf's own geometry (it imports nothing from
apfcli.engine, apfcli.world or apfcli.flow; only the scenario models, to read the file's values).

What it checks (docs/scenario-format.md, "Semantics every planner shares": a collision is any instant with
clearance below zero, checked continuously along each step):

* the robot moves along a straight segment from one recorded state to the next, at constant speed;
* walls: the clearance is linear along a segment, so its least value is at an end point;
* static circles: the exact distance from the segment to the centre;
* polygons and rectangles: shapely's distance from the segment to the polygon (0 when the segment enters
  it, so the clearance is then ``-radius``);
* moving discs: their motion is recomputed here from the file (constant velocity; ``bounce``: the centre
  reflects within the bounds shrunk by the disc's radius; ``waypoints``: piecewise linear, holding the first
  point before and the last after). Each step is split at the disc's kinks (bounces, waypoint times), and on
  each piece the relative motion is linear, so the closest approach is exact; ``SAMPLES`` instants per step
  are also evaluated as a cross-check of the exact minimum.

A run that apf ends in ``collision`` is cut at the contact; the oracle checks the step apf planned instead
(from the recorded speed and heading at the contact: the heading follows the velocity, docs/engine.md), so
that it decides for itself whether and where that step touched.

Verdicts are compared with a tolerance ``TOLERANCE`` = 1e-9 m at grazing contacts: the oracle and apf
compute the same distances by different formulas (shapely's GEOS versus apf's projections, a segment
rebuilt from speed and heading versus the one apf stepped), which differ by rounding, about 1e-15 relative
to coordinates of tens of metres, i.e. 1e-14 m; 1e-9 m is far above that and far below anything physical
(a collision that deep would be seen by both). A step whose least clearance lies within ±TOLERANCE is a
graze: either verdict is right there, and the comparison counts it separately.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
import shapely

from apfcli.scenario.models import Circle, MovingDisc, Polygon, Rectangle, Scenario

TOLERANCE = 1e-9
SAMPLES = 8


# -- geometry -----------------------------------------------------------------------------------------------


def segment_point_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distances from segments a-b (N, 2) to points c (M, 2): (N, M), exact up to rounding."""
    ab = (b - a)[:, None, :]
    ac = c[None, :, :] - a[:, None, :]
    length2 = np.sum(ab * ab, axis=2)
    s = np.where(length2 > 0, np.sum(ac * ab, axis=2) / np.where(length2 > 0, length2, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    gap = ac - s[:, :, None] * ab
    return np.hypot(gap[..., 0], gap[..., 1])


def rectangle_polygon(rect: Rectangle) -> shapely.Polygon:
    """The rectangle built here from its centre, size and angle (not from the model's own vertices)."""
    w, h = rect.size
    box = shapely.box(-w / 2, -h / 2, w / 2, h / 2)
    a = math.radians(rect.angle)
    cos_a, sin_a = math.cos(a), math.sin(a)
    coords = np.asarray(box.exterior.coords)
    turned = np.column_stack(
        [
            rect.center[0] + coords[:, 0] * cos_a - coords[:, 1] * sin_a,
            rect.center[1] + coords[:, 0] * sin_a + coords[:, 1] * cos_a,
        ]
    )
    return shapely.Polygon(turned)


def disc_position(disc: MovingDisc, bounds: list[float], t: np.ndarray) -> np.ndarray:
    """Centre of a moving disc at times t (K,): (K, 2)."""
    t = np.asarray(t, dtype=float)
    if disc.waypoints is not None:
        w = np.asarray(disc.waypoints, dtype=float)
        return np.column_stack([np.interp(t, w[:, 0], w[:, 1]), np.interp(t, w[:, 0], w[:, 2])])
    start, velocity = np.asarray(disc.start, float), np.asarray(disc.velocity, float)
    free = start[None, :] + t[:, None] * velocity[None, :]
    if not disc.bounce:
        return free
    low = np.array([bounds[0], bounds[1]]) + disc.radius
    span = np.array([bounds[2], bounds[3]]) - disc.radius - low
    out = np.empty_like(free)
    for axis in range(2):
        if span[axis] <= 0:
            out[:, axis] = low[axis]
            continue
        phase = np.mod(free[:, axis] - low[axis], 2 * span[axis])  # triangle wave of period 2 span
        out[:, axis] = low[axis] + span[axis] - np.abs(phase - span[axis])
    return out


def disc_kinks(disc: MovingDisc, bounds: list[float], t0: float, t1: float) -> np.ndarray:
    """The instants in (t0, t1) where the disc's motion changes direction."""
    if disc.waypoints is not None:
        times = np.array([w[0] for w in disc.waypoints], dtype=float)
        return times[(times > t0) & (times < t1)]
    if not disc.bounce:
        return np.empty(0)
    kinks = []
    for axis in range(2):
        v = disc.velocity[axis]
        low = bounds[axis] + disc.radius
        span = bounds[axis + 2] - disc.radius - low
        if v == 0 or span <= 0:
            continue
        # the free coordinate start + v t meets a wall whenever it is low + m span for an integer m
        start = disc.start[axis] - low
        m0, m1 = sorted(((start + v * t0) / span, (start + v * t1) / span))
        m = np.arange(math.floor(m0), math.ceil(m1) + 1)
        times = (m * span - start) / v
        kinks.append(times[(times > t0) & (times < t1)])
    return np.concatenate(kinks) if kinks else np.empty(0)


def closest_approach(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least |d| for d moving linearly from a to b (K, 2), row by row: the closest approach of linear
    relative motion (the distance from the origin to the segment a-b), exact up to rounding."""
    ab = b - a
    length2 = np.sum(ab * ab, axis=1)
    s = np.where(length2 > 0, -np.sum(a * ab, axis=1) / np.where(length2 > 0, length2, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    gap = a + s[:, None] * ab
    return np.hypot(gap[:, 0], gap[:, 1])


# -- the check ----------------------------------------------------------------------------------------------


@dataclass
class Check:
    """Per step (N,): the least clearance over the step to static geometry and to moving discs."""

    static: np.ndarray
    moving: np.ndarray

    @property
    def clearance(self) -> np.ndarray:
        return np.minimum(self.static, self.moving)


def check_segments(scenario: Scenario, xy: np.ndarray, t: np.ndarray) -> Check:
    """Least clearance over each segment xy[k] -> xy[k+1] travelled from t[k] to t[k+1]."""
    r = scenario.robot.radius
    a, b = xy[:-1], xy[1:]
    n = len(a)
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    ends = np.stack([a, b], axis=0)  # (2, N, 2)
    walls = np.min(
        np.stack([ends[..., 0] - xmin, xmax - ends[..., 0], ends[..., 1] - ymin, ymax - ends[..., 1]]),
        axis=(0, 1),
    )
    static = walls - r

    circles = [o for o in scenario.obstacles if isinstance(o, Circle)]
    if circles:
        centres = np.array([c.center for c in circles], dtype=float)
        radii = np.array([c.radius for c in circles], dtype=float)
        gaps = segment_point_distance(a, b, centres) - radii[None, :] - r
        static = np.minimum(static, gaps.min(axis=1))

    polygons = [
        shapely.Polygon(o.points) if isinstance(o, Polygon) else rectangle_polygon(o)
        for o in scenario.obstacles
        if isinstance(o, (Polygon, Rectangle))
    ]
    if polygons:
        lines = shapely.linestrings(np.stack([a, b], axis=1))
        gaps = shapely.distance(lines[:, None], np.array(polygons, dtype=object)[None, :]) - r
        static = np.minimum(static, gaps.min(axis=1))

    moving = np.full(n, np.inf)
    discs = [o for o in scenario.obstacles if isinstance(o, MovingDisc)]
    bounds = scenario.workspace.bounds
    duration = t[1:] - t[:-1]
    safe = np.where(duration > 0, duration, 1.0)

    def robot_at(times_: np.ndarray, steps: np.ndarray) -> np.ndarray:
        s = np.where(duration[steps] > 0, (times_ - t[steps]) / safe[steps], 0.0)
        return a[steps] + s[:, None] * (b[steps] - a[steps])

    for disc in discs:
        # pieces: every step, split at the disc's kinks within it
        kinks = disc_kinks(disc, bounds, float(t[0]), float(t[-1])) if n else np.empty(0)
        times = np.unique(np.concatenate([t, kinks]))
        step_of = np.clip(np.searchsorted(t, times[:-1], side="right") - 1, 0, n - 1)
        t0, t1 = times[:-1], times[1:]
        d0 = robot_at(t0, step_of) - disc_position(disc, bounds, t0)
        d1 = robot_at(t1, step_of) - disc_position(disc, bounds, t1)
        exact = closest_approach(d0, d1) - disc.radius - r
        per_step = np.full(n, np.inf)
        np.minimum.at(per_step, step_of, exact)
        # a step of zero duration (the robot at rest at an instant) is its end point
        zero = duration <= 0
        if zero.any():
            at = disc_position(disc, bounds, t[:-1][zero])
            per_step[zero] = np.hypot(*(a[zero] - at).T) - disc.radius - r

        # several samples per step: never below the exact minimum
        fractions = np.linspace(0.0, 1.0, SAMPLES)
        sample_t = t[:-1, None] + fractions[None, :] * duration[:, None]
        steps = np.repeat(np.arange(n), SAMPLES)
        sample_xy = robot_at(sample_t.ravel(), steps)
        sampled = (
            (np.hypot(*(sample_xy - disc_position(disc, bounds, sample_t.ravel())).T) - disc.radius - r)
            .reshape(n, SAMPLES)
            .min(axis=1)
        )
        assert np.all(sampled >= per_step - 1e-9), "the oracle's closest approach is above a sample"
        moving = np.minimum(moving, per_step)
    return Check(static=static, moving=moving)


@dataclass(frozen=True)
class Verdict:
    """The oracle's reading of one run and how it compares with apf's status."""

    apf_collision: bool
    oracle_collision: bool  # some step goes deeper than TOLERANCE
    first_step: int | None  # the oracle's first step deeper than TOLERANCE (1-based: the step ending there)
    graze: bool  # the verdicts were decided within ±TOLERANCE
    agrees: bool
    missed: bool  # the oracle finds a collision apf did not (or an earlier one)
    invented: bool  # apf reports a collision the oracle does not find, even within TOLERANCE
    least_clearance: float


def judge(scenario: Scenario, run) -> Verdict:
    """The oracle's verdict on a finished run (``run`` has ``t``, ``x``, ``y``, ``speed``, ``heading``,
    ``status``), compared with apf's status."""
    xy = np.column_stack([run.x, run.y]).astype(float)
    t = np.asarray(run.t, dtype=float)
    apf_collision = run.status == "collision"
    if apf_collision and len(t) >= 2:
        # the step apf planned, rebuilt from the speed and heading at the contact
        dt = scenario.sim.dt
        heading, speed = float(run.heading[-1]), float(run.speed[-1])
        xy = xy.copy()
        t = t.copy()
        xy[-1] = xy[-2] + speed * dt * np.array([math.cos(heading), math.sin(heading)])
        t[-1] = t[-2] + dt
    n = len(t) - 1
    if n < 1:
        return Verdict(apf_collision, False, None, False, not apf_collision, False, apf_collision, math.inf)
    clearance = check_segments(scenario, xy, t).clearance
    deep = np.flatnonzero(clearance < -TOLERANCE)
    first = int(deep[0]) + 1 if len(deep) else None
    least = float(clearance.min())
    if apf_collision:
        if first is None:
            graze = bool(clearance[-1] < TOLERANCE) and not (clearance[:-1] < -TOLERANCE).any()
            return Verdict(True, False, None, graze, graze, False, not graze, least)
        agrees = first == n
        return Verdict(True, True, first, False, agrees, first < n, False, least)
    if first is None:
        graze = bool((clearance < TOLERANCE).any())
        return Verdict(False, False, None, graze, True, False, False, least)
    return Verdict(False, True, first, False, False, True, False, least)


# -- generated runs -----------------------------------------------------------------------------------------

KINDS = ("forest", "polygons", "traffic", "maze")
# A robot that cannot stop or turn at once (benchmarks/safety_filter.py), so that collisions occur, and
# traffic discs three times as fast as generated, so that some of them are with moving discs.
FAST_ROBOT = {"max_speed": 3.0, "max_accel": 1.5, "max_turn_rate": 90.0}
TRAFFIC_SPEEDUP = 3.0


def fast_scene(data: dict) -> dict:
    data = copy.deepcopy(data)
    data["robot"].update(FAST_ROBOT)
    data.pop("expect", None)
    for obstacle in data.get("obstacles", []):
        if obstacle.get("type") == "moving_disc" and obstacle.get("velocity") is not None:
            obstacle["velocity"] = [v * TRAFFIC_SPEEDUP for v in obstacle["velocity"]]
    return data


def generated_runs(seed: int, count: int, kinds=KINDS, planners=None, max_time: float | None = None):
    """(kind, planner, safety filter, scenario, run) for ``count`` scenes of each kind (``apf generate
    KIND --seed SEED``), every planner, safety filter off and on (safety margin 0)."""
    from apfcli.generate import generate
    from apfcli.planners import planner_names
    from apfcli.scenario import PlannerSpec, scenario_from_dict
    from apfcli.sim import simulate

    for kind in kinds:
        for data in generate(kind, seed, count):
            data = fast_scene(data)
            if max_time is not None:
                data.setdefault("sim", {})["max_time"] = max_time
            scenario = scenario_from_dict(data)
            for planner in planners or planner_names():
                for on in (False, True):
                    spec = PlannerSpec(name=planner, params={"safety_margin": 0.0, "safety_filter": on})
                    yield kind, planner, on, scenario, simulate(scenario, spec)
