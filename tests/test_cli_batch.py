"""`apf compare`, `apf batch` and `apf generate` through the CLI, including a real interrupted batch."""

from __future__ import annotations

import csv
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
import yaml
from typer.testing import CliRunner

from apfcli.cli import app

ROOT = Path(__file__).resolve().parent.parent
runner = CliRunner()


def copy_scenarios(folder: Path, names: list[str]) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names:
        target = folder / f"{name}.yaml"
        target.write_text((ROOT / "scenarios" / f"{name}.yaml").read_text())
        paths.append(target)
    return paths


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_compare_writes_tables_overlays_and_aggregate(tmp_path: Path) -> None:
    files = copy_scenarios(tmp_path / "in", ["open-field", "u-cup"])
    out = tmp_path / "out"
    result = runner.invoke(
        app, ["compare", *map(str, files), "--planners", "classic", "--out", str(out), "-j", "1"]
    )
    assert result.exit_code == 0, result.output
    for name in ("open-field", "u-cup"):
        rows = read_csv(out / name / "compare.csv")
        assert [r["planner"] for r in rows] == ["classic"]
        metrics = json.loads((out / name / "classic" / "metrics.json").read_text())
        assert rows[0]["status"] == metrics["status"]
        assert float(rows[0]["path_length"]) == float(f"{metrics['path_length']:.6g}")
        assert (out / name / "compare.png").stat().st_size > 10_000
        assert (out / name / "compare.svg").is_file()
    runs = read_csv(out / "compare" / "runs.csv")  # one row per run
    assert [(r["scenario"], r["planner"]) for r in runs] == [("open-field", "classic"), ("u-cup", "classic")]
    aggregate = read_csv(out / "compare" / "aggregate.csv")  # one row per scenario x planner
    assert [(r["scenario"], r["n"]) for r in aggregate] == [("open-field", "1"), ("u-cup", "1")]
    assert (out / "compare" / "aggregate.png").is_file()


def test_compare_exits_1_on_an_unmet_expectation(tmp_path: Path) -> None:
    path = tmp_path / "cup.yaml"
    data = yaml.safe_load((ROOT / "scenarios" / "u-cup.yaml").read_text())
    data["expect"] = {"classic": {"reached": True}}
    path.write_text(yaml.safe_dump(data))
    result = runner.invoke(
        app, ["compare", str(path), "--planners", "classic", "--out", str(tmp_path / "o"), "--no-plots"]
    )
    assert result.exit_code == 1
    assert "reached: expected true, measured false" in result.stdout  # in the results table


def test_compare_with_bad_input_exits_2_before_running(tmp_path: Path) -> None:
    good = copy_scenarios(tmp_path / "in", ["open-field"])[0]
    bad = tmp_path / "in" / "bad.yaml"
    bad.write_text("version: 1\nname: bad\n")
    out = tmp_path / "out"
    result = runner.invoke(app, ["compare", str(good), str(bad), "--out", str(out)])
    assert result.exit_code == 2
    assert "bad.yaml:1" in result.stderr
    assert not out.exists()
    result = runner.invoke(app, ["compare", str(good), "--planners", "nope", "--out", str(out)])
    assert result.exit_code == 2 and "nope" in result.stderr


