"""Bounded input (docs/scenario-format.md, "Limits"): everything the reader or the simulator cannot take is
refused at validation with a located message naming the field, the estimate and the limit."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from apfcli.scenario import Problem, ScenarioError, load_scenario
from apfcli.scenario.limits import (
    MAX_BOUNCES_PER_STEP,
    MAX_COORDINATE,
    MAX_FILE_BYTES,
    MAX_NAME_LENGTH,
    MAX_STEPS,
)

BASE = """\
version: 1
name: limits
workspace: {bounds: [0, 0, 20, 10]}
robot: {start: [1, 1], max_speed: 1.0}
targets: [[18, 8]]
"""


def problems(tmp_path: Path, text: str, overrides: tuple[str, ...] = ()) -> list[Problem]:
    path = tmp_path / "scenario.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path, overrides)
    return caught.value.problems


def only(tmp_path: Path, text: str, overrides: tuple[str, ...] = ()) -> Problem:
    [problem] = problems(tmp_path, text, overrides)
    return problem


# ---------------------------------------------------------------------------------------------------------
# The reader


def test_an_integer_longer_than_python_reads_is_a_located_problem(tmp_path):
    problem = only(tmp_path, BASE.replace("max_speed: 1.0", "max_speed: " + "9" * 5000))
    assert (problem.field, problem.line) == ("robot.max_speed", 4)
    assert "5000 digits" in problem.message and "4300" in problem.message


@pytest.mark.parametrize("byte", ["\x00", "\x01", "\x1b"])
def test_a_control_byte_is_a_located_problem(tmp_path, byte):
    problem = only(tmp_path, BASE.replace("name: limits", f"name: lim{byte}its"))
    assert (problem.line, problem.column) == (2, 10)
    assert "control character" in problem.message
    assert byte not in str(problem)  # escaped, printable


@pytest.mark.parametrize(
    ("tagged", "tag"), [("!!int x", "!!int"), ("!!float x", "!!float"), ("!!bool x", "!!bool")]
)
def test_a_core_tag_with_an_unreadable_value_is_a_located_problem(tmp_path, tagged, tag):
    problem = only(tmp_path, BASE + f"goal_tolerance: {tagged}\n")
    assert (problem.field, problem.line) == ("goal_tolerance", 6)
    assert problem.message == f"'x' cannot be read as {tag}"


@pytest.mark.parametrize("value", ["!!float x", "9" * 5000, "a\x00b", "[1"])
def test_unreadable_set_values_name_the_override(tmp_path, value):
    problem = only(tmp_path, BASE, (f"sim.dt={value}",))
    assert problem.source.startswith("--set sim.dt=")
    assert "cannot parse value" in problem.message


def test_validate_reports_every_file_when_one_cannot_be_read(tmp_path):
    good = tmp_path / "good.yaml"
    good.write_text(BASE)
    bad = tmp_path / "bad.yaml"
    bad.write_text(BASE + "goal_tolerance: !!int x\n")
    other = tmp_path / "other.yaml"
    other.write_text(BASE.replace("limits", "other"))
    result = subprocess.run(
        [sys.executable, "-m", "apfcli", "validate", str(good), str(bad), str(other)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    output = result.stdout + result.stderr
    assert f"ok {good}" in output and f"ok {other}" in output
    assert f"{bad}:6:17: goal_tolerance: 'x' cannot be read as !!int" in output
    assert "Traceback" not in output and "internal error" not in output


# ---------------------------------------------------------------------------------------------------------
# Files that are not files


def test_a_device_is_refused_without_reading_it():
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero")
    with pytest.raises(ScenarioError) as caught:
        load_scenario("/dev/zero")
    assert "not a regular file" in caught.value.problems[0].message


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "scenario.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ScenarioError) as caught:
        load_scenario(fifo)  # would block forever if opened
    assert "not a regular file" in caught.value.problems[0].message


def test_a_file_over_the_byte_bound_is_refused(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text(BASE + "#" * MAX_FILE_BYTES + "\n")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    assert f"larger than {MAX_FILE_BYTES} bytes" in caught.value.problems[0].message


def test_a_name_over_the_length_limit_is_refused(tmp_path):
    problem = only(tmp_path, BASE.replace("name: limits", "name: " + "a" * 300))
    assert problem.field == "name" and f"at most {MAX_NAME_LENGTH} characters" in problem.message
    assert len(str(problem)) < 300  # the value is shortened in the message
    load_scenario_text = BASE.replace("name: limits", "name: " + "a" * MAX_NAME_LENGTH)
    path = tmp_path / "ok.yaml"
    path.write_text(load_scenario_text)
    assert len(load_scenario(path).name) == MAX_NAME_LENGTH


# ---------------------------------------------------------------------------------------------------------
# The work a scenario implies


@pytest.mark.parametrize(
    ("sim", "field", "fragment"),
    [
        ("{dt: 1.0e-6}", "sim.dt", "1e-06 s over max_time 300 s gives 3.0e+08 steps; at most 1e+07"),
        ("{dt: 1.0e-300}", "sim.dt", "gives 3.0e+302 steps"),
        ("{max_time: 1.0e+9}", "sim.max_time", "1e+09 s at dt 0.05 s gives 2.0e+10 steps; at most 1e+07"),
        ("{max_time: 1.0e+308}", "sim.max_time", "gives more than 1e308 steps"),
        ("{stuck_time: 1.0e+308}", "sim.stuck_time", "stuck window of more than 1e308 steps"),
    ],
)
def test_runs_longer_than_the_step_limit_are_refused(tmp_path, sim, field, fragment):
    problem = only(tmp_path, BASE + f"sim: {sim}\n")
    assert problem.field == field and problem.line == 6
    assert fragment in problem.message


def test_the_step_limit_itself_is_accepted(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text(BASE + f"sim: {{dt: 0.001, max_time: {MAX_STEPS * 0.001:g}}}\n")
    assert load_scenario(path).sim.max_time / load_scenario(path).sim.dt == pytest.approx(MAX_STEPS)


def test_a_step_limit_problem_through_set_is_located_at_the_set(tmp_path):
    problem = only(tmp_path, BASE, ("sim.dt=1e-7",))
    assert problem.line is None and problem.message.endswith("(from --set sim.dt=1e-7)")


@pytest.mark.parametrize(
    "obstacle",
    [
        "{type: polygon, points: [[-1.0e+308, 0], [5, 0], [5, 5]]}",
        "{type: circle, center: [5, 5], radius: 1.0e+300}",
        "{type: moving_disc, radius: 0.5, waypoints: [[0, 5, 5], [1.0e+9, 5, 5]]}",
    ],
)
def test_coordinates_and_lengths_beyond_the_limit_are_refused(tmp_path, obstacle):
    problem = only(tmp_path, BASE + f"obstacles: [{obstacle}]\n")
    assert problem.field.startswith("obstacles[0].")
    assert f"beyond ±{MAX_COORDINATE:g} m" in problem.message


def test_a_workspace_beyond_the_limit_is_refused_per_bound(tmp_path):
    found = problems(tmp_path, BASE.replace("[0, 0, 20, 10]", "[-1e300, -1e300, 1e300, 1e300]"))
    assert [p.field for p in found] == [f"workspace.bounds[{i}]" for i in range(4)]


def test_a_bouncing_disc_too_fast_for_the_step_is_refused(tmp_path):
    # 19 m of free width: 1 000 m/s over a 0.05 s step crosses it 50 / 19 = 2.6 times (x), 0 times (y).
    disc = "{type: moving_disc, radius: 0.5, start: [10, 5], velocity: [1000, 0], bounce: true}"
    problem = only(tmp_path, BASE + f"obstacles: [{disc}]\n")
    assert problem.field == "obstacles[0].velocity"
    assert (
        f"meets the walls 2.6e+00 times per step of 0.05 s; at most {MAX_BOUNCES_PER_STEP}" in problem.message
    )


def test_a_bouncing_disc_within_the_limit_loads(tmp_path):
    # 19 m free in x, 9 m in y: (19/19 + 9/9) * 0.05 * 20 = 2 wall hits per step, the limit.
    disc = "{type: moving_disc, radius: 0.5, start: [10, 5], velocity: [380, 180], bounce: true}"
    path = tmp_path / "ok.yaml"
    path.write_text(BASE + f"obstacles: [{disc}]\n")
    assert load_scenario(path).obstacles[0].bounce


def test_speeds_beyond_the_limit_are_refused(tmp_path):
    problem = only(tmp_path, BASE.replace("max_speed: 1.0", "max_speed: 1.0e+300"))
    assert problem.field == "robot.max_speed" and "a speed beyond" in problem.message


def test_too_many_static_corners_for_the_reference_path_are_refused(tmp_path, monkeypatch):
    # The limit is 400 000 corners (about 12 500 circles); a file of that size takes minutes to build and
    # load, so the rule is checked against a limit of 4 000: 126 circles, 126 * 32 = 4032 estimated corners.
    from apfcli.scenario import checks

    monkeypatch.setattr(checks, "MAX_REFERENCE_CORNERS", 4000)
    circles = ", ".join(
        f"{{type: circle, center: [{1 + 0.15 * (i % 120):.2f}, {5 + 2 * (i // 120)}], radius: 0.01}}"
        for i in range(126)
    )
    problem = only(tmp_path, BASE + f"obstacles: [{circles}]\n")
    assert problem.field == "obstacles"
    assert "about 4032 corners" in problem.message and "at most 4000" in problem.message


@pytest.mark.parametrize(
    ("planner", "param", "value"),
    [
        ("classic", "k", ".inf"),
        ("boot-point", "eta", ".inf"),
        ("potential-flow", "circulations", "{0: .inf}"),
    ],
)
def test_non_finite_planner_parameters_are_refused(tmp_path, planner, param, value):
    problem = only(tmp_path, BASE + f"planner: {{name: {planner}, params: {{{param}: {value}}}}}\n")
    assert problem.field.startswith(f"planner.params.{param}")
    assert "must be a finite number" in problem.message
