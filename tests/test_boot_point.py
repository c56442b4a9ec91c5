"""`boot-point`: Ge & Cui's potential, the GNRON case, manual and automatic boot points (seed 002)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from apfcli.metrics import escapes
from apfcli.planners import boot_point, load_planner_class
from apfcli.scenario import PlannerSpec, load_scenario, scenario_from_dict
from apfcli.sim import make_planner, simulate
from apfcli.world import World, segment_segment_distance

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"

FIELD_SCENE = {
    "version": 1,
    "name": "field-check",
    "workspace": {"bounds": [0, 0, 20, 12]},
    "robot": {"start": [1, 1], "max_speed": 1.0, "radius": 0.2},
    "targets": [[15, 6]],
    "obstacles": [
        {"type": "circle", "center": [8, 6], "radius": 1.0},
        {"type": "polygon", "points": [[12, 2], [15, 3], [13, 4.5]]},
        {"type": "moving_disc", "radius": 0.5, "start": [11, 9], "velocity": [0.3, -0.2]},
    ],
}


def boot_planner(data: dict, **params):
    scenario = scenario_from_dict(data)
    return make_planner(scenario, World(scenario), PlannerSpec(name="boot-point", params=params))


@pytest.mark.parametrize("n", [0.5, 1.0, 2.0, 3.0])
def test_the_force_is_minus_the_gradient_of_the_potential(n: float) -> None:
    planner = boot_planner(FIELD_SCENE, n=n, rho0=2.5, eta=3.0, k=0.7)
    goal, eta, t = np.array([15.0, 6.0]), planner.scaled_eta(10.0), 1.5
    rng = np.random.default_rng(3)
    points = rng.uniform([0.5, 0.5], [19.5, 11.5], size=(4000, 2))
    # Inside every obstacle's influence region but clear of the clearance floor, and not on a polygon's
    # medial axis (where the nearest edge switches and the distance has a kink).
    distance, _ = planner.world.distances(points, t)
    rho = distance - planner.inflation
    influenced = ((rho > 0.05) & (rho < 2.5)).any(axis=1) & (rho.min(axis=1) > 0.05)
    points = points[influenced][:300]
    assert len(points) == 300
    h = 1e-6
    gradient = np.stack(
        [
            (
                planner.potential(points + [h, 0], t, goal, eta)
                - planner.potential(points - [h, 0], t, goal, eta)
            )
            / (2 * h),
            (
                planner.potential(points + [0, h], t, goal, eta)
                - planner.potential(points - [0, h], t, goal, eta)
            )
            / (2 * h),
        ],
        axis=1,
    )
    force = planner.force(points, t, goal, eta)
    scale = np.maximum(np.hypot(force[:, 0], force[:, 1]), 1.0)
    kink = np.hypot(*(force + gradient).T) / scale
    # A handful of points may sit within h of a polygon's medial axis; everywhere else they agree to 1e-6.
    assert np.quantile(kink, 0.98) < 1e-6


def test_the_repulsion_has_ge_and_cuis_two_components_for_one_disc() -> None:
    """One disc, walls out of reach: F_rep = F_rep1 n_OR + F_rep2 n_RG with the corrected formulas."""
    data = {**FIELD_SCENE, "obstacles": [{"type": "circle", "center": [10, 6], "radius": 1.0}]}
    planner = boot_planner(data, n=2.0, rho0=3.0, eta=5.0, k=1.0, rho_ref=2.0)
    eta = planner.scaled_eta(123.0)  # rho_ref is fixed: the leg length does not matter
    assert eta == pytest.approx(5.0 / 2.0**2)
    q, goal = np.array([10.0, 8.0]), np.array([13.0, 9.0])
    rho_o = 2.0 - 1.0 - 0.3  # centre distance - radius - (robot radius + safety margin)
    rho_g = math.hypot(3.0, 1.0)
    excess = 1 / rho_o - 1 / 3.0
    f_rep1 = eta * excess * rho_g**2 / rho_o**2
    f_rep2 = 0.5 * 2.0 * eta * excess**2 * rho_g
    expected = 1.0 * (goal - q) + f_rep1 * np.array([0.0, 1.0]) + f_rep2 * (goal - q) / rho_g
    np.testing.assert_allclose(planner.force(q[None], 0.0, goal, eta)[0], expected, rtol=1e-12)
    # n > 1: at the goal itself both repulsive components vanish.
    near_goal = np.array([[10.0, 7.4]])
    np.testing.assert_allclose(planner.force(near_goal, 0.0, near_goal[0], eta)[0], 0.0, atol=1e-12)


def test_gnron_classic_stops_short_and_boot_point_arrives() -> None:
    scenario = load_scenario(SCENARIOS / "papers" / "boot-point-gnron.yaml")
    goal = np.array(scenario.targets[0].position)
    tolerance = scenario.target_tolerance(0)
    classic = simulate(scenario, "classic")
    assert classic.status == "stuck"
    short = math.dist(classic.positions[-1], goal)
    assert 0.5 < short < 1.0  # it settles where the repulsion at the goal is balanced by attraction
    assert classic.y[-1] > goal[1]  # on the far side from the obstacle
    ge_cui = simulate(scenario, "boot-point")
    assert ge_cui.status == "reached"
    assert math.dist(ge_cui.positions[-1], goal) <= tolerance + 1e-9
    assert escapes(ge_cui.mode, ge_cui.escape_modes) == 0  # no boot point needed: the field itself works
    assert min(ge_cui.swept_static.min(), classic.swept_static.min()) > 0.5


def test_manual_boot_points_m_and_n_lead_out_of_the_papers_trap() -> None:
    scenario = load_scenario(SCENARIOS / "papers" / "boot-point-trap.yaml")
    spec = scenario.planner_spec_for("boot-point")
    boot_m, boot_n = (np.array(p) for p in spec.params["boot_points"])
    run = simulate(scenario, spec)
    assert run.status == "reached" and run.collision is None
    assert escapes(run.mode, run.escape_modes) == 1
    tolerance = make_planner(scenario, World(scenario), spec).boot_tolerance
    positions = run.positions
    first_boot = run.mode.index("boot_point")
    # Trapped in the cup first (its inside spans x 13..18, y 6..14), then through M, then N, then G.
    assert 13.0 < positions[first_boot, 0] < 18.0 and 6.0 < positions[first_boot, 1] < 14.0
    at_m = int(np.argmax(np.hypot(*(positions - boot_m).T) < tolerance))
    at_n = int(np.argmax(np.hypot(*(positions - boot_n).T) < tolerance))
    assert first_boot < at_m < at_n
    assert all(mode == "boot_point" for mode in run.mode[first_boot:at_n])
    assert run.mode[-1] == "attract"
    # Without them, and without the automatic search, the robot stays trapped.
    stuck = simulate(scenario, PlannerSpec(name="boot-point", params={"auto_boot": False}))
    assert stuck.status == "stuck" and stuck.mode[-1] == "failed"


def test_the_trap_rule_fires_after_three_times_the_straight_line_steps() -> None:
    """The paper's rule alone (no stagnation test): trapped after more than 3 ⌈|q0 - T| / s⌉ calls."""
    data = load_scenario(SCENARIOS / "u-cup.yaml").model_dump(mode="json", exclude_none=True)
    data["sim"] = {"dt": 0.05, "max_time": 150, "stuck_time": None}
    scenario = scenario_from_dict(data)
    run = simulate(scenario, PlannerSpec(name="boot-point", params={"stagnation_window": None}))
    line_steps = math.ceil(math.dist(scenario.robot.start, scenario.targets[0].position) / 0.05)
    # Call number 3 N_line + 1 (0-based state index 3 N_line) is the first with more than 3 N_line calls.
    assert run.mode.index("boot_point") == 3 * line_steps
    assert run.status == "reached"


