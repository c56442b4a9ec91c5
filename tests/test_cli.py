"""The `apf` command line: exit codes, located error messages, outputs, overrides, start-up cost.

Most tests go through typer's CliRunner (stdout and stderr are captured separately: results, tables or
`--json`, on stdout; progress, warnings and errors on stderr). A few run `python -m apfcli` in a real
subprocess, where the installed entry point, the bundled showcase and the imports of a fresh interpreter
are what is being tested.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
import time
import traceback
from pathlib import Path

import pytest
from typer.testing import CliRunner

import apfcli
from apfcli.cli import app

runner = CliRunner()

# The folder that holds the `apfcli` package, for subprocesses when the project is not installed.
PACKAGE_ROOT = str(Path(apfcli.__file__).resolve().parent.parent)

# An open field: nothing between start and goal, so every planner reaches it in a few seconds.
OPEN_FIELD = """\
version: 1
name: open-field
workspace:
  bounds: [0, 0, 10, 10]
robot:
  start: [1, 1]
  max_speed: 2.0
targets:
  - [8, 8]
planner: {name: classic}
sim: {max_time: 30}
"""

# The base of the bad-input cases: valid, in block style so that each case can change one line.
BASE = """\
version: 1
name: base
workspace:
  bounds: [0, 0, 10, 10]
robot:
  start: [1, 1]
  max_speed: 1.0
targets:
  - [8, 8]
