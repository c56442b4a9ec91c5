"""`apf basin`: outcome maps. Classic's basin of the cup's local minimum is the side facing the cup's mouth,
cells inside obstacles are blocked and not run, files are deterministic, bad input is exit 2 located."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from apfcli.app.basin import basin, grid_starts
from apfcli.cli import app
from apfcli.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
U_CUP = SCENARIOS / "u-cup.yaml"
runner = CliRunner()


def test_classic_is_stuck_from_every_start_facing_the_cups_mouth_and_reaches_from_behind_it() -> None:
    scenario = load_scenario(U_CUP)  # cup [9, 14] x [3, 11] opening towards -x, goal (20, 7)
    starts = np.array(
        [[3.0, 7.0], [6.0, 6.0], [11.0, 7.0], [17.0, 7.0], [20.0, 12.0], [16.0, 2.0], [11.0, 3.5]]
    )
    result = basin(scenario, scenario.planner_spec_for("classic"), starts)
    assert list(result.status[:6]) == ["stuck", "stuck", "stuck", "reached", "reached", "reached"]
    assert result.status[6] == "blocked"  # inside the cup's lower arm
    assert np.isnan(result.time[6]) and result.targets_reached[6] == -1
    # reached runs end within the goal's tolerance, quickest from nearest
    reached = result.status == "reached"
    assert (result.targets_reached[reached] == 1).all()
    assert result.time[3] < result.time[5]
    assert result.fractions()["stuck"] == pytest.approx(3 / 6)


def test_potential_flow_reaches_where_classic_is_trapped() -> None:
    scenario = load_scenario(U_CUP)
    starts = np.array([[3.0, 7.0], [6.0, 9.0], [11.0, 7.0]])
    classic = basin(scenario, scenario.planner_spec_for("classic"), starts)
    flow = basin(scenario, scenario.planner_spec_for("potential-flow"), starts)
    assert (classic.status == "stuck").all()
    assert (flow.status == "reached").all()
    assert (flow.min_clearance > 0).all()


def test_grid_cells_cover_the_workspace_row_by_row() -> None:
    scenario = load_scenario(U_CUP)  # 24 x 14 m
    cells = grid_starts(scenario, 4)
    assert cells.shape == (16, 2)
    np.testing.assert_allclose(cells[0], [3.0, 1.75])
    np.testing.assert_allclose(cells[1], [9.0, 1.75])
    np.testing.assert_allclose(cells[-1], [21.0, 12.25])


def test_apf_basin_writes_deterministic_maps_and_a_summary(tmp_path: Path) -> None:
    outputs = []
    for name in ("a", "b"):
        result = runner.invoke(
            app,
            ["basin", str(U_CUP), "-p", "classic", "--grid", "12", "--out", str(tmp_path / name), "--json"],
        )
        assert result.exit_code == 0, result.output
        outputs.append(tmp_path / name / "u-cup" / "basin" / "classic")
    summary = json.loads(result.stdout)["basins"][0]
    assert summary["starts"] == 144
    assert sum(summary["counts"].values()) == 144
    assert sum(summary["fractions"].values()) == pytest.approx(1.0)
    assert summary["counts"]["stuck"] > 0 and summary["counts"]["reached"] > 0
    for name in ("basin.csv", "basin.json", "basin.svg"):
        assert (outputs[0] / name).read_bytes() == (outputs[1] / name).read_bytes(), name
    rows = (outputs[0] / "basin.csv").read_text().splitlines()
    assert rows[0] == "x,y,status,time,path_length,targets_reached,min_clearance,escapes"
    assert len(rows) == 145


def test_several_planners_share_one_figure(tmp_path: Path) -> None:
    result = runner.invoke(
        app,
        ["basin", str(U_CUP), "--planners", "classic,boot-point", "--grid", "6", "--out", str(tmp_path)],
    )
    assert result.exit_code == 0, result.output
    folder = tmp_path / "u-cup" / "basin"
    assert (folder / "basin.png").is_file() and (folder / "classic" / "basin.csv").is_file()
    assert (folder / "boot-point" / "basin.json").is_file()


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("x,y\n1,2\n3\n", ":3: expected `x,y`"),
        ("1,2\nfoo,4\n", ":2: x and y must be numbers"),
        ("1,2\n30,4\n", ":2: start (30, 4) is outside the workspace"),
        ("# nothing\n", "no starts"),
    ],
)
def test_a_bad_starts_file_is_exit_2_with_its_line(tmp_path: Path, content: str, message: str) -> None:
    starts = tmp_path / "starts.csv"
    starts.write_text(content)
    result = runner.invoke(app, ["basin", str(U_CUP), "--starts", str(starts), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert message in result.output
    assert not (tmp_path / "o").exists()


def test_a_grid_of_fewer_than_two_cells_is_refused(tmp_path: Path) -> None:
    result = runner.invoke(app, ["basin", str(U_CUP), "--grid", "1", "--out", str(tmp_path)])
    assert result.exit_code == 2
    assert "--grid" in result.output


def test_starts_from_a_file_are_run(tmp_path: Path) -> None:
    starts = tmp_path / "starts.csv"
    starts.write_text("x,y\n3,7\n17,7\n")
    result = runner.invoke(
        app, ["basin", str(U_CUP), "-p", "classic", "--starts", str(starts), "--out", str(tmp_path), "--json"]
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)["basins"][0]
    assert summary["counts"]["stuck"] == 1 and summary["counts"]["reached"] == 1