def test_batch_runs_valid_files_then_exits_2_for_an_invalid_one(tmp_path: Path) -> None:
    folder = tmp_path / "suite"
    copy_scenarios(folder / "sub", ["open-field", "u-cup", "crossing-disc"])
    (folder / "broken.yml").write_text("version: 1\nname: broken\nrobot: {start: [1, 1]}\n")
    out, report, db = tmp_path / "out", tmp_path / "report.xml", tmp_path / "runs.sqlite"
    args = ["batch", str(folder), "--out", str(out), "-j", "2", "--junit", str(report), "--db", str(db)]
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert "broken.yml:3" in result.stderr  # robot.max_speed is missing, located
    rows = read_csv(out / "batch" / "summary.csv")
    assert sorted(r["scenario"] for r in rows) == ["crossing-disc", "open-field", "u-cup"]
    summary = json.loads((out / "batch" / "summary.json").read_text())
    assert [f["file"] for f in summary["invalid_files"]] == [str(folder / "broken.yml")]
    for row in summary["runs"]:  # summary rows equal the per-run metrics.json values
        metrics = json.loads((out / row["scenario"] / row["planner"] / "metrics.json").read_text())
        for key in (
            "status",
            "time",
            "path_length",
            "min_clearance",
            "path_length_ratio",
            "steps",
            "escapes",
        ):
            assert row[key] == metrics[key], key
    suite = ET.parse(report).getroot().find("testsuite")
    assert suite is not None
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("4", "0", "1")
    assert len(suite.findall("testcase/error")) == 1
    with sqlite3.connect(db) as connection:
        assert connection.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 3
    # A second batch appends to the same database as a new experiment.
    assert runner.invoke(app, [*args[:2], "--out", str(out), "--db", str(db), "-j", "1"]).exit_code == 2
    with sqlite3.connect(db) as connection:
        assert connection.execute("SELECT COUNT(*) FROM experiments").fetchone()[0] == 2
        assert connection.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 6


def test_batch_exits_1_on_an_unmet_expectation_and_reports_it_in_junit(tmp_path: Path) -> None:
    folder = tmp_path / "suite"
    folder.mkdir()
    data = yaml.safe_load((ROOT / "scenarios" / "u-cup.yaml").read_text())
    data["expect"] = {"classic": {"reached": True, "max_time": 5}}
    (folder / "cup.yaml").write_text(yaml.safe_dump(data))
    copy_scenarios(folder, ["open-field"])
    report = tmp_path / "report.xml"
    result = runner.invoke(
        app, ["batch", str(folder), "--out", str(tmp_path / "o"), "--junit", str(report), "-j", "1"]
    )
    assert result.exit_code == 1
    suite = ET.parse(report).getroot().find("testsuite")
    assert suite is not None and suite.get("failures") == "1"
    failures = suite.findall("testcase/failure")
    assert sorted(f.get("message").split(":")[0] for f in failures) == ["max_time", "reached"]
    assert "measured 19.0" in " ".join(f.get("message") for f in failures)


HEAD_ON = """\
version: 1
name: head-on
workspace: {bounds: [0, 0, 10, 10]}
robot: {start: [1, 5], max_speed: 1.0}
targets: [[9, 5]]
obstacles:
  - {type: moving_disc, radius: 0.5, start: [9, 5], velocity: [-3, 0]}
planner: {name: classic}
sim: {max_time: 20}
"""