@pytest.mark.parametrize("name", ["u-cup", "room-door-away", "comb-dead-ends"])
def test_automatic_boot_points_escape_the_trap(name: str) -> None:
    scenario = load_scenario(SCENARIOS / f"{name}.yaml")
    run = simulate(scenario, "boot-point")
    assert run.status == "reached"
    assert run.collision is None
    assert run.swept_static.min() > 0.1  # the planning inflation (safety margin) is kept
    assert 1 <= escapes(run.mode, run.escape_modes) <= 2
    assert "failed" not in run.mode


def test_automatic_boot_points_avoid_tabu_discs_and_see_the_goal_at_the_end() -> None:
    scenario = load_scenario(SCENARIOS / "room-door-away.yaml")
    planner = make_planner(scenario, World(scenario), scenario.planner_spec_for("boot-point"))
    trap = np.array([15.3, 10.0])  # against the east wall, inside
    planner.tabu.append(trap)
    chain = planner.find_boot_points(trap, np.array(scenario.targets[0].position))
    assert len(chain) >= 3
    points = np.array(chain)
    assert np.all(np.hypot(*(points - trap).T) >= planner.tabu_radius - 1e-9)
    # Every hop is straight and clear of the inflated walls, and the last point sees the goal.
    hops = [trap, *chain, np.array(scenario.targets[0].position)]
    for a, b in zip(hops[:-1], hops[1:], strict=False):
        assert planner.world.static.sweep(a, b)[0] - planner.inflation >= -1e-9
    # The first boot point is the door's middle (x = 6, y 9.2..10.8): the way out of the room.
    assert abs(points[0, 1] - 10.0) < 0.3 and abs(points[0, 0] - 6.0) < 0.5


