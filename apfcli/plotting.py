"""Paper-style figures with matplotlib's object API (Figure + Agg, no pyplot), saved deterministically.

The scene is drawn the way the papers draw it: the workspace walls, static obstacles filled, the region the
robot centre may not enter (obstacles inflated by the robot radius) dashed, moving discs at several instants
fading in with velocity arrows, targets numbered, the start, and the trajectory coloured by time with the
planner's escape modes highlighted and a collision marked.
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import (
    Figure,
)  # figures are drawn by the Agg canvas; pyplot and its backend are not used
from matplotlib.lines import Line2D
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Patch, Rectangle
from matplotlib.patches import Polygon as PolygonPatch

from apfcli.outputs import atomic_write
from apfcli.scenario import Scenario

OBSTACLE_FACE = "#9aa0a6"
OBSTACLE_EDGE = "#3c4043"
MOVING_COLOR = "#d93025"
TARGET_COLOR = "#1a73e8"
MODE_COLORS = {"vortex": "#f29900", "follow_wall": "#a142f4", "boot_point": "#e52592"}
# Planner colours never include the moving discs' red; line styles tell planners apart in print too.
PLANNER_COLORS = ("#1a73e8", "#188038", "#a142f4", "#f29900", "#12b5cb", "#e52592", "#5f6368", "#795548")
PLANNER_STYLES = ("-", "--", "-.", (0, (1, 1)), (0, (5, 1, 1, 1, 1, 1)), (0, (3, 1)), "-", "--")
_SVG_SALT = "apf"


def new_figure(scenario: Scenario, width: float = 9.0) -> tuple[Figure, object]:
    width = layout_width(width)
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    aspect = (ymax - ymin) / (xmax - xmin)
    # room for the legend below the axes: one column of entries on a narrow (one-column) figure
    height = min(max(width * aspect * 0.92 + (1.2 if width >= 5 else 2.4), 3.5), 12.0)
    figure = Figure(figsize=(width, height), layout="constrained")
    axes = figure.add_subplot()
    return figure, axes


def draw_scene(
    axes,
    scenario: Scenario,
    instants: Sequence[float] = (0.0,),
    *,
    show_inflation: bool = True,
    moving_labels: bool = True,
) -> None:
    """Workspace, static obstacles, moving discs at ``instants``, start and numbered targets."""
    from apfcli.world import World

    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    radius = scenario.robot.radius
    axes.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, lw=2.0, ec=OBSTACLE_EDGE))
    for _, circle in scenario.static_circles():
        axes.add_patch(CirclePatch(circle.center, circle.radius, fc=OBSTACLE_FACE, ec=OBSTACLE_EDGE, lw=1.0))
        if show_inflation:
            axes.add_patch(
                CirclePatch(
                    circle.center,
                    circle.radius + radius,
                    fill=False,
                    ec=OBSTACLE_EDGE,
                    lw=0.6,
                    ls=(0, (3, 3)),
                    alpha=0.6,
                )
            )
    for _, points in scenario.static_polygons():
        axes.add_patch(PolygonPatch(points, closed=True, fc=OBSTACLE_FACE, ec=OBSTACLE_EDGE, lw=1.0))
    if show_inflation and scenario.static_polygons():
        from shapely.geometry import Polygon as ShapelyPolygon

        for _, points in scenario.static_polygons():
            outline = np.asarray(ShapelyPolygon(points).buffer(radius, quad_segs=8).exterior.coords)
            axes.plot(outline[:, 0], outline[:, 1], color=OBSTACLE_EDGE, lw=0.6, ls=(0, (3, 3)), alpha=0.6)

    world = World(scenario)
    if world.moving.count:
        times = np.asarray(instants, dtype=float)
        track_t = np.linspace(0.0, max(float(times.max()), 1e-9), 200)
        track = np.array([world.moving.positions(t) for t in track_t])  # (T, M, 2)
        for m in range(world.moving.count):
            axes.plot(track[:, m, 0], track[:, m, 1], color=MOVING_COLOR, lw=0.8, ls=":", alpha=0.7)
        span = max(xmax - xmin, ymax - ymin)
        for k, t in enumerate(times):
            alpha = 0.15 + 0.55 * (k + 1) / len(times)
            positions, velocities = world.moving.state(float(t))
            for m in range(world.moving.count):
                axes.add_patch(
                    CirclePatch(
                        positions[m],
                        world.moving.radii[m],
                        fc=MOVING_COLOR,
                        ec=MOVING_COLOR,
                        alpha=alpha,
                        lw=0.8,
                    )
                )
                speed = float(np.hypot(*velocities[m]))
                if speed > 1e-9:
                    arrow = velocities[m] / speed * min(max(speed * 1.5, 0.04 * span), 0.12 * span)
                    axes.annotate(
                        "",
                        xy=positions[m] + arrow,
                        xytext=positions[m],
                        arrowprops={"arrowstyle": "->", "color": MOVING_COLOR, "alpha": alpha, "lw": 1.2},
                    )
            if moving_labels and k == len(times) - 1 and len(times) > 1:
                for m in range(world.moving.count):
                    axes.annotate(
                        f"t={t:.0f}s",
                        positions[m],
                        xytext=(4, -10),
                        textcoords="offset points",
                        fontsize=7,
                        color=MOVING_COLOR,
                    )

    start = scenario.robot.start
    axes.add_patch(CirclePatch(start, radius, fill=False, ec="black", lw=1.0))
    axes.plot(*start, marker="s", color="black", ms=5, ls="none")
    for index, target in enumerate(scenario.targets):
        last = index == len(scenario.targets) - 1
        tolerance = scenario.target_tolerance(index)
        axes.add_patch(CirclePatch(target.position, tolerance, fill=False, ec=TARGET_COLOR, lw=0.8, ls="--"))
        axes.plot(
            *target.position, marker="*" if last else "o", color=TARGET_COLOR, ms=12 if last else 6, ls="none"
        )
        label = target.name or (f"T{index + 1}" if len(scenario.targets) > 1 else "goal")
        axes.annotate(
            label,
            target.position,
            xytext=(5, 5),
            textcoords="offset points",
            fontsize=9,
            color=TARGET_COLOR,
            fontweight="bold",
        )
    margin = 0.02 * max(xmax - xmin, ymax - ymin)
    axes.set_xlim(xmin - margin, xmax + margin)
    axes.set_ylim(ymin - margin, ymax + margin)
    axes.set_aspect("equal")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.grid(True, lw=0.3, alpha=0.5)


def scene_legend_handles(scenario: Scenario) -> list:
    handles = [
        Patch(fc=OBSTACLE_FACE, ec=OBSTACLE_EDGE, label="static obstacle"),
        Line2D([], [], color=OBSTACLE_EDGE, lw=0.6, ls=(0, (3, 3)), label="inflated by robot radius"),
        Line2D([], [], marker="s", color="black", ls="none", label="start"),
        Line2D([], [], marker="*", color=TARGET_COLOR, ms=10, ls="none", label="targets (numbered)"),
    ]
    if scenario.moving_discs():
        handles.insert(2, Patch(fc=MOVING_COLOR, alpha=0.5, label="moving disc (fading in over time)"))
    return handles


def instants_for(duration: float, count: int = 4) -> list[float]:
    return list(np.linspace(0.0, max(duration, 0.0), count)) if duration > 0 else [0.0]


def path_figure(
    run, metrics: dict, reference_points: np.ndarray | None = None, straightened: np.ndarray | None = None
) -> Figure:
    """The figure of one run (path.png / path.svg)."""
    scenario = run.scenario
    figure, axes = new_figure(scenario)
    instants = instants_for(float(run.t[-1]))
    draw_scene(axes, scenario, instants)
    handles = scene_legend_handles(scenario)
    if scenario.moving_discs():
        # The robot at the instants the moving discs are drawn, so that encounters can be read off the plot.
        for k, t in enumerate(instants):
            index = min(int(np.searchsorted(run.t, t)), len(run.t) - 1)
            alpha = 0.15 + 0.55 * (k + 1) / len(instants)
            axes.add_patch(
                CirclePatch(
                    (run.x[index], run.y[index]),
                    scenario.robot.radius,
                    fill=False,
                    ec="black",
                    lw=1.0,
                    alpha=alpha,
                )
            )
        handles.append(
            Line2D([], [], marker="o", mfc="none", mec="black", ls="none", label="robot at the same instants")
        )

    if reference_points is not None and len(reference_points) > 1:
        axes.plot(reference_points[:, 0], reference_points[:, 1], color="#5f6368", lw=0.9, ls=(0, (1, 2)))
        handles.append(
            Line2D([], [], color="#5f6368", lw=0.9, ls=(0, (1, 2)), label="shortest path (reference)")
        )

    positions = run.positions
    modes = np.array(run.mode)
    for mode, color in MODE_COLORS.items():
        mask = modes == mode
        if mask.any():
            segments = _segments(positions, mask)
            axes.add_collection(
                LineCollection(segments, colors=color, linewidths=7, alpha=0.3, capstyle="round")
            )
            handles.append(Line2D([], [], color=color, lw=6, alpha=0.35, label=f"mode: {mode}"))
    if len(positions) > 1:
        segments = np.stack([positions[:-1], positions[1:]], axis=1)
        lines = LineCollection(segments, cmap="viridis", linewidths=2.0)
        lines.set_array(run.t[1:])
        axes.add_collection(lines)
        colorbar = figure.colorbar(
            lines, ax=axes, shrink=0.8 if figure.get_figwidth() >= 5 else 0.45, pad=0.01
        )
        colorbar.set_label("time (s)")
    handles.append(
        Line2D([], [], color=matplotlib.colormaps["viridis"](0.6), lw=2, label=f"path ({run.planner_name})")
    )

    if straightened is not None and len(straightened) > 1:
        axes.plot(straightened[:, 0], straightened[:, 1], color="black", lw=1.4, ls="--")
        handles.append(Line2D([], [], color="black", lw=1.4, ls="--", label="straightened path"))

    end = positions[-1]
    axes.add_patch(CirclePatch(end, scenario.robot.radius, fc="#188038", ec="black", lw=0.8, alpha=0.8))
    if run.collision is not None:
        axes.plot(
            *run.collision.position, marker="X", color="#d93025", ms=14, mec="black", ls="none", zorder=5
        )
        axes.annotate(
            f"collision: {run.collision.obstacle}\nt = {run.collision.t:.2f} s",
            run.collision.position,
            xytext=(10, 10),
            textcoords="offset points",
            fontsize=8,
            color="#d93025",
            bbox={"fc": "white", "ec": "#d93025", "alpha": 0.85},
        )
        handles.append(
            Line2D([], [], marker="X", color="#d93025", mec="black", ms=10, ls="none", label="collision")
        )

    axes.set_title(_title(run, metrics))
    axes.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(0.0, -0.09),
        ncol=legend_columns(figure, 3),
        frameon=False,
    )
    return figure


def _title(run, metrics: dict) -> str:
    ratio = metrics.get("path_length_ratio")
    ratio_text = f" (×{ratio:.2f} shortest)" if ratio is not None else ""
    return (
        f"{run.scenario.name} — {run.planner_name}: {run.status.upper()}"
        f" — {metrics['targets_reached']}/{metrics['targets_total']} targets\n"
        f"t = {metrics['time']:.1f} s, path {metrics['path_length']:.2f} m{ratio_text}, "
        f"min clearance {metrics['min_clearance']:.3f} m"
    )


def _segments(positions: np.ndarray, mask: np.ndarray) -> np.ndarray:
    keep = mask[:-1] & mask[1:]
    return np.stack([positions[:-1][keep], positions[1:][keep]], axis=1)


FORMATS = ("png", "svg", "pdf")
# Fixed metadata per format: no dates, no versions, so that reruns give identical bytes.
_METADATA = {
    "png": {"Software": None},
    "svg": {"Date": None, "Creator": None},
    "pdf": {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None},
}
# Figure widths (inches): a screen, a paper's full text width, one column of a two-column paper.
WIDTHS = {"screen": 9.0, "two-column": 7.0, "one-column": 3.5}
_layout = {"width": None, "formats": ("png", "svg")}


@contextmanager
def figure_layout(width: str = "screen", formats: Sequence[str] = ("png", "svg")) -> Iterator[None]:
    """Figures built and saved inside are ``width`` wide (a name of :data:`WIDTHS`) with fonts that stay
    legible at that width, and are saved in ``formats`` (of :data:`FORMATS`). ``screen`` is the figures
    as they always were: each its own width, matplotlib's fonts."""
    if width not in WIDTHS:
        raise ValueError(f"unknown figure width {width!r}; use one of {', '.join(WIDTHS)}")
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise ValueError(
            f"unknown figure format(s) {', '.join(unknown) or '(none)'}; use {', '.join(FORMATS)}"
        )
    inches = WIDTHS[width]
    scale = min(1.0, 0.35 + 0.65 * inches / WIDTHS["screen"])  # 3.5 in: fonts at 60 %, never below 6 pt
    fonts = {key: max(6.0, 10.0 * scale) for key in ("font.size", "axes.titlesize", "axes.labelsize")}
    fonts.update(
        {key: max(5.5, 8.0 * scale) for key in ("xtick.labelsize", "ytick.labelsize", "legend.fontsize")}
    )
    if width == "screen":  # today's figures, byte for byte
        fonts = {}
    previous = dict(_layout)
    _layout.update(width=None if width == "screen" else inches, formats=tuple(formats))
    try:
        with matplotlib.rc_context(fonts):
            yield
    finally:
        _layout.update(previous)


