"""Numbers for the `potential-flow` planner (paper 000; docs/algorithms.md §2, §6.1-6.5, §6.9).

Exactness of the planner's own assembled field, the corrections, the parameters, the run-time guard, the
paper's three figures (and the variants that fail as the paper says), the traps that the `panels` model
solves, the bundled scenarios, and a seeded subset of the robustness benchmark
(`benchmarks/potential_flow_robustness.py` has the full run).
"""

from __future__ import annotations

import importlib.util
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from conftest import make_scenario
from pydantic import ValidationError

from apfcli.flow import elements as fe
from apfcli.flow.moving import moving_ellipses
from apfcli.planners.base import Command, Observation
from apfcli.planners.potential_flow import PotentialFlowParams, PotentialFlowPlanner
from apfcli.planners.potential_flow.panel_field import _moving_disturbance
from apfcli.scenario import PlannerSpec, Scenario, ScenarioError, load_scenario
from apfcli.sim import Run, simulate
from apfcli.world import World

ROOT = Path(__file__).resolve().parent.parent
PAPERS = ROOT / "scenarios" / "papers"
THETA = np.linspace(0.0, 2.0 * np.pi, 361)[:-1]
MARGIN = PotentialFlowParams().safety_margin


def planner_for(scenario: Scenario, **params: object) -> PotentialFlowPlanner:
    planner = PotentialFlowPlanner.from_spec(World(scenario), scenario, dict(params))
    assert isinstance(planner, PotentialFlowPlanner)
    return planner


def conjugate(planner: PotentialFlowPlanner, z: np.ndarray, t: float = 0.0) -> np.ndarray:
    """The planner's assembled conjugate velocity (heading field, M_W = 1) for its current leg."""
    positions, velocities = planner.world.moving.state(t)
    return planner._conjugate(
        np.asarray(z, dtype=complex), planner.leg, planner._moving(positions, velocities)
    )


def boundary_flux(c: np.ndarray, dz: np.ndarray, body_velocity: complex = 0j) -> np.ndarray:
    """Normal velocity of the fluid relative to the body along a boundary, per unit speed:
    ``Im((c - conj U) dz) / (|c| |dz|)`` (zero flux through ``dz`` <=> a streamline of the relative flow)."""
    return np.imag((c - np.conj(body_velocity)) * dz) / (np.abs(c) * np.abs(dz))


@cache
def run_file(path: Path, **params: object) -> Run:
    """One simulation of a bundled scenario with potential-flow, shared between tests."""
    scenario = load_scenario(path)
    base = dict(scenario.planner_spec_for("potential-flow").params)
    base.update(params)
    return simulate(scenario, PlannerSpec(name="potential-flow", params=base))


def min_static_clearance(run: Run) -> float:
    return float(run.swept_static.min())


# ----------------------------------------------------------------------------------------------------------
# exactness of the planner's own field
# ----------------------------------------------------------------------------------------------------------

OPEN = {
    "workspace": {"bounds": [0.0, 0.0, 40.0, 40.0]},
    "robot": {"start": [4.0, 20.0]},
    "targets": [[34.0, 21.0]],
}


@pytest.mark.parametrize("gamma", [0.0, 1.55, -1.74])
def test_single_cylinder_boundary_is_a_streamline_of_the_planners_field(gamma: float) -> None:
    """§2.1 + §2.7: the inflated circle is a streamline of the planner's own assembled field, with or without
    the vortex, and the field is exactly the circle-theorem flow (far from the walls, whose barrier is 0)."""
    scenario = make_scenario(**OPEN, obstacles=[{"type": "circle", "center": [20.0, 20.0], "radius": 1.0}])
    planner = planner_for(scenario, obstacle_model="ellipses", vortex="off", circulations={0: gamma})
    radius = 1.0 + planner.inflation
    z = 20 + 20j + radius * np.exp(1j * THETA)
    c = conjugate(planner, z)
    assert np.max(np.abs(boundary_flux(c, 1j * (z - (20 + 20j))))) < 1e-12
    exact = fe.cylinder_velocity(z, 20 + 20j, radius, 34 + 21j, 1.0) + fe.vortex_velocity(
        z, 20 + 20j, gamma, 1.8
    )
    assert np.max(np.abs(c - exact)) < 1e-12 * np.abs(exact).max()


def test_single_polygon_becomes_one_ellipse_whose_boundary_is_a_streamline() -> None:
    """§2.6: a convex polygon is one Zhukovsky ellipse (its inflated minimum-area enclosing ellipse) and the
    model ellipse is a streamline of the planner's field; it encloses the inflated polygon."""
    rectangle = {"type": "rectangle", "center": [20.0, 20.0], "size": [4.0, 1.5], "angle": 30.0}
    scenario = make_scenario(**OPEN, obstacles=[rectangle])
    planner = planner_for(scenario, obstacle_model="ellipses", vortex="off")
    model = planner.ellipses
    assert len(model.ellipses) == 1
    r, m, centre = float(model.r[0]), complex(model.m[0]), complex(model.centre[0])
    zeta = r * np.exp(1j * THETA)
    z = centre + fe.zhukovsky(zeta, m)
    c = conjugate(planner, z)
    assert np.max(np.abs(boundary_flux(c, 1j * zeta * fe.zhukovsky_jacobian(zeta, m)))) < 1e-10
    # the model ellipse encloses the inflated rectangle: every boundary point is at least the inflation away
    distance = planner.world.static.min_distance(np.column_stack([z.real, z.imag]))
    assert distance.min() >= planner.inflation - 1e-9
    axes = model.ellipses[0]
    # tight: no larger than the minimum ellipse of the inflated rectangle's bounding box, (w h)/2 = 4.83,
    # and larger than the inflated rectangle itself
    assert (4.6 * 2.1 - (4 - math.pi) * 0.09) / math.pi < axes.semi_major * axes.semi_minor < 4.6 * 2.1 / 2