def test_the_ring_fallback_picks_a_free_visible_point_off_the_tabu_discs() -> None:
    scenario = load_scenario(SCENARIOS / "u-cup.yaml")
    planner = make_planner(scenario, World(scenario), scenario.planner_spec_for("boot-point"))
    trap, goal = np.array([12.4, 7.0]), np.array(scenario.targets[0].position)
    planner.tabu.append(trap)
    (point,) = planner._ring_fallback(trap, goal)
    # Rings of radius 2^k ρ0 round the trap: the first one (on the tabu disc's edge) has free visible points.
    assert math.dist(point, trap) == pytest.approx(planner.params.rho0)
    # Among the 16 of that ring that are free and visible, the one with the least |q - B| + |B - goal|.
    angles = np.linspace(0, 2 * math.pi, 16, endpoint=False)
    ring = trap + planner.params.rho0 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    usable = [b for b in ring[planner._free(ring)] if planner._visible(trap, b)]
    scores = [math.dist(trap, b) + math.dist(b, goal) for b in usable]
    assert len(usable) >= 3
    assert math.dist(trap, point) + math.dist(point, goal) == pytest.approx(min(scores))
    assert planner.world.static.sweep(trap, point)[0] - planner.inflation >= 0
    assert (
        planner.world.static.min_distance(point[None])[0] - planner.inflation >= planner.params.safety_margin
    )


def test_a_goal_walled_in_fails_at_the_first_trap_and_the_robot_stops() -> None:
    walls = [
        {"type": "rectangle", "center": [14, 4], "size": [6.3, 0.3]},
        {"type": "rectangle", "center": [14, 10], "size": [6.3, 0.3]},
        {"type": "rectangle", "center": [11, 7], "size": [0.3, 6.3]},
        {"type": "rectangle", "center": [17, 7], "size": [0.3, 6.3]},
    ]
    data = {
        **FIELD_SCENE,
        "workspace": {"bounds": [0, 0, 24, 14]},
        "robot": {"start": [3, 7], "max_speed": 1.0},
    }
    data = {**data, "targets": [[14, 7]], "obstacles": walls, "sim": {"max_time": 100, "stuck_time": 5}}
    run = simulate(scenario_from_dict(data), "boot-point")
    assert run.status == "stuck" and run.collision is None
    assert "boot_point" not in run.mode  # no boot point was set: none could lead into the box
    first_failed = run.mode.index("failed")
    assert run.t[first_failed] < 20.0
    assert np.allclose(run.positions[first_failed + 1 :], run.positions[first_failed + 1])


def test_boot_point_parameters() -> None:
    params_class = load_planner_class("boot-point").Params
    assert params_class().n == 2.0
    flat = params_class(boot_points=[[1, 2], [3, 4]])
    assert flat.boot_points == [[[1, 2], [3, 4]]]  # a flat list is the first target's
    per_target = params_class(boot_points=[[[1, 2]], [[3, 4], [5, 6]]])
    assert len(per_target.boot_points) == 2
    for bad in ({"n": 0}, {"boot_points": [[1, 2, 3]]}, {"trap_factor": 1.0}, {"unknown": 1}):
        with pytest.raises(ValidationError):
            params_class(**bad)
    for field in params_class.model_fields.values():
        assert field.description