def legend_columns(figure: Figure, wide: int) -> int:
    """``wide`` legend columns on a screen-wide figure, one on a one-column figure."""
    return wide if figure.get_figwidth() >= 5 else 1


def layout_width(default: float) -> float:
    """The width to build a figure at: the layout's, else the figure's own default."""
    return _layout["width"] or default


def figure_bytes(figure: Figure, dpi: int = 130, formats: Sequence[str] | None = None) -> dict[str, bytes]:
    """The figure's bytes per format (the layout's formats by default, PNG and SVG) with fixed metadata,
    so that reruns give identical SVG and PDF bytes."""
    out = {}
    for fmt in formats or _layout["formats"]:
        buffer = io.BytesIO()
        with matplotlib.rc_context({"svg.hashsalt": _SVG_SALT, "svg.fonttype": "path", "pdf.fonttype": 42}):
            figure.savefig(buffer, format=fmt, dpi=dpi, metadata=_METADATA[fmt])
        out[fmt] = buffer.getvalue()
    return out


def render_path(
    run, metrics: dict, reference_points: np.ndarray | None = None, straightened: np.ndarray | None = None
) -> dict[str, bytes]:
    """path.png and path.svg of a run, as bytes (rendered wherever the run happened)."""
    return figure_bytes(path_figure(run, metrics, reference_points, straightened))


