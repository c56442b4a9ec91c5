"""Path straightening, the boot-point paper's "line theory" (docs/algorithms.md §4, §6.7): a post-process for any path.

Greedy line of sight: from the current vertex ``P_i`` of the input path, jump to the furthest later vertex
``P_j`` that the straight segment ``P_i P_j`` reaches with a clearance of at least robot radius + margin from
every static obstacle and wall (the paper's "longer than that the car can be passed"); repeat from ``P_j``.
Where the input itself comes closer than that, no shortcut is taken: the input's own step ``P_i P_{i+1}``
is kept, which the simulator has already checked collision-free. So the result

* starts and ends where the input does, and its fold points are input vertices;
* is never longer than the input (each shortcut replaces a sub-path by its chord);
* keeps a clearance of at least radius + margin on every shortcut, and never less than the input's own.

Only static geometry is considered: moving discs are not on a path that is replayed later.
Long segments are then cut into pieces no longer than ``max_segment_length`` for a path tracker (the paper's
"cutting the long route into short ones"), which adds points on the straight segments, not folds.

Every clearance test is vectorized over the candidate segments and the obstacles at once (exact
segment-segment and segment-point distances, the kernels of :mod:`apfcli.engine.geometry`), in chunks that
bound the memory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from apfcli.engine.geometry import segments_edges_parts, segments_points_distance
from apfcli.engine.world import StaticGeometry

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.scenario import Scenario
    from apfcli.sim import Run

STRAIGHTENED_FILE = "trajectory_straightened.csv"
_CHUNK_ELEMENTS = 2_000_000  # segments x obstacle elements per vectorized block
_DUPLICATE = 1e-9  # consecutive input points closer than this (m) are one point (the robot stood still)


@dataclass(frozen=True)
class StraightenedPath:
    """A straightened path: its fold points (input vertices) and the polyline cut for tracking."""

    points: np.ndarray  # (K, 2) the polyline: folds plus the cut points on long segments
    folds: np.ndarray  # (F, 2) the fold points: A, B, C, ..., G of the paper's Fig. 4
    fold_indices: np.ndarray  # (F,) index of each fold point in the input path
    length: float
    input_length: float


def segments_clearance(p0: np.ndarray, p1: np.ndarray, static: StaticGeometry) -> np.ndarray:
    """Distance (M,) from each segment p0-p1 to the nearest static obstacle surface or wall.

    The segments' end points lie outside every obstacle, so a segment can only enter a polygon by
    crossing an edge, which the segment-edge distance sees as 0.
    """
    p0 = np.atleast_2d(np.asarray(p0, dtype=float))
    p1 = np.atleast_2d(np.asarray(p1, dtype=float))
    xmin, ymin, xmax, ymax = static.bounds
    # The box is convex: a segment's distance to each wall is attained at an end point.
    best = np.minimum.reduce(
        [
            np.minimum(p0[:, 0], p1[:, 0]) - xmin,
            xmax - np.maximum(p0[:, 0], p1[:, 0]),
            np.minimum(p0[:, 1], p1[:, 1]) - ymin,
            ymax - np.maximum(p0[:, 1], p1[:, 1]),
        ]
    )
    elements = max(static.n_circles + len(static.edge_start), 1)
    chunk = max(1, _CHUNK_ELEMENTS // elements)
    for first in range(0, len(p0), chunk):
        rows = slice(first, first + chunk)
        a, b = p0[rows], p1[rows]
        if static.n_circles:
            circles = segments_points_distance(a, b, static.circle_centers) - static.circle_radii
            best[rows] = np.minimum(best[rows], circles.min(axis=1))
        if len(static.edge_start):
            edges, _ = segments_edges_parts(a, b, static.edge_start, static.edge_end)
            best[rows] = np.minimum(best[rows], edges.min(axis=1))
    return best


def straighten_path(
    points: np.ndarray,
    scenario: Scenario,
    *,
    margin: float = 0.1,
    max_segment_length: float | None = None,
    folds_at: Sequence[int] = (),
) -> StraightenedPath:
    """Straighten a path (N, 2) among the scenario's static obstacles (see the module docstring).

    ``margin`` is the clearance kept beyond the robot radius on shortcuts; ``max_segment_length`` (m)
    cuts longer segments for tracking (default: 5 robot radii; ``inf`` keeps only the folds).
    ``folds_at`` are input indices that must stay fold points (where the path reached an intermediate
    target: a shortcut past them would skip the target).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    steps = np.hypot(*np.diff(points, axis=0).T) if len(points) > 1 else np.empty(0)
    input_length = float(steps.sum())
    # One index per place the robot actually was: standing still adds nothing to straighten.
    keep = np.concatenate([[0], np.flatnonzero(steps > _DUPLICATE) + 1]) if len(points) else np.empty(0, int)
    if len(points) > 1 and keep[-1] != len(points) - 1:
        keep = np.append(keep, len(points) - 1)
    path = points[keep]
    static = StaticGeometry(scenario)
    needed = scenario.robot.radius + margin

    # input indices that must stay folds, as indices into `path` (the last kept point at or before each)
    required = sorted(
        {int(np.searchsorted(keep, k, side="right")) - 1 for k in folds_at if 0 < k < len(points)}
    )
    folds = [0]
    i = 0
    while i < len(path) - 1:
        limit = next((r for r in required if r > i), len(path) - 1)
        j = _furthest_visible(path[: limit + 1], i, static, needed)
        folds.append(j)
        i = j
    fold_indices = keep[np.array(folds, dtype=int)] if len(path) else np.empty(0, dtype=int)
    fold_points = points[fold_indices] if len(points) else np.empty((0, 2))
    if max_segment_length is None:
        max_segment_length = 5.0 * scenario.robot.radius
    polyline = _cut(fold_points, max_segment_length)
    length = float(np.hypot(*np.diff(fold_points, axis=0).T).sum()) if len(fold_points) > 1 else 0.0
    return StraightenedPath(polyline, fold_points, fold_indices, length, input_length)