def test_a_run_without_expectations_is_marked_and_require_demands_defaults(tmp_path: Path) -> None:
    """A disc driving head-on into the robot: a collision, in a file with no `expect`."""
    folder = tmp_path / "suite"
    folder.mkdir()
    (folder / "head-on.yaml").write_text(HEAD_ON)
    copy_scenarios(folder, ["u-cup"])  # expects classic to be stuck (reached: false): its verdict holds
    out, report = tmp_path / "out", tmp_path / "report.xml"
    args = ["batch", str(folder), "--out", str(out), "--junit", str(report), "-j", "1"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output  # nothing was expected of the collision...
    rows = {r["scenario"]: r for r in read_csv(out / "batch" / "summary.csv")}
    assert rows["head-on"]["status"] == "collision"
    assert rows["head-on"]["expectations"] == "none"  # ...but it is not reported as a pass
    assert rows["u-cup"]["expectations"] == "met"
    suite = ET.parse(report).getroot().find("testsuite")
    assert suite is not None and (suite.get("failures"), suite.get("skipped")) == ("0", "1")
    [skipped] = suite.findall("testcase/skipped")
    assert "no expectations" in skipped.get("message")
    assert suite.find("testcase[@name='head-on[classic]']/skipped") is not None

    result = runner.invoke(app, [*args, "--require", "collision_free,reached"])
    assert result.exit_code == 1, result.output
    rows = {r["scenario"]: r for r in read_csv(out / "batch" / "summary.csv")}
    assert rows["head-on"]["expectations"] == "failed"
    assert "collision_free: expected true, measured false" in rows["head-on"]["expectations_failed"]
    assert rows["u-cup"]["expectations"] == "met"  # its own `reached: false` is kept
    suite = ET.parse(report).getroot().find("testsuite")
    assert suite is not None and (suite.get("failures"), suite.get("skipped")) == ("1", "0")

    # compare and run take --require too; unknown conditions are usage errors.
    path = str(folder / "head-on.yaml")
    compare = ["compare", path, "--planners", "classic", "--no-plots", "--out", str(out)]
    assert runner.invoke(app, compare).exit_code == 0
    assert runner.invoke(app, [*compare, "--require", "collision_free"]).exit_code == 1
    run = ["run", path, "--no-plots", "--out", str(out)]
    assert "expectations: none" in runner.invoke(app, run).stdout
    assert runner.invoke(app, [*run, "--require", "reached"]).exit_code == 1
    result = runner.invoke(app, [*run, "--require", "fast"])
    assert result.exit_code == 2 and "--require: unknown condition(s) fast" in result.stderr


def test_batch_fail_fast_and_usage_errors(tmp_path: Path) -> None:
    folder = tmp_path / "suite"
    copy_scenarios(folder, ["open-field"])
    out = str(tmp_path / "o")
    assert runner.invoke(app, ["batch", str(tmp_path / "missing"), "--out", out]).exit_code == 2
    assert runner.invoke(app, ["batch", str(folder), "--backend", "spark", "--out", out]).exit_code == 2
    assert runner.invoke(app, ["batch", str(folder), "--scheduler", "tcp://x:1", "--out", out]).exit_code == 2
    assert runner.invoke(app, ["batch", str(folder), "--name", "../up", "--out", out]).exit_code == 2
    empty = tmp_path / "empty"
    empty.mkdir()
    assert runner.invoke(app, ["batch", str(empty), "--out", out]).exit_code == 2
    result = runner.invoke(app, ["batch", str(folder), "--json", "--out", out, "-j", "1"])
    assert result.exit_code == 0
    assert json.loads(result.stdout)["runs"][0]["scenario"] == "open-field"


def test_results_go_to_stdout_and_diagnostics_to_stderr(tmp_path: Path) -> None:
    folder = tmp_path / "suite"
    copy_scenarios(folder, ["open-field"])
    (folder / "broken.yml").write_text("version: 1\nname: broken\n")
    out = tmp_path / "out"
    result = runner.invoke(app, ["batch", str(folder), "--out", str(out), "-j", "1"])
    assert result.exit_code == 2
    assert "open-field · classic" in result.stdout and "summary in" in result.stdout
    assert "broken.yml" in result.stderr and "open-field" not in result.stderr
    result = runner.invoke(app, ["generate", "maze", "--count", "1", "--out", str(tmp_path / "g")])
    assert result.exit_code == 0 and "wrote 1 maze scenario(s)" in result.stdout and result.stderr == ""
    result = runner.invoke(app, ["generate", "maze", "--count", "1", "--json", "--out", str(tmp_path / "h")])
    assert json.loads(result.stdout) == {
        "kind": "maze",
        "seed": 0,
        "files": [str(tmp_path / "h" / "maze-s0-000.yaml")],
    }
    scenario = str(ROOT / "scenarios" / "open-field.yaml")
    result = runner.invoke(app, ["field", scenario, "--resolution", "20", "--json", "--out", str(out)])
    assert result.exit_code == 0, result.output
    written = json.loads(result.stdout)
    assert [Path(p).name for p in written["files"]] == ["field.png", "field.svg"]
    assert written["path_drawn"] is True  # the batch ran open-field with classic into the same folder


def test_dask_backend_without_the_extra_exits_2_before_any_run(tmp_path: Path, monkeypatch) -> None:
    # None in sys.modules makes `import dask.distributed` raise ImportError, as without the extra.
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    monkeypatch.setitem(sys.modules, "distributed", None)
    folder = tmp_path / "suite"
    copy_scenarios(folder, ["open-field"])
    out = tmp_path / "out"
    result = runner.invoke(app, ["batch", str(folder), "--backend", "dask", "--out", str(out)])
    assert result.exit_code == 2, result.output
    [line] = result.stderr.splitlines()
    assert "--backend dask needs the optional dask extra" in line
    assert "pip install -e '.[dask]'" in line and "apfcli[dask]" not in line
    assert not out.exists()  # nothing ran, nothing written


def test_help_shows_the_extra_literally() -> None:
    result = runner.invoke(app, ["batch", "--help"], env={"COLUMNS": "200"})
    assert "pip install -e '.[dask]'" in result.stdout


def test_scenarios_named_like_a_summary_folder_are_refused(tmp_path: Path) -> None:
    folder = tmp_path / "suite"
    copy_scenarios(folder, ["open-field"])
    data = yaml.safe_load((ROOT / "scenarios" / "open-field.yaml").read_text())
    (folder / "named-batch.yaml").write_text(yaml.safe_dump(dict(data, name="batch")))
    out = tmp_path / "out"
    result = runner.invoke(app, ["batch", str(folder), "--out", str(out), "-j", "1"])
    assert result.exit_code == 2, result.output  # reported after the valid file ran
    assert "named-batch.yaml: name: 'batch' is the name of the summary folder" in result.stderr
    assert [r["scenario"] for r in read_csv(out / "batch" / "summary.csv")] == ["open-field"]
    assert not (out / "batch" / "classic").exists()
    # With --name elsewhere the same file is fine; a scenario named like --name is refused.
    result = runner.invoke(app, ["batch", str(folder), "--out", str(out), "--name", "suite", "-j", "1"])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["batch", str(folder), "--out", str(out), "--name", "open-field", "-j", "1"])
    assert result.exit_code == 2 and "'open-field' is the name of the summary folder" in result.stderr

    (folder / "named-compare.yaml").write_text(yaml.safe_dump(dict(data, name="compare")))
    files = [str(folder / "open-field.yaml"), str(folder / "named-compare.yaml")]
    compare_out = tmp_path / "compare-out"
    result = runner.invoke(app, ["compare", *files, "--planners", "classic", "--out", str(compare_out)])
    assert result.exit_code == 2 and "'compare' is the name of the folder of the aggregate" in result.stderr
    assert not compare_out.exists()  # refused before anything ran