@pytest.mark.parametrize("look_ahead", [0.0, 1.0])
def test_moving_disc_and_its_zhukovsky_ellipse_carry_the_body_velocity_on_their_boundary(
    look_ahead: float,
) -> None:
    """§2.2 / §2.6 eq 7-8: a lone moving obstacle (M_D = 1) is a streamline of the relative flow: the
    fluid's normal velocity on the disc (T_h = 0) or on its elongated ellipse (T_h = 1 s) is the body's."""
    velocity = [0.3, -0.6]
    disc = {"type": "moving_disc", "radius": 0.8, "start": [20.0, 22.0], "velocity": velocity}
    scenario = make_scenario(**OPEN, obstacles=[disc])
    planner = planner_for(scenario, obstacle_model="ellipses", chasing_domain=False, look_ahead=look_ahead)
    moving = planner._moving(*planner.world.moving.state(0.0))
    r, m = float(moving.r[0]), complex(moving.m[0])
    assert (m == 0) == (look_ahead == 0.0)
    zeta = r * (1.0 + 1e-12) * np.exp(1j * THETA)  # the fluid side of the boundary
    z = moving.centre[0] + fe.zhukovsky(zeta, m)
    c = conjugate(planner, z)
    flux = boundary_flux(c, 1j * zeta * fe.zhukovsky_jacobian(zeta, m), complex(*velocity))
    assert np.max(np.abs(flux)) < 1e-9


def test_assembled_field_is_the_weighted_superposition_of_section_2_8() -> None:
    """Several circles and a polygon's ellipse with vortices: the planner's field equals
    ``elements.superposed_velocity`` (eq 12) at points outside every body and away from the walls."""
    obstacles = [
        {"type": "circle", "center": [14.0, 18.0], "radius": 1.0},
        {"type": "circle", "center": [22.0, 25.0], "radius": 1.5},
        {"type": "polygon", "points": [[26.0, 14.0], [29.0, 15.0], [27.0, 17.5]]},
    ]
    scenario = make_scenario(**OPEN, obstacles=obstacles)
    planner = planner_for(scenario, obstacle_model="ellipses", vortex="off", circulations={0: 0.9, 2: -1.2})
    model = planner.ellipses
    gamma = planner.leg.strengths
    reference = fe.FlowObstacles.build(model.centre, model.r, model.m, gamma=gamma, length=1.0, chi=1.0)
    rng = np.random.default_rng(1)
    z = rng.uniform(8, 32, 400) + 1j * rng.uniform(8, 32, 400)
    zeta = fe.zhukovsky_inverse(z[:, None] - model.centre, model.m)
    outside = np.all(np.abs(zeta) > model.r * 1.001, axis=1)
    got = conjugate(planner, z[outside])
    want = fe.superposed_velocity(z[outside], 34 + 21j, 1.0, reference, delta=planner.params.weight_floor)
    assert outside.sum() > 300
    assert np.max(np.abs(got - want)) < 1e-10 * np.abs(want).max()
    assert gamma[1] == 0.0 and gamma[0] == pytest.approx(0.9 / 1.8) and gamma[2] == pytest.approx(-1.2 / 1.8)


def test_next_to_a_body_its_own_exact_flow_dominates() -> None:
    """λ of §2.8 -> 1 at a body: just outside one of three cylinders the field is that body's exact flow, up
    to the others' weights, which the floor δ = 0.01 m keeps near δ Σ 1/d_k (here about 0.2 %)."""
    obstacles = [{"type": "circle", "center": [x, 20.0], "radius": 1.0} for x in (12.0, 20.0, 28.0)]
    scenario = make_scenario(**OPEN, obstacles=obstacles)
    planner = planner_for(scenario, obstacle_model="ellipses", vortex="off")
    radius = 1.0 + planner.inflation
    z = 20 + 20j + (radius + 1e-4) * np.exp(1j * THETA)
    exact = fe.cylinder_velocity(z, 20 + 20j, radius, 34 + 21j, 1.0)
    assert np.max(np.abs(conjugate(planner, z) - exact) / np.abs(exact).max()) < 5e-3


def test_panel_model_encloses_the_inflated_obstacles_and_its_boundaries_are_streamlines() -> None:
    """§6.3 panels: the model's boundaries lie outside the inflated obstacles (chord sag added), and the
    field has no flux through any panel (exact collocation) and a small normal velocity between."""
    for name in ("u-cup.yaml", "benchmark/polygons-s1-005.yaml"):  # the second has shallow polygon corners
        scenario = load_scenario(ROOT / "scenarios" / name)
        planner = planner_for(scenario)
        model = planner.panels.model
        # Along every panel, not just at its ends: straight panels cut inside curved inflated outlines.
        along = model.z1[:, None] + np.linspace(0.0, 1.0, 11)[None, :] * (model.z2 - model.z1)[:, None]
        samples = np.column_stack([along.real.ravel(), along.imag.ravel()])
        assert planner.world.static.min_distance(samples).min() >= planner.inflation - 1e-9, name
    q = planner.leg.strengths
    near = model.control_points + 1e-6 * model.normals
    speed = np.abs(model.conjugate_velocity(near, q))
    normal = model.normal_velocity(near, model.normals, q)
    assert np.median(np.abs(normal) / speed) < 0.01
    assert model.n_panels < planner.params.max_panels


def test_moving_ellipse_in_a_uniform_stream_is_exact() -> None:
    """The panels model's moving-obstacle term ``d_V - M_D d_U`` (M_D = 1): an ellipse moving at U through a
    uniform stream V has zero relative normal velocity on its boundary."""
    params = PotentialFlowParams(chasing_domain=False)
    moving = moving_ellipses(np.array([[3.0, -2.0]]), np.array([[0.4, 0.5]]), np.array([0.7]), 0.3, 1.0)
    stream = np.array([1.0 - 0.3j])  # velocity vector of the stream
    zeta = moving.r[0] * (1.0 + 1e-12) * np.exp(1j * THETA)  # the fluid side of the boundary
    z = moving.centre[0] + fe.zhukovsky(zeta, moving.m[0])
    c = np.conj(stream[0]) + _moving_disturbance(z[:, None], moving, stream, params, 0.0)
    flux = boundary_flux(c, 1j * zeta * fe.zhukovsky_jacobian(zeta, moving.m[0]), complex(0.4, 0.5))
    assert np.max(np.abs(flux)) < 1e-10


# ----------------------------------------------------------------------------------------------------------
# corrections
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("model", ["panels", "ellipses"])
def test_speed_is_max_speed_times_m_w_finite_and_braking_into_the_target(model: str) -> None:
    """§2.3/§6.5: the desired speed is max_speed * (1 - exp(-k1 d)), finite, decreasing into the target."""
    scenario = make_scenario(robot={"max_speed": 1.5})
    planner = planner_for(scenario, obstacle_model=model, k1=2.0)
    distance = np.array([6.0, 3.0, 1.0, 0.5, 0.1, 0.01, 0.0])
    points = np.column_stack([19.0 - distance, np.full(distance.shape, 5.0)])
    speed = np.hypot(*planner.field(points, 0.0).T)
    assert np.all(np.isfinite(speed)) and speed[-1] == 0.0
    assert np.allclose(speed, 1.5 * -np.expm1(-2.0 * distance), rtol=1e-12)
    assert np.all(np.diff(speed) < 0)