planner: {name: classic}
"""


def write(tmp_path: Path, text: str, name: str = "scenario.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def invoke(*args: str):
    return runner.invoke(app, [str(a) for a in args])


def line_of(text: str, marker: str) -> int:
    """1-based number of the only line of ``text`` that contains ``marker``."""
    lines = [i for i, line in enumerate(text.splitlines(), start=1) if marker in line]
    assert len(lines) == 1, f"marker {marker!r} must be on exactly one line of the fixture"
    return lines[0]


def replace_line(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def with_obstacles(*lines: str) -> str:
    return BASE + "obstacles:\n" + "".join(f"  - {line}\n" for line in lines)


def error_lines(output: str) -> list[str]:
    return [line for line in output.splitlines() if line.startswith("error ")]


def assert_located(output: str, source: Path, line: int | None, field: str | None, fragment: str) -> None:
    """One line of ``output`` names the file, the line, the field path and what is wrong."""
    where = re.escape(str(source)) + (f":{line}(:\\d+)?:" if line is not None else ":")
    pattern = re.compile(where + (f" {re.escape(field)}:" if field else "") + ".*" + re.escape(fragment))
    assert any(pattern.search(text) for text in error_lines(output)), (
        f"no error line matching {pattern.pattern!r} in:\n{output}"
    )


# ---------------------------------------------------------------------------------------------------------
# Every class of bad input: exit 2 from `apf validate` and `apf run`, located, no traceback, no output folder

BOWTIE = "{type: polygon, points: [[4, 4], [6, 6], [6, 4], [4, 6]]}"

# (id, file text, marker of the offending line or None, field path or None, fragment of the message)
BAD_INPUTS = [
    (
        "yaml-syntax",
        replace_line(BASE, "max_speed: 1.0", "max_speed: 1.0: 2"),
        "max_speed",
        None,
        "invalid YAML",
    ),
    ("not-a-mapping", "- 1\n- 2\n", "- 1", None, "must be a YAML mapping"),
    ("empty-file", "", None, None, "the file is empty"),
    ("comments-only", "# nothing here\n", None, None, "the file is empty"),
    ("unknown-top-level-field", BASE + "nme: x\n", "nme:", "nme", "did you mean 'name'?"),
    (
        "unknown-nested-field",
        replace_line(BASE, "  max_speed: 1.0\n", "  max_speed: 1.0\n  radiu: 0.3\n"),
        "radiu",
        "robot.radiu",
        "did you mean 'radius'?",
    ),
    (
        "missing-max-speed",
        replace_line(BASE, "  max_speed: 1.0\n", ""),
        "start: [1, 1]",  # located at the `robot` mapping, which starts on its first key
        "robot.max_speed",
        "required field is missing",
    ),
    (
        "missing-targets",
        replace_line(BASE, "targets:\n  - [8, 8]\n", ""),
        "version",  # located at the top-level mapping
        "targets",
        "required field is missing",
    ),
    (
        "radius-as-string",
        replace_line(BASE, "  max_speed: 1.0\n", '  max_speed: 1.0\n  radius: "1"\n'),
        "radius",
        "robot.radius",
        "valid number (got '1')",
    ),
    (
        "max-speed-bool",
        replace_line(BASE, "max_speed: 1.0", "max_speed: true"),
        "max_speed",
        "robot.max_speed",
        "valid number (got True)",
    ),
    (
        "max-speed-zero",
        replace_line(BASE, "max_speed: 1.0", "max_speed: 0"),
        "max_speed",
        "robot.max_speed",
        "greater than 0",
    ),
    (
        "negative-obstacle-radius",
        with_obstacles(
            "{type: circle, center: [5, 5], radius: 1}", "{type: circle, center: [3, 7], radius: -1}"
        ),
        "radius: -1",
        "obstacles[1].radius",
        "greater than 0",
    ),
    ("infinite-dt", BASE + "sim: {dt: .inf}\n", "sim:", "sim.dt", "finite number"),
    ("nan-max-time", BASE + "sim: {max_time: .nan}\n", "sim:", "sim.max_time", "finite number"),
    (
        "version-2",
        replace_line(BASE, "version: 1", "version: 2"),
        "version",
        "version",
        "reads scenario format version 1",
    ),
    (
        "name-pattern",
        replace_line(BASE, "name: base", "name: my scenario!"),
        "name: my scenario!",
        "name",
        "must match",
    ),
    ("name-dotdot", replace_line(BASE, "name: base", "name: ../x"), "name: ../x", "name", "'..'"),
    ("name-slash", replace_line(BASE, "name: base", "name: a/b"), "name: a/b", "name", "must match"),
    (
        "bounds-not-ordered",
        replace_line(BASE, "bounds: [0, 0, 10, 10]", "bounds: [10, 0, 0, 10]"),
        "bounds",
        "workspace.bounds",
        "xmin < xmax",
    ),
    (
        "point-wrong-length",
        replace_line(BASE, "start: [1, 1]", "start: [1, 1, 1]"),
        "start",
        "robot.start",
        "at most 2 items",
    ),
    (
        "polygon-two-points",
        with_obstacles("{type: polygon, points: [[4, 4], [6, 6]]}"),
        "polygon",
        "obstacles[0].points",
        "at least 3 items",
    ),
    ("polygon-bowtie", with_obstacles(BOWTIE), "polygon", "obstacles[0].points", "not a simple polygon"),
    (
        "polygon-zero-area",
        with_obstacles("{type: polygon, points: [[4, 4], [5, 5], [6, 6]]}"),
        "polygon",
        "obstacles[0].points",
        "zero area",
    ),
    (
        "unknown-obstacle-type",
        with_obstacles("{type: square, center: [5, 5], size: 1}"),
        "square",
        "obstacles[0].type",
        "unknown obstacle type",
    ),
    (
        "moving-disc-both-motions",
        with_obstacles(
            "{type: moving_disc, radius: 0.3, start: [5, 5], velocity: [1, 0], waypoints: [[0, 5, 5]]}"
        ),
        "moving_disc",
        "obstacles[0].start",
        "not both",
    ),
    (
        "moving-disc-no-motion",
        with_obstacles("{type: moving_disc, radius: 0.3}"),
        "moving_disc",
        "obstacles[0].start",
        "needs a motion",
    ),
    (
        "moving-disc-start-without-velocity",
        with_obstacles("{type: moving_disc, radius: 0.3, start: [5, 5]}"),
        "moving_disc",
        "obstacles[0].velocity",
        "needs a motion",
    ),
    (
        "waypoint-times-not-increasing",
        with_obstacles("{type: moving_disc, radius: 0.3, waypoints: [[0, 5, 5], [2, 6, 6], [2, 7, 7]]}"),
        "moving_disc",
        "obstacles[0].waypoints[2][0]",
        "strictly increasing",
    ),
    (
        "bounce-with-waypoints",
        with_obstacles("{type: moving_disc, radius: 0.3, waypoints: [[0, 5, 5], [2, 6, 6]], bounce: true}"),
        "moving_disc",
        "obstacles[0].bounce",
        "constant-velocity",
    ),
    (
        "start-outside-bounds",
        replace_line(BASE, "start: [1, 1]", "start: [11, 5]"),
        "start",
        "robot.start",
        "not inside the workspace",
    ),
    (
        "start-touching-static-obstacle",
        with_obstacles("{type: circle, center: [1.5, 1], radius: 0.4}"),
        "start",
        "robot.start",
        "touches obstacles[0]",
    ),
    (
        "start-touching-moving-disc",
        with_obstacles("{type: moving_disc, radius: 0.3, start: [1.4, 1], velocity: [0, 0.5]}"),
        "start: [1, 1]",
        "robot.start",
        "touches obstacles[0] (a moving disc at t = 0)",
    ),
    (
        "target-outside-bounds",
        replace_line(BASE, "  - [8, 8]\n", "  - [8, 8]\n  - [12, 5]\n"),
        "[12, 5]",
        "targets[1]",
        "outside the workspace bounds",
    ),
    (
        "target-inside-static-obstacle",
        with_obstacles("{type: circle, center: [8, 7.5], radius: 1}"),
        "- [8, 8]",
        "targets[0]",
        "inside obstacles[0]",
    ),
    (
        "unknown-planner",
        replace_line(BASE, "{name: classic}", "{name: nope}"),
        "planner",
        "planner.name",
        "unknown planner 'nope'",
    ),
    (
        "unknown-planner-param",
        replace_line(BASE, "{name: classic}", "{name: classic, params: {kk: 2}}"),
        "planner",
        "planner.params.kk",
        "unknown field 'kk'",
    ),
    (
        "planner-param-out-of-range",
        replace_line(BASE, "{name: classic}", "{name: classic, params: {k: -1}}"),
        "planner",
        "planner.params.k",
        "greater than 0",
    ),
    (
        "unknown-expect-key",
        BASE + "expect:\n  nope: {reached: true}\n",
        "nope",
        "expect.nope",
        "'all', a planner name or a compare label",
    ),
    (
        "unknown-expect-condition",
        BASE + "expect:\n  all: {reachd: true}\n",
        "reachd",
        "expect.all.reachd",
        "did you mean 'reached'?",
    ),
    (
        "bad-expect-status",
        BASE + "expect:\n  all: {status: flying}\n",
        "flying",
        "expect.all.status",
        "'reached'",
    ),
    (
        "duplicate-key",
        replace_line(BASE, "  max_speed: 1.0\n", "  max_speed: 1.0\n  max_speed: 2.0\n"),
        "max_speed: 2.0",
        "robot.max_speed",
        "duplicate key 'max_speed'",
    ),
]


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize(
    ("text", "marker", "field", "fragment"), [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS]
)
def test_bad_input_exits_2_with_a_located_message(tmp_path, command, text, marker, field, fragment):
    path = write(tmp_path, text)
    out = tmp_path / "out"
    args = ["validate", path] if command == "validate" else ["run", path, "--out", out]
    result = invoke(*args)

    assert result.exit_code == 2, result.output
    line = line_of(text, marker) if marker else None
    assert_located(result.stderr, path, line, field, fragment)
    assert "Traceback" not in result.output
    assert not out.exists()


def test_every_problem_of_a_file_is_listed_on_its_own_line(tmp_path):
    text = textwrap.dedent(
        """\
        version: 1
        name: many
        workspace:
          bounds: [0, 0, 10, 10]
        robot:
          start: [1, 1]
          radius: "1"
          max_speed: 1.0
        targets:
          - [8, 8]
        obstacles:
          - {type: circle, center: [5, 5], radius: -1}
        sim: {dt: .inf}
        colour: red
        """
    )
    path = write(tmp_path, text)
    for args in (["validate", path], ["run", path, "--out", tmp_path / "out"]):
        result = invoke(*args)
        assert result.exit_code == 2
        assert len(error_lines(result.stderr)) == 4, result.stderr
        assert_located(result.stderr, path, line_of(text, 'radius: "1"'), "robot.radius", "valid number")
        assert_located(
            result.stderr, path, line_of(text, "radius: -1"), "obstacles[0].radius", "greater than 0"
        )
        assert_located(result.stderr, path, line_of(text, "dt:"), "sim.dt", "finite number")
        assert_located(result.stderr, path, line_of(text, "colour"), "colour", "unknown field 'colour'")
    assert not (tmp_path / "out").exists()


def test_every_semantic_problem_is_listed(tmp_path):
    text = (
        with_obstacles(
            BOWTIE,
            "{type: circle, center: [1.5, 1], radius: 0.4}",
            "{type: moving_disc, radius: 0.3}",
        )
        + "expect:\n  nope: {reached: true}\n"
    )
    path = write(tmp_path, text)
    result = invoke("validate", path)
    assert result.exit_code == 2
    fields = [re.search(r":\d+:\d+: (\S+):", line).group(1) for line in error_lines(result.stderr)]
    assert sorted(fields) == sorted(
        ["obstacles[0].points", "robot.start", "obstacles[2].start", "expect.nope"]
    )


def test_missing_file_exits_2(tmp_path):
    missing = tmp_path / "nope.yaml"
    for args in (["validate", missing], ["run", missing, "--out", tmp_path / "out"]):
        result = invoke(*args)
        assert result.exit_code == 2
        assert f"{missing}: no such file" in result.stderr
    assert not (tmp_path / "out").exists()


def test_long_error_lines_are_not_wrapped(tmp_path):
    """One problem, one line, whatever the terminal width: CI logs are grepped for file:line."""
    deep = tmp_path / ("a-rather-long-folder-name-" * 4)
    deep.mkdir()
    path = write(deep, replace_line(BASE, "max_speed: 1.0", "max_speed: -1.0"))
    result = invoke("validate", path)
    [line] = error_lines(result.stderr)
    assert line.endswith("robot.max_speed: Input should be greater than 0 (got -1.0)")
    assert len(line) > 120


# ---------------------------------------------------------------------------------------------------------
# Security: scenarios are plain data


@pytest.mark.parametrize(
    "tagged",
    [
        "!!python/object/apply:os.system ['touch {marker}']",
        "!!python/object/apply:subprocess.check_call [['touch', '{marker}']]",
        "!!python/name:os.system",
        "!!python/object/new:os.system ['touch {marker}']",
    ],
)
def test_python_tags_are_refused_and_not_executed(tmp_path, tagged):
    marker = tmp_path / "pwned"
    text = replace_line(BASE, "name: base", "name: " + tagged.format(marker=marker))
    path = write(tmp_path, text)
    for args in (["validate", path], ["run", path, "--out", tmp_path / "out"]):
        result = invoke(*args)
        assert result.exit_code == 2
        assert_located(result.stderr, path, 2, "name", "is not allowed")
    assert not marker.exists()
    assert not (tmp_path / "out").exists()


def test_python_tag_in_a_set_value_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    result = invoke(
        "run",
        write(tmp_path, BASE),
        "--out",
        tmp_path / "out",
        "--set",
        f"name=!!python/object/apply:os.system ['touch {marker}']",
    )
    assert result.exit_code == 2
    assert "--set name=" in result.stderr
    assert not marker.exists()


def billion_laughs(levels: int = 9, width: int = 9) -> str:
    lines = ['a0: &a0 ["lol"' + ', "lol"' * (width - 1) + "]"]
    for level in range(1, levels):
        lines.append(f"a{level}: &a{level} [" + ", ".join([f"*a{level - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


def test_alias_bomb_is_refused_quickly(tmp_path):
    path = write(tmp_path, billion_laughs())
    started = time.perf_counter()
    result = invoke("validate", path)
    elapsed = time.perf_counter() - started
    assert result.exit_code == 2
    assert "alias bomb" in result.stderr
    assert elapsed < 2.0


def test_modest_aliases_are_plain_data(tmp_path):
    """Anchors and aliases themselves are fine: the guard is on the expanded size, not on their use."""
    text = (
        replace_line(BASE, "start: [1, 1]", "start: &corner [1, 1]")
        + "obstacles:\n  - {type: circle, center: [5, 5], radius: 1}\n"
    )
    text += "compare: [&c classic, *c]\n"
    result = invoke("validate", write(tmp_path, text))
    assert result.exit_code == 0, result.output


def test_recursive_anchor_is_refused(tmp_path):
    text = BASE + "extra: &loop [1, *loop]\n"
    path = write(tmp_path, text)
    result = invoke("validate", path)
    assert result.exit_code == 2
    assert_located(result.stderr, path, line_of(text, "&loop"), None, "recursive YAML anchor")
    assert "Traceback" not in result.output


@pytest.mark.parametrize("opening", ["[", "{a: "], ids=["sequences", "mappings"])
def test_very_deep_nesting_is_refused_without_traceback(tmp_path, opening):
    closing = "]" if opening == "[" else "}"
    depth = 2_000  # far beyond Python's recursion limit, which a recursive walker would hit
    path = write(tmp_path, BASE + "extra: " + opening * depth + "1" + closing * depth + "\n")
    for args in (["validate", path], ["run", path, "--out", tmp_path / "out"]):
        result = invoke(*args)
        assert result.exit_code == 2
        assert "nesting is too deep" in result.stderr
        assert "Traceback" not in result.output
        assert result.exception is None or isinstance(result.exception, SystemExit)
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------------------------------------
# --set and --planner


def run_json(*args: str) -> dict:
    result = invoke("run", *args, "--json", "--no-plots")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_set_planner_param_takes_effect(tmp_path):
    path = write(tmp_path, OPEN_FIELD)
    default = run_json(path, "--out", tmp_path / "a")
    changed = run_json(path, "--out", tmp_path / "b", "--set", "planner.params.k=2")
    assert default["planner_params"]["k"] == 1.0
    assert changed["planner_params"]["k"] == 2


def test_set_robot_and_obstacle_fields_take_effect(tmp_path):
    # A circle on the straight line from start to goal, so that its radius changes the shortest path.
    text = OPEN_FIELD + "obstacles:\n  - {type: circle, center: [4.5, 4.5], radius: 1}\n"
    path = write(tmp_path, text)
    fast = run_json(path, "--out", tmp_path / "a")
    slow = run_json(
        path, "--out", tmp_path / "b", "--set", "robot.max_speed=0.5", "--set", "obstacles[0].radius=0.5"
    )
    # The simulator holds the robot to max_speed: the mean speed of the slow run cannot exceed 0.5 m/s,
    # while the default 2 m/s run is faster than that.
    assert slow["path_length"] / slow["time"] <= 0.5 + 1e-9
    assert fast["path_length"] / fast["time"] > 0.5
    # A smaller obstacle is a shorter detour.
    assert slow["shortest_path_length"] < fast["shortest_path_length"] - 0.1


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ("robot..max_speed=1", "is not a field path"),
        ("robot.max_speed", "expected path=value"),
        ("robot.max_speed=-1", "greater than 0"),
        ("robot.max_speed=fast", "valid number"),
        ("obstacles[3].radius=1", "does not exist"),
        ("planner.params.kk=1", "unknown field 'kk'"),
        ("robot.max_speed=[1", "cannot parse value"),
    ],
)
def test_invalid_set_exits_2_naming_the_override(tmp_path, override, fragment):
    path = write(tmp_path, BASE)
    result = invoke("run", path, "--out", tmp_path / "out", "--set", override)
    assert result.exit_code == 2
    [line] = error_lines(result.stderr)
    assert f"--set {override}" in line and fragment in line
    assert not (tmp_path / "out").exists()


def test_unknown_planner_option_exits_2(tmp_path):
    result = invoke("run", write(tmp_path, BASE), "--out", tmp_path / "out", "--planner", "nope")
    assert result.exit_code == 2
    [line] = error_lines(result.stderr)
    assert "--planner: unknown planner 'nope'; known: " in line and "classic" in line
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------------------------------------
# Commands


def test_help_lists_the_commands():
    result = invoke("--help")
    assert result.exit_code == 0
    for command in ("run", "validate", "planners", "schema"):
        assert re.search(rf"\b{command}\b", result.output)


def test_version():
    result = invoke("--version")
    assert result.exit_code == 0
    assert result.stdout.strip() == f"apf {apfcli.__version__}"


def test_planners_lists_classic_with_parameters_and_defaults():
    result = invoke("planners")
    assert result.exit_code == 0
    assert "classic" in result.stdout and result.stderr == ""  # a result: on stdout
    for name, default in (("k", "1.0"), ("eta", "1.0"), ("rho0", "2.0"), ("safety_margin", "0.1")):
        # A table row: the parameter's name, then its default in the next column.
        assert re.search(rf"^\W+{name}\s+\W+\s*{re.escape(default)}\s", result.stdout, re.MULTILINE), name


def test_planners_json():
    result = invoke("planners", "--json")
    assert result.exit_code == 0
    planners = {p["name"]: p for p in json.loads(result.stdout)}
    assert "classic" in planners
    params = {p["name"]: p for p in planners["classic"]["params"]}
    assert params["k"]["default"] == 1.0
    assert params["k"]["description"]


def test_schema_is_draft07_json():
    result = invoke("schema")
    assert result.exit_code == 0
    schema = json.loads(result.stdout)
    assert schema["$schema"] == "http://json-schema.org/draft-07/schema#"
    assert "$defs" not in result.stdout  # Draft-07 readers know `definitions` only
    assert all(ref.startswith("#/definitions/") for ref in re.findall(r'"\$ref": "([^"]+)"', result.stdout))


def test_schema_prints_the_library_schema():
    """What `apf schema` prints is `json_schema()`, which test_scenario.py checks against the format's example."""
    from apfcli.scenario import json_schema

    assert json.loads(invoke("schema").stdout) == json_schema()


