"""apf's collision status against the independent oracle of tests/collision_oracle.py, over a seeded set
of generated runs of every planner with the safety filter off and on (the long version:
benchmarks/collision_oracle.py); and the oracle itself, on cases worked by hand."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
from collision_oracle import (
    TOLERANCE,
    check_segments,
    disc_kinks,
    disc_position,
    generated_runs,
    judge,
)
from conftest import make_scenario

from apfcli.planners import planner_names
from apfcli.scenario.models import MovingDisc


def fake_run(points, times, status, speed=0.0, heading=0.0):
    points = np.asarray(points, dtype=float)
    return SimpleNamespace(
        x=points[:, 0],
        y=points[:, 1],
        t=np.asarray(times, float),
        status=status,
        speed=np.full(len(points), speed),
        heading=np.full(len(points), heading),
    )


def test_a_bouncing_disc_folds_back_at_the_walls():
    # bounds 0..10, radius 1: the centre stays in [1, 9]; from x = 5 at 2 m/s it meets x = 9 at t = 2
    disc = MovingDisc(type="moving_disc", radius=1.0, start=[5.0, 5.0], velocity=[2.0, 0.0], bounce=True)
    bounds = [0.0, 0.0, 10.0, 10.0]
    x = disc_position(disc, bounds, np.array([0.0, 1.0, 2.0, 3.0, 6.0, 10.0]))[:, 0]
    np.testing.assert_allclose(x, [5.0, 7.0, 9.0, 7.0, 1.0, 9.0])
    np.testing.assert_allclose(disc_kinks(disc, bounds, 0.0, 10.5), [2.0, 6.0, 10.0])


def test_waypoints_hold_their_ends_and_interpolate():
    disc = MovingDisc(type="moving_disc", radius=0.5, waypoints=[[1.0, 0.0, 0.0], [3.0, 4.0, 2.0]])
    xy = disc_position(disc, [-9.0, -9.0, 9.0, 9.0], np.array([0.0, 2.0, 5.0]))
    np.testing.assert_allclose(xy, [[0.0, 0.0], [2.0, 1.0], [4.0, 2.0]])


def test_segment_clearances_worked_by_hand():
    # a 20 x 10 field, robot radius 0.2; a circle of radius 1 at (10, 5): a segment along y = 3 passes
    # 2 m from its centre
    scenario = make_scenario(
        obstacles=[
            {"type": "circle", "center": [10.0, 5.0], "radius": 1.0},
            {"type": "rectangle", "center": [10.0, 9.0], "size": [2.0, 1.0]},
            {"type": "moving_disc", "radius": 0.5, "start": [10.0, 0.5], "velocity": [0.0, 1.0]},
        ]
    )
    check = check_segments(scenario, np.array([[8.0, 3.0], [12.0, 3.0]]), np.array([0.0, 2.0]))
    # static: circle 2 - 1 - 0.2 = 0.8 (the rectangle's lower edge y = 8.5: 5.3; the wall y = 0: 2.8)
    assert math.isclose(check.static[0], 0.8, abs_tol=1e-12)
    # the disc goes up x = 10 from y = 0.5 at 1 m/s, the robot along y = 3 at 2 m/s from x = 8: robot − disc
    # d(t) = (2t − 2, 2.5 − t), |d|² = 5t² − 13t + 10.25, least at t = 1.3: |d| = sqrt(1.8); clearance
    # sqrt(1.8) − 0.5 − 0.2
    assert math.isclose(check.moving[0], math.sqrt(1.8) - 0.7, abs_tol=1e-12)


def test_the_oracle_finds_what_a_wrong_status_hides():
    scenario = make_scenario(obstacles=[{"type": "circle", "center": [10.0, 5.0], "radius": 1.0}])
    through = fake_run([[8.0, 5.0], [12.0, 5.0]], [0.0, 4.0], "reached")
    assert judge(scenario, through).missed and not judge(scenario, through).agrees
    clear = fake_run([[8.0, 2.0], [12.0, 2.0]], [0.0, 4.0], "collision", speed=1.0, heading=0.0)
    assert judge(scenario, clear).invented and not judge(scenario, clear).agrees
    # a contact: the planned step (speed 1 m/s, heading +x, dt 0.05) from 1e-3 m short of the circle
    edge = 10.0 - 1.0 - 0.2 - 1e-3
    touch = fake_run([[8.0, 5.0], [edge, 5.0], [edge + 1e-3, 5.0]], [0.0, 1.0, 1.001], "collision", 1.0, 0.0)
    verdict = judge(scenario, touch)
    assert verdict.agrees and verdict.first_step == 2


def test_a_graze_within_the_tolerance_is_not_a_disagreement():
    scenario = make_scenario(obstacles=[{"type": "circle", "center": [10.0, 5.0], "radius": 1.0}])
    y = 5.0 - 1.2 + TOLERANCE / 2  # passes the circle half the tolerance deep
    verdict = judge(scenario, fake_run([[8.0, y], [12.0, y]], [0.0, 4.0], "reached"))
    assert verdict.graze and verdict.agrees


def test_apf_and_the_oracle_agree_on_generated_runs():
    verdicts = [
        (kind, planner, on, judge(scenario, run), run)
        for kind, planner, on, scenario, run in generated_runs(seed=4, count=1, max_time=40.0)
    ]
    assert len(verdicts) == 4 * len(planner_names()) * 2
    disagreements = [(k, p, on, run.status, v) for k, p, on, v, run in verdicts if not v.agrees]
    assert disagreements == []
    collisions = [v for *_, v, run in verdicts if v.apf_collision]
    moving = [run for *_, v, run in verdicts if run.collision and "moving_disc" in run.collision.obstacle]
    # the set exercises both verdicts, static and moving contacts
    assert len(collisions) >= 4 and len(verdicts) - len(collisions) >= 4
    assert moving
