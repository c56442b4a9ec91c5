"""Planner parameters have physical ranges beyond finiteness (docs/scenario-format.md: "Planner parameters
have their own ranges, listed by `apf planners`"): every absurd value of issue 14's list is refused at
validation, exit 2, located at the parameter (file:line:col: planner.params.x: ...), and the bundled and
paper scenarios still validate."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from apfcli.planners import load_planner_class, planner_names
from apfcli.scenario import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parent.parent

SCENE = """\
version: 1
name: ranges
workspace: {{bounds: [0, 0, 20, 10]}}
robot: {{start: [1, 5], max_speed: 1.0}}
targets: [[19, 5]]
obstacles:
  - {{type: circle, center: [10, 5], radius: 1}}
planner:
  name: {planner}
  params:
    {key}: {value}
"""
PARAM_LINE = 11


def value_column(key: str) -> int:
    """The column of the value on the parameter's line: '    key: value'."""
    return 4 + len(key) + 2 + 1


# issue 14's list, and what each would have done
ABSURD = [
    ("boot-point", "rho_ref", "1.0e-300"),  # ZeroDivisionError (rho_ref^n underflows)
    ("boot-point", "rho_ref", "1.0e+300"),
    ("boot-point", "n", "1.0e+300"),  # OverflowError
    ("potential-flow", "panel_length", "1.0e-300"),  # OverflowError
    ("potential-flow", "panel_length", "3.0"),  # chords longer than the inflated radius: no free space
    ("potential-flow", "corner_radius", "1.0e+300"),  # OverflowError
    ("potential-flow", "stagnation_time", "1.0e+300"),
    ("potential-flow", "max_panels", "1000000000"),
    ("follow-wall", "fan_step_deg", "1.0e-9"),  # 1.3 TiB of candidates
    ("follow-wall", "memory_scans", "1000000000"),  # 149 GiB of hit memory
    ("classic", "k", ".inf"),
    ("classic", "k", "1.0e+300"),
    ("classic", "eta", "1.0e+300"),
]


@pytest.mark.parametrize(("planner", "key", "value"), ABSURD, ids=lambda v: str(v))
def test_an_absurd_parameter_is_refused_where_it_is_written(tmp_path, planner, key, value):
    path = tmp_path / "ranges.yaml"
    path.write_text(SCENE.format(planner=planner, key=key, value=value), encoding="utf-8")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    [problem] = caught.value.problems
    assert problem.field == f"planner.params.{key}"
    assert problem.line == PARAM_LINE and problem.column in (5, value_column(key))  # the key or its value
    assert str(problem).startswith(f"{path}:{PARAM_LINE}:{problem.column}: planner.params.{key}: ")


def test_the_command_line_exits_2_with_the_located_message(tmp_path):
    path = tmp_path / "ranges.yaml"
    path.write_text(SCENE.format(planner="follow-wall", key="fan_step_deg", value="1.0e-9"), encoding="utf-8")
    done = subprocess.run(
        [sys.executable, "-m", "apfcli", "validate", str(path)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2
    where = f"{path}:{PARAM_LINE}:{value_column('fan_step_deg')}: planner.params.fan_step_deg: "
    assert where in done.stderr
    assert "greater than or equal to 1" in done.stderr
    assert "Traceback" not in done.stderr


def test_a_scenario_dependent_bound_names_its_estimate(tmp_path):
    path = tmp_path / "ranges.yaml"
    path.write_text(SCENE.format(planner="potential-flow", key="panel_length", value="3.0"), encoding="utf-8")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    # robot radius 0.2 + safety margin 0.1: chords of 3 m would add (2 * 3)^2 / (8 * 0.3) = 15 m
    message = caught.value.problems[0].message
    assert "longer than the inflated radius 0.3 m" in message and "add 15 m" in message
    assert "at most 0.3 m" in message


def test_every_numeric_parameter_has_an_upper_bound():
    """No float or int parameter of a built-in planner is left without an upper bound (or a range its
    planner checks against the scenario): each one was checked for what 1e300 does."""
    unbounded = []
    for name in planner_names():
        for field, info in load_planner_class(name).Params.model_fields.items():
            if info.annotation not in (float, int, float | None, int | None):
                continue
            bounds = [m for m in info.metadata if type(m).__name__ in ("Le", "Lt")]
            if not bounds:
                unbounded.append(f"{name}.{field}")
    assert unbounded == []


@pytest.mark.parametrize(
    "source",
    sorted(ROOT.glob("scenarios/*.yaml")) + sorted(ROOT.glob("scenarios/papers/*.yaml")),
    ids=lambda p: p.name,
)
def test_bundled_and_paper_scenarios_still_validate(source):
    load_scenario(source)


def test_potential_flows_stagnation_window_is_bounded_in_steps(tmp_path):
    # 60 s is within the field's range, but at dt 1e-4 s the window holds 6e5 states, scanned every step
    path = tmp_path / "ranges.yaml"
    text = SCENE.format(planner="potential-flow", key="stagnation_time", value="60") + "sim: {dt: 1.0e-4}\n"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    [problem] = caught.value.problems
    assert problem.field == "planner.params.stagnation_time" and problem.line == PARAM_LINE
    assert "gives a window of 6.0e+05 steps" in problem.message and "at most 1e+05" in problem.message
    path.write_text(text.replace("dt: 1.0e-4", "dt: 1.0e-3"), encoding="utf-8")
    load_scenario(path)  # 6e4 states: fine
