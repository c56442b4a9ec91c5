"""Outputs: the four files per run, atomic writes, and byte-identical reruns."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from apfcli.metrics import compute_metrics, reference_path, timing_metrics
from apfcli.outputs import TRAJECTORY_COLUMNS, VELOCITY_COLUMNS, atomic_write, run_folder, write_run
from apfcli.plotting import render_path
from apfcli.scenario import load_scenario
from apfcli.sim import simulate

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def write_once(folder: Path, name: str = "waypoint-disc") -> list[Path]:
    scenario = load_scenario(SCENARIOS / f"{name}.yaml")
    run = simulate(scenario, "classic")
    reference = reference_path(scenario)
    metrics = compute_metrics(run, reference)
    plots = render_path(run, metrics, reference.points)
    return write_run(folder, run, metrics, timing_metrics(run), plots)


def test_rerun_gives_byte_identical_csv_json_and_svg(tmp_path: Path) -> None:
    first = write_once(tmp_path / "a")
    write_once(tmp_path / "b")
    names = sorted(p.name for p in first)
    assert names == sorted(
        ["trajectory.csv", "discs.csv", "metrics.json", "timing.json", "path.png", "path.svg"]
    )
    for name in ("trajectory.csv", "discs.csv", "metrics.json", "path.svg"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    svg = (tmp_path / "a" / "path.svg").read_text()
    assert "<dc:date>" not in svg  # no timestamp in the SVG metadata
    # Written files get ordinary permissions (the temporary file's 0600 is not kept).
    assert (tmp_path / "a" / "metrics.json").stat().st_mode & 0o044 == 0o044


def test_trajectory_csv_matches_the_run(tmp_path: Path) -> None:
    write_once(tmp_path)
    with (tmp_path / "trajectory.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0].keys()) == TRAJECTORY_COLUMNS + VELOCITY_COLUMNS
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert len(rows) == metrics["steps"] + 1
    assert float(rows[0]["t"]) == 0.0
    assert float(rows[-1]["t"]) == pytest.approx(metrics["time"], abs=1e-6)
    assert min(float(r["clearance"]) for r in rows) >= metrics["min_clearance"] - 1e-6
    assert {r["mode"] for r in rows} == {"attract"}
    targets = [int(r["target"]) for r in rows]
    assert targets == sorted(targets) and targets[-1] == 1


def test_atomic_write_leaves_nothing_when_writing_fails(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    target.write_text("old")

    def failing(f) -> None:
        f.write("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, failing)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


@pytest.mark.parametrize("name", ["..", "a/b", "../x", ""])
def test_run_folder_refuses_names_that_escape_the_output_root(tmp_path: Path, name: str) -> None:
    with pytest.raises(ValueError):
        run_folder(tmp_path, name, "classic")


def test_animation_is_written_and_deterministic(tmp_path: Path) -> None:
    from apfcli.plotting import animate

    scenario = load_scenario(SCENARIOS / "crossing-disc.yaml")
    run = simulate(scenario, "classic")
    first = animate(scenario, [run], tmp_path / "a.gif", max_frames=8)
    second = animate(scenario, [run], tmp_path / "b.gif", max_frames=8)
    data = first.read_bytes()
    assert data[:6] == b"GIF89a"
    assert data == second.read_bytes()
    assert not [p for p in tmp_path.iterdir() if p.suffix == ".tmp" or p.name.startswith(".")]


def test_a_rerun_without_plots_removes_the_stale_figures(tmp_path: Path) -> None:
    write_once(tmp_path)
    assert (tmp_path / "path.png").is_file()
    scenario = load_scenario(SCENARIOS / "waypoint-disc.yaml")
    run = simulate(scenario, "classic")
    write_run(tmp_path, run, compute_metrics(run), timing_metrics(run), None)
    assert not (tmp_path / "path.png").exists() and not (tmp_path / "path.svg").exists()


def test_an_interrupt_right_after_the_temporary_file_is_created_leaves_nothing(tmp_path, monkeypatch) -> None:
    import os

    target = tmp_path / "metrics.json"
    created = []

    def interrupted_fdopen(handle, *args, **kwargs):
        created.append([p.name for p in tmp_path.iterdir()])  # the temporary file exists now
        os.close(handle)
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fdopen", interrupted_fdopen)
    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, lambda f: f.write("{}"))
    assert len(created) == 1 and created[0][0].endswith(".tmp")
    assert list(tmp_path.iterdir()) == []