def test_generate_refuses_to_overwrite_without_force(tmp_path: Path) -> None:
    args = ["generate", "forest", "--seed", "1", "--count", "2", "--out", str(tmp_path)]
    assert runner.invoke(app, args).exit_code == 0
    first = tmp_path / "forest-s1-000.yaml"
    first.write_text("# edited by hand\n")
    result = runner.invoke(app, args)
    assert result.exit_code == 2 and "2 file(s) already exist" in result.stderr and "--force" in result.stderr
    assert first.read_text() == "# edited by hand\n"
    assert runner.invoke(app, [*args, "--force"]).exit_code == 0
    fresh = tmp_path / "fresh"
    assert runner.invoke(app, [*args[:-1], str(fresh)]).exit_code == 0
    assert first.read_bytes() == (fresh / first.name).read_bytes()  # overwritten with the generated file


def test_field_is_stale_after_a_new_run_and_skips_a_path_of_another_scenario(tmp_path: Path) -> None:
    scenario, out = str(ROOT / "scenarios" / "open-field.yaml"), tmp_path / "out"
    folder = out / "open-field" / "classic"
    field = ["field", scenario, "--resolution", "20", "--json", "--out", str(out)]
    assert runner.invoke(app, ["run", scenario, "--no-plots", "--out", str(out)]).exit_code == 0
    result = runner.invoke(app, field)
    assert json.loads(result.stdout)["path_drawn"] is True and result.stderr == ""
    assert (folder / "field.png").is_file()
    # A new run into the folder removes the field figure that drew the old path.
    changed = ["--set", "robot.max_speed=0.5", "--no-plots", "--out", str(out)]
    assert runner.invoke(app, ["run", scenario, *changed]).exit_code in (0, 1)
    assert not (folder / "field.png").exists() and not (folder / "field.svg").exists()
    # That run was of another scene (another max_speed): its path is not drawn over this field.
    result = runner.invoke(app, field)
    assert result.exit_code == 0
    assert json.loads(result.stdout)["path_drawn"] is False
    assert "is not drawn: it was run on a different scenario" in result.stderr
    result = runner.invoke(app, [*field, "--set", "robot.max_speed=0.5"])
    assert json.loads(result.stdout)["path_drawn"] is True