def save_figure(figure: Figure, stem: Path) -> list[Path]:
    """Write ``stem`` in the layout's formats (PNG and SVG by default) atomically, and remove the stem's
    files of the other formats (an earlier command's, which would no longer match); returns the paths."""
    images = figure_bytes(figure)
    for fmt in FORMATS:
        if fmt not in images:
            stem.with_suffix(f".{fmt}").unlink(missing_ok=True)
    return write_figure_bytes(images, stem)


def write_figure_bytes(images: dict[str, bytes], stem: Path) -> list[Path]:
    paths = []
    for fmt, data in images.items():
        path = stem.with_suffix(f".{fmt}")
        atomic_write(path, lambda f, data=data: f.write(data), binary=True)
        paths.append(path)
    return paths


# ---------------------------------------------------------------------------------------------------------
# apf compare: all planners' paths over one scene, and the per-planner aggregate over many scenes

STATUS_MARKERS = {"reached": "o", "collision": "X", "stuck": "s", "timeout": "D"}


def compare_figure(
    scenario: Scenario,
    runs: Sequence,
    metrics: Sequence[dict],
    reference_points: np.ndarray | None = None,
    straightened: Sequence[np.ndarray | None] | None = None,
) -> Figure:
    """Every planner's path over the same scene, one colour and line style per planner, the end marked
    by status, numbered markers on every path at the instants the moving discs are drawn (so that who
    passed where when can be read off), and straightened paths dashed."""
    figure, axes = new_figure(scenario)
    duration = max(float(run.t[-1]) for run in runs) if runs else 0.0
    instants = instants_for(duration)
    draw_scene(axes, scenario, instants)
    handles = scene_legend_handles(scenario)
    if reference_points is not None and len(reference_points) > 1:
        axes.plot(reference_points[:, 0], reference_points[:, 1], color="#5f6368", lw=0.9, ls=(0, (1, 2)))
        handles.append(
            Line2D([], [], color="#5f6368", lw=0.9, ls=(0, (1, 2)), label="shortest path (reference)")
        )
    timed = bool(scenario.moving_discs()) and len(instants) > 1
    for k, (run, m) in enumerate(zip(runs, metrics, strict=True)):
        color = PLANNER_COLORS[k % len(PLANNER_COLORS)]
        style = PLANNER_STYLES[k % len(PLANNER_STYLES)]
        axes.plot(run.x, run.y, color=color, lw=1.8, ls=style, alpha=0.9)
        if timed:
            for number, t in enumerate(instants):
                if t > float(run.t[-1]) + 1e-9:
                    break
                index = min(int(np.searchsorted(run.t, t)), len(run.t) - 1)
                axes.plot(
                    run.x[index],
                    run.y[index],
                    marker="o",
                    ms=4.5,
                    color=color,
                    mec="black",
                    mew=0.5,
                    ls="none",
                    zorder=4,
                )
                axes.annotate(
                    str(number),
                    (run.x[index], run.y[index]),
                    xytext=(3, 3),
                    textcoords="offset points",
                    fontsize=6,
                    color=color,
                )
        lines = straightened[k] if straightened is not None and k < len(straightened) else None
        if lines is not None and len(lines) > 1:
            axes.plot(lines[:, 0], lines[:, 1], color=color, lw=1.1, ls=(0, (4, 2)), alpha=0.8)
        marker = STATUS_MARKERS.get(run.status, "o")
        axes.plot(run.x[-1], run.y[-1], marker=marker, color=color, mec="black", ms=9, ls="none", zorder=5)
        ratio = m.get("path_length_ratio")
        ratio_text = f", ×{ratio:.2f}" if ratio is not None and run.reached else ""
        label = f"{run.planner_name}: {run.status} ({m['path_length']:.1f} m{ratio_text})"
        handles.append(Line2D([], [], color=color, lw=1.8, ls=style, marker=marker, mec="black", label=label))
    if timed:
        times = ", ".join(f"{n}: {t:.0f} s" for n, t in enumerate(instants))
        handles.append(
            Line2D([], [], marker="o", color="black", ms=4.5, ls="none", label=f"robots and discs at {times}")
        )
    if straightened is not None and any(p is not None and len(p) > 1 for p in straightened):
        handles.append(Line2D([], [], color="black", lw=1.1, ls=(0, (4, 2)), label="straightened path"))
    axes.set_title(f"{scenario.name} — {len(runs)} planner(s) compared")
    axes.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(0.0, -0.09),
        ncol=legend_columns(figure, 2),
        frameon=False,
    )
    return figure