def test_chasing_correction_removes_the_doublet_behind_a_moving_disc_and_keeps_it_in_front() -> None:
    """§2.4: behind the disc the field equals that of the same disc at rest (M_D = 0), in front that of the
    plain doublet (M_D = 1); ``chasing_domain: false`` keeps the pull behind (Fig. 4a)."""
    disc = {"type": "moving_disc", "radius": 0.8, "start": [20.0, 20.0], "velocity": [0.8, 0.0]}
    still = {"type": "moving_disc", "radius": 0.8, "start": [20.0, 20.0], "velocity": [0.0, 0.0]}
    common = {"obstacle_model": "ellipses", "look_ahead": 0.0}
    with_md = planner_for(make_scenario(**OPEN, obstacles=[disc]), **common)
    without_md = planner_for(make_scenario(**OPEN, obstacles=[disc]), chasing_domain=False, **common)
    at_rest = planner_for(make_scenario(**OPEN, obstacles=[still]), **common)
    behind, ahead = np.array([18.0 + 20.0j]), np.array([22.0 + 20.0j])
    assert conjugate(with_md, behind) == pytest.approx(conjugate(at_rest, behind), rel=1e-12)
    assert conjugate(with_md, ahead) == pytest.approx(conjugate(without_md, ahead), rel=1e-12)
    pull = np.conj(conjugate(without_md, behind) - conjugate(with_md, behind))[0]
    assert pull.real > 0.05  # the removed doublet drags the robot after the disc (+x)


# ----------------------------------------------------------------------------------------------------------
# parameters
# ----------------------------------------------------------------------------------------------------------


def test_every_parameter_has_a_default_and_a_description() -> None:
    for name, spec in PotentialFlowParams.model_fields.items():
        assert not spec.is_required(), name
        assert spec.description and len(spec.description) > 20, name
    defaults = PotentialFlowParams()
    assert (defaults.q_e, defaults.vortex_length, defaults.obstacle_model) == (1.0, 1.8, "panels")
    with pytest.raises(ValidationError):
        PotentialFlowParams.model_validate({"no_such_parameter": 1})


def test_circulations_naming_a_missing_or_moving_obstacle_are_refused_at_construction() -> None:
    scenario = make_scenario(
        obstacles=[
            {"type": "circle", "center": [10.0, 5.0], "radius": 1.0},
            {"type": "moving_disc", "radius": 0.4, "start": [15.0, 2.0], "velocity": [0.0, 0.3]},
        ]
    )
    with pytest.raises(ValueError, match=r"circulations: obstacle index 5 does not exist.*2 obstacles"):
        planner_for(scenario, circulations={5: 1.0})
    with pytest.raises(ValueError, match=r"circulations: obstacles\[1\] is a moving_disc"):
        planner_for(scenario, circulations={1: 1.0})
    strengths = planner_for(scenario, obstacle_model="ellipses", circulations={0: 1.8}).leg.strengths
    assert strengths.tolist() == [1.0]  # Γ / L
    problems = PotentialFlowPlanner.scenario_problems(
        scenario, PotentialFlowParams(circulations={5: 1.0, 1: 2.0})
    )
    assert [where for where, _ in problems] == [("circulations", 5), ("circulations", 1)]


# ----------------------------------------------------------------------------------------------------------
# the guard
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("max_turn_rate", [None, 90.0])
def test_guard_keeps_the_inflated_boundary_and_half_the_clearance(max_turn_rate: float | None) -> None:
    """§2.9/§6.9: whatever the field asks, the step the robot takes approaches no inflated boundary by more
    than half the remaining gap and covers at most half the clearance (so it cannot collide)."""
    from apfcli.sim import apply_limits

    obstacles = [
        {"type": "circle", "center": [6.0, 5.0], "radius": 1.0},
        {
            "type": "polygon",
            "points": [[11, 2], [14, 2], [14, 8], [11, 8], [11, 7], [13, 7], [13, 3], [11, 3]],
        },
    ]
    scenario = make_scenario(obstacles=obstacles, robot={"max_turn_rate": max_turn_rate})
    planner = planner_for(scenario)
    rng = np.random.default_rng(3)
    dt, checked = scenario.sim.dt, 0
    turn = math.radians(max_turn_rate) if max_turn_rate else None
    for _ in range(3000):
        p = rng.uniform([0.3, 0.3], [19.7, 9.7])
        distance, normal, _ = planner.query.pieces(p)
        gap = distance - planner.inflation
        if gap.min() < 0 or gap.min() > 0.3:
            continue
        desired = rng.normal(size=2) * 2.0
        heading = float(rng.uniform(-math.pi, math.pi))
        state = (np.zeros(2), heading)
        v = planner._guard(p, desired, (distance, normal), np.empty((0, 2)), np.empty((0, 2)), state)
        actual, _ = apply_limits(v, np.zeros(2), heading, dt, 1.0, None, turn)
        approach = -(normal @ actual) * dt
        assert np.all(approach <= 0.5 * gap + 1e-12)
        assert math.hypot(*actual) * dt <= 0.5 * (distance.min() - 0.2) + 1e-12
        checked += 1
    assert checked > 200


# ----------------------------------------------------------------------------------------------------------
# the paper's figures
# ----------------------------------------------------------------------------------------------------------


def test_fig3_classic_stalls_at_a_and_the_vortices_carry_the_robot_round_the_north_side() -> None:
    path = PAPERS / "potential-flow-fig3-vortices.yaml"
    scenario = load_scenario(path)
    classic = simulate(scenario, "classic")
    assert classic.status == "stuck" and 7.0 < classic.x[-1] < 9.0 and abs(classic.y[-1]) < 0.05  # point A
    flow = run_file(path)
    assert flow.status == "reached" and min_static_clearance(flow) > 1.0
    crossing = np.argmin(np.abs(flow.x - 10.0))
    assert flow.y[crossing] > 3.0 and flow.y.max() < 8.0  # over the top, as Γ > 0 (clockwise) says (§2.7)
    # The paper's vortices are part of the field from the start, not an escape: no escape mode is entered.
    assert set(flow.mode) == {"attract"}
    without = simulate(
        scenario,
        scenario.planner.model_copy(
            update={"params": {**scenario.planner.params, "circulations": {}, "vortex": "off"}}
        ),
    )
    assert without.y.max() < flow.y.max() - 2.0  # the detour over the top is the vortices' doing