def test_schema_validates_scenarios():
    jsonschema = pytest.importorskip("jsonschema")
    import yaml

    validator = jsonschema.Draft7Validator(json.loads(invoke("schema").stdout))
    data = yaml.safe_load(OPEN_FIELD + "obstacles:\n  - {type: rectangle, center: [5, 5], size: [1, 2]}\n")
    assert list(validator.iter_errors(data)) == []
    data["obstacles"][0]["type"] = "square"
    assert list(validator.iter_errors(data))


def test_schema_out_is_a_folder_and_the_old_file_form_still_works(tmp_path):
    result = invoke("schema", "--out", tmp_path)
    assert result.exit_code == 0 and result.stderr == ""
    written = tmp_path / "scenario.schema.json"
    assert written.read_text(encoding="utf-8") == invoke("schema").stdout
    old_form = tmp_path / "named.json"
    result = invoke("schema", "-o", old_form)
    assert result.exit_code == 0
    assert "--out FILE" in result.stderr and "deprecated" in result.stderr
    assert old_form.read_text(encoding="utf-8") == written.read_text(encoding="utf-8")


def test_validate_ok_and_mixed(tmp_path):
    good = write(tmp_path, BASE, "good.yaml")
    bad = write(tmp_path, BASE + "nme: x\n", "bad.yaml")

    result = invoke("validate", good)
    assert result.exit_code == 0
    assert result.stdout == f"ok {good}\n" and result.stderr == ""

    result = invoke("validate", good, bad)
    assert result.exit_code == 2
    assert result.stdout == f"ok {good}\n"  # results on stdout, problems on stderr
    assert "1 of 2 file(s) invalid" in result.stderr
    assert len(error_lines(result.stderr)) == 1

    result = invoke("validate", good, bad, "--json")
    assert result.exit_code == 2
    files = json.loads(result.stdout)["files"]
    assert [(f["file"], f["valid"]) for f in files] == [(str(good), True), (str(bad), False)]
    assert len(files[1]["problems"]) == 1 and "nme" in files[1]["problems"][0]
    assert files[0]["problems"] == []


