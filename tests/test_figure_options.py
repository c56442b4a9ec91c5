"""Figures for papers: --format png,svg,pdf and --width one-column|two-column|screen on run, compare, batch,
basin and field; the layout travels with the jobs to the workers, and --resume reruns a run whose
chosen format is missing. Also: the time series of every run, deterministic."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from PIL import Image
from typer.testing import CliRunner

from apfcli.cli import app

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
OPEN_FIELD = SCENARIOS / "open-field.yaml"
CROSSING = SCENARIOS / "crossing-disc.yaml"
DPI = 130  # apfcli.plotting.figure_bytes

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def png_width(path: Path) -> int:
    with Image.open(io.BytesIO(path.read_bytes())) as image:
        return image.size[0]


def files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


def test_run_writes_the_time_series_and_reruns_give_the_same_bytes(tmp_path) -> None:
    for name in ("a", "b"):
        assert invoke("run", CROSSING, "-o", tmp_path / name).exit_code == 0
    folder = Path("crossing-disc") / "classic"
    assert {"timeseries.png", "timeseries.svg", "path.png", "path.svg", "discs.csv"} <= files(
        tmp_path / "a" / folder
    )
    for name in ("timeseries.png", "timeseries.svg", "path.png", "path.svg", "discs.csv", "trajectory.csv"):
        assert (tmp_path / "a" / folder / name).read_bytes() == (tmp_path / "b" / folder / name).read_bytes()
    assert png_width(tmp_path / "a" / folder / "timeseries.png") == 8 * DPI  # its own width on a screen


def test_format_pdf_writes_pdf_only_and_screen_is_todays_figures(tmp_path) -> None:
    result = invoke("run", CROSSING, "-o", tmp_path / "pdf", "--format", "pdf")
    assert result.exit_code == 0, result.output
    folder = tmp_path / "pdf" / "crossing-disc" / "classic"
    names = files(folder)
    assert {"path.pdf", "timeseries.pdf"} <= names
    assert not {n for n in names if n.endswith((".png", ".svg"))}
    assert (folder / "path.pdf").read_bytes().startswith(b"%PDF")
    # the defaults spelled out are the defaults: the same bytes as without the options
    assert invoke("run", OPEN_FIELD, "-o", tmp_path / "default").exit_code == 0
    spelled = ("--format", "png,svg", "--width", "screen")
    assert invoke("run", OPEN_FIELD, "-o", tmp_path / "spelled", *spelled).exit_code == 0
    for name in ("path.png", "path.svg", "timeseries.png", "timeseries.svg"):
        default = (tmp_path / "default" / "open-field" / "classic" / name).read_bytes()
        assert default == (tmp_path / "spelled" / "open-field" / "classic" / name).read_bytes(), name


@pytest.mark.parametrize(("width", "inches"), [("one-column", 3.5), ("two-column", 7.0), (None, 9.0)])
def test_width_sets_the_png_pixel_width(tmp_path, width, inches) -> None:
    args = ("--width", width) if width else ()
    assert invoke("run", OPEN_FIELD, "-o", tmp_path, "--format", "png", *args).exit_code == 0
    folder = tmp_path / "open-field" / "classic"
    assert png_width(folder / "path.png") == round(inches * DPI)
    assert png_width(folder / "timeseries.png") == round((inches if width else 8.0) * DPI)


@pytest.mark.parametrize(
    ("option", "value", "choices"),
    [
        ("--format", "png,gif", "png, svg, pdf"),
        ("--format", ",", "png, svg, pdf"),
        ("--width", "poster", "one-column, two-column, screen"),
    ],
)
@pytest.mark.parametrize("command", ["run", "compare", "batch", "basin", "field"])
def test_bad_values_exit_2_listing_the_choices_before_anything_is_written(
    tmp_path, command, option, value, choices
) -> None:
    result = invoke(command, OPEN_FIELD, "-o", tmp_path / "out", option, value)
    assert result.exit_code == 2, result.output
    assert f"error {option}:" in result.stderr and choices in result.stderr
    assert "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


def test_the_layout_travels_to_the_workers_and_resume_reruns_a_missing_format(tmp_path) -> None:
    out = tmp_path / "out"
    base = ("batch", OPEN_FIELD, CROSSING, "-o", out, "--plots", "-j", "2", "--width", "one-column")
    result = invoke(*base)
    assert result.exit_code == 0, result.output
    for scenario in ("open-field", "crossing-disc"):
        folder = out / scenario / "classic"
        assert png_width(folder / "path.png") == round(3.5 * DPI)  # rendered in a worker process
        assert png_width(folder / "timeseries.png") == round(3.5 * DPI)
        assert not (folder / "path.pdf").exists()
    # the same batch with a format more: each run lacks its PDFs, so it is run again
    result = invoke(*base, "--resume", "--format", "png,svg,pdf")
    assert result.exit_code == 0, result.output
    assert "resuming" not in result.stderr  # no run was complete: each is run again
    for scenario in ("open-field", "crossing-disc"):
        folder = out / scenario / "classic"
        assert {"path.pdf", "timeseries.pdf", "path.png", "path.svg"} <= files(folder)
    result = invoke(*base, "--resume", "--format", "png,svg,pdf")
    assert "resuming: 2 run(s) already done, 0 to run" in result.stderr
    # a missing file of a chosen format alone makes its run incomplete
    (out / "crossing-disc" / "classic" / "timeseries.pdf").unlink()
    result = invoke(*base, "--resume", "--format", "pdf")
    assert "resuming: 1 run(s) already done, 1 to run" in result.stderr
    assert (out / "crossing-disc" / "classic" / "timeseries.pdf").is_file()
    assert not (out / "crossing-disc" / "classic" / "path.png").exists()  # the rerun wrote its formats only


def test_compare_overlays_and_box_plots_honour_the_layout(tmp_path) -> None:
    out = tmp_path / "out"
    args = ("compare", OPEN_FIELD, CROSSING, "--planners", "classic,potential-flow", "-o", out, "-j", "1")
    result = invoke(*args, "--format", "pdf,png", "--width", "two-column")
    assert result.exit_code == 0, result.output
    for scenario in ("open-field", "crossing-disc"):
        names = files(out / scenario)
        assert {"compare.pdf", "compare.png"} <= names and "compare.svg" not in names
        assert png_width(out / scenario / "compare.png") == round(7.0 * DPI)
        assert {"path.pdf", "timeseries.pdf"} <= files(out / scenario / "potential-flow")
    assert {"aggregate.pdf", "aggregate.png"} <= files(out / "compare")
    assert png_width(out / "compare" / "aggregate.png") == round(7.0 * DPI)
    assert (out / "compare" / "aggregate.pdf").read_bytes().startswith(b"%PDF")


def test_basin_and_field_honour_the_layout(tmp_path) -> None:
    out = tmp_path / "out"
    result = invoke("basin", OPEN_FIELD, "--grid", "6", "-o", out, "--format", "pdf")
    assert result.exit_code == 0, result.output
    folder = out / "open-field" / "basin" / "classic"
    assert "basin.pdf" in files(folder) and "basin.png" not in files(folder)
    result = invoke("basin", OPEN_FIELD, "--grid", "6", "-o", out, "--width", "one-column")
    assert result.exit_code == 0, result.output
    assert png_width(folder / "basin.png") == round(3.5 * DPI)
    assert "basin.pdf" not in files(folder)  # the earlier PDF no longer matches: removed
    result = invoke("field", OPEN_FIELD, "-o", out, "--format", "pdf", "--resolution", "40")
    assert result.exit_code == 0, result.output
    assert "field.pdf" in files(out / "open-field" / "classic")


def test_the_library_refuses_a_bad_layout_before_any_run() -> None:
    from apfcli.app.common import RunOptions
    from apfcli.app.errors import AppError

    with pytest.raises(AppError, match="--width: unknown figure width 'poster'"):
        RunOptions(figure_width="poster")
    with pytest.raises(AppError, match="--format: unknown figure format"):
        RunOptions(figure_formats=("png", "tiff"))
    assert RunOptions(figure_formats=("pdf",)).figure_formats == ("pdf",)
