"""The scenario format (docs/scenario-format.md) through the library: what loads, with which values and defaults.

Refusals are tested through the command line in test_cli.py (exit code, located messages, no output
folder); here the focus is on the values a valid file produces and on the library-level error objects.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from apfcli.planners import default_planner_name
from apfcli.scenario import (
    Circle,
    MovingDisc,
    Polygon,
    Problem,
    Rectangle,
    ScenarioError,
    json_schema,
    load_scenario,
    parse_override_path,
    scenario_from_dict,
)

# The format's own complete example, adapted so that its planner exists: only `classic` is registered for
# now, so `planner`, `compare` and `expect` name only `classic` (and `all`).
FORMAT_EXAMPLE = """\
# yaml-language-server: $schema=../schema/scenario.schema.json
version: 1
name: two-cylinders-vortex          # [A-Za-z0-9._-]+, used in output paths
description: Two fixed cylinders with a stagnation point between them.
workspace:
  bounds: [0, 0, 20, 12]            # xmin, ymin, xmax, ymax; the boundary is a wall
robot:
  start: [1, 6]
  heading: 0                        # optional; default: towards the first target
  radius: 0.2                       # default 0.2
  max_speed: 1.2                    # required, > 0
  max_accel: null                   # optional, m/s^2; null = unlimited
  max_turn_rate: null               # optional, deg/s; null = turns at once
targets:                            # required, visited in order; the last is the goal
  - [10, 9]                         # short form
  - {position: [19, 6], tolerance: 0.3, name: goal}
goal_tolerance: 0.2                 # for targets without their own tolerance
obstacles:
  - {type: circle, center: [10, 5], radius: 1.0}
  - {type: polygon, points: [[4, 1], [6, 1], [6, 3], [4, 3]]}
  - {type: rectangle, center: [14, 9], size: [3, 0.5], angle: 30}
  - {type: moving_disc, radius: 0.5, start: [15, 1], velocity: [0, 0.4]}
  - {type: moving_disc, radius: 0.4, waypoints: [[0, 18, 11], [5, 12, 6], [9, 12, 6], [12, 5, 6]]}
planner:                            # what `apf run` uses; default {name: potential-flow}
  name: classic
  params: {}                        # the planner's own parameters; unknown keys are errors
compare: [classic]                  # default for `apf compare`: all
sim:
  dt: 0.05                          # step, s
  max_time: 120                     # s; the run ends as `timeout`
  stuck_time: 15                    # s within stuck_radius ends the run as `stuck`; null = never
expect:                             # optional; see "Expectations"
  all: {reached: true, collision_free: true}
  classic: {reached: false}
"""

# The smallest valid scenario: only the required fields.
MINIMAL = """\
version: 1
name: minimal
workspace:
  bounds: [0, 0, 10, 10]
robot:
  start: [1, 1]
  max_speed: 1.0
targets:
  - [4, 5]