AGGREGATE_METRICS = (
    ("path_length_ratio", "path length / shortest", True),
    ("time", "time (s)", True),
    ("min_clearance", "min clearance (m)", False),
    ("smoothness", "smoothness (deg/m)", True),
)  # wall-clock costs are left out: the figure depends only on the runs, so reruns give the same SVG


STATUS_COLORS = {"reached": "#188038", "stuck": "#f29900", "timeout": "#fdd663", "collision": "#d93025"}


def aggregate_figure(rows: Sequence[dict]) -> Figure:
    """Planner Arena style: the share of each status per planner (stacked), then box plots of the numeric
    metrics per planner with every run drawn as a point and n written under each box.

    Path-length ratio, time and smoothness are over successful runs; clearance over all runs. The points'
    horizontal jitter is a fixed function of their order, so reruns give the same bytes.
    """
    planners = list(dict.fromkeys(row["planner"] for row in rows))
    width = layout_width(3.0 * (len(AGGREGATE_METRICS) + 1))
    figure = Figure(figsize=(width, 4.2 * min(1.0, width / 15.0) ** 0.3), layout="constrained")
    axes_list = figure.subplots(1, len(AGGREGATE_METRICS) + 1)
    colors = [PLANNER_COLORS[k % len(PLANNER_COLORS)] for k in range(len(planners))]
    status_axes = axes_list[0]
    bottoms = np.zeros(len(planners))
    counts = [sum(1 for row in rows if row["planner"] == planner) for planner in planners]
    for status, color in STATUS_COLORS.items():
        shares = np.array(
            [
                100.0
                * sum(1 for row in rows if row["planner"] == planner and row["status"] == status)
                / max(n, 1)
                for planner, n in zip(planners, counts, strict=True)
            ]
        )
        status_axes.bar(range(len(planners)), shares, bottom=bottoms, color=color, label=status, width=0.7)
        bottoms += shares
    for k, n in enumerate(counts):
        status_axes.annotate(f"n={n}", (k, 100.0), ha="center", va="bottom", fontsize=7)
    status_axes.set_ylim(0, 112)
    status_axes.set_title("outcome (% of runs)")
    status_axes.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=2, frameon=False)
    for axes, (key, title, successes_only) in zip(axes_list[1:], AGGREGATE_METRICS, strict=True):
        data = []
        for planner in planners:
            values = [
                row[key]
                for row in rows
                if row["planner"] == planner and (row["reached"] or not successes_only)
            ]
            data.append([v for v in values if v is not None and np.isfinite(v)])
        positions = [k for k, values in enumerate(data) if values]
        if positions:
            boxes = axes.boxplot(
                [data[k] for k in positions],
                positions=positions,
                widths=0.6,
                patch_artist=True,
                medianprops={"color": "black"},
                showfliers=False,  # every point is drawn below
            )
            for patch, k in zip(boxes["boxes"], positions, strict=True):
                patch.set_facecolor(colors[k])
                patch.set_alpha(0.45)
            for k in positions:
                values = np.asarray(data[k])
                jitter = 0.18 * (((np.arange(len(values)) * 0.618034) % 1.0) - 0.5)
                axes.plot(k + jitter, values, "o", ms=2.5, color=colors[k], mec="black", mew=0.3, ls="none")
        low, high = axes.get_ylim()
        for k, values in enumerate(data):
            axes.annotate(
                f"n={len(values)}",
                (k, low),
                xytext=(0, 2),
                textcoords="offset points",
                ha="center",
                fontsize=6,
            )
        axes.set_ylim(low, high)
        axes.set_title(title + (" (successes)" if successes_only else ""))
    for axes in axes_list:
        axes.set_xticks(range(len(planners)), planners, rotation=30, ha="right")
        axes.set_xlim(-0.6, len(planners) - 0.4)
        axes.grid(True, axis="y", lw=0.3, alpha=0.5)
    return figure