def test_validate_takes_folders_and_standard_input(tmp_path):
    folder = tmp_path / "suite"
    (folder / "sub").mkdir(parents=True)
    write(folder, BASE, "a.yaml")
    write(folder / "sub", BASE + "nme: x\n", "b.yml")
    write(folder, "not a scenario", "notes.txt")
    result = invoke("validate", folder)
    assert result.exit_code == 2
    assert result.stdout == f"ok {folder / 'a.yaml'}\n"
    assert "b.yml" in result.stderr and "1 of 2 file(s) invalid" in result.stderr

    result = runner.invoke(app, ["validate", "-"], input=BASE)
    assert result.exit_code == 0 and result.stdout == "ok -\n"
    result = runner.invoke(app, ["validate", "-", "--json"], input=BASE + "nme: x\n")
    assert result.exit_code == 2
    [entry] = json.loads(result.stdout)["files"]
    assert entry["file"] == "-" and not entry["valid"] and entry["problems"][0].startswith("<stdin>:")
    result = runner.invoke(app, ["validate", "-"], input=b"\xff\xfe")
    assert result.exit_code == 2 and "<stdin>: not UTF-8" in result.stderr
    assert invoke("validate", tmp_path / "missing.yaml").exit_code == 2


def test_run_json_writes_every_output(tmp_path):
    out = tmp_path / "out"
    result = invoke("run", write(tmp_path, OPEN_FIELD), "--json", "--out", out)
    assert result.exit_code == 0, result.output
    metrics = json.loads(result.stdout)  # stdout is the JSON alone
    assert metrics["status"] == "reached" and metrics["reached"] is True
    assert metrics["collision_free"] is True
    assert metrics["expectations_failed"] == []
    folder = out / "open-field" / "classic"
    assert Path(metrics["output_folder"]) == folder
    assert sorted(p.name for p in folder.iterdir()) == [
        "metrics.json",
        "path.png",
        "path.svg",
        "timeseries.png",
        "timeseries.svg",
        "timing.json",
        "trajectory.csv",
    ]
    assert json.loads((folder / "metrics.json").read_text())["status"] == "reached"
    header = (folder / "trajectory.csv").read_text().splitlines()[0]
    assert header == "t,x,y,heading_deg,speed,target,mode,clearance,cmd_vx,cmd_vy,vx,vy"