"""


def write(tmp_path: Path, text: str, name: str = "scenario.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def load_text(tmp_path: Path, text: str, **kwargs):
    return load_scenario(write(tmp_path, text), **kwargs)


def problems_of(tmp_path: Path, text: str, **kwargs) -> list[Problem]:
    with pytest.raises(ScenarioError) as caught:
        load_text(tmp_path, text, **kwargs)
    return caught.value.problems


# ---------------------------------------------------------------------------------------------------------
# The complete example


def test_format_example_loads_every_field(tmp_path):
    scenario = load_text(tmp_path, FORMAT_EXAMPLE)

    assert scenario.version == 1
    assert scenario.name == "two-cylinders-vortex"
    assert scenario.description.startswith("Two fixed cylinders")
    assert scenario.workspace.bounds == [0, 0, 20, 12]

    robot = scenario.robot
    assert (robot.start, robot.heading, robot.radius, robot.max_speed) == ([1, 6], 0, 0.2, 1.2)
    assert robot.max_accel is None and robot.max_turn_rate is None

    # Short form [x, y] and long form {position, tolerance, name}.
    first, goal = scenario.targets
    assert (first.position, first.tolerance, first.name) == ([10, 9], None, None)
    assert (goal.position, goal.tolerance, goal.name) == ([19, 6], 0.3, "goal")
    assert scenario.target_tolerance(0) == 0.2  # goal_tolerance for the target without its own
    assert scenario.target_tolerance(1) == 0.3

    kinds = [type(o) for o in scenario.obstacles]
    assert kinds == [Circle, Polygon, Rectangle, MovingDisc, MovingDisc]
    assert scenario.obstacles[0].center == [10, 5] and scenario.obstacles[0].radius == 1.0
    assert scenario.obstacles[1].points == [[4, 1], [6, 1], [6, 3], [4, 3]]
    assert scenario.obstacles[2].size == [3, 0.5] and scenario.obstacles[2].angle == 30
    constant, timed = scenario.obstacles[3], scenario.obstacles[4]
    assert (constant.start, constant.velocity, constant.waypoints, constant.bounce) == (
        [15, 1],
        [0, 0.4],
        None,
        False,
    )
    assert timed.waypoints == [[0, 18, 11], [5, 12, 6], [9, 12, 6], [12, 5, 6]] and timed.start is None
    assert [i for i, _ in scenario.moving_discs()] == [3, 4]
    assert [i for i, _ in scenario.static_circles()] == [0]
    assert [i for i, _ in scenario.static_polygons()] == [1, 2]

    assert scenario.planner.name == "classic" and scenario.planner.params == {}
    assert scenario.planner_spec.name == "classic"
    assert [entry.name for entry in scenario.compare] == ["classic"]
    assert (scenario.sim.dt, scenario.sim.max_time, scenario.sim.stuck_time) == (0.05, 120, 15)
    assert set(scenario.expect) == {"all", "classic"}


def test_format_example_validates_against_the_json_schema():
    """What `apf schema` publishes accepts the example and refuses a misspelt field (editors rely on it)."""
    jsonschema = pytest.importorskip("jsonschema")
    import yaml

    schema = json_schema()
    jsonschema.Draft7Validator.check_schema(schema)
    validator = jsonschema.Draft7Validator(schema)
    data = yaml.safe_load(FORMAT_EXAMPLE)
    assert list(validator.iter_errors(data)) == []

    data["robot"]["radiu"] = 0.3
    assert any("radiu" in error.message for error in validator.iter_errors(data))


# ---------------------------------------------------------------------------------------------------------
# Defaults


def test_defaults_of_optional_fields(tmp_path):
    scenario = load_text(tmp_path, MINIMAL)

    assert scenario.robot.radius == 0.2
    assert scenario.robot.heading is None  # the simulator turns it towards the first target
    assert scenario.robot.max_accel is None and scenario.robot.max_turn_rate is None
    assert scenario.goal_tolerance == 0.2
    assert scenario.target_tolerance(0) == 0.2
    assert scenario.sim.dt == 0.05
    assert scenario.sim.max_time == 300
    assert scenario.sim.stuck_time == 15
    assert scenario.stuck_radius == 0.25  # max(radius 0.2, 0.25)
    assert scenario.obstacles == []
    assert scenario.description == ""
    assert scenario.planner is None
    assert scenario.planner_spec.name == default_planner_name()
    assert scenario.expect == {} and scenario.expectation_for("classic") is None


def test_stuck_radius_default_follows_a_large_robot_and_can_be_given(tmp_path):
    large = load_text(tmp_path, MINIMAL.replace("  max_speed: 1.0\n", "  max_speed: 1.0\n  radius: 0.4\n"))
    assert large.stuck_radius == 0.4  # max(0.4, 0.25)

    given = load_text(tmp_path, MINIMAL + "sim: {stuck_radius: 0.1}\n")
    assert given.stuck_radius == 0.1


def test_stuck_time_null_disables_the_stuck_check(tmp_path):
    assert load_text(tmp_path, MINIMAL + "sim: {stuck_time: null}\n").sim.stuck_time is None


def test_goal_tolerance_applies_to_targets_without_their_own(tmp_path):
    text = MINIMAL.replace("  - [4, 5]\n", "  - [4, 5]\n  - {position: [6, 6], tolerance: 0.5}\n")
    scenario = load_text(tmp_path, text + "goal_tolerance: 0.1\n")
    assert [scenario.target_tolerance(i) for i in range(2)] == [0.1, 0.5]


@pytest.mark.parametrize(
    ("heading_line", "expected_rad"),
    [
        ("", math.atan2(5 - 1, 4 - 1)),  # default: from the start (1, 1) towards the first target (4, 5)
        ("  heading: 90\n", math.pi / 2),  # degrees in the file, radians inside
    ],
)
def test_initial_heading(tmp_path, heading_line, expected_rad):
    from apfcli.sim import simulate

    text = MINIMAL.replace("  max_speed: 1.0\n", "  max_speed: 1.0\n" + heading_line)
    scenario = load_text(tmp_path, text + "planner: classic\nsim: {max_time: 0.05}\n")
    run = simulate(scenario)
    assert run.heading[0] == pytest.approx(expected_rad)


# ---------------------------------------------------------------------------------------------------------
# Rectangles are polygons


@pytest.mark.parametrize("angle", [0, 30, 90, -135])
def test_rectangle_becomes_a_rotated_polygon(tmp_path, angle):
    text = MINIMAL + f"obstacles:\n  - {{type: rectangle, center: [6, 4], size: [3, 1], angle: {angle}}}\n"
    scenario = load_text(tmp_path, text)
    [(index, vertices)] = scenario.static_polygons()
    assert index == 0
    corners = [complex(x, y) for x, y in vertices]
    assert sum(corners) / 4 == pytest.approx(complex(6, 4))
    edges = [corners[(i + 1) % 4] - corners[i] for i in range(4)]
    assert [abs(e) for e in edges] == pytest.approx([3, 1, 3, 1])
    # The first edge runs along the width, turned counter-clockwise by `angle` degrees.
    rotation = complex(math.cos(math.radians(angle)), math.sin(math.radians(angle)))
    assert edges[0] / 3 == pytest.approx(rotation)


def test_rectangle_angle_defaults_to_zero(tmp_path):
    text = MINIMAL + "obstacles:\n  - {type: rectangle, center: [6, 4], size: [2, 1]}\n"
    [(_, vertices)] = load_text(tmp_path, text).static_polygons()
    assert [complex(x, y) for x, y in vertices] == pytest.approx([5 + 3.5j, 7 + 3.5j, 7 + 4.5j, 5 + 4.5j])


# ---------------------------------------------------------------------------------------------------------
# Expectations


def test_expect_planner_entry_overrides_keys_of_all(tmp_path):
    scenario = load_text(tmp_path, FORMAT_EXAMPLE)
    classic = scenario.expectation_for("classic")
    # `reached` comes from the planner's own entry, `collision_free` from `all`.
    assert classic.model_dump(exclude_none=True) == {"reached": False, "collision_free": True}
    # A planner without its own entry gets `all` alone.
    other = scenario.expectation_for("some-other-planner")
    assert other.model_dump(exclude_none=True) == {"reached": True, "collision_free": True}


def test_expect_planner_entry_without_all(tmp_path):
    scenario = load_text(tmp_path, MINIMAL + "expect:\n  classic: {max_time: 12, min_clearance: 0.05}\n")
    assert scenario.expectation_for("classic").model_dump(exclude_none=True) == {
        "max_time": 12,
        "min_clearance": 0.05,
    }
    assert scenario.expectation_for("some-other-planner") is None


def test_every_expectation_condition_loads(tmp_path):
    conditions = (
        "{reached: true, collision_free: true, status: reached, max_time: 30, max_path_length: 12, "
        "max_path_length_ratio: 1.5, min_clearance: 0.1, min_clearance_static: 0.2, "
        "min_clearance_moving: 0.3, min_escapes: 1, max_escapes: 4, targets_reached: 1}"
    )
    scenario = load_text(tmp_path, MINIMAL + f"expect:\n  all: {conditions}\n")
    assert scenario.expectation_for("classic").model_dump() == {
        "reached": True,
        "collision_free": True,
        "status": "reached",
        "max_time": 30,
        "max_path_length": 12,
        "max_path_length_ratio": 1.5,
        "min_clearance": 0.1,
        "min_clearance_static": 0.2,
        "min_clearance_moving": 0.3,
        "min_escapes": 1,
        "max_escapes": 4,
        "targets_reached": 1,
    }


# ---------------------------------------------------------------------------------------------------------
# Planner entries


def test_planner_short_form_and_compare_entries_with_params(tmp_path):
    text = MINIMAL + "planner: classic\ncompare: [classic, {name: classic, params: {k: 2}}]\n"
    scenario = load_text(tmp_path, text)
    assert scenario.planner.name == "classic" and scenario.planner.params == {}
    assert [(c.name, c.params) for c in scenario.compare] == [("classic", {}), ("classic", {"k": 2})]


def test_planner_params_are_checked_against_the_planner_model(tmp_path):
    problems = problems_of(tmp_path, MINIMAL + "planner: {name: classic, params: {k: 0, rho0: 3}}\n")
    assert [p.field for p in problems] == ["planner.params.k"]


# ---------------------------------------------------------------------------------------------------------
# Numbers


def test_exponent_floats_are_numbers(tmp_path):
    """YAML 1.2 floats without a dot (1e3, 5E-2) are numbers, not the strings PyYAML's 1.1 rules make them."""
    scenario = load_text(
        tmp_path, MINIMAL.replace("max_speed: 1.0", "max_speed: 1e3") + "sim: {dt: 5E-2, max_time: 1.5e+2}\n"
    )
    assert (scenario.robot.max_speed, scenario.sim.dt, scenario.sim.max_time) == (1000.0, 0.05, 150.0)