# ---------------------------------------------------------------------------------------------------------
# Animation


def animate(
    scenario: Scenario, runs: Sequence, path: Path, fps: int = 10, max_frames: int = 150, dpi: int = 72
) -> Path:
    """A GIF of the run(s): robots with their trails, moving discs and targets over time (Pillow writer).

    Frames are sampled evenly in simulated time; the bytes depend only on the runs, so reruns match.
    """
    import os
    import tempfile

    from matplotlib.animation import FuncAnimation, PillowWriter

    from apfcli.world import World

    world = World(scenario)
    duration = max(float(run.t[-1]) for run in runs)
    frames = max(2, min(max_frames, int(duration * fps) + 1))
    times = np.linspace(0.0, duration, frames)
    figure, axes = new_figure(scenario, width=7.0)
    draw_scene(axes, scenario, (0.0,), moving_labels=False)
    for patch in list(axes.patches):  # moving discs are redrawn each frame
        if patch.get_facecolor()[:3] == matplotlib.colors.to_rgb(MOVING_COLOR):
            patch.remove()
    for text in list(axes.texts):
        if text.get_text() == "":
            text.remove()
    disc_patches = [
        CirclePatch((0, 0), r, fc=MOVING_COLOR, ec=MOVING_COLOR, alpha=0.7) for r in world.moving.radii
    ]
    for patch in disc_patches:
        axes.add_patch(patch)
    robots, trails = [], []
    for k, run in enumerate(runs):
        color = PLANNER_COLORS[k % len(PLANNER_COLORS)]
        (trail,) = axes.plot([], [], color=color, lw=1.6, label=run.planner_name)
        robot = CirclePatch((run.x[0], run.y[0]), scenario.robot.radius, fc=color, ec="black", lw=0.8)
        axes.add_patch(robot)
        robots.append(robot)
        trails.append(trail)
    clock = axes.set_title("", fontsize=10)
    if len(runs) > 1:
        axes.legend(loc="upper left", fontsize=8)

    def draw(frame: int) -> list:
        t = times[frame]
        positions = world.moving.positions(float(t))
        for patch, centre in zip(disc_patches, positions, strict=True):
            patch.center = centre
        for run, robot, trail in zip(runs, robots, trails, strict=True):
            index = min(int(np.searchsorted(run.t, t, side="right")) - 1, len(run.t) - 1)
            robot.center = (run.x[index], run.y[index])
            trail.set_data(run.x[: index + 1], run.y[: index + 1])
        clock.set_text(f"{scenario.name}   t = {t:5.1f} s")
        return [*disc_patches, *robots, *trails, clock]

    animation = FuncAnimation(figure, draw, frames=frames, blit=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".gif", dir=path.parent)
    os.close(handle)
    try:
        animation.save(temporary, writer=PillowWriter(fps=fps), dpi=dpi)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


# ---------------------------------------------------------------------------------------------------------
# apf field: a planner's velocity field as streamlines (the paper's Fig. 1)


