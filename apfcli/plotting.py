"""Paper-style figures with matplotlib's object API (Figure + Agg, no pyplot), saved deterministically.

The scene is drawn the way the papers draw it: the workspace walls, static obstacles filled, the region the
robot centre may not enter (obstacles inflated by the robot radius) dashed, moving discs at several instants
fading in with velocity arrows, targets numbered, the start, and the trajectory coloured by time with the
planner's escape modes highlighted and a collision marked.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle as CirclePatch  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402
from matplotlib.patches import Polygon as PolygonPatch  # noqa: E402

from apfcli.outputs import atomic_write  # noqa: E402
from apfcli.scenario import Scenario  # noqa: E402

OBSTACLE_FACE = "#9aa0a6"
OBSTACLE_EDGE = "#3c4043"
MOVING_COLOR = "#d93025"
TARGET_COLOR = "#1a73e8"
MODE_COLORS = {"vortex": "#f29900", "follow_wall": "#a142f4", "boot_point": "#e52592"}
PLANNER_COLORS = ("#1a73e8", "#d93025", "#188038", "#f29900", "#a142f4", "#12b5cb", "#e52592", "#5f6368")
_SVG_SALT = "apf"


def new_figure(scenario: Scenario, width: float = 9.0) -> tuple[Figure, object]:
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    aspect = (ymax - ymin) / (xmax - xmin)
    height = min(max(width * aspect * 0.92 + 1.2, 3.5), 12.0)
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
            axes.add_patch(CirclePatch((run.x[index], run.y[index]), scenario.robot.radius, fill=False, ec="black",
                                       lw=1.0, alpha=alpha))
        handles.append(Line2D([], [], marker="o", mfc="none", mec="black", ls="none", label="robot at the same instants"))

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
        colorbar = figure.colorbar(lines, ax=axes, shrink=0.8, pad=0.01)
        colorbar.set_label("time (s)")
    handles.append(
        Line2D([], [], color=matplotlib.colormaps["viridis"](0.6), lw=2, label=f"path ({run.planner_name})")
    )

    if straightened is not None and len(straightened) > 1:
        axes.plot(straightened[:, 0], straightened[:, 1], color="black", lw=1.4, ls="--", marker="o", ms=3)
        handles.append(
            Line2D([], [], color="black", lw=1.4, ls="--", marker="o", ms=3, label="straightened path")
        )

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

    axes.set_title(_title(run, metrics), fontsize=10)
    axes.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(0.0, -0.09), ncol=3, fontsize=8, frameon=False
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


def save_figure(figure: Figure, png: Path | None, svg: Path | None, dpi: int = 130) -> None:
    """Save PNG and SVG atomically with fixed metadata, so reruns give identical SVG bytes."""
    for path, fmt, metadata in (
        (png, "png", {"Software": None}),
        (svg, "svg", {"Date": None, "Creator": None}),
    ):
        if path is None:
            continue
        buffer = io.BytesIO()
        with matplotlib.rc_context({"svg.hashsalt": _SVG_SALT, "svg.fonttype": "path"}):
            figure.savefig(buffer, format=fmt, dpi=dpi, metadata=metadata)
        data = buffer.getvalue()
        atomic_write(path, lambda f, data=data: f.write(data), binary=True)
