"""Figures: time series of a run, compare overlays whose planner colours never look like a moving disc,
deterministic bytes."""

from __future__ import annotations

from pathlib import Path

import matplotlib.colors as mcolors
import pytest

from apfcli.metrics import compute_metrics
from apfcli.plotting import (
    MOVING_COLOR,
    PLANNER_COLORS,
    PLANNER_STYLES,
    compare_figure,
    figure_bytes,
    timeseries_figure,
)
from apfcli.scenario import load_scenario
from apfcli.sim import simulate

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def test_planner_colours_and_styles_are_distinct_and_never_the_discs_red() -> None:
    assert len(set(PLANNER_COLORS)) == len(PLANNER_COLORS)
    red = mcolors.to_rgb(MOVING_COLOR)
    for color in PLANNER_COLORS:
        rgb = mcolors.to_rgb(color)
        assert sum((a - b) ** 2 for a, b in zip(rgb, red, strict=True)) > 0.1, color
    assert len({str(s) for s in PLANNER_STYLES[:4]}) == 4  # the first planners differ in line style too


def test_timeseries_has_a_panel_per_series_and_is_deterministic() -> None:
    scenario = load_scenario(SCENARIOS / "crossing-disc.yaml")
    run = simulate(scenario, "classic")
    figure = timeseries_figure(run)
    labels = [axes.get_ylabel() for axes in figure.axes]
    assert labels == ["speed (m/s)", "clearance (m)", "time to collision (s)"]
    assert figure_bytes(figure)["svg"] == figure_bytes(timeseries_figure(run))["svg"]


def test_a_static_scene_has_no_time_to_collision_panel() -> None:
    run = simulate(load_scenario(SCENARIOS / "u-cup.yaml"), "classic")
    assert [a.get_ylabel() for a in timeseries_figure(run).axes] == ["speed (m/s)", "clearance (m)"]


def test_compare_overlay_marks_the_robots_at_the_discs_instants() -> None:
    scenario = load_scenario(SCENARIOS / "crossing-disc.yaml")
    runs = [simulate(scenario, name) for name in ("classic", "potential-flow")]
    figure = compare_figure(scenario, runs, [compute_metrics(r) for r in runs])
    legend = [t.get_text() for t in figure.axes[0].get_legend().get_texts()]
    assert any(text.startswith("robots and discs at 0: 0 s") for text in legend)


def test_paper_layouts_set_the_width_and_formats_and_pdf_bytes_are_deterministic() -> None:
    import pytest

    from apfcli.plotting import figure_layout, path_figure

    scenario = load_scenario(SCENARIOS / "u-cup.yaml")
    run = simulate(scenario, "classic")
    metrics = compute_metrics(run)
    with figure_layout("one-column", ("pdf", "png")):
        figure = path_figure(run, metrics)
        images = figure_bytes(figure)
        again = figure_bytes(path_figure(run, metrics))
    assert figure.get_figwidth() == pytest.approx(3.5)
    assert set(images) == {"pdf", "png"}
    assert images["pdf"].startswith(b"%PDF") and images["pdf"] == again["pdf"]
    assert path_figure(run, metrics).get_figwidth() == pytest.approx(9.0)  # outside the layout: the screen
    with pytest.raises(ValueError), figure_layout("poster"):
        pass


def test_stagnation_points_are_found_and_told_apart_on_analytic_flows() -> None:
    import numpy as np

    from apfcli.plotting import stagnation_points

    xs = np.linspace(-2.05, 2.05, 42)
    ys = np.linspace(-1.55, 1.55, 32)
    gx, gy = np.meshgrid(xs, ys)
    # a saddle at (0.5, -0.3): u = x - 0.5, v = -(y + 0.3)
    points, saddle = stagnation_points(xs, ys, np.ma.asarray(gx - 0.5), np.ma.asarray(-(gy + 0.3)))
    assert len(points) == 1 and saddle.tolist() == [True]
    assert np.allclose(points[0], [0.5, -0.3], atol=0.1)
    # a sink (node) at (-1, 0.5): u = -(x + 1), v = -(y - 0.5); the uniform part of a stream has none
    points, saddle = stagnation_points(xs, ys, np.ma.asarray(-(gx + 1.0)), np.ma.asarray(-(gy - 0.5)))
    assert len(points) == 1 and saddle.tolist() == [False]
    assert np.allclose(points[0], [-1.0, 0.5], atol=0.1)
    points, _ = stagnation_points(xs, ys, np.ma.asarray(np.ones_like(gx)), np.ma.asarray(0.2 * gx))
    assert len(points) == 0