def stagnation_points(
    xs: np.ndarray, ys: np.ndarray, u: np.ma.MaskedArray, v: np.ma.MaskedArray
) -> tuple[np.ndarray, np.ndarray]:
    """Grid points next to which the flow comes to rest, and whether each is a saddle.

    A point counts when its speed is the least of its 3 x 3 neighbourhood and the flow's direction turns
    by a whole turn along the ring of its 8 neighbours (the Poincaré index of the zero inside): +1 for a
    node (a sink, a source or a centre), -1 for a saddle. A uniform stream's minima turn by nothing and are
    left out, whatever the grid's resolution.
    """
    speed = np.ma.filled(np.hypot(u, v), np.inf)
    angle = np.arctan2(np.ma.filled(v, np.nan), np.ma.filled(u, np.nan))
    height, width = speed.shape
    ring = [
        (-1, -1),
        (-1, 0),
        (-1, 1),
        (0, 1),
        (1, 1),
        (1, 0),
        (1, -1),
        (0, -1),
    ]  # counter-clockwise in (y, x)

    def shifted(array: np.ndarray, dy: int, dx: int) -> np.ndarray:
        return array[1 + dy : height - 1 + dy, 1 + dx : width - 1 + dx]

    inner = speed[1:-1, 1:-1]
    neighbours = np.stack([shifted(speed, dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx])
    minimum = (inner <= neighbours.min(axis=0)) & np.isfinite(neighbours).all(axis=0) & np.isfinite(inner)
    angles = [shifted(angle, dy, dx) for dy, dx in ring]
    following = angles[1:] + angles[:1]
    turn = sum(np.mod(b - a + np.pi, 2 * np.pi) - np.pi for a, b in zip(angles, following, strict=True))
    index = np.rint(np.nan_to_num(turn, nan=0.0) / (2 * np.pi)).astype(int)
    rows, cols = np.nonzero(minimum & (index != 0))
    # Neighbouring points can tie round one zero (equal speeds by symmetry): keep the slowest of each group.
    spacing = 1.5 * max(abs(xs[1] - xs[0]), abs(ys[1] - ys[0]))
    kept: list[int] = []
    for k in np.argsort(inner[rows, cols], kind="stable"):
        if all(abs(xs[cols[k]] - xs[cols[j]]) + abs(ys[rows[k]] - ys[rows[j]]) > spacing for j in kept):
            kept.append(int(k))
    rows, cols = rows[kept], cols[kept]
    points = np.column_stack([xs[cols + 1], ys[rows + 1]])
    return points, index[rows, cols] < 0


def field_figure(
    scenario: Scenario,
    planner,
    t: float = 0.0,
    target_index: int = 0,
    *,
    resolution: int = 160,
    arrows: bool = False,
    path: np.ndarray | None = None,
    bodies: bool = False,
) -> Figure:
    """Streamlines of the planner's field over the scene at time ``t`` for target ``target_index``,
    coloured by log10 of the underlying flow speed (:meth:`Planner.flow_velocity`: for potential-flow the
    fluid's own speed, which spans decades, not the commanded speed, which is saturated almost
    everywhere), obstacles masked, stagnation points (nodes) and saddles marked; ``bodies`` draws the
    obstacle model as the planner sees it (panels, merged ellipses); the robot's path on top when given."""
    from matplotlib.colors import Normalize

    from apfcli.world import World

    world = World(scenario)
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    nx = resolution
    ny = max(int(round(resolution * (ymax - ymin) / (xmax - xmin))), 20)
    xs, ys = np.linspace(xmin, xmax, nx), np.linspace(ymin, ymax, ny)
    grid_x, grid_y = np.meshgrid(xs, ys)
    points = np.column_stack([grid_x.ravel(), grid_y.ravel()])
    # Masked: where the planner's own inflated obstacles are (the robot centre never goes there by design).
    inflation = getattr(planner, "inflation", world.robot_radius)
    inside = world.clearance(points, t) + world.robot_radius - inflation <= 0
    free = ~inside
    flow = np.full_like(points, np.nan)
    flow[free] = planner.flow_velocity(points[free], t, target_index)
    u = np.ma.masked_invalid(flow[:, 0].reshape(ny, nx))
    v = np.ma.masked_invalid(flow[:, 1].reshape(ny, nx))
    speed = np.hypot(u, v)
    log_speed = np.ma.log10(np.ma.maximum(speed, 1e-9))

    figure, axes = new_figure(scenario)
    # The flow's speed spans decades (0 at stagnation points, large at the sink and near obstacles for
    # classic's repulsion): the colour scale covers the bulk of it, from the 2nd to the 98th percentile.
    finite = log_speed.compressed()
    low, high = np.percentile(finite, [2, 98]) if finite.size else (0.0, 1.0)
    lines = axes.streamplot(
        xs,
        ys,
        u,
        v,
        color=log_speed,
        cmap="plasma",
        norm=Normalize(float(low), float(max(high, low + 1e-6))),
        density=1.8,
        linewidth=0.7,
        arrowsize=0.8,
        broken_streamlines=True,
    )
    colorbar = figure.colorbar(lines.lines, ax=axes, shrink=0.8, pad=0.01)
    colorbar.set_label("log10 flow speed")
    if arrows:
        step = max(nx // 28, 1)
        norm = np.ma.maximum(speed, 1e-12)
        axes.quiver(
            grid_x[::step, ::step],
            grid_y[::step, ::step],
            (u / norm)[::step, ::step],
            (v / norm)[::step, ::step],
            color="#202124",
            alpha=0.55,
            scale=45,
            width=0.0022,
        )
    rest, saddle = stagnation_points(xs, ys, u, v)
    draw_scene(axes, scenario, (t,), moving_labels=False)
    target = scenario.targets[target_index].position
    axes.plot(*target, marker="*", color="#188038", ms=18, mec="black", ls="none", zorder=6)
    if len(rest):
        axes.plot(*rest[~saddle].T, marker="o", ms=6, mfc="white", mec="black", ls="none", zorder=7)
        axes.plot(*rest[saddle].T, marker="X", ms=7, color="black", mec="white", mew=0.6, ls="none", zorder=7)
    if bodies:
        for outline in planner.model_outlines():
            axes.plot(outline[:, 0], outline[:, 1], color="#12b5cb", lw=1.0, zorder=5)
    handles = scene_legend_handles(scenario)
    if (~saddle).any():
        handles.append(
            Line2D([], [], marker="o", mfc="white", mec="black", ls="none", label="stagnation point")
        )
    if saddle.any():
        handles.append(Line2D([], [], marker="X", color="black", mec="white", ls="none", label="saddle"))
    if bodies and planner.model_outlines():
        handles.append(Line2D([], [], color="#12b5cb", lw=1.0, label="the planner's obstacle model"))
    handles.append(
        Line2D(
            [],
            [],
            marker="*",
            color="#188038",
            mec="black",
            ms=12,
            ls="none",
            label=f"active target T{target_index + 1}",
        )
    )
    if path is not None and len(path) > 1:
        axes.plot(path[:, 0], path[:, 1], color="black", lw=1.6)
        handles.append(Line2D([], [], color="black", lw=1.6, label="robot path (from the last run)"))
    axes.set_title(f"{scenario.name} — {planner.name} velocity field at t = {t:g} s", fontsize=10)
    axes.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(0.0, -0.09),
        ncol=legend_columns(figure, 3),
        fontsize=8,
        frameon=False,
    )
    return figure


# ---------------------------------------------------------------------------------------------------------
# apf basin: outcome maps

BASIN_COLORS = {
    "stuck": "#f29900",
    "timeout": "#fdd663",
    "collision": "#d93025",
    "blocked": "#5f6368",
}


def basin_figure(basins: Sequence) -> Figure:
    """One panel per planner: every start cell coloured by its outcome, reached cells shaded by the time
    to the goal (one shared scale), the scene on top, the scenario's own start marked, and a legend with
    counts and percentages (of the starts that were run)."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap, Normalize

    scenario = basins[0].scenario
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    panels = len(basins)
    width = layout_width(6.4 * min(panels, 3))
    rows = math.ceil(panels / 3)
    aspect = (ymax - ymin) / (xmax - xmin)
    figure = Figure(
        figsize=(width, rows * (width / min(panels, 3) * 0.875 * aspect + 1.5)), layout="constrained"
    )
    reached_times = np.concatenate([b.time[b.status == "reached"] for b in basins])
    top = float(reached_times.max()) if len(reached_times) else 1.0
    norm = Normalize(vmin=0.0, vmax=max(top, 1e-9))
    # dark green: quick to the goal; light green (never white, which would read as empty): slow
    cmap = ListedColormap(colormaps["Greens"](np.linspace(0.95, 0.3, 256)))
    axes_list = []
    for k, result in enumerate(basins):
        axes = figure.add_subplot(rows, min(panels, 3), k + 1)
        axes_list.append(axes)
        if result.grid is not None:
            columns, grid_rows = result.grid
            image = np.ones((grid_rows, columns, 4))
            status = result.status.reshape(grid_rows, columns)
            times = result.time.reshape(grid_rows, columns)
            reached = status == "reached"
            image[reached] = cmap(norm(np.where(reached, times, 0.0)))[reached]
            for outcome, color in BASIN_COLORS.items():
                image[status == outcome] = matplotlib.colors.to_rgba(color)
            axes.imshow(
                image, origin="lower", extent=(xmin, xmax, ymin, ymax), interpolation="nearest", zorder=0
            )
        else:
            colors = [
                cmap(norm(t)) if s == "reached" else BASIN_COLORS.get(s, "#000000")
                for s, t in zip(result.status, result.time, strict=True)
            ]
            axes.scatter(result.starts[:, 0], result.starts[:, 1], c=colors, s=12, marker="s", zorder=1)
        draw_scene(axes, scenario, (0.0,), show_inflation=False, moving_labels=False)
        counts = result.counts()
        run = len(result.status) - counts["blocked"]
        handles = []
        for outcome in ("reached", "stuck", "timeout", "collision", "blocked"):
            share = f" ({counts[outcome] / run:.0%})" if run and outcome != "blocked" else ""
            color = cmap(0.35) if outcome == "reached" else BASIN_COLORS[outcome]
            handles.append(Patch(fc=color, ec="none", label=f"{outcome}: {counts[outcome]}{share}"))
        axes.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(0.0, -0.1),
            ncol=legend_columns(figure, 3) if panels == 1 else 3,
            fontsize=8,
            frameon=False,
        )
        axes.set_title(f"{result.planner}: {counts['reached']} of {run} starts reach the goal", fontsize=10)
    mappable = matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap)
    figure.colorbar(mappable, ax=axes_list, shrink=0.6, label="time to goal (s), reached starts")
    figure.suptitle(f"{scenario.name}: outcome by start", fontsize=11)
    return figure


# ---------------------------------------------------------------------------------------------------------
# time series of one run (timeseries.png / timeseries.svg)


def timeseries_figure(run, width: float = 8.0) -> Figure:
    """Speed (commanded and applied), static and moving clearance, and time to collision against time,
    with the target arrivals and the escape modes marked (docs/metrics.md defines each series)."""
    from apfcli.engine.world import World
    from apfcli.metrics import time_to_collision, velocities

    scenario = run.scenario
    world = World(scenario)
    moving = world.moving.count > 0
    panels = 3 if moving else 2
    width = layout_width(width)
    figure = Figure(
        figsize=(width, (1.9 * panels + 0.6) * min(1.0, width / 8.0) ** 0.5), layout="constrained"
    )
    axes = figure.subplots(panels, 1, sharex=True)
    t = run.t
    speed_axes, clearance_axes = axes[0], axes[1]
    narrow = figure.get_figwidth() < 5  # one column of a paper: legends inside, fonts of the layout
    small = max(5.5, 7.0 * matplotlib.rcParams["font.size"] / 10.0) if narrow else 7
    max_speed = scenario.robot.max_speed
    if run.commanded is not None:
        commanded = np.hypot(run.commanded[1:, 0], run.commanded[1:, 1])
        # A planner may ask for many times what the robot can do (classic's attraction grows with the
        # distance): the axis stops above max_speed so that the applied speed stays readable.
        clipped = commanded.max(initial=0.0) > 1.3 * max_speed
        label = "commanded (cut at the top)" if clipped else "commanded"
        speed_axes.step(t[1:], commanded, where="pre", color="#5f6368", lw=1.0, ls="--", label=label)
        if clipped:
            speed_axes.set_ylim(0.0, 1.3 * max_speed)
    speed_axes.plot(t, run.speed, color="#1a73e8", lw=1.4, label="applied")
    speed_axes.axhline(max_speed, color="black", lw=0.6, ls=":", label="max_speed")
    speed_axes.set_ylabel("speed (m/s)")
    static = world.static.min_distance(run.positions) - scenario.robot.radius
    clearance_axes.plot(t, static, color="#3c4043", lw=1.4, label="static")
    if moving:
        if run.discs is not None:  # the discs as the simulator used them (discs.csv)
            centres, disc_velocity = run.discs[..., :2], run.discs[..., 2:]
        else:
            states = [world.moving.state(float(v)) for v in t]
            centres = np.stack([c for c, _ in states])
            disc_velocity = np.stack([v for _, v in states])
        gap = run.positions[:, None, :] - centres
        contact = world.moving.radii + scenario.robot.radius
        clearance_axes.plot(
            t,
            (np.hypot(gap[..., 0], gap[..., 1]) - contact).min(axis=1),
            color=MOVING_COLOR,
            lw=1.4,
            label="moving discs",
        )
        ttc = time_to_collision(gap, velocities(run)[:, None, :] - disc_velocity, contact).min(axis=1)
        axes[2].plot(t, np.where(np.isfinite(ttc), ttc, np.nan), color=MOVING_COLOR, lw=1.2)
        axes[2].set_ylabel("time to collision (s)")
        axes[2].set_yscale("log")
    clearance_axes.axhline(0.0, color="black", lw=0.6)
    clearance_axes.set_ylabel("clearance (m)")
    modes = np.array(run.mode)
    escaping = np.array([mode in run.escape_modes for mode in modes])
    for ax in axes:
        if escaping.any():
            edges = np.flatnonzero(np.diff(np.concatenate([[0], escaping.astype(int), [0]])))
            for start, stop in zip(edges[0::2], edges[1::2], strict=True):
                ax.axvspan(
                    t[start],
                    t[min(stop, len(t) - 1)],
                    color=MODE_COLORS.get(modes[start], "#f29900"),
                    alpha=0.15,
                    lw=0,
                )
        for arrival in run.arrivals if run.arrivals is not None else []:
            if np.isfinite(arrival):
                ax.axvline(arrival, color=TARGET_COLOR, lw=0.8, ls="--")
        ax.grid(True, lw=0.3, alpha=0.5)
    for index, arrival in enumerate(run.arrivals if run.arrivals is not None else []):
        if np.isfinite(arrival):
            speed_axes.annotate(
                f"T{index + 1}",
                (arrival, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(2, -10),
                textcoords="offset points",
                fontsize=small,
                color=TARGET_COLOR,
                bbox={"fc": "white", "ec": "none", "alpha": 0.85, "pad": 0.5},
                zorder=6,
            )
    handles, _ = speed_axes.get_legend_handles_labels()
    if escaping.any():
        handles.append(Patch(fc="#f29900", alpha=0.3, label="escape mode"))
    # above the panel: the speed curves fill its width
    speed_axes.legend(
        handles=handles,
        fontsize=small,
        loc="lower left",
        bbox_to_anchor=(0.0, 1.0),
        frameon=False,
        ncol=2 if narrow else 5,
    )
    if narrow:
        clearance_axes.legend(fontsize=small, loc="upper right", frameon=False)
    else:
        clearance_axes.legend(fontsize=small, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    axes[-1].set_xlabel("time (s)")
    title = f"{scenario.name} · {run.planner_name}:{chr(10) if narrow else ' '}{run.status} at {t[-1]:.1f} s"
    figure.suptitle(title, fontsize=matplotlib.rcParams["font.size"] if narrow else 10)
    return figure