@pytest.mark.parametrize(("gamma", "side"), [(1.55, 1.0), (-1.55, -1.0)])
def test_t3c_the_sign_of_the_vortex_chooses_the_side_and_without_one_the_robot_stalls(
    gamma: float, side: float
) -> None:
    """§2.10 T3c: one cylinder on the line; Γ = 0 stalls at the rear stagnation point (the inflated circle's
    rear, x = 10 - 1.5), Γ > 0 passes north, Γ < 0 south (ellipses model, automatic vortices off)."""
    data = {
        "workspace": {"bounds": [-2.0, -9.0, 24.0, 9.0]},
        "robot": {"start": [0.0, 0.0], "max_speed": 1.2, "heading": 0.0},
        "targets": [[20.0, 0.0]],
        "obstacles": [{"type": "circle", "center": [10.0, 0.0], "radius": 1.2}],
        "sim": {"max_time": 80.0, "stuck_time": 8.0},
    }
    scenario = make_scenario(**data)
    base = {"obstacle_model": "ellipses", "vortex": "off"}
    stalled = simulate(scenario, PlannerSpec(name="potential-flow", params=base))
    assert stalled.status == "stuck"
    assert stalled.x[-1] == pytest.approx(10.0 - 1.2 - 0.3, abs=0.05) and abs(stalled.y[-1]) < 1e-6
    turned = simulate(
        scenario, PlannerSpec(name="potential-flow", params={**base, "circulations": {0: gamma}})
    )
    assert turned.status == "reached"
    assert side * turned.y[np.argmin(np.abs(turned.x - 10.0))] > 1.5


def test_fig4_a_plain_doublet_follows_the_obstacle_and_the_full_method_goes_round() -> None:
    """§2.10 T4: with M_D (the full method) the robot passes behind the disc and reaches the target without
    straying; the plain doublet (chasing_domain: false) draws it along after the disc, away from the target."""
    path = PAPERS / "potential-flow-fig4-moving-obstacle.yaml"
    scenario = load_scenario(path)
    variants = [spec.params for spec in scenario.compare_specs() if spec.name == "potential-flow"]
    assert {"obstacle_model": "ellipses", "chasing_domain": False} in variants  # shown by `apf compare`
    full = run_file(path)
    plain = run_file(path, chasing_domain=False)
    assert full.status == "reached" and full.y.min() > -1.0 and float(full.swept_moving.min()) > 0.3
    assert plain.status == "reached"  # eventually, after the detour
    assert plain.y.min() < -6.0  # followed the disc (moving to -y) far from the line to the target
    assert plain.t[-1] > 1.5 * full.t[-1]
    # while it followed, it stayed in the disc's wake: behind it (relative to the disc's motion) and close
    discs = np.array([World(scenario).moving.positions(t)[0] for t in plain.t])
    behind = (plain.y > discs[:, 1]) & (np.hypot(plain.x - discs[:, 0], plain.y - discs[:, 1]) < 4.0)
    assert np.count_nonzero(behind & (plain.y < -2.0)) * scenario.sim.dt > 3.0


def test_fig5_every_sub_target_without_contact_and_the_moving_obstacles_never_hit_the_fixed_ones() -> None:
    path = PAPERS / "potential-flow-fig5-complex.yaml"
    scenario = load_scenario(path)
    world = World(scenario)
    for t in np.arange(0.0, scenario.sim.max_time, 0.25):  # the paper's assumption, checked on the scene
        centres = world.moving.positions(t)
        gaps = world.static.distances(centres)[0][:, : world.static.n_circles] - world.moving.radii[:, None]
        assert gaps.min() > 0.5
    run = run_file(path)
    assert run.status == "reached" and run.targets_reached == 7
    assert float(run.swept_moving.min()) > 0.05 and min_static_clearance(run) >= MARGIN - 1e-9
    assert math.degrees(run.heading[0]) == pytest.approx(255.0 - 360.0)


@cache
def run_entry(path: Path, label: str, **overrides: object) -> Run:
    """One simulation of a labelled `compare` entry of a bundled scenario (its params, then ``overrides``)."""
    scenario = load_scenario(path)
    spec = scenario.spec_named(label)
    return simulate(scenario, spec.model_copy(update={"params": {**spec.params, **overrides}}))


def test_fig3_paper_vortices_carry_the_robot_north_and_without_them_it_runs_into_the_cusp() -> None:
    """The paper's method (variant paper: two bodies, Γ1 = 1.55 and Γ2 = 1.74 each its own): round the
    north side about 6 m up, as the reconstruction of §2.10 T3b says, with no escape.  Without vortices the
    paper's weighted superposition of the two touching cylinders leaks through their union (§2.8
    limitation): the flow runs into the cusp where they meet, which the simulator reports."""
    path = PAPERS / "potential-flow-fig3-vortices.yaml"
    run = run_entry(path, "potential-flow-paper")
    assert run.status == "reached" and set(run.mode) == {"attract"}
    crossing = np.argmin(np.abs(run.x - 10.0))
    assert run.y[crossing] > 4.0 and 5.0 < run.y.max() < 7.0
    assert min_static_clearance(run) > 1.0
    scenario = load_scenario(path)
    leak = simulate(scenario, PlannerSpec(name="potential-flow", params={"variant": "paper"}))
    assert leak.status == "collision" and leak.collision.obstacle.startswith("obstacles[")
    # on the line, straight into the cusp: first contact where the robot's disc (radius 0.2) meets both circles
    contact = 10.0 - math.sqrt((1.2 + scenario.robot.radius) ** 2 - 1.0**2)
    assert leak.collision.position[0] == pytest.approx(contact, abs=0.02)
    assert abs(leak.collision.position[1]) < 1e-6