def test_the_door_scenario_is_left_through_the_door() -> None:
    """A wall across the whole workspace, its one door (y 16 to 17.2) 10 m off the start-goal line."""
    scenario = load_scenario(SCENARIOS / "boot-point-door.yaml")
    run = simulate(scenario, "boot-point")
    assert run.status == "reached" and run.collision is None
    # Every crossing of the wall's line x = 15 lies in the door, with the robot's radius to spare.
    side = np.sign(run.x - 15.0)
    crossings = np.flatnonzero(side[:-1] != side[1:])
    assert len(crossings) >= 1
    radius = scenario.robot.radius
    for i in crossings:
        y = run.y[i] + (run.y[i + 1] - run.y[i]) * (15.0 - run.x[i]) / (run.x[i + 1] - run.x[i])
        assert 16.0 + radius <= y <= 17.2 - radius
    assert escapes(run.mode, run.escape_modes) == 1  # one trap, one chain of boot points, out
    assert run.swept_static.min() > 0.1  # the safety margin is kept, in the door too
    # The paper variant's search (tangents only, no rollout) never finds the way: it stays on the start's
    # side of the wall until the time limit.
    paper = simulate(scenario, scenario.spec_named("boot-point-paper"))
    assert paper.status == "timeout" and paper.x.max() < 15.0


def test_the_rollout_rejects_a_boot_point_that_leads_back_into_the_tabu_disc() -> None:
    scenario = load_scenario(SCENARIOS / "u-cup.yaml")
    planner = make_planner(scenario, World(scenario), scenario.planner_spec_for("boot-point"))
    trap, goal = np.array([12.4, 7.0]), np.array(scenario.targets[0].position)
    planner.tabu.append(trap)
    # Straight out of the cup's mouth (x = 9): from there the APF heads for the goal behind the cup's
    # bottom and drives back into the cup.
    back_in = planner.rollout(trap, [np.array([7.5, 7.0])], goal)
    assert back_in.outcome == "tabu"
    distance = np.hypot(*(back_in.path - trap).T)
    assert distance.max() > 4.5  # it was out, at the boot point 4.9 m from the trap...
    assert distance[-1] < planner.tabu_radius  # ...and came back within ρ0 = 2 m of it
    assert not planner.rollout_arrives(trap, [np.array([7.5, 7.0])], goal)
    # The chain the search finds goes round the top arm, and its rollout arrives at the goal.
    chain = planner.find_boot_points(trap, goal)
    over = planner.rollout(trap, chain, goal)
    assert over.outcome == "arrived"
    assert math.dist(over.path[-1], goal) < planner.boot_tolerance
    assert over.path[:, 1].max() > 11.3  # above the inflated top arm (y = 11 + 0.3)
    assert np.all(planner.world.static.min_distance(over.path) > planner.robot_radius)


def test_the_rollout_is_on_in_robust_and_off_in_paper() -> None:
    scenario = load_scenario(SCENARIOS / "boot-point-door.yaml")
    world = World(scenario)
    robust = make_planner(scenario, world, PlannerSpec(name="boot-point"))
    paper = make_planner(scenario, world, PlannerSpec(name="boot-point", params={"variant": "paper"}))
    assert robust.params.rollout and robust.params.stagnation_window == 40
    assert not paper.params.rollout and paper.params.stagnation_window is None
    trap, goal = np.array([14.27, 6.0]), np.array(scenario.targets[0].position)
    for planner in (robust, paper):
        planner.tabu.append(trap)
    # Without the rollout, the tangent chain (a diagonal line through the door, from above it) is taken;
    # its rollout does not arrive, and the robust variant takes the chain through the door's middle.
    tangent_chain = paper.find_boot_points(trap, goal)
    assert not robust.rollout_arrives(trap, tangent_chain, goal)
    door_chain = robust.find_boot_points(trap, goal)
    assert robust.rollout_arrives(trap, door_chain, goal)
    in_door = [p for p in door_chain if abs(p[0] - 15.0) < 0.2]
    assert len(in_door) == 1 and 16.3 <= in_door[0][1] <= 16.9  # the middle of the inflated door
    assert any(p[0] > 15.45 and abs(p[1] - 16.6) < 0.1 for p in door_chain)  # its far end, head on


def test_the_paper_variant_detects_the_trap_after_three_times_the_straight_line_calls() -> None:
    """The paper's rule alone: in Fig. 2's trap the first boot point is set at call 3 N_line + 1."""
    scenario = load_scenario(SCENARIOS / "papers" / "boot-point-trap.yaml")
    line_steps = math.ceil(math.dist(scenario.robot.start, scenario.targets[0].position) / 0.05)
    assert line_steps == 502
    paper = simulate(scenario, scenario.spec_named("boot-point-paper"))
    assert paper.mode.index("boot_point") == 3 * line_steps  # 0-based: the 1507th call
    assert paper.t[3 * line_steps] == pytest.approx(75.3)
    assert paper.status == "reached" and escapes(paper.mode, paper.escape_modes) == 1
    # The robust variant's stagnation test fires within N_line calls, in the cup (x 13 to 18).
    robust = simulate(scenario, scenario.spec_named("boot-point"))
    first = robust.mode.index("boot_point")
    assert first < line_steps and 13.0 < robust.x[first] < 18.0
    assert robust.status == "reached" and robust.t[-1] < paper.t[-1] - 40.0
    # The stuck timer (80 s) lets the paper's rule fire: classic, without a trap rule, is stuck then.
    classic = simulate(scenario, "classic")
    assert classic.status == "stuck" and classic.t[-1] > 80.0