def test_integers_are_accepted_where_numbers_are_expected(tmp_path):
    scenario = load_text(tmp_path, MINIMAL.replace("max_speed: 1.0", "max_speed: 2"))
    assert scenario.robot.max_speed == 2


# ---------------------------------------------------------------------------------------------------------
# --set overrides through the library


@pytest.mark.parametrize(
    ("override", "read"),
    [
        ("planner.params.k=2", lambda s: s.planner.params["k"] == 2),
        ("robot.max_speed=0.5", lambda s: s.robot.max_speed == 0.5),
        ("obstacles[0].radius=0.5", lambda s: s.obstacles[0].radius == 0.5),
        ("robot.start=[2, 3]", lambda s: s.robot.start == [2, 3]),
        ("targets[0][1]=6", lambda s: s.targets[0].position == [4, 6]),
        ("sim.stuck_time=null", lambda s: s.sim.stuck_time is None),
        ("robot.max_accel=1e1", lambda s: s.robot.max_accel == 10.0),
    ],
)
def test_override_takes_effect(tmp_path, override, read):
    text = MINIMAL + "planner: {name: classic}\nobstacles:\n  - {type: circle, center: [7, 7], radius: 1}\n"
    assert read(load_text(tmp_path, text, overrides=[override]))


@pytest.mark.parametrize("planner_line", ["planner: classic\n", ""], ids=["short-form", "no-planner"])
def test_override_of_planner_params_without_a_planner_mapping(tmp_path, planner_line):
    """`--set planner.params.X=...` works on `planner: classic` and on a file that names no planner (the
    default planner's parameters; safety_margin is one every planner has)."""
    scenario = load_text(tmp_path, MINIMAL + planner_line, overrides=["planner.params.safety_margin=0.2"])
    assert scenario.planner.params == {"safety_margin": 0.2}
    assert scenario.planner.name == ("classic" if planner_line else default_planner_name())