def test_fig4_paper_passes_behind_the_disc_and_without_m_d_follows_it_away_from_the_target() -> None:
    """The paper's method: the ellipse's doublet with M_D sends the robot behind the disc (the disc is south
    of it when it crosses the disc's track), about 3 m clear (the reconstruction's 3.1); without M_D the
    wake draws the robot after the disc, away from the target: in the figure's workspace into the south
    wall (no wall treatment in the paper's method), in the deep one 30 m south when the time runs out."""
    path = PAPERS / "potential-flow-fig4-moving-obstacle.yaml"
    scenario = load_scenario(path)
    world = World(scenario)
    full = run_entry(path, "potential-flow-paper")
    assert full.status == "reached" and float(full.swept_moving.min()) > 3.0 and full.y.min() > -0.5
    crossing = int(np.argmin(np.abs(full.x - 7.0)))
    assert world.moving.positions(full.t[crossing])[0][1] < full.y[crossing] - 3.0  # behind the disc
    into_wall = simulate(
        scenario, PlannerSpec(name="potential-flow", params={"variant": "paper", "chasing_domain": False})
    )
    assert into_wall.status == "collision" and into_wall.collision.obstacle == "wall ymin"
    deep = PAPERS / "potential-flow-fig4a-chasing-domain.yaml"
    deep_scenario = load_scenario(deep)
    for label in ("potential-flow-paper-no-chasing", "potential-flow-no-chasing"):
        plain = run_entry(deep, label)
        assert plain.status == "timeout" and plain.y[-1] < -25.0 and plain.x.max() < 10.0
        discs = np.array([world.moving.positions(t)[0] for t in plain.t])
        behind = (plain.y > discs[:, 1]) & (np.hypot(plain.x - discs[:, 0], plain.y - discs[:, 1]) < 4.0)
        assert np.count_nonzero(behind) * deep_scenario.sim.dt > 25.0, label  # in the wake most of the 45 s
    assert run_entry(deep, "potential-flow-paper").status == "reached"


def test_fig5_paper_every_sub_target_in_order_without_contact() -> None:
    run = run_entry(PAPERS / "potential-flow-fig5-complex.yaml", "potential-flow-paper")
    assert run.status == "reached" and run.targets_reached == 7
    assert np.all(np.diff(run.target) >= 0)  # in order
    assert float(run.swept_moving.min()) > 0.5 and min_static_clearance(run) > 0.05
    assert set(run.mode) == {"attract"}


@pytest.mark.parametrize("name", ["potential-flow-fig4-moving-obstacle", "potential-flow-fig5-complex"])
def test_the_default_panels_model_also_solves_the_moving_figures(name: str) -> None:
    run = run_file(PAPERS / f"{name}.yaml", obstacle_model="panels")
    assert run.status == "reached" and min_static_clearance(run) >= MARGIN - 1e-9
    assert float(run.swept_moving.min()) > 0.05


# ----------------------------------------------------------------------------------------------------------
# traps the panels model solves, and the bundled scenarios
# ----------------------------------------------------------------------------------------------------------

TRAPS = [
    "scenarios/u-cup.yaml",
    "scenarios/benchmark/trap-deep-cup.yaml",
    "scenarios/room-door-away.yaml",
    "scenarios/benchmark/trap-room-door.yaml",
    "scenarios/corridor.yaml",
    "scenarios/comb-dead-ends.yaml",
    "scenarios/benchmark/trap-twin-cylinders.yaml",
]


@pytest.mark.parametrize("relative", TRAPS, ids=lambda p: Path(p).stem)
def test_panels_solve_cups_rooms_with_a_door_away_and_corridors(relative: str) -> None:
    """§6.3: a harmonic field with exact boundaries has no interior minima; the classic field is stuck in
    each of these (their own `expect` entries), potential-flow with panels reaches the goal."""
    run = run_file(ROOT / relative, obstacle_model="panels")
    assert run.status == "reached", run.status
    assert min_static_clearance(run) >= MARGIN - 1e-9  # never inside an inflated obstacle
    shortest = {"corridor": 26.0, "u-cup": 17.0}.get(Path(relative).stem)
    if shortest:  # straight through the corridor; round the cup without a long detour
        path = float(np.hypot(*np.diff(np.column_stack([run.x, run.y]), axis=0).T).sum())
        assert path < 1.25 * shortest


BUNDLED = sorted(p for p in (ROOT / "scenarios").glob("**/*.yaml") if "follow-wall" not in p.name) + [
    ROOT / "apfcli" / "data" / "showcase.yaml"
]


@pytest.mark.parametrize("path", BUNDLED, ids=lambda p: p.stem)
def test_bundled_scenarios_never_see_the_robot_inside_an_inflated_obstacle(path: Path) -> None:
    """Every bundled scenario with potential-flow (its default model): no collision, and the swept static
    clearance never below the safety margin (the robot never enters an inflated static obstacle)."""
    run = run_file(path)
    assert run.status != "collision", run.collision
    assert min_static_clearance(run) >= MARGIN - 1e-9
    assert run.status == "reached", run.status  # measured: all of them


# ----------------------------------------------------------------------------------------------------------
# robustness (seeded subset of benchmarks/potential_flow_robustness.py)
# ----------------------------------------------------------------------------------------------------------


def _robustness_module():
    spec = importlib.util.spec_from_file_location(
        "potential_flow_robustness", ROOT / "benchmarks" / "potential_flow_robustness.py"
    )
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


def test_random_scenes_never_see_a_static_collision() -> None:
    """25 random static scenes (circles, non-convex polygons, cups, walls fused with the box) and 10 with
    moving discs: zero static collisions (asserted), and the success rate measured against the benchmark."""
    bench = _robustness_module()
    static = [bench.run_scene(bench.static_scene(0, i), {}) for i in range(25)]
    moving = [bench.run_scene(bench.moving_scene(0, i), {}) for i in range(10)]
    for family in (static, moving):
        assert sum(r["static_collision"] for r in family) == 0
        assert min(r["min_clearance_static"] for r in family) >= MARGIN - 1e-9
    static_summary, moving_summary = bench.summary(static), bench.summary(moving)
    print(f"\nstatic: {static_summary}\nmoving: {moving_summary}")
    assert static_summary["success"] >= 0.95 and moving_summary["success"] >= 0.9
    assert static_summary["median_ratio"] < 1.15


def test_random_scenes_with_acceleration_and_turn_rate_limits_never_see_a_static_collision() -> None:
    """With max_accel and max_turn_rate the robot cannot always brake or turn in time: the guard checks the
    velocity the limits will produce and brakes along the boundary normals; no static collision, and at
    most a couple of centimetres into the safety margin."""
    bench = _robustness_module()
    for index in range(6):
        data = bench.static_scene(0, index)
        data["robot"].update({"max_accel": 1.0, "max_turn_rate": 90.0})
        result = bench.run_scene(data, {})
        assert not result["static_collision"], result
        assert result["min_clearance_static"] > MARGIN - 0.02, result
        assert result["status"] == "reached", result