def test_run_without_json_prints_a_summary(tmp_path):
    result = invoke("run", write(tmp_path, OPEN_FIELD), "--out", tmp_path / "out", "--no-plots")
    assert result.exit_code == 0
    assert result.stderr == ""  # the summary is the result: stdout; no progress bar off a terminal
    assert "reached" in result.stdout and "outputs in" in result.stdout


def test_old_option_spellings_work_with_a_deprecation_warning(tmp_path):
    path = write(tmp_path, OPEN_FIELD)
    result = invoke("run", path, "--out", tmp_path / "out", "--no-plot", "--json")
    assert result.exit_code == 0
    assert "--no-plot is deprecated" in result.stderr and "--no-plots" in result.stderr
    assert not (tmp_path / "out" / "open-field" / "classic" / "path.png").exists()
    assert json.loads(result.stdout)["status"] == "reached"  # stdout stays pure JSON


def test_help_shows_choices_flags_and_completion():
    env = {"COLUMNS": "200"}
    top = runner.invoke(app, ["--help"], env=env).stdout
    assert "--install-completion" in top
    batch = runner.invoke(app, ["batch", "--help"], env=env).stdout
    assert "loky" in batch and "dask" in batch and "[dask]" in batch
    assert "--plots" in batch and "--no-plots" in batch and "--no-plot " not in batch  # the alias is hidden
    generate = runner.invoke(app, ["generate", "--help"], env=env).stdout
    assert "forest|polygons|traffic|maze" in generate
    run = runner.invoke(app, ["run", "--help"], env=env).stdout
    json_line = next(line for line in run.splitlines() if "--json" in line)
    assert "<bool>" not in json_line and "BOOLEAN" not in json_line  # a flag, not an option with a value
    for command in ("run", "compare", "batch"):
        text = runner.invoke(app, [command, "--help"], env=env).stdout
        for option in (
            "--set",
            "--plots",
            "--straighten",
            "--no-straighten",
            "--require",
            "--out",
            "--debug",
        ):
            assert option in text, (command, option)
    for option in ("--junit", "--db", "--resume", "--backend", "--scheduler", "--animate"):
        assert option in runner.invoke(app, ["compare", "--help"], env=env).stdout, option
        assert option in batch, option