def test_the_paper_variant_refuses_the_robust_additions() -> None:
    params_class = load_planner_class("boot-point").Params
    paper = params_class(variant="paper")
    assert paper.stagnation_window is None and paper.rollout is False
    assert params_class(variant="paper", stagnation_window=None, rollout=False) == paper
    for extra in ({"stagnation_window": 40}, {"rollout": True}):
        with pytest.raises(ValidationError, match="variant 'paper'"):
            params_class(variant="paper", **extra)
    robust = params_class()
    assert robust.variant == "robust" and robust.rollout and robust.stagnation_window == 40
    assert params_class(rollout=False).rollout is False


def test_the_paper_variant_is_the_robust_one_until_a_trap_and_straightening_shortens_it() -> None:
    """Seed 002, Figs. 3-4: no trap on the way, so both variants drive the same path; straightened by
    line of sight it is shorter (the paper's AB-BC-CG) and still clear."""
    from apfcli.straighten import straighten_run

    scenario = load_scenario(SCENARIOS / "papers" / "boot-point-straightening.yaml")
    robust = simulate(scenario, scenario.spec_named("boot-point"))
    paper = simulate(scenario, scenario.spec_named("boot-point-paper"))
    assert paper.status == robust.status == "reached"
    np.testing.assert_array_equal(paper.positions, robust.positions)
    result = straighten_run(paper)
    assert result.length < 0.95 * result.input_length
    assert result.input_length == pytest.approx(32.5, abs=0.1)


@pytest.mark.parametrize(("gap_at", "start_y"), [("bottom", 12.0), ("top", 6.0)])
def test_a_wall_that_leaves_a_gap_at_the_workspace_edge_is_passed_through_the_gap(
    gap_at: str, start_y: float
) -> None:
    """A wall from one workspace edge to 1.2 m short of the other: the gap between the wall's end and the
    workspace edge is a door too (between a cluster and a wall)."""
    length = 20.0 - 1.2
    centre_y = 1.2 + length / 2 if gap_at == "bottom" else length / 2
    data = {
        **FIELD_SCENE,
        "workspace": {"bounds": [0, 0, 30, 20]},
        "robot": {"start": [3, start_y], "max_speed": 1.0},
        "targets": [[27, start_y]],
        "obstacles": [{"type": "rectangle", "center": [15, centre_y], "size": [0.3, length]}],
        "sim": {"max_time": 200, "stuck_time": 10},
    }
    run = simulate(scenario_from_dict(data), "boot-point")
    assert run.status == "reached" and run.collision is None
    assert escapes(run.mode, run.escape_modes) == 1
    crossing = int(np.flatnonzero(run.x >= 15.0)[0])
    gap = (0.0, 1.2) if gap_at == "bottom" else (18.8, 20.0)
    assert gap[0] + 0.2 <= run.y[crossing] <= gap[1] - 0.2  # in the gap, the robot's radius to spare


def _crowded_scene(seed: int = 3) -> dict:
    """300 circles (some overlapping, so clusters form) and a polygon on a 40 m square."""
    rng = np.random.default_rng(seed)
    circles = [
        {"type": "circle", "center": [float(x), float(y)], "radius": float(r)}
        for x, y, r in zip(
            rng.uniform(3, 37, 300), rng.uniform(3, 37, 300), rng.uniform(0.2, 0.9, 300), strict=True
        )
    ]
    polygon = {"type": "polygon", "points": [[1.5, 20], [2.5, 20], [2.5, 24]]}
    return {
        "version": 1,
        "name": "crowded",
        "workspace": {"bounds": [0, 0, 40, 40]},
        "robot": {"start": [0.5, 0.5], "max_speed": 1.0, "radius": 0.2},
        "targets": [[39.5, 39.5]],
        "obstacles": [*circles, polygon],
    }