def test_the_field_is_coloured_by_the_flow_speed_over_decades_and_shows_the_model() -> None:
    import numpy as np

    from apfcli.engine.world import World
    from apfcli.sim import make_planner

    scenario = load_scenario(SCENARIOS / "papers" / "potential-flow-fig3-vortices.yaml")
    planner = make_planner(scenario, World(scenario), scenario.planner_spec_for("potential-flow"))
    points = np.array([[2.0, 0.0], [10.0, 6.0], [14.0, -4.5], [5.0, -5.0]])
    flow = np.hypot(*planner.flow_velocity(points, 0.0).T)
    commanded = np.hypot(*planner.field(points, 0.0).T)
    # the commanded speed is saturated near max_speed; the flow's own speed differs by far more
    assert commanded.max() / commanded.min() < 1.5
    assert flow.max() / flow.min() > 3.0
    assert planner.model_outlines()  # the bodies the flow goes round
    from apfcli.plotting import field_figure

    figure = field_figure(scenario, planner, bodies=True, resolution=60)
    labels = [t.get_text() for t in figure.axes[0].get_legend().get_texts()]
    assert "the planner's obstacle model" in labels


def test_apf_field_draws_the_planners_bodies_on_request(tmp_path) -> None:
    from typer.testing import CliRunner

    from apfcli.cli import app

    scenario = SCENARIOS / "papers" / "potential-flow-fig3-vortices.yaml"
    result = CliRunner().invoke(
        app, ["field", str(scenario), "--bodies", "--resolution", "40", "--out", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output
    svg = (tmp_path / "potential-flow-fig3-vortices" / "potential-flow" / "field.svg").read_text()
    assert "the planner" in svg or "#12b5cb" in svg


def test_timeseries_marks_every_arrival_and_escape_on_every_panel() -> None:
    import dataclasses

    import numpy as np

    scenario = load_scenario(SCENARIOS / "crossing-disc.yaml")
    run = simulate(scenario, "classic")
    modes = list(run.mode)
    modes[40:81] = ["vortex"] * 41  # an escape from state 40 to state 80
    arrivals = np.array([run.t[120] + 0.01, np.nan])  # one target reached inside a step, one never
    marked = dataclasses.replace(run, mode=modes, escape_modes=frozenset({"vortex"}), arrivals=arrivals)
    figure = timeseries_figure(marked)
    assert len(figure.axes) >= 3
    for axes in figure.axes[:3]:
        vertical = [line.get_xdata() for line in axes.lines if len(set(line.get_xdata())) == 1]
        assert [x[0] for x in vertical] == pytest.approx([arrivals[0]])  # the reached one only
        spans = [p.get_x() for p in axes.patches] if axes.patches else []
        assert spans == pytest.approx([run.t[40]])
        assert axes.patches[0].get_width() == pytest.approx(run.t[81] - run.t[40])
    texts = [t.get_text() for t in figure.axes[0].texts]
    assert texts == ["T1"]
    legend = [t.get_text() for t in figure.axes[0].get_legend().get_texts()]
    assert legend[:3] == ["commanded (cut at the top)", "applied", "max_speed"] and "escape mode" in legend
    # the speed axis stops above max_speed: the applied speed stays readable under classic's large commands
    assert figure.axes[0].get_ylim()[1] == pytest.approx(1.3 * scenario.robot.max_speed)
    assert figure_bytes(figure)["png"] == figure_bytes(timeseries_figure(marked))["png"]
    # the moving clearance drawn is the one of the disc states the simulator recorded
    moving = [line for line in figure.axes[1].lines if line.get_label() == "moving discs"][0]
    gap = np.hypot(*(run.positions - run.discs[:, 0, :2]).T) - 0.6 - scenario.robot.radius
    assert np.asarray(moving.get_ydata()) == pytest.approx(gap)