def _furthest_visible(path: np.ndarray, i: int, static: StaticGeometry, needed: float) -> int:
    """The largest j > i with a clear chord path[i] -> path[j]; i + 1 when there is none (the input step)."""
    block = 512
    end = len(path)
    while end > i + 1:
        start = max(i + 1, end - block)
        candidates = np.arange(start, end)
        clearance = segments_clearance(
            np.broadcast_to(path[i], (len(candidates), 2)), path[candidates], static
        )
        clear = np.flatnonzero(clearance >= needed - 1e-9)
        if len(clear):
            return int(candidates[clear[-1]])
        end = start
    return i + 1


def _cut(points: np.ndarray, max_length: float) -> np.ndarray:
    """Insert evenly spaced points so that no segment is longer than ``max_length``."""
    if len(points) < 2 or not np.isfinite(max_length):
        return points.copy()
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:], strict=False):
        pieces = max(1, int(np.ceil(float(np.hypot(*(b - a))) / max_length - 1e-9)))
        fractions = np.arange(1, pieces + 1) / pieces
        piece = a[None] + fractions[:, None] * (b - a)[None]
        piece[-1] = b  # exactly b: a + 1.0 (b - a) can differ from b in the last bit
        out.append(piece)
    return np.concatenate(out)


def straighten_run(
    run: Run, *, margin: float | None = None, max_segment_length: float | None = None
) -> StraightenedPath:
    """Straighten a run's trajectory; ``margin`` defaults to the planner's own safety margin (0.1)."""
    if margin is None:
        margin = float(run.planner_params.get("safety_margin", 0.1))
    # Where an intermediate target was reached (the step that entered its tolerance, both ends), so that
    # the straightened path still visits every target in order.
    reached = np.flatnonzero(np.diff(run.target) > 0) + 1
    folds_at = sorted({int(k) for k in reached} | {int(k) - 1 for k in reached})
    return straighten_path(
        run.positions, run.scenario, margin=margin, max_segment_length=max_segment_length, folds_at=folds_at
    )


def straightening_metrics(straight: StraightenedPath, path_length: float) -> dict[str, float | None]:
    """The metrics of a straightened run (docs/metrics.md): its length, and that length over the path's
    (how much the paper's line theory saves)."""
    return {
        "path_length_straightened": straight.length,
        "straightening_ratio": straight.length / path_length if path_length > 0 else None,
    }