def test_generate_writes_reproducible_valid_files(tmp_path: Path) -> None:
    for attempt in ("a", "b"):
        result = runner.invoke(
            app, ["generate", "forest", "--seed", "3", "--count", "2", "--out", str(tmp_path / attempt)]
        )
        assert result.exit_code == 0, result.output
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == ["forest-s3-000.yaml", "forest-s3-001.yaml"]
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert runner.invoke(app, ["validate", *(str(tmp_path / "a" / n) for n in names)]).exit_code == 0
    assert runner.invoke(app, ["generate", "lava", "--out", str(tmp_path / "c")]).exit_code == 2


def slow_suite(folder: Path, count: int) -> None:
    """Scenarios that take a second or two each: classic oscillating in a cup, never declared stuck."""
    folder.mkdir(parents=True)
    base = yaml.safe_load((ROOT / "scenarios" / "u-cup.yaml").read_text())
    for k in range(count):
        data = dict(base, name=f"slow-{k}", sim={"max_time": 150, "stuck_time": None}, expect={})
        (folder / f"slow-{k}.yaml").write_text(yaml.safe_dump(data))


def test_interrupted_batch_keeps_complete_files_and_resume_finishes_the_rest(tmp_path: Path) -> None:
    folder, out = tmp_path / "slow", tmp_path / "out"
    slow_suite(folder, 6)
    command = [sys.executable, "-m", "apfcli", "batch", str(folder), "--out", str(out), "-j", "2"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(out.glob("slow-*/classic/metrics.json")):
        time.sleep(0.05)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 128 + signal.SIGTERM, stderr.decode()
    done = sorted(out.glob("slow-*/classic/metrics.json"))
    assert 1 <= len(done) < 6
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]  # no half-written file
    for metrics_file in done:
        folder_done = metrics_file.parent
        json.loads(metrics_file.read_text())
        assert {p.name for p in folder_done.iterdir()} >= {"trajectory.csv", "metrics.json", "timing.json"}
    summary = json.loads((out / "batch" / "summary.json").read_text())
    assert summary["complete"] is False and len(summary["runs"]) == len(done)
    stamps = {p: p.stat().st_mtime_ns for p in done}

    result = subprocess.run([*command, "--resume"], env=env, capture_output=True, timeout=300)
    assert result.returncode == 0, result.stderr.decode()
    assert f"{len(done)} run(s) already done" in result.stderr.decode()
    assert all(p.stat().st_mtime_ns == stamp for p, stamp in stamps.items())  # not redone
    summary = json.loads((out / "batch" / "summary.json").read_text())
    assert summary["complete"] is True and len(summary["runs"]) == 6