def test_override_value_failing_validation_names_the_override(tmp_path):
    problems = problems_of(tmp_path, MINIMAL, overrides=["robot.max_speed=-1"])
    [problem] = problems
    assert problem.field == "robot.max_speed"
    assert "--set robot.max_speed=-1" in problem.message


@pytest.mark.parametrize(
    ("text", "path"),
    [
        ("planner.params.k", ("planner", "params", "k")),
        ("obstacles[2].radius", ("obstacles", 2, "radius")),
        ("targets[0][1]", ("targets", 0, 1)),
    ],
)
def test_parse_override_path(text, path):
    assert parse_override_path(text) == path


@pytest.mark.parametrize("text", ["robot..max_speed", "", "[0].x", "robot.", "robot.max speed", "a[x]"])
def test_parse_override_path_refuses_bad_syntax(text):
    with pytest.raises(ValueError, match="not a field path"):
        parse_override_path(text)


# ---------------------------------------------------------------------------------------------------------
# Error objects


def test_problems_carry_file_line_column_and_field(tmp_path):
    path = write(tmp_path, MINIMAL.replace("max_speed: 1.0", "max_speed: -1.0"))
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    [problem] = caught.value.problems
    assert (problem.source, problem.line, problem.column, problem.field) == (
        str(path),
        7,
        14,
        "robot.max_speed",
    )
    assert str(problem) == f"{path}:7:14: robot.max_speed: Input should be greater than 0 (got -1.0)"
    assert str(caught.value) == str(problem)