def test_a_slow_turning_robot_next_to_an_obstacle_turns_away_instead_of_freezing() -> None:
    """With a low turn-rate limit a robot starting just outside the safety margin, facing the obstacle, can
    take no step of its wish at once; it must turn in place towards it and go on, not freeze at the
    boundary (a review found 9 of 30 such starts stuck at 30°/s before the fix)."""
    rng = np.random.default_rng(5)
    reached = 0
    for _ in range(10):
        angle = rng.uniform(0.5 * math.pi, 1.5 * math.pi)  # on the side facing away from the goal
        gap = rng.uniform(0.12, 0.2)
        start = np.array([6.0, 5.0]) + (1.0 + 0.2 + gap) * np.array([math.cos(angle), math.sin(angle)])
        heading = math.degrees(angle + math.pi + rng.uniform(-0.6, 0.6))  # facing the circle, roughly
        scenario = make_scenario(
            obstacles=[{"type": "circle", "center": [6.0, 5.0], "radius": 1.0}],
            robot={"start": start.round(3).tolist(), "heading": heading, "max_turn_rate": 30.0},
            targets=[[18.0, 5.0]],
            planner={"name": "potential-flow"},
            # Turning half round at 30°/s takes 6 s, and it may take two such turns: give it time before
            # calling it stuck.
            sim={"max_time": 90.0, "stuck_time": 30.0},
        )
        run = simulate(scenario)
        assert run.status != "collision"
        reached += run.status == "reached"
    assert reached == 10


# ----------------------------------------------------------------------------------------------------------
# variant: paper (Hu, Li & Cao's method alone) and its options
# ----------------------------------------------------------------------------------------------------------

TWO_CYLINDERS = {
    **OPEN,
    "obstacles": [
        {"type": "circle", "center": [18.0, 26.0], "radius": 1.5},
        {"type": "circle", "center": [18.0, 14.0], "radius": 1.0},
    ],
}


def paper_by_hand(z: complex, planner: PotentialFlowPlanner, lam: np.ndarray, gammas: list[float]) -> complex:
    """Eq 12 of §2.8 for circles, from the elements: ``M_W [S' + Σ λ_j I_j'] + Σ λ_j i Γ_j/(L_j (z - z_cj))``
    (``gammas`` already divided by L_j), with the planner's inflated radii."""
    target = complex(*planner.targets[0])
    q = planner.params.q_e
    braking = float(fe.speed_correction(z, target, planner.params.k1, planner.params.eps))
    total_induced, total_vortex = 0j, 0j
    for j, obstacle in enumerate(planner.scenario.obstacles):
        centre = complex(*obstacle.center)
        radius = obstacle.radius + planner.inflation
        total_induced += lam[j] * complex(fe.cylinder_induced_velocity(z, centre, radius, target, q))
        total_vortex += lam[j] * complex(fe.vortex_velocity(z, centre, gammas[j]))
    return braking * (complex(fe.sink_velocity(z, target, q)) + total_induced) + total_vortex


def test_paper_vortex_per_body_is_i_gamma_j_over_l_j_z_minus_z_cj_with_its_own_length() -> None:
    """Per-body Γ and L: each obstacle's vortex ``i Γ_j/(L_j (z - z_cj))`` (§2.7 eq 9), L_j from vortex_lengths
    or vortex_length, weighted by eq 11's λ_j; checked at a point against the elements by hand."""
    scenario = make_scenario(**TWO_CYLINDERS)
    params = {"variant": "paper", "circulations": {0: 1.2, 1: -0.7}, "vortex_lengths": {1: 2.5}}
    planner = planner_for(scenario, **params)
    plain = planner_for(scenario, variant="paper")
    assert planner.leg.strengths.tolist() == [pytest.approx(1.2 / 1.8), pytest.approx(-0.7 / 2.5)]
    z = 14.0 + 23.0j
    centres = np.array([18.0 + 26.0j, 18.0 + 14.0j])
    gaps = np.abs(z - centres) - (np.array([1.5, 1.0]) + planner.inflation)
    lam = (1.0 / gaps) / np.sum(1.0 / gaps)
    vortices = conjugate(planner, np.array([z]))[0] - conjugate(plain, np.array([z]))[0]
    by_hand = np.sum(lam * 1j * np.array([1.2 / 1.8, -0.7 / 2.5]) / (z - centres))
    assert vortices == pytest.approx(by_hand, rel=1e-12)
    assert abs(by_hand) > 0.01  # the check is not of two zeros
    assert conjugate(planner, np.array([z]))[0] == pytest.approx(
        paper_by_hand(z, planner, lam, [1.2 / 1.8, -0.7 / 2.5]), rel=1e-12
    )


def test_paper_keeps_the_fig3_cylinders_apart_with_their_own_gamma_and_apf_merges_them() -> None:
    scenario = load_scenario(PAPERS / "potential-flow-fig3-vortices.yaml")
    gammas = {0: 1.55, 1: 1.74}
    paper = planner_for(scenario, variant="paper", circulations=gammas)
    apf = planner_for(scenario, obstacle_model="ellipses", circulations=gammas)
    assert paper.bodies.members == [[0], [1]]
    assert paper.leg.strengths.tolist() == [pytest.approx(1.55 / 1.8), pytest.approx(1.74 / 1.8)]
    assert apf.bodies.members == [[0, 1]]
    assert apf.leg.strengths.tolist() == [pytest.approx((1.55 + 1.74) / 2 / 1.8)]


def test_paper_nearest_weighting_gives_the_nearest_body_weight_one() -> None:
    """``weighting: nearest`` is the paper's λ_1 = 1 (§2.8): the field is the nearest body's own flow (its
    images and vortex, the other body absent); ``normalised`` mixes in the other body."""
    scenario = make_scenario(**TWO_CYLINDERS)
    gammas = {0: 1.2, 1: -0.7}
    nearest = planner_for(scenario, variant="paper", circulations=gammas, weighting="nearest")
    normalised = planner_for(scenario, variant="paper", circulations=gammas)
    for z, j in ((14.0 + 23.0j, 0), (15.0 + 16.0j, 1)):
        lam = np.zeros(2)
        lam[j] = 1.0
        alone = paper_by_hand(z, nearest, lam, [1.2 / 1.8, -0.7 / 1.8])
        assert conjugate(nearest, np.array([z]))[0] == pytest.approx(alone, rel=1e-12)
        assert abs(conjugate(normalised, np.array([z]))[0] - alone) > 1e-3 * abs(alone)


