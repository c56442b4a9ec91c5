"""Planner plug-ins through a real entry point: a tiny package, built and installed into a folder of its
own (a temporary environment on the path of a subprocess), registers two planners in the entry-point
group ``apfcli.planners``: one that conforms (it runs through `apf`, alone and in a batch), one whose
name is a built-in's (shadowed: warned about, never used) and one that is not a Planner (refused with a
located error, exit 2)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PLUGIN = '''
import numpy as np
from apfcli.planners.base import Command, Planner, PlannerParams


class StraightParams(PlannerParams):
    speed: float = 1.0


class StraightPlanner(Planner):
    """Drives straight at the active target: a minimal third-party planner."""

    name = "straight"
    summary = "straight at the target (a plug-in)"
    Params = StraightParams

    def field(self, points, t, target_index=0):
        points = np.atleast_2d(points)
        gap = self.targets[target_index] - points
        norm = np.maximum(np.hypot(gap[:, 0], gap[:, 1]), 1e-12)[:, None]
        return gap / norm * self.params.speed

    def command(self, obs):
        return Command(self.field(obs.position[None], obs.t, obs.target_index)[0], "attract")


class NotAPlanner:
    pass
'''

PYPROJECT = """
[build-system]
requires = ["setuptools"]
build-backend = "setuptools.build_meta"

[project]
name = "apf-straight-plugin"
version = "0.0.1"

[project.entry-points."apfcli.planners"]
straight = "apf_straight:StraightPlanner"
classic = "apf_straight:StraightPlanner"
broken = "apf_straight:NotAPlanner"

[tool.setuptools]
py-modules = ["apf_straight"]
"""

SCENARIO = """\
version: 1
name: plugin-run
workspace: {bounds: [0, 0, 10, 6]}
robot: {start: [1, 3], max_speed: 1.0}
targets: [[9, 3]]
planner: {name: straight}
expect:
  all: {reached: true, collision_free: true}
"""


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory) -> Path:
    source = tmp_path_factory.mktemp("plugin-source")
    (source / "apf_straight.py").write_text(PLUGIN)
    (source / "pyproject.toml").write_text(PYPROJECT)
    target = tmp_path_factory.mktemp("plugin-env")
    built = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "--target",
            str(target),
            str(source),
        ],
        capture_output=True,
        text=True,
    )
    if built.returncode != 0:
        pytest.skip(f"could not build the test plug-in with setuptools: {built.stderr.strip()[-300:]}")
    return target


def apf(plugin_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(plugin_path), str(ROOT)]))
    return subprocess.run(
        [sys.executable, "-m", "apfcli", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=300,
    )


def test_a_plugin_planner_is_listed_and_runs_alone_and_in_a_batch(plugin_path, tmp_path) -> None:
    listed = apf(plugin_path, "planners", "--json")
    assert listed.returncode == 0, listed.stderr
    names = [p["name"] for p in json.loads(listed.stdout)]
    assert "straight" in names and names.count("classic") == 1
    scenario = tmp_path / "plugin.yaml"
    scenario.write_text(SCENARIO)
    run = apf(plugin_path, "run", str(scenario), "--out", str(tmp_path / "out"), "--no-plots", "--json")
    assert run.returncode == 0, run.stderr
    metrics = json.loads(run.stdout)
    assert metrics["status"] == "reached" and metrics["planner"] == "straight"
    assert abs(metrics["path_length"] - 7.8) < 0.05  # straight from (1, 3) to within 0.2 of (9, 3)
    # the per-robot adapter gives the plug-in batches on day one: an outcome map of 16 starts
    basin = apf(
        plugin_path,
        "basin",
        str(scenario),
        "--grid",
        "4",
        "--no-plots",
        "--json",
        "--out",
        str(tmp_path / "b"),
    )
    assert basin.returncode == 0, basin.stderr
    summary = json.loads(basin.stdout)["basins"][0]
    assert summary["counts"]["reached"] == summary["run"] > 0


def test_a_plugin_that_takes_a_builtin_name_is_warned_about_and_not_used(plugin_path) -> None:
    listed = apf(plugin_path, "planners", "--json")
    assert "ignored: the name is already taken" in listed.stderr
    classic = next(p for p in json.loads(listed.stdout) if p["name"] == "classic")
    assert "Khatib" in classic["summary"]


def test_a_plugin_that_is_not_a_planner_is_a_located_input_error(plugin_path, tmp_path) -> None:
    scenario = tmp_path / "broken.yaml"
    scenario.write_text(SCENARIO.replace("name: straight", "name: broken"))
    result = apf(plugin_path, "validate", str(scenario))
    assert result.returncode == 2
    assert "broken.yaml" in result.stderr and "planner.name" in result.stderr
    assert "is not a subclass of apfcli.planners.base.Planner" in result.stderr
    assert "Traceback" not in result.stderr