def test_own_validator_messages_do_not_repeat_the_value(tmp_path):
    [problem] = problems_of(tmp_path, MINIMAL.replace("version: 1", "version: 2"))
    assert problem.message.count("2") == 1, problem.message


def test_scenario_from_dict_validates_plain_data():
    import yaml

    scenario = scenario_from_dict(yaml.safe_load(MINIMAL))
    assert scenario.name == "minimal"
    with pytest.raises(ScenarioError) as caught:
        scenario_from_dict({**yaml.safe_load(MINIMAL), "nme": "x"}, source="<worker>")
    [problem] = caught.value.problems
    assert (problem.source, problem.field, problem.line) == ("<worker>", "nme", None)


def test_empty_optional_sections_read_as_their_defaults(tmp_path: Path) -> None:
    """`obstacles:` with every obstacle commented out is YAML null: it means no obstacles, not an error."""
    path = tmp_path / "empty.yaml"
    path.write_text(
        "version: 1\nname: empty\nworkspace: {bounds: [0, 0, 10, 10]}\nrobot: {start: [1, 1], max_speed: 1}\n"
        "targets: [[9, 9]]\nobstacles:\n#  - {type: circle, center: [5, 5], radius: 1}\nexpect:\nsim:\n"
    )
    scenario = load_scenario(path)
    assert scenario.obstacles == [] and scenario.expect == {} and scenario.sim.dt == 0.05
    import jsonschema
    import yaml

    from apfcli.scenario import json_schema

    jsonschema.Draft7Validator(json_schema()).validate(yaml.safe_load(path.read_text()))


def test_compare_entries_get_distinct_display_names(tmp_path):
    """A labelled entry is a variant with its own name; exact repeats run once; unlabelled repeats with other
    parameters are numbered, so that no two runs of a compare share an output folder."""
    text = MINIMAL + (
        "compare:\n  - classic\n  - classic\n  - {name: classic, params: {k: 2}}\n"
        "  - {name: classic, label: gentle, params: {k: 0.5}}\n"
        "expect:\n  gentle: {reached: true}\n"
    )
    scenario = load_text(tmp_path, text)
    assert [s.display_name for s in scenario.compare_specs()] == ["classic", "classic-2", "gentle"]
    assert scenario.spec_named("gentle").params == {"k": 0.5}
    assert scenario.planner_spec_for("classic").params == {}  # the unlabelled entry, not a variant
    assert scenario.expectation_for("classic", "gentle").reached is True
    assert scenario.expectation_for("classic") is None