def test_paper_speed_model_is_the_flow_scaled_so_that_the_initial_speed_is_v() -> None:
    """speed_model flow (§2.9 mode A): the desired velocity is κ conj(c) with κ = V/|c(start)|, so the speed
    is proportional to |c|; the simulator saturates it at max_speed."""
    scenario = make_scenario(**{**TWO_CYLINDERS, "robot": {"start": [4.0, 20.0], "max_speed": 1.2}})
    planner = planner_for(scenario, variant="paper", initial_speed=0.5)
    start = np.array([complex(*scenario.robot.start)])
    assert planner.kappa * abs(conjugate(planner, start)[0]) == pytest.approx(0.5, rel=1e-12)
    points = np.array([[4.0, 20.0], [10.0, 22.0], [15.0, 19.0], [30.0, 21.0], [33.5, 21.0]])
    c = conjugate(planner, points[:, 0] + 1j * points[:, 1])
    desired = planner.field(points, 0.0)
    assert desired[:, 0] + 1j * desired[:, 1] == pytest.approx(planner.kappa * np.conj(c), rel=1e-12)
    speeds = np.hypot(*desired.T)
    assert speeds / np.abs(c) == pytest.approx(np.full(len(points), planner.kappa), rel=1e-12)
    assert speeds[0] == pytest.approx(0.5) and speeds.max() > 1.2  # near the target the flow is faster
    run = simulate(
        scenario, PlannerSpec(name="potential-flow", params={"variant": "paper", "initial_speed": 0.5})
    )
    assert run.status == "reached"
    assert run.speed[1] == pytest.approx(0.5, rel=0.02)  # the initial speed is V
    assert run.speed.max() == pytest.approx(1.2)  # saturated by the robot's limit, not by the planner
    # the default V is max_speed
    assert planner_for(scenario, variant="paper").kappa == pytest.approx(planner.kappa * 1.2 / 0.5)


def test_planner_du_dt_term_from_successive_calls_keeps_the_ellipse_moving_tau_a_ahead_a_streamline() -> None:
    """accel_time: the planner estimates du/dt from the discs' speeds at its previous call and its assembled
    field (sink, images, doublet; M_D off) is then the exact flow of the ellipse moving at u + τ_a du/dt:
    zero normal velocity relative to that body on its boundary; the command uses the same field."""
    disc = {"type": "moving_disc", "radius": 0.8, "start": [20.0, 20.0], "velocity": [0.6, 0.0]}
    scenario = make_scenario(**OPEN, obstacles=[disc])
    tau, dt = 0.8, scenario.sim.dt
    params = {"variant": "paper", "chasing_domain": False, "accel_time": tau}
    planner = planner_for(scenario, **params)
    robot = np.array([12.0, 21.0])

    def observe(t: float, speed: float) -> Command:
        return planner.command(
            Observation(
                t,
                robot,
                np.zeros(2),
                0.0,
                0,
                planner.targets[0],
                np.array([[20.0, 20.0]]),
                np.array([[speed, 0.0]]),
            )
        )

    observe(1.0, 0.6)
    command = observe(1.0 + dt, 0.62)  # du/dt = 0.4 m/s^2
    ahead = 0.62 + tau * 0.4
    moving = planner._moving(np.array([[20.0, 20.0]]), np.array([[0.62, 0.0]]), np.array([0.4]))
    assert moving.velocity[0] == pytest.approx(ahead)
    r, m = float(moving.r[0]), complex(moving.m[0])
    zeta = r * np.exp(1j * THETA)
    normal = zeta * fe.zhukovsky_jacobian(zeta, m)
    boundary = 20.0 + 20.0j + fe.zhukovsky(zeta, m)
    c = planner._conjugate(boundary, planner.leg, moving)
    relative = np.real((c - ahead) * normal / np.abs(normal))  # fluid minus body velocity, along the normal
    assert np.max(np.abs(relative)) < 1e-9 * np.max(np.abs(c))
    expected = planner.kappa * np.conj(planner._conjugate(np.array([12.0 + 21.0j]), planner.leg, moving)[0])
    assert command.velocity == pytest.approx([expected.real, expected.imag], rel=1e-12)
    off = planner_for(scenario, variant="paper", chasing_domain=False)
    assert off._moving(np.array([[20.0, 20.0]]), np.array([[0.62, 0.0]]), np.array([0.4])).velocity[0] == 0.62


def test_paper_chasing_beta_is_the_printed_one_and_equals_the_scaled_one_at_90_degrees() -> None:
    disc = {"type": "moving_disc", "radius": 0.8, "start": [20.0, 20.0], "velocity": [0.8, 0.0]}
    scenario = make_scenario(**OPEN, obstacles=[disc])
    z = np.array([20.0 + 20.0j + 4.0 * np.exp(1j * math.radians(115.0))])  # in the taper band of 45°
    fields = {
        (beta, taper): conjugate(
            planner_for(scenario, variant="paper", chasing_beta=beta, chasing_taper=taper), z
        )[0]
        for beta in ("scaled", "paper")
        for taper in (45.0, 90.0)
    }
    assert fields["scaled", 90.0] == pytest.approx(fields["paper", 90.0], rel=1e-12)
    assert abs(fields["scaled", 45.0] - fields["paper", 45.0]) > 1e-3


def test_paper_settings_are_filled_in_and_conflicts_are_located_problems() -> None:
    params = PotentialFlowParams(variant="paper")
    assert (params.obstacle_model, params.vortex, params.speed_model, params.chasing_beta) == (
        "ellipses",
        "off",
        "flow",
        "paper",
    )
    assert PotentialFlowParams(variant="paper", speed_model="max_speed_mw").speed_model == "max_speed_mw"
    scenario = make_scenario(**TWO_CYLINDERS)
    wrong = PotentialFlowParams(
        variant="paper", obstacle_model="panels", vortex="auto", vortex_lengths={4: 1.0}
    )
    problems = dict(PotentialFlowPlanner.scenario_problems(scenario, wrong))
    assert "obstacle index 4 does not exist" in problems["vortex_lengths", 4]
    assert "must be 'ellipses'" in problems["obstacle_model",] and "must be 'off'" in problems["vortex",]
    assert (
        len(problems) == 3
    )  # the paper's own settings (speed_model flow, ...) are not reported against panels
    panels = PotentialFlowParams(weighting="nearest", speed_model="flow", initial_speed=1.0)
    assert {where for where, _ in PotentialFlowPlanner.scenario_problems(scenario, panels)} == {
        ("weighting",),
        ("speed_model",),
    }
    with pytest.raises(ValueError, match="initial_speed only applies"):
        planner_for(scenario, obstacle_model="ellipses", initial_speed=1.0)
    with pytest.raises(ValidationError, match="must be > 0"):
        PotentialFlowParams(vortex_lengths={0: 0.0})