def test_generate_kinds_are_the_library_kinds():
    from apfcli.cli import Kind
    from apfcli.generate import KINDS

    assert tuple(k.value for k in Kind) == KINDS
    result = invoke("generate", "lava")
    assert result.exit_code == 2 and "forest" in result.stderr


def test_run_no_plot_skips_the_figures(tmp_path):
    out = tmp_path / "out"
    result = invoke("run", write(tmp_path, OPEN_FIELD), "--out", out, "--no-plots")
    assert result.exit_code == 0
    assert sorted(p.name for p in (out / "open-field" / "classic").iterdir()) == [
        "metrics.json",
        "timing.json",
        "trajectory.csv",
    ]


def test_unmet_expectation_exits_1_with_the_measured_value(tmp_path):
    path = write(tmp_path, OPEN_FIELD + "expect:\n  all: {reached: true, max_time: 1}\n")

    result = invoke("run", path, "--out", tmp_path / "a", "--no-plots")
    assert result.exit_code == 1
    match = re.search(r"expectation failed max_time: expected <= 1\.0, measured (\d+\.\d+)", result.stdout)
    assert match, result.stdout
    assert float(match.group(1)) > 1
    assert "reached" not in " ".join(
        line for line in result.stdout.splitlines() if "expectation failed" in line
    )

    result = invoke("run", path, "--out", tmp_path / "b", "--no-plots", "--json")
    assert result.exit_code == 1
    metrics = json.loads(result.stdout)
    assert metrics["expectations_failed"] == [
        f"max_time: expected <= 1.0, measured {round(metrics['time'], 4)!r}"
    ]


