"""Repetitions through the commands (docs/cli.md, docs/scenario-format.md "Repetitions and noise"):
--repeat and --seed, the folder layout, the seeds written with the results, byte-identical reruns, the
aggregates on disk (CSV, JSON, SQLite, --json) and the sonar noise.
"""

from __future__ import annotations

import csv
import json
import math
import sqlite3
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from apfcli.cli import app
from apfcli.planners.follow_wall import FollowWallPlanner

runner = CliRunner()

# A cylinder just off the line from start to goal: classic slides round it in about 8 s, so a repetition
# costs about 170 steps; the noise moves the start, the heading and every command.
NOISY = """\
version: 1
name: noisy
workspace:
  bounds: [0, 0, 14, 8]
robot:
  start: [1, 4]
  max_speed: 1.5
targets:
  - [11, 4]
obstacles:
  - {type: circle, center: [6, 3.4], radius: 1.0}
planner: classic
sim: {max_time: 30}
noise: {start: 0.3, heading: 10, actuation: 0.05}
"""

# The same scene without noise: today's deterministic run.
PLAIN = NOISY.replace("noise: {start: 0.3, heading: 10, actuation: 0.05}\n", "").replace("noisy", "plain")


def write(tmp_path: Path, text: str, name: str = "scenario.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def files_of(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` by relative path, wall-clock costs left out (they are never equal)."""
    wall_clock = {"timing.json", "timing.csv", "compare_timing.csv"}
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name not in wall_clock
    }


def csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as f:
        return list(csv.DictReader(f))


def metrics(folder: Path) -> dict:
    return json.loads((folder / "metrics.json").read_text())


# ---------------------------------------------------------------------------------------------------------
# Seeds


def test_repetition_i_is_the_spawn_key_i_of_the_seed_whatever_the_count() -> None:
    from apfcli.app.repetitions import generator

    for count in (3, 10):
        children = np.random.SeedSequence(7).spawn(count)
        assert children[2].entropy == 7 and children[2].spawn_key == (2,)
        expected = np.random.default_rng(children[2]).normal(size=5)
        assert np.array_equal(generator(7, 2).normal(size=5), expected)


def test_the_same_seed_gives_byte_identical_folders_and_another_seed_other_starts(tmp_path) -> None:
    scenario = write(tmp_path, NOISY)
    outs = {}
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        result = invoke("run", scenario, "--repeat", 3, "--seed", seed, "-o", tmp_path / name)
        assert result.exit_code == 0, result.output
        outs[name] = files_of(tmp_path / name)
    assert outs["a"] == outs["b"]
    assert len([name for name in outs["a"] if name.endswith("metrics.json")]) == 3
    for i in range(3):
        folder = f"noisy/classic/rep-{i:03d}"
        one, other = (metrics(tmp_path / name / folder) for name in ("a", "c"))
        assert (one["seed"], one["repetition"], other["seed"]) == (1, i, 2)
        assert one["start"] != other["start"]
        # the drawn start is where the trajectory begins, within a few sigma (0.3 m) of the file's [1, 4]
        first = csv_rows(tmp_path / "a" / folder / "trajectory.csv")[0]
        assert [float(first["x"]), float(first["y"])] == pytest.approx(one["start"], abs=1e-6)
        assert math.dist(one["start"], [1, 4]) < 5 * 0.3
    # the three repetitions of one seed differ from each other too
    starts = {tuple(metrics(tmp_path / "a" / f"noisy/classic/rep-{i:03d}")["start"]) for i in range(3)}
    assert len(starts) == 3


def test_a_run_without_noise_keeps_todays_layout_and_a_noisy_single_run_records_its_seed(tmp_path) -> None:
    plain = invoke("run", write(tmp_path, PLAIN, "plain.yaml"), "--no-plots", "-o", tmp_path / "out")
    assert plain.exit_code == 0, plain.output
    folder = tmp_path / "out" / "plain" / "classic"
    assert not list(folder.glob("rep-*")) and "seed" not in metrics(folder)
    noisy = invoke("run", write(tmp_path, NOISY), "--no-plots", "--seed", 4, "-o", tmp_path / "out")
    assert noisy.exit_code == 0, noisy.output
    folder = tmp_path / "out" / "noisy" / "classic"
    assert not list(folder.glob("rep-*"))
    assert (metrics(folder)["seed"], metrics(folder)["repetition"]) == (4, 0)