def test_the_local_queries_give_the_whole_worlds_bits(monkeypatch: pytest.MonkeyPatch) -> None:
    """The boot-point search's clearance, free and visibility tests look only at nearby circles (a k-d
    tree): on 300 circles they give exactly (bit for bit) what the same computation over every obstacle
    gives, at random points and hops, near the obstacles and far from them."""
    monkeypatch.setattr(boot_point, "LOCAL_QUERIES_FROM", 0)  # they start at 3 000 circles
    planner = boot_planner(_crowded_scene())
    assert planner._near.local
    static = planner.world.static
    rng = np.random.default_rng(7)
    points = rng.uniform(0.3, 39.7, (400, 2))
    near = planner._near
    looked_at = [len(near.near_points(p[None], planner.params.rho0 + planner.inflation)) for p in points]
    assert max(looked_at) < 0.2 * static.n_circles  # it does look at few of them
    assert near.min_distance(points).tobytes() == static.min_distance(points).tobytes()
    single = np.concatenate([near.min_distance(p[None]) for p in points])  # the one-point path
    assert single.tobytes() == static.min_distance(points).tobytes()
    assert (static.min_distance(points) > near.largest).any()  # some rows need their nearest circle
    ends = rng.uniform(0.3, 39.7, (200, 2))
    visible = []
    for a, b in zip(points[:200], ends, strict=True):
        clearance, _ = static.sweep(a, b)
        visible.append(planner._visible(a, b))
        assert visible[-1] == (clearance - planner.inflation >= -1e-9)
    short = [
        planner._visible(a, a + 0.3 * (b - a) / np.hypot(*(b - a)))
        for a, b in zip(points, ends, strict=False)
    ]
    assert any(visible) and not all(visible) and any(short)
    expected_free = static.min_distance(points) - planner.inflation >= planner.params.safety_margin
    assert np.array_equal(planner._free(points), expected_free)
    assert expected_free.any() and not expected_free.all()
    planner._ensure_clusters()
    starts, ends_, owner = planner._cluster_edges
    for a, b in zip(points[:100], ends[:100], strict=True):
        crossing = segment_segment_distance(a, b, starts, ends_) <= 1e-9
        assert planner._blocking(a, b) == sorted({int(i) for i in owner[crossing]})


def test_a_run_with_local_queries_is_the_run_without_them_bit_for_bit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Across 300 circles (traps, the tangent and door searches, rollouts): the same trajectory, bit for
    bit, whether the field and the search look at the near circles only or at all of them."""
    scenario = scenario_from_dict({**_crowded_scene(), "sim": {"max_time": 25.0}})  # up to the first trap
    everything = simulate(scenario, "boot-point")
    monkeypatch.setattr(boot_point, "LOCAL_QUERIES_FROM", 0)
    local = simulate(scenario, "boot-point")
    assert everything.positions.tobytes() == local.positions.tobytes()
    assert everything.status == local.status
    assert escapes(everything.mode, everything.escape_modes) == 1  # the search did run


def test_the_door_pairs_of_the_str_tree_are_those_of_every_pair() -> None:
    """The door search takes the cluster pairs closer than 2(ρ0 + margin) from an STR tree: the same
    doors, in the same order, as comparing every pair of clusters."""
    import shapely
    from shapely.geometry import Polygon as ShapelyPolygon

    planner = boot_planner(_crowded_scene(), rho0=0.8)
    planner._ensure_clusters()
    doors = planner._ensure_doors()
    shapes = np.array([ShapelyPolygon(c.ring) for c in planner._clusters], dtype=object)
    gaps = shapely.distance(shapes[:, None], shapes[None, :])
    close_pairs = np.argwhere(np.triu(gaps < 2 * planner.push, k=1))
    assert len(close_pairs) > 10
    # Every close pair gives a door to both of its clusters unless something lies in the gap; count them.
    with_doors = sum(len(d) > 0 for d in doors)
    assert with_doors > 0
    original = shapely.STRtree

    class EveryPair:  # a tree that answers every pair: the brute-force search
        def __init__(self, geometries):
            self.n = len(geometries)

        def query(self, geometries, predicate, distance):
            first, second = np.meshgrid(np.arange(self.n), np.arange(self.n), indexing="ij")
            return first.ravel(), second.ravel()

    shapely.STRtree = EveryPair
    try:
        planner._doors = None
        brute = planner._ensure_doors()
    finally:
        shapely.STRtree = original
    assert len(brute) == len(doors)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(brute, doors, strict=True))
