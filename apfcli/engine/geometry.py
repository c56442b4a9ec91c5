"""Geometry kernels shared by the world, the planners, the sensors and the straightening: one home, one
epsilon.

Every kernel is vectorized: points, segments and edges come as ``(N, 2)`` arrays and the result is one
array operation over all of them (never a Python loop over obstacles). Distances are Euclidean; a segment
is the set ``p0 + s (p1 - p0)`` for ``s`` in [0, 1].
"""

from __future__ import annotations

import math

import numpy as np

# Squared lengths below this count as zero (degenerate segments), and unit vectors are taken of
# vectors no shorter than its square root: far below any geometry a scenario can describe.
EPS = 1e-12


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def wrap_angles(angles: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi), element-wise (the same arithmetic as :func:`wrap_angle`)."""
    return np.mod(angles + math.pi, 2 * math.pi) - math.pi


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The z component of the cross product of 2-vectors (last axis)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def counter_clockwise(points: np.ndarray) -> np.ndarray:
    """A polygon's vertices in counter-clockwise order, without a repeated closing vertex."""
    if len(points) > 1 and np.allclose(points[0], points[-1]):
        points = points[:-1]
    x, y = points[:, 0], points[:, 1]
    signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return points if signed_area >= 0 else points[::-1].copy()


def point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances (N, E) and closest points (N, E, 2) from points (N, 2) to segments a-b (E, 2)."""
    ab = b - a  # (E, 2)
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), EPS)
    ap = points[:, None, :] - a[None, :, :]  # (N, E, 2)
    s = np.minimum(np.maximum(np.einsum("nej,ej->ne", ap, ab) / length2, 0.0), 1.0)
    closest = a[None, :, :] + s[..., None] * ab[None, :, :]
    diff = points[:, None, :] - closest
    return np.sqrt(np.einsum("nej,nej->ne", diff, diff)), closest


def segment_point_distance(p0: np.ndarray, p1: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance (N,) from each point (N, 2) to the single segment p0-p1."""
    direction = p1 - p0
    length2 = float(direction @ direction)
    rel = points - p0
    if length2 < EPS:
        return np.hypot(rel[:, 0], rel[:, 1])
    s = np.minimum(np.maximum((rel @ direction) / length2, 0.0), 1.0)
    return np.hypot(rel[:, 0] - s * direction[0], rel[:, 1] - s * direction[1])