def test_run_and_compare_animate_write_gifs(tmp_path: Path) -> None:
    data = yaml.safe_load((ROOT / "scenarios" / "crossing-disc.yaml").read_text())
    data["sim"] = {"max_time": 2.0}  # a short run: a handful of frames
    data["expect"] = {}
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(path), "--animate", "--no-plots", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "crossing-disc" / "classic" / "run.gif").read_bytes()[:6] == b"GIF89a"
    result = runner.invoke(
        app, ["compare", str(path), "--planners", "classic", "--animate", "--no-plots", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert (out / "crossing-disc" / "compare.gif").read_bytes()[:6] == b"GIF89a"


def test_field_draws_streamlines_with_the_last_run_on_top(tmp_path: Path) -> None:
    scenario = str(ROOT / "scenarios" / "u-cup.yaml")
    out = tmp_path / "out"
    assert runner.invoke(app, ["run", scenario, "--no-plots", "--out", str(out)]).exit_code == 0
    result = runner.invoke(app, ["field", scenario, "--out", str(out), "--arrows", "--resolution", "60"])
    assert result.exit_code == 0, result.output
    folder = out / "u-cup" / "classic"
    assert (folder / "field.png").stat().st_size > 10_000
    svg = (folder / "field.svg").read_text()
    assert svg.count("<path") > 100  # streamlines, not an empty axes
    again = tmp_path / "again"
    assert (
        runner.invoke(
            app, ["field", scenario, "--out", str(again), "--resolution", "60", "--arrows"]
        ).exit_code
        == 0
    )
    # Without the earlier run there is no path on top; otherwise the same figure.
    assert (again / "u-cup" / "classic" / "field.svg").read_text() != svg
    # Targets count from 0, as in trajectory.csv: u-cup has one target, 0.
    result = runner.invoke(app, ["field", scenario, "--target", "1", "--out", str(out)])
    assert result.exit_code == 2 and "targets 0 to 0, not 1; targets are counted from 0 now" in result.stderr
    assert runner.invoke(app, ["field", scenario, "--planner", "nope", "--out", str(out)]).exit_code == 2


def test_field_time_and_zero_based_target(tmp_path: Path) -> None:
    scenario = str(ROOT / "scenarios" / "crossing-disc.yaml")  # one moving disc: time matters
    common = ["field", scenario, "--resolution", "24"]

    def svg(*args: str) -> str:
        out = tmp_path / str(len(list(tmp_path.iterdir())))
        result = runner.invoke(app, [*common, *args, "--out", str(out)])
        assert result.exit_code == 0, result.output
        return (out / "crossing-disc" / "classic" / "field.svg").read_text()

    at_zero, at_three = svg(), svg("-t", "3")
    assert at_three != at_zero  # the disc has moved
    assert svg("--time", "3") == at_three
    result = runner.invoke(app, [*common, "--t", "3", "--out", str(tmp_path / "old")])
    assert result.exit_code == 0 and "--t is deprecated" in result.stderr
    assert (tmp_path / "old" / "crossing-disc" / "classic" / "field.svg").read_text() == at_three
    # open-field has three targets, 0 to 2; --target 0 is the default, the first target.
    scenario = str(ROOT / "scenarios" / "open-field.yaml")
    common = ["field", scenario, "--resolution", "24"]
    first, default, last = (
        runner.invoke(app, [*common, *extra, "--out", str(tmp_path / name)])
        for name, extra in (("t0", ["--target", "0"]), ("td", []), ("t2", ["--target", "2"]))
    )
    assert first.exit_code == default.exit_code == last.exit_code == 0
    read = lambda name: (tmp_path / name / "open-field" / "classic" / "field.svg").read_text()  # noqa: E731
    assert read("t0") == read("td") and read("t0") != read("t2")
    assert runner.invoke(app, [*common, "--target", "3", "--out", str(tmp_path / "x")]).exit_code == 2


def test_compare_takes_junit_db_resume_and_set(tmp_path: Path) -> None:
    files = [str(p) for p in copy_scenarios(tmp_path / "in", ["open-field", "u-cup"])]
    out, report, db = tmp_path / "out", tmp_path / "report.xml", tmp_path / "runs.sqlite"
    args = ["compare", *files, "--planners", "classic", "--out", str(out), "-j", "1"]
    args += ["--junit", str(report), "--db", str(db), "--set", "sim.max_time=12"]
    result = runner.invoke(app, args)
    assert result.exit_code == 1, result.output  # 12 s are too short for both files' expectations
    rows = read_csv(out / "open-field" / "compare.csv")
    assert [r["status"] for r in rows] == ["timeout"]  # --set applies to every scenario
    assert float(read_csv(out / "u-cup" / "compare.csv")[0]["time"]) <= 12.0
    suite = ET.parse(report).getroot().find("testsuite")
    assert suite is not None and (suite.get("tests"), suite.get("failures")) == ("2", "2")
    with sqlite3.connect(db) as connection:
        assert connection.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 2
    svg = (out / "open-field" / "compare.svg").read_text()
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/classic/metrics.json")}
    result = runner.invoke(app, [*args, "--resume"])
    assert result.exit_code == 1, result.output
    assert "2 run(s) already done, 0 to run" in result.stderr
    assert all(p.stat().st_mtime_ns == stamp for p, stamp in stamps.items())  # not redone
    assert read_csv(out / "open-field" / "compare.csv") == rows  # the same table from the files
    assert (out / "open-field" / "compare.svg").read_text().count("<path") == svg.count("<path")
    with sqlite3.connect(db) as connection:  # resumed runs are not added again
        assert connection.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 2


def test_batch_takes_set_animate_and_straighten(tmp_path: Path) -> None:
    data = yaml.safe_load((ROOT / "scenarios" / "crossing-disc.yaml").read_text())
    folder = tmp_path / "suite"
    folder.mkdir()
    (folder / "short.yaml").write_text(yaml.safe_dump(dict(data, expect={})))
    out = tmp_path / "out"
    args = ["batch", str(folder), "--out", str(out), "-j", "1", "--set", "sim.max_time=2", "--animate"]
    result = runner.invoke(app, [*args, "--straighten", "--json"])
    assert result.exit_code == 0, result.output
    [row] = json.loads(result.stdout)["runs"]
    assert row["status"] == "timeout" and abs(row["time"] - 2.0) < 1e-9  # sim.max_time=2 applied
    assert row["path_length_straightened"] > 0
    run_folder = out / "crossing-disc" / "classic"
    assert (run_folder / "run.gif").read_bytes()[:6] == b"GIF89a"
    assert (run_folder / "trajectory_straightened.csv").is_file()
    result = runner.invoke(app, [*args, "--no-straighten", "--plots", "--json"])
    assert json.loads(result.stdout)["runs"][0]["path_length_straightened"] is None
    assert (run_folder / "path.png").is_file() and not (run_folder / "trajectory_straightened.csv").exists()


def test_straightening_is_on_for_boot_point_and_on_request_for_others(tmp_path: Path) -> None:
    scenario, out = str(ROOT / "scenarios" / "u-cup.yaml"), tmp_path / "out"
    result = runner.invoke(
        app, ["run", scenario, "--planner", "boot-point", "--no-plots", "--json", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    metrics = json.loads(result.stdout)
    assert metrics["reached"] and metrics["path_length_straightened"] <= metrics["path_length"]
    folder = out / "u-cup" / "boot-point"
    rows = read_csv(folder / "trajectory_straightened.csv")
    assert len(rows) >= 2 and list(rows[0]) == ["x", "y"]
    straight_length = sum(
        ((float(b["x"]) - float(a["x"])) ** 2 + (float(b["y"]) - float(a["y"])) ** 2) ** 0.5
        for a, b in zip(rows, rows[1:], strict=False)
    )
    assert abs(straight_length - metrics["path_length_straightened"]) < 1e-4
    # --no-straighten turns it off (and removes the stale file); --straighten works for any planner.
    args = [
        "run",
        scenario,
        "--planner",
        "boot-point",
        "--no-plots",
        "--json",
        "--no-straighten",
        "--out",
        str(out),
    ]
    assert "path_length_straightened" not in json.loads(runner.invoke(app, args).stdout)
    assert not (folder / "trajectory_straightened.csv").exists()
    args = [
        "run",
        scenario,
        "--planner",
        "classic",
        "--no-plots",
        "--json",
        "--straighten",
        "--out",
        str(out),
    ]
    assert json.loads(runner.invoke(app, args).stdout)["path_length_straightened"] > 0


def test_compare_and_batch_summaries_are_byte_identical_on_rerun(tmp_path: Path) -> None:
    files = [str(p) for p in copy_scenarios(tmp_path / "in", ["open-field", "crossing-disc"])]
    for attempt in ("a", "b"):
        out = str(tmp_path / attempt)
        assert (
            runner.invoke(
                app, ["compare", *files, "--planners", "classic", "--out", out, "-j", "1"]
            ).exit_code
            == 0
        )
        assert runner.invoke(app, ["batch", str(tmp_path / "in"), "--out", out, "-j", "1"]).exit_code == 0
    for name in (
        "open-field/compare.csv",
        "open-field/compare.svg",
        "compare/aggregate.csv",
        "compare/runs.csv",
        "compare/aggregate.svg",
        "batch/summary.csv",
        "batch/summary.json",
        "crossing-disc/classic/metrics.json",
        "crossing-disc/classic/trajectory.csv",
    ):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    timing = read_csv(tmp_path / "a" / "batch" / "timing.csv")
    assert [r["scenario"] for r in timing] == ["crossing-disc", "open-field"]
    assert all(float(r["step_time_us"]) > 0 for r in timing)


def test_unusable_output_paths_exit_2_before_any_work(tmp_path: Path) -> None:
    scenario = str(ROOT / "scenarios" / "open-field.yaml")
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    for args in (
        ["run", scenario, "--out", str(blocker / "out")],
        ["compare", scenario, "--out", str(blocker)],
        ["batch", scenario, "--out", str(tmp_path / "ok"), "--junit", str(blocker / "report.xml")],
        ["batch", scenario, "--out", str(tmp_path / "ok"), "--junit", str(tmp_path)],
        ["batch", scenario, "--out", str(tmp_path / "ok"), "--db", str(blocker)],
    ):
        result = runner.invoke(app, args)
        assert result.exit_code == 2, (args, result.output)
        assert "Traceback" not in result.output and "internal error" not in result.stderr
    assert not (tmp_path / "ok" / "open-field").exists()  # nothing ran
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    result = runner.invoke(app, ["run", scenario, "--out", str(dangling)])
    assert result.exit_code == 2 and "is a symbolic link to nothing" in result.stderr
    assert not (tmp_path / "nowhere").exists()


@pytest.mark.parametrize(
    ("number", "gap"),
    [(signal.SIGINT, 0.05), (signal.SIGINT, 0.4), (signal.SIGTERM, 0.05), (signal.SIGTERM, 0.4)],
)
def test_a_double_ctrl_c_stops_cleanly_without_a_traceback(tmp_path: Path, number: int, gap: float) -> None:
    """Ctrl-C twice at a terminal: SIGINT to the whole process group (parent and workers), twice; or
    SIGTERM twice to the parent, as a job scheduler may send it."""
    folder, out = tmp_path / "slow", tmp_path / "out"
    slow_suite(folder, 6)
    command = [sys.executable, "-m", "apfcli", "batch", str(folder), "--out", str(out), "-j", "2"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen(
        command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(out.glob("slow-*/classic/metrics.json")):
        time.sleep(0.05)

    def send() -> None:
        if number == signal.SIGINT:
            os.killpg(process.pid, signal.SIGINT)
        else:
            process.send_signal(signal.SIGTERM)

    send()
    time.sleep(gap)
    send()
    _, stderr = process.communicate(timeout=60)
    text = stderr.decode()
    assert process.returncode == 128 + number, text
    assert "Traceback" not in text and "Exception ignored" not in text, text
    assert "interrupted" in text and "rerun with --resume" in text
    for metrics_file in out.glob("slow-*/classic/metrics.json"):  # every recorded run is complete
        assert {"trajectory.csv", "timing.json"} <= {p.name for p in metrics_file.parent.iterdir()}
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_one_worker_two_workers_and_dask_write_byte_identical_files(tmp_path: Path) -> None:
    """The same small batch (potential-flow's LU included, whose BLAS threads are pinned) through -j 1, -j 2
    and --backend dask: every summary and run file is the same bytes; only the wall-clock timings differ."""
    pytest.importorskip("distributed")
    folder = tmp_path / "scenes"
    folder.mkdir()
    for name in ("single-cylinder.yaml", "crossing-disc.yaml"):
        (folder / name).write_text((ROOT / "scenarios" / name).read_text())
    common = ["batch", str(folder), "--planners", "classic,potential-flow", "--no-plots"]
    modes = {"j1": ["-j", "1"], "j2": ["-j", "2"], "dask": ["--backend", "dask", "-j", "2"]}
    for mode, extra in modes.items():
        result = runner.invoke(app, [*common, "--out", str(tmp_path / mode), *extra])
        assert result.exit_code == 0, result.output

    def files(mode: str) -> dict[str, bytes]:
        root = tmp_path / mode
        return {
            p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*"))
            if p.is_file() and not p.name.startswith("timing.")
        }

    reference = files("j1")
    assert {
        "batch/summary.csv",
        "batch/summary.json",
        "single-cylinder/potential-flow/trajectory.csv",
    } <= set(reference)
    # the summaries and the aggregate, metrics + trajectory of 4 runs, and discs.csv of the 2 runs of the
    # scene with a moving disc
    assert len(reference) == 4 + 2 * 2 * 2 + 2
    assert {"batch/aggregate.csv", "crossing-disc/classic/discs.csv"} <= set(reference)
    for mode in ("j2", "dask"):
        assert files(mode) == reference, mode