def test_a_paper_variant_that_contradicts_itself_is_a_located_input_error(tmp_path: Path) -> None:
    path = tmp_path / "contradiction.yaml"
    path.write_text(
        "version: 1\nname: t\nworkspace: {bounds: [0, 0, 20, 10]}\nrobot: {start: [1, 5], max_speed: 1.0}\n"
        "targets: [[19, 5]]\nobstacles:\n  - {type: circle, center: [10, 5], radius: 1}\n"
        "planner:\n  name: potential-flow\n  params:\n    variant: paper\n    vortex: auto\n"
    )
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    [problem] = caught.value.problems
    assert (problem.field, problem.line) == ("planner.params.vortex", 12)
    assert "no automatic vortices" in problem.message


def test_apf_variant_with_the_flow_speed_model_scales_its_heading_field_by_kappa() -> None:
    """speed_model flow under `apf` (ellipses): κ conj(c) of apf's own field (M_W = 1, wall barrier), κ set by
    initial_speed at the start; the default max_speed_mw is unchanged: max_speed * M_W along the flow."""
    scenario = make_scenario(**TWO_CYLINDERS)
    planner = planner_for(scenario, obstacle_model="ellipses", speed_model="flow", initial_speed=0.6)
    start = np.array([complex(*scenario.robot.start)])
    assert planner.kappa * abs(conjugate(planner, start)[0]) == pytest.approx(0.6, rel=1e-12)
    points = np.array([[4.0, 20.0], [12.0, 24.0], [16.0, 20.0], [30.0, 21.0]])
    desired = planner.field(points, 0.0)
    c = conjugate(planner, points[:, 0] + 1j * points[:, 1])
    assert desired[:, 0] + 1j * desired[:, 1] == pytest.approx(planner.kappa * np.conj(c), rel=1e-12)
    default = planner_for(scenario, obstacle_model="ellipses").field(points, 0.0)
    assert np.hypot(*default.T) == pytest.approx(
        1.0 * -np.expm1(-np.abs(points[:, 0] + 1j * points[:, 1] - (34 + 21j)))
    )


def test_paper_gives_each_polygon_one_ellipse_and_never_merges() -> None:
    """`paper`: one body per obstacle, a polygon's the minimum-area ellipse round its inflated outline; apf
    splits an L-shaped polygon into convex pieces, which touch and are merged, and merges the touching
    circle into them."""
    scenario = make_scenario(
        **OPEN,
        obstacles=[
            {"type": "polygon", "points": [[15, 15], [21, 15], [21, 17], [17, 17], [17, 25], [15, 25]]},
            {"type": "circle", "center": [22.0, 16.0], "radius": 1.0},  # touching the polygon's foot
        ],
    )
    paper = planner_for(scenario, variant="paper")
    apf = planner_for(scenario, obstacle_model="ellipses")
    assert paper.bodies.members == [[1], [0]]  # circles first, then polygons, one body each
    assert apf.bodies.members == [[0, 1]]
    inflated = paper.ellipses.ellipses[1]
    corners = np.array([[15, 15], [21, 15], [21, 17], [17, 17], [17, 25], [15, 25]], dtype=float)
    local = (corners[:, 0] + 1j * corners[:, 1] - inflated.centre) * np.exp(-1j * inflated.orientation)
    inside = (local.real / inflated.semi_major) ** 2 + (local.imag / inflated.semi_minor) ** 2
    assert inside.max() < 1.0  # the one ellipse encloses the whole polygon


def test_field_plots_estimate_du_dt_from_the_state_one_step_earlier() -> None:
    """`apf field` at time t uses the du/dt the planner would have seen: the discs' speeds at t and t - dt
    (a waypoint disc speeding up from 0.5 to 2 m/s between them: du/dt = 1.5/dt)."""
    disc = {"type": "moving_disc", "radius": 0.6, "waypoints": [[0, 20, 20], [2, 21, 20], [4, 25, 20]]}
    scenario = make_scenario(**OPEN, obstacles=[disc])
    dt = scenario.sim.dt
    planner = planner_for(scenario, variant="paper", accel_time=0.1)
    t = 2.0 + 0.5 * dt
    points = np.array([[12.0, 21.0], [27.0, 19.0]])
    positions, velocities = planner.world.moving.state(t)
    assert velocities[0] == pytest.approx([2.0, 0.0])
    assert planner.world.moving.state(t - dt)[1][0] == pytest.approx([0.5, 0.0])
    moving = planner._moving(positions, velocities, np.array([1.5 / dt]))
    assert moving.velocity[0] == pytest.approx(2.0 + 0.1 * 1.5 / dt)
    expected = planner.kappa * np.conj(
        planner._conjugate(points[:, 0] + 1j * points[:, 1], planner.leg, moving)
    )
    desired = planner.field(points, t)
    assert desired[:, 0] + 1j * desired[:, 1] == pytest.approx(expected, rel=1e-9)
    still = planner_for(scenario, variant="paper").field(points, t)
    assert np.abs(still - desired).max() > 1e-3  # the term changes the field


@pytest.mark.parametrize("name", ["single-cylinder", "corridor"])
def test_a_leg_without_a_shot_departs_along_the_regular_field(name):
    # shooting_directions 0 "departs along the field's regular part": before 0.4 the robot sat on its leg's
    # compensating source, where the field is infinite, and ended stuck having moved 0 m
    from apfcli.scenario import PlannerSpec
    from apfcli.scenario.loader import load_scenario
    from apfcli.sim import simulate

    scenario = load_scenario(f"scenarios/{name}.yaml")
    run = simulate(scenario, PlannerSpec(name="potential-flow", params={"shooting_directions": 0}))
    assert run.status == "reached"
    start = np.array(scenario.robot.start)
    goal = np.array(scenario.targets[-1].position)
    length = float(np.hypot(np.diff(run.x), np.diff(run.y)).sum())
    assert length >= np.hypot(*(goal - start)) - 0.5  # at least the straight line, less a tolerance
    assert np.hypot(run.x[1] - run.x[0], run.y[1] - run.y[0]) > 0  # it moves from the first step