def test_planner_parameters_checked_against_the_scenario_are_located(tmp_path):
    """potential-flow's `circulations` names obstacles by index: a missing one is a located input error."""
    text = MINIMAL + (
        "obstacles:\n  - {type: circle, center: [7, 7], radius: 1}\n"
        "planner:\n  name: potential-flow\n  params: {circulations: {3: 1.5}}\n"
    )
    [problem] = problems_of(tmp_path, text)
    assert problem.field == "planner.params.circulations[3]"
    assert "obstacle index 3 does not exist" in problem.message and problem.line is not None


def test_the_format_models_import_nothing_above_them():
    # A subprocess, so that modules other tests imported do not hide an import the models make.
    import subprocess
    import sys

    code = (
        "import sys, apfcli.scenario.models; "
        "print(sorted(m for m in sys.modules if m.startswith('apfcli.') and not m.startswith('apfcli.scenario')))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


# ---------------------------------------------------------------------------------------------------------
# One pass: structure, semantics and planners reported together


def test_structure_semantic_and_planner_problems_are_reported_in_one_pass(tmp_path):
    text = """\
version: 1
name: one-pass
workspace: {bounds: [0, 0, 10, 10]}
robot: {start: [1, 1], max_speed: 1, radiu: 3}
targets: [[5, 5], [100, 100]]
obstacles:
  - {type: circle, center: [5, 5], radius: 1}
planner: {name: potential_flow}
"""
    found = {(p.field, p.line): p.message for p in problems_of(tmp_path, text)}
    assert found[("robot.radiu", 4)] == "unknown field 'radiu'; did you mean 'radius'?"
    assert "lies inside obstacles[0]" in found[("targets[0]", 5)]
    assert "outside the workspace bounds" in found[("targets[1]", 5)]
    assert found[("planner.name", 8)].startswith(
        "unknown planner 'potential_flow'; did you mean 'potential-flow'? known: "
    )
    assert len(found) == 4


def test_a_reader_problem_is_not_reported_again_by_the_models(tmp_path):
    text = MINIMAL.replace("max_speed: 1.0", "max_speed: !!python/object:os.system 1")
    [problem] = problems_of(tmp_path, text)
    assert problem.field == "robot.max_speed" and "not allowed" in problem.message


@pytest.mark.parametrize(("written", "suggested"), [("Classic", "classic"), ("boot_point", "boot-point")])
def test_unknown_planner_names_get_a_did_you_mean(tmp_path, written, suggested):
    [problem] = problems_of(tmp_path, MINIMAL + f"planner: {written}\n")
    assert problem.field == "planner.name"
    assert f"did you mean '{suggested}'?" in problem.message


def test_misspelt_expect_key_gets_a_did_you_mean(tmp_path):
    [problem] = problems_of(tmp_path, MINIMAL + "expect: {potential_flow: {reached: true}}\n")
    assert problem.field == "expect.potential_flow"
    assert "did you mean 'potential-flow'?" in problem.message


@pytest.mark.parametrize("written", ["off", "false", "no"])
def test_vortex_off_unquoted_is_the_word_off(tmp_path, written):
    scenario = load_text(
        tmp_path, MINIMAL + f"planner: {{name: potential-flow, params: {{vortex: {written}}}}}\n"
    )
    assert scenario.planner is not None and scenario.planner.params == {"vortex": "off"}


def test_vortex_true_is_not_a_choice_and_stays_refused(tmp_path):
    [problem] = problems_of(tmp_path, MINIMAL + "planner: {name: potential-flow, params: {vortex: true}}\n")
    assert problem.field == "planner.params.vortex"


def test_vortex_off_through_set(tmp_path):
    scenario = load_scenario(
        write(tmp_path, MINIMAL), ["planner.params.vortex=off"], planner="potential-flow"
    )
    assert scenario.planner_spec.params == {"vortex": "off"}


def test_plain_data_is_not_changed_by_validation():
    data = {
        "version": 1,
        "name": "plain",
        "workspace": {"bounds": [0, 0, 10, 10]},
        "robot": {"start": [1, 1], "max_speed": 1.0},
        "targets": [[8, 8]],
        "planner": {"name": "potential-flow", "params": {"vortex": False}},
    }
    assert scenario_from_dict(data).planner_spec.params == {"vortex": "off"}
    assert data["planner"]["params"] == {"vortex": False}


# ---------------------------------------------------------------------------------------------------------
# Messages: plain text, one line each, located


def test_names_written_as_numbers_are_names_as_written(tmp_path):
    # Both `2024` (an int to YAML) and `1e3` (a float) are names; the float keeps the file's spelling.
    assert load_text(tmp_path, MINIMAL.replace("name: minimal", "name: 2024")).name == "2024"
    assert load_text(tmp_path, MINIMAL.replace("name: minimal", "name: 1e3")).name == "1e3"
    assert load_scenario(write(tmp_path, MINIMAL), ["name=1e3"]).name == "1e3"


def test_a_key_with_newlines_prints_as_one_line(tmp_path):
    [problem] = problems_of(tmp_path, MINIMAL + '"a\\nb\\nc": 1\n')
    text = str(problem)
    assert "\n" not in text
    assert "a\\nb\\nc: unknown field 'a\\nb\\nc'" in text


def test_control_characters_in_a_message_are_escaped():
    assert str(Problem("f\x1b.yaml", "x\ty", "bad\rvalue", 3, 1)) == "f\\x1b.yaml:3:1: x\\ty: bad\\rvalue"


def test_an_explicit_key_overrides_a_merged_one(tmp_path):
    text = (
        MINIMAL
        + "obstacles:\n  - &c {type: circle, center: [8, 2], radius: 1}\n  - {<<: *c, center: [8, 8]}\n"
    )
    scenario = load_text(tmp_path, text)
    assert [o.center for o in scenario.obstacles] == [[8, 2], [8, 8]]
    assert scenario.obstacles[1].radius == 1


def test_the_first_of_several_merged_mappings_wins_and_duplicates_stay_refused(tmp_path):
    text = MINIMAL + (
        "obstacles:\n  - &a {type: circle, center: [8, 2], radius: 1}\n"
        "  - &b {type: circle, center: [8, 8], radius: 0.5}\n  - {<<: [*a, *b]}\n"
    )
    third = load_text(tmp_path, text).obstacles[2]
    assert (third.center, third.radius) == ([8, 2], 1)
    text = MINIMAL + "obstacles:\n  - {type: circle, center: [8, 2], radius: 1, radius: 2}\n"
    [problem] = problems_of(tmp_path, text)
    assert problem.message == "duplicate key 'radius'" and problem.line == 11


def test_a_problem_inside_a_set_value_is_located_at_the_set_not_the_file(tmp_path):
    path = write(tmp_path, MINIMAL)
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path, ['robot.start=[1, "a"]'])
    [problem] = caught.value.problems
    assert problem.field == "robot.start[1]" and problem.line is None
    assert str(problem).endswith('(from --set robot.start=[1, "a"])')