def test_met_expectation_exits_0(tmp_path):
    path = write(tmp_path, OPEN_FIELD + "expect:\n  all: {reached: true}\n  classic: {max_time: 29}\n")
    assert invoke("run", path, "--out", tmp_path / "out", "--no-plots").exit_code == 0


def boom(*args, **kwargs):
    raise RuntimeError("simulated failure inside the simulator")


def test_internal_error_exits_3_without_traceback(tmp_path, monkeypatch):
    monkeypatch.setattr("apfcli.sim.simulate", boom)
    out = tmp_path / "out"
    result = invoke("run", write(tmp_path, OPEN_FIELD), "--out", out)
    assert result.exit_code == 3
    assert "internal error RuntimeError: simulated failure inside the simulator" in result.stderr
    assert "--debug" in result.stderr
    assert "Traceback" not in result.output
    assert not out.exists()


def test_debug_lets_the_traceback_through(tmp_path, monkeypatch):
    monkeypatch.setattr("apfcli.sim.simulate", boom)
    result = invoke("--debug", "run", write(tmp_path, OPEN_FIELD), "--out", tmp_path / "out")
    assert result.exit_code != 3
    assert isinstance(result.exception, RuntimeError)
    formatted = "".join(traceback.format_exception(*result.exc_info))
    assert "Traceback" in formatted and "in boom" in formatted