def segments_points_distance(p0: np.ndarray, p1: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distances (R, C) from each of R segments p0-p1 (R, 2) to each of C points (C, 2)."""
    # Both coordinates in one array operation each (fewer numpy calls: the per-call cost dominates for
    # one robot); the arithmetic per element is the textbook one, dx*dx + dy*dy and so on.
    direction = p1 - p0  # (R, 2)
    squares = direction * direction
    length2 = squares[:, 0:1] + squares[:, 1:2]  # (R, 1)
    rel = points[None] - p0[:, None, :]  # (R, C, 2)
    products = rel * direction[:, None, :]
    # A degenerate segment (a robot at rest) is its start point: s = 0. Dividing by max(length2, EPS)
    # instead keeps s finite there; those rows are set to 0 below.
    s = np.minimum(np.maximum((products[..., 0] + products[..., 1]) / np.maximum(length2, EPS), 0.0), 1.0)
    if length2.min(initial=np.inf) < EPS:
        s = np.where(length2 < EPS, 0.0, s)
    closest = rel - s[..., None] * direction[:, None, :]
    return np.hypot(closest[..., 0], closest[..., 1])


def segment_segment_distance(p0: np.ndarray, p1: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (E,) between the segment p0-p1 and each segment a-b (E, 2); 0 where they cross."""
    return segment_edges_parts(p0, p1, a, b)[0]


def segment_edges_parts(
    p0: np.ndarray, p1: np.ndarray, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Segment-to-edge distances (E,) and, computed on the way, the end point p1's distances to the edges.

    Two segments that do not cross are closest at an end point of one of them, so the distance is the
    least of four point-segment distances, all computed in two vectorized passes.
    """
    if len(a) == 0:
        return np.empty(0), np.empty(0)
    edge = b - a
    edge_length2 = np.maximum(np.einsum("ij,ij->i", edge, edge), EPS)
    # The robot segment's two end points against every edge: (2, E).
    ap = np.stack([p0, p1])[:, None, :] - a[None]
    s = np.minimum(np.maximum(np.einsum("kej,ej->ke", ap, edge) / edge_length2, 0.0), 1.0)
    gap = ap - s[..., None] * edge
    ends = np.sqrt(np.einsum("kej,kej->ke", gap, gap))
    ends_to_edges = ends.min(axis=0)
    # Every edge's two end points against the robot segment: (2E,).
    direction = p1 - p0
    length2 = max(float(direction @ direction), EPS)
    rel = np.concatenate([a, b]) - p0
    t = np.minimum(np.maximum(rel @ direction / length2, 0.0), 1.0)
    gap2 = rel - t[:, None] * direction
    edges_to_segment = np.sqrt(np.einsum("ij,ij->i", gap2, gap2)).reshape(2, -1).min(axis=0)
    # Proper crossing: each segment's end points lie strictly on both sides of the other's line.
    side_p0 = edge[:, 0] * ap[0, :, 1] - edge[:, 1] * ap[0, :, 0]
    side_p1 = edge[:, 0] * ap[1, :, 1] - edge[:, 1] * ap[1, :, 0]
    side_ab = direction[0] * rel[:, 1] - direction[1] * rel[:, 0]
    n = len(a)
    crossing = (side_p0 * side_p1 < 0) & (side_ab[:n] * side_ab[n:] < 0)
    return np.where(crossing, 0.0, np.minimum(ends_to_edges, edges_to_segment)), ends[1]


def _points_to_edges(px: np.ndarray, py: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (R, E) from points (px, py each (R, 1)) to edges a-b (E, 2)."""
    ex, ey = (b - a)[:, 0], (b - a)[:, 1]
    length2 = np.maximum(ex * ex + ey * ey, EPS)
    rx, ry = px - a[:, 0], py - a[:, 1]
    s = np.minimum(np.maximum((rx * ex + ry * ey) / length2, 0.0), 1.0)
    return np.hypot(rx - s * ex, ry - s * ey)


def segments_edges_parts(
    p0: np.ndarray, p1: np.ndarray, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`segment_edges_parts` for R segments at once: distances (R, E) from each segment p0-p1 (R, 2)
    to each edge a-b (E, 2), 0 where they cross, and the end points p1's distances (R, E) to the edges."""
    x0, y0, x1, y1 = p0[:, 0:1], p0[:, 1:2], p1[:, 0:1], p1[:, 1:2]
    start_ends = _points_to_edges(x0, y0, a, b)
    end_ends = _points_to_edges(x1, y1, a, b)
    # Every edge's end points against every robot segment.
    dx, dy = x1 - x0, y1 - y0
    length2 = dx * dx + dy * dy
    safe = np.where(length2 < EPS, 1.0, length2)
    edges_to_segment = None
    sides = []
    for corner in (a, b):
        rx, ry = corner[:, 0] - x0, corner[:, 1] - y0  # (R, E)
        s = np.where(length2 < EPS, 0.0, np.minimum(np.maximum((rx * dx + ry * dy) / safe, 0.0), 1.0))
        d = np.hypot(rx - s * dx, ry - s * dy)
        edges_to_segment = d if edges_to_segment is None else np.minimum(edges_to_segment, d)
        sides.append(dx * ry - dy * rx)
    ex, ey = (b - a)[:, 0], (b - a)[:, 1]
    side_p0 = ex * (y0 - a[:, 1]) - ey * (x0 - a[:, 0])
    side_p1 = ex * (y1 - a[:, 1]) - ey * (x1 - a[:, 0])
    crossing = (side_p0 * side_p1 < 0) & (sides[0] * sides[1] < 0)
    distance = np.minimum(np.minimum(start_ends, end_ends), edges_to_segment)
    return np.where(crossing, 0.0, distance), end_ends