def test_runtime_warnings_of_geometry_checks_do_not_leak(tmp_path, monkeypatch):
    import warnings

    import shapely

    distance = shapely.distance

    def warning_distance(*args, **kwargs):
        warnings.warn("invalid value encountered in distance", RuntimeWarning, stacklevel=1)
        return distance(*args, **kwargs)

    monkeypatch.setattr(shapely, "distance", warning_distance)
    text = MINIMAL + "obstacles:\n  - {type: polygon, points: [[6, 6], [8, 6], [8, 8]]}\n"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scenario = load_text(tmp_path, text)
    assert len(scenario.obstacles) == 1


def test_a_bad_key_does_not_hide_the_problems_of_its_mapping(tmp_path):
    text = MINIMAL.replace("max_speed: 1.0", "max_speed: -1.0\n  [1, 2]: 3")
    found = {p.field: p.message for p in problems_of(tmp_path, text)}
    assert found["robot"] == "mapping keys must be plain scalars"
    assert "greater than 0" in found["robot.max_speed"]


# ---------------------------------------------------------------------------------------------------------
# noise and repeat (docs/scenario-format.md, "Repetitions and noise")


def test_noise_and_repeat_load_with_their_values(tmp_path):
    text = MINIMAL + (
        "noise:\n  start: 0.1\n  heading: 5\n  disc_phase: 0.5\n  disc_speed: 0.1\n"
        "  sensor_sigma: 0.02\n  sensor_dropout: 0.25\n  actuation: 0.05\nrepeat: 7\n"
    )
    scenario = load_text(tmp_path, text)
    noise = scenario.noise
    assert (noise.start, noise.heading, noise.disc_phase, noise.disc_speed) == (0.1, 5.0, 0.5, 0.1)
    assert (noise.sensor_sigma, noise.sensor_dropout, noise.actuation) == (0.02, 0.25, 0.05)
    assert scenario.repeat == 7 and scenario.repetitions == 7
    assert noise.moves_discs and noise.senses and noise.any