def test_debug_works_after_the_subcommand_too(tmp_path, monkeypatch):
    monkeypatch.setattr("apfcli.sim.simulate", boom)
    result = invoke("run", write(tmp_path, OPEN_FIELD), "--out", tmp_path / "out", "--debug")
    assert isinstance(result.exception, RuntimeError)
    assert "in boom" in "".join(traceback.format_exception(*result.exc_info))


def test_expectation_messages_speak_yaml(tmp_path):
    path = write(tmp_path, OPEN_FIELD + "expect:\n  all: {reached: false, collision_free: true}\n")
    result = invoke("run", path, "--out", tmp_path / "out", "--no-plots", "--json")
    assert result.exit_code == 1
    assert json.loads(result.stdout)["expectations_failed"] == ["reached: expected false, measured true"]


def test_debug_does_not_stick_to_later_invocations(tmp_path, monkeypatch):
    monkeypatch.setattr("apfcli.sim.simulate", boom)
    path = write(tmp_path, OPEN_FIELD)
    invoke("--debug", "run", path, "--out", tmp_path / "out")
    assert invoke("run", path, "--out", tmp_path / "out").exit_code == 3


# ---------------------------------------------------------------------------------------------------------
# Real subprocesses


def subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [PACKAGE_ROOT, env.get("PYTHONPATH")]))
    return env


def run_apf(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "apfcli", *map(str, args)],
        cwd=cwd,
        env=subprocess_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_subprocess_run_prints_json(tmp_path):
    out = tmp_path / "out"
    completed = run_apf("run", write(tmp_path, OPEN_FIELD), "--out", out, "--json", cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    assert json.loads(completed.stdout)["status"] == "reached"
    assert (out / "open-field" / "classic" / "path.svg").exists()


def test_subprocess_run_without_argument_runs_the_bundled_showcase(tmp_path):
    out = tmp_path / "out"
    completed = run_apf("run", "--out", out, "--json", cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    metrics = json.loads(completed.stdout)
    assert metrics["scenario"] == "showcase"
    assert metrics["expectations_failed"] == []
    assert (out / "showcase" / metrics["planner"] / "trajectory.csv").exists()


def test_start_up_imports_neither_matplotlib_nor_scipy(tmp_path):
    """`apf --help`, `apf validate` and `apf planners` answer without the heavy plotting/science imports."""
    scenario = write(tmp_path, BASE)
    script = textwrap.dedent(
        f"""
        import sys
        from typer.testing import CliRunner
        import apfcli.cli

        runner = CliRunner()
        for args in (["--help"], ["validate", {str(scenario)!r}], ["planners"], ["planners", "--json"]):
            result = runner.invoke(apfcli.cli.app, args)
            assert result.exit_code == 0, (args, result.output)
        heavy = sorted(m for m in sys.modules if m.split(".")[0] in ("matplotlib", "scipy"))
        print(",".join(heavy) or "none")
        """
    )
    completed = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        env=subprocess_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.strip() == "none"