def test_the_command_line_overrides_the_files_repeat(tmp_path) -> None:
    scenario = write(tmp_path, NOISY + "repeat: 2\n")
    assert invoke("run", scenario, "--no-plots", "-o", tmp_path / "file").exit_code == 0
    assert len(list((tmp_path / "file" / "noisy" / "classic").glob("rep-*"))) == 2
    assert invoke("run", scenario, "--no-plots", "--repeat", 3, "-o", tmp_path / "cli").exit_code == 0
    assert len(list((tmp_path / "cli" / "noisy" / "classic").glob("rep-*"))) == 3
    # repetition i is the same run whatever the count: the first two folders are the same bytes
    for i in range(2):
        name = f"noisy/classic/rep-{i:03d}/metrics.json"
        assert (tmp_path / "file" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes()


@pytest.mark.parametrize(
    ("args", "fragment"),
    [(("--repeat", "0"), "--repeat"), (("--seed", "-1"), "--seed")],
)
def test_bad_repeat_and_seed_options_are_usage_errors(tmp_path, args, fragment) -> None:
    for command in ("run", "compare", "batch"):
        result = invoke(command, write(tmp_path, NOISY), *args, "-o", tmp_path / "out")
        assert result.exit_code == 2, result.output
        assert fragment in result.output
    assert not (tmp_path / "out").exists()


def test_a_bad_repeat_in_the_file_is_a_located_exit_2(tmp_path) -> None:
    path = write(tmp_path, NOISY + "repeat: 0\n")
    result = invoke("run", path, "-o", tmp_path / "out")
    assert result.exit_code == 2
    line = NOISY.count("\n") + 1
    assert f"{path}:{line}:9: repeat: Input should be greater than or equal to 1" in result.output
    assert "Traceback" not in result.output and not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------------------------------------
# Rows, aggregates, database


def test_n_repetitions_give_n_rows_an_aggregate_of_n_and_database_rows(tmp_path) -> None:
    from apfcli.statistics import AGGREGATE_COLUMNS, aggregate

    scenario = write(tmp_path, NOISY)
    db = tmp_path / "runs.sqlite"
    result = invoke(
        "batch", scenario, "--repeat", 4, "--seed", 9, "-o", tmp_path / "out", "-j", 1, "--db", db, "--json"
    )
    assert result.exit_code == 0, result.output
    printed = json.loads(result.stdout)
    rows = csv_rows(tmp_path / "out" / "batch" / "summary.csv")
    assert [(r["repetition"], r["seed"]) for r in rows] == [(str(i), "9") for i in range(4)]
    assert [r["repetition"] for r in printed["runs"]] == [0, 1, 2, 3]
    written = json.loads((tmp_path / "out" / "batch" / "aggregate.json").read_text())["aggregates"]
    [one] = written
    assert one["n"] == 4 and (one["scenario"], one["planner"]) == ("noisy", "classic")
    assert printed["aggregates"] == written
    # the aggregate is apfcli.statistics over the same rows, to the last bit
    summary = json.loads((tmp_path / "out" / "batch" / "summary.json").read_text())["runs"]
    assert written == [a.flat() for a in aggregate(summary)]
    [csv_row] = csv_rows(tmp_path / "out" / "batch" / "aggregate.csv")
    assert tuple(csv_row) == AGGREGATE_COLUMNS and csv_row["n"] == "4"
    with sqlite3.connect(db) as connection:
        runs = connection.execute("SELECT seed, repetition FROM runs ORDER BY run_index").fetchall()
        [stored] = connection.execute("SELECT n, success_low, time_ci_high FROM aggregates").fetchall()
    assert runs == [(9, i) for i in range(4)]
    assert stored == (4, one["success_low"], one["time_ci_high"])


def test_resume_keeps_repetitions_of_the_same_seed_and_reruns_another(tmp_path) -> None:
    scenario = write(tmp_path, NOISY)
    out = tmp_path / "out"
    assert invoke("batch", scenario, "--repeat", 2, "-o", out, "-j", 1).exit_code == 0
    before = metrics(out / "noisy" / "classic" / "rep-001")
    resumed = invoke("batch", scenario, "--repeat", 2, "-o", out, "-j", 1, "--resume")
    assert resumed.exit_code == 0 and "2 run(s) already done" in resumed.stderr
    again = invoke("batch", scenario, "--repeat", 2, "--seed", 5, "-o", out, "-j", 1, "--resume")
    assert again.exit_code == 0
    after = metrics(out / "noisy" / "classic" / "rep-001")
    assert (before["seed"], after["seed"]) == (0, 5) and before["start"] != after["start"]


def test_compare_repeat_50_writes_an_aggregate_with_intervals_and_box_plots(tmp_path) -> None:
    from apfcli.statistics import Z_95

    scenario = write(tmp_path, NOISY)
    started = time.perf_counter()
    result = invoke(
        "compare", scenario, "--planners", "classic", "--repeat", 50, "--seed", 1, "--no-plots",
        "-o", tmp_path / "out", "-j", 1,
    )  # fmt: skip
    elapsed = time.perf_counter() - started
    assert result.exit_code == 0, result.output
    print(f"apf compare --repeat 50 (classic, lockstep, no plots): {elapsed:.1f} s")
    folder = tmp_path / "out" / "noisy"
    assert len(csv_rows(folder / "compare.csv")) == 50
    [row] = json.loads((folder / "aggregate.json").read_text())["aggregates"]
    assert row["n"] == 50 and row["success_rate"] == 1.0  # the cylinder is always passed
    # Wilson at 50 of 50: the lower bound is n / (n + z^2), the upper 1
    assert row["success_low"] == pytest.approx(50 / (50 + Z_95**2), rel=1e-12)
    assert row["success_high"] == 1.0
    for name in ("path_length_ratio", "time", "min_clearance"):
        assert row[f"{name}_n"] == 50
        assert row[f"{name}_ci_low"] <= row[f"{name}_median"] <= row[f"{name}_ci_high"]
        assert row[f"{name}_ci_low"] < row[f"{name}_ci_high"]  # the noise spreads the runs
    assert 1.0 < row["path_length_ratio_median"] < 1.2
    assert "aggregate (95 % intervals" in result.stdout


def test_compare_of_several_scenarios_names_its_per_run_rows_runs_csv(tmp_path) -> None:
    from apfcli.app.jobs import IdenticalRepetitionsWarning

    first, second = write(tmp_path, NOISY), write(tmp_path, PLAIN, "plain.yaml")
    with pytest.warns(IdenticalRepetitionsWarning, match="plain has no noise"):
        result = invoke(
            "compare", first, second, "--planners", "classic", "--repeat", 2, "-o", tmp_path / "out", "-j", 1
        )
    assert result.exit_code == 0, result.output
    folder = tmp_path / "out" / "compare"
    assert len(csv_rows(folder / "runs.csv")) == 4
    assert [(r["scenario"], r["n"]) for r in csv_rows(folder / "aggregate.csv")] == [
        ("noisy", "2"),
        ("plain", "2"),
    ]
    assert (folder / "aggregate.png").is_file() and (tmp_path / "out" / "noisy" / "aggregate.png").is_file()
    # without noise both repetitions of `plain` are the deterministic run
    plain = csv_rows(tmp_path / "out" / "plain" / "compare.csv")
    assert plain[0]["path_length"] == plain[1]["path_length"]
    # apf report and apf export find every repetition in its own folder
    from apfcli.html_report import read_results

    results = read_results([tmp_path / "out"])
    folders = sorted(str(run.folder.relative_to(tmp_path / "out")) for run in results.runs)
    assert folders == [f"{name}/classic/rep-00{i}" for name in ("noisy", "plain") for i in range(2)]


# ---------------------------------------------------------------------------------------------------------
# Lockstep


def test_repetitions_in_lockstep_give_what_each_gives_alone() -> None:
    import yaml

    from apfcli.app.jobs import execute_repetitions, jobs_for, lockstep_groups
    from apfcli.scenario import scenario_from_dict

    data = yaml.safe_load(NOISY)
    data["noise"].update(sensor_sigma=0.05, sensor_dropout=0.2)
    scenario = scenario_from_dict(data)
    jobs = jobs_for(0, "noisy", scenario, scenario.planner_spec_for("follow-wall"), repeat=3, seed=2)
    assert [len(group) for group in lockstep_groups(jobs)] == [3]
    assert [len(group) for group in lockstep_groups(jobs, 2)] == [2, 1]
    together = execute_repetitions(jobs)
    for job, result in zip(jobs, together, strict=True):
        [alone] = execute_repetitions([job])
        assert alone["metrics"] == result["metrics"]
        assert np.array_equal(alone["run"]["x"], result["run"]["x"])


def test_perturbed_discs_make_each_repetition_its_own_group() -> None:
    import yaml

    from apfcli.app.jobs import jobs_for, lockstep_groups
    from apfcli.scenario import scenario_from_dict

    data = yaml.safe_load(NOISY)
    data["obstacles"].append({"type": "moving_disc", "radius": 0.3, "start": [9, 1], "velocity": [0, 0.3]})
    data["noise"]["disc_phase"] = 1.0
    scenario = scenario_from_dict(data)
    jobs = jobs_for(0, "noisy", scenario, scenario.planner_spec, repeat=3, seed=0)
    assert [len(group) for group in lockstep_groups(jobs)] == [1, 1, 1]


def test_repetitions_without_noise_are_flagged_as_the_same_run() -> None:
    import warnings

    import yaml

    from apfcli.app.jobs import IdenticalRepetitionsWarning, jobs_for
    from apfcli.scenario import scenario_from_dict

    data = yaml.safe_load(NOISY)
    noisy = scenario_from_dict(data)
    del data["noise"]
    plain = scenario_from_dict(data)
    with pytest.warns(IdenticalRepetitionsWarning, match="its 4 repetitions are the same run"):
        jobs = jobs_for(0, "plain", plain, plain.planner_spec, repeat=4, seed=0)
    assert len(jobs) == 4
    with warnings.catch_warnings():
        warnings.simplefilter("error", IdenticalRepetitionsWarning)
        jobs_for(0, "noisy", noisy, noisy.planner_spec, repeat=4, seed=0)
        jobs_for(0, "plain", plain, plain.planner_spec, repeat=1, seed=0)


# ---------------------------------------------------------------------------------------------------------
# Sonar noise reaches the sonars (follow-wall)


def _follow_wall_runs(**noise):
    """follow-wall on u-cup (it needs its sonars to get out of the cup) with the given sonar noise."""
    from apfcli.scenario import load_scenario
    from apfcli.sim import simulate, simulate_many

    scenario = load_scenario(Path(__file__).parent.parent / "scenarios" / "u-cup.yaml")
    exact = simulate(scenario, "follow-wall")
    [noisy] = simulate_many(
        scenario,
        None,
        "follow-wall",
        record="full",
        generators=[np.random.default_rng(0)],
        sensor_sigma=noise.get("sigma", 0.0),
        sensor_dropout=noise.get("dropout", 0.0),
    )
    return exact, noisy


def test_dropout_1_leaves_follow_wall_blind() -> None:
    exact, blind = _follow_wall_runs(dropout=1.0)
    assert exact.status == "reached" and "follow_wall" in set(exact.mode)
    assert (exact.readings >= 0).any()
    assert np.all(blind.readings == -1.0)  # no sonar ever echoes
    assert "follow_wall" not in set(blind.mode)  # so wall following never starts
    assert blind.status != "reached"  # and the cup holds the robot


def test_sonar_sigma_changes_the_readings_by_about_sigma() -> None:
    exact, noisy = _follow_wall_runs(sigma=0.05)
    # until the first echo the noise has nothing to act on, so both runs are at the same place when it
    # comes: the difference of that scan is the noise alone
    k = int(np.flatnonzero((exact.readings >= 0).any(axis=1))[0])
    assert np.array_equal(exact.x[: k + 1], noisy.x[: k + 1])
    both = (exact.readings[k] >= 0) & (noisy.readings[k] >= 0)
    assert both.any()
    error = noisy.readings[k][both] - exact.readings[k][both]
    assert np.all(error != 0) and np.all(np.abs(error) < 5 * 0.05)
    assert not np.array_equal(exact.x, noisy.x)  # and the planner acts on what it reads


def test_sonar_sigma_0_is_todays_run_bit_for_bit() -> None:
    exact, same = _follow_wall_runs(sigma=0.0, dropout=0.0)
    assert np.array_equal(exact.x, same.x) and np.array_equal(exact.readings, same.readings)


def test_sonar_noise_moves_the_hit_along_the_line_of_sight() -> None:
    import yaml

    from apfcli.scenario import scenario_from_dict
    from apfcli.sensors import RangeNoise, SonarRing
    from apfcli.world import World

    scenario = scenario_from_dict(yaml.safe_load(PLAIN))
    ring = SonarRing(World(scenario), 0.2, max_range=5.0)
    exact = ring.scan(np.array([4.0, 3.4]), 0.0, 0.0)
    ring.noise = RangeNoise(0.1, 0.0, [np.random.default_rng(3)])
    noisy = ring.scan(np.array([4.0, 3.4]), 0.0, 0.0)
    echo = exact.readings >= 0
    assert echo.any()
    for k in np.flatnonzero(echo):
        sight = exact.hits[k] - exact.origins[k]
        moved = noisy.hits[k] - exact.origins[k]
        assert np.hypot(*moved) == pytest.approx(noisy.readings[k], abs=1e-12)
        assert sight[0] * moved[1] - sight[1] * moved[0] == pytest.approx(0.0, abs=1e-9)  # same direction
    ring.noise = RangeNoise(0.0, 1.0, [np.random.default_rng(3)])
    assert np.all(ring.scan(np.array([4.0, 3.4]), 0.0, 0.0).readings == -1.0)


def test_the_files_sonar_noise_reaches_the_sonars_through_apf_run(tmp_path) -> None:
    scenario = Path(__file__).parent.parent / "scenarios" / "u-cup.yaml"
    args = ("run", scenario, "-p", "follow-wall", "--no-plots", "--set", "noise.sensor_dropout=1")
    result = invoke(*args, "-o", tmp_path / "out", "--json")
    assert result.exit_code in (0, 1), result.output  # u-cup expects follow-wall to reach the goal
    assert json.loads(result.stdout)["seed"] == 0
    rows = csv_rows(tmp_path / "out" / "u-cup" / "follow-wall" / "trajectory.csv")
    sonars = [name for name in rows[0] if name.startswith("sonar")]
    assert len(sonars) == 10
    assert {row[name] for row in rows for name in sonars} == {"-1.000000"}  # blind: no sonar ever echoes


class RelabelledFollowWall(FollowWallPlanner):
    """A follow-wall with its own `command`: the engine runs it through the per-robot adapter."""

    name = "relabelled-follow-wall"

    def command(self, obs):
        return super().command(obs)


def test_sonar_noise_reaches_the_rings_of_planners_run_per_robot(register_planner) -> None:
    from apfcli.engine.simulator import Lockstep
    from apfcli.planners.base import PerRobotPlanners
    from apfcli.scenario import PlannerSpec, load_scenario
    from apfcli.sim import simulate_many

    register_planner("relabelled-follow-wall", RelabelledFollowWall)
    scenario = load_scenario(Path(__file__).parent.parent / "scenarios" / "u-cup.yaml")
    starts = np.array([scenario.robot.start, scenario.robot.start])
    spec = PlannerSpec(name="relabelled-follow-wall")
    assert isinstance(Lockstep(scenario, spec, starts).planner, PerRobotPlanners)
    generators = [np.random.default_rng(1), np.random.default_rng(2)]
    blind = simulate_many(scenario, starts, spec, record="full", generators=generators, sensor_dropout=1.0)
    assert all(np.all(run.readings == -1.0) for run in blind)
    exact = simulate_many(scenario, starts[:1], spec, record="full")[0]
    assert (exact.readings >= 0).any()