def test_without_noise_and_repeat_a_file_is_one_deterministic_run_and_hashes_as_before(tmp_path):
    from apfcli.app.jobs import scenario_hash

    scenario = load_text(tmp_path, MINIMAL)
    assert scenario.noise is None and scenario.repeat is None
    assert scenario.repetitions == 1 and not scenario.noise_model.any
    dump = scenario.model_dump(mode="json")
    assert "noise" not in dump and "repeat" not in dump  # an older file's dump (and hash) is unchanged
    # the hash the release before these sections computed for this very file
    assert scenario_hash(scenario) == "07f20b720d864c38"
    given = load_text(tmp_path, MINIMAL + "noise: {start: 0.1}\nrepeat: 3\n")
    assert given.model_dump(mode="json")["noise"]["start"] == 0.1
    assert given.model_dump(mode="json")["repeat"] == 3
    assert scenario_hash(given) != scenario_hash(scenario)
    assert scenario_from_dict(given.model_dump(mode="json")) == given


def test_empty_noise_and_repeat_read_as_their_defaults(tmp_path):
    scenario = load_text(tmp_path, MINIMAL + "noise:\nrepeat:\n")
    assert scenario.noise is None and scenario.repeat is None


@pytest.mark.parametrize(
    ("line", "field", "message"),
    [
        ("noise: {start: -0.1}", "noise.start", "greater than or equal to 0"),
        ("noise: {heading: -2}", "noise.heading", "greater than or equal to 0"),
        ("noise: {disc_phase: -1}", "noise.disc_phase", "greater than or equal to 0"),
        ("noise: {disc_speed: -0.5}", "noise.disc_speed", "greater than or equal to 0"),
        ("noise: {sensor_sigma: -0.01}", "noise.sensor_sigma", "greater than or equal to 0"),
        ("noise: {actuation: -0.2}", "noise.actuation", "greater than or equal to 0"),
        ("noise: {sensor_dropout: 1.5}", "noise.sensor_dropout", "less than or equal to 1"),
        ("noise: {sensor_dropout: -0.1}", "noise.sensor_dropout", "greater than or equal to 0"),
        ("noise: {start: .nan}", "noise.start", "finite"),
        ("noise: {jitter: 1}", "noise.jitter", "unknown field 'jitter'"),
        ("repeat: 0", "repeat", "greater than or equal to 1"),
        ("repeat: -3", "repeat", "greater than or equal to 1"),
        ("repeat: 2.5", "repeat", "integer"),
    ],
)
def test_bad_noise_and_repeat_are_located(tmp_path, line, field, message):
    path = write(tmp_path, MINIMAL + line + "\n")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    [problem] = caught.value.problems
    assert problem.field == field
    assert problem.line == MINIMAL.count("\n") + 1  # the line the field is written on
    assert message in problem.message, problem.message
    assert str(problem).startswith(f"{path}:{problem.line}:{problem.column}: {field}: ")
