"""Numbers for apfcli.flow.decompose: convex pieces of polygons and merged model ellipses (ALGORITHMS §6.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon
from shapely.ops import unary_union

from apfcli.flow.decompose import (
    convex_pieces,
    ellipse_contains,
    ellipses_overlap,
    merge_ellipses,
    simplify_ring,
    triangulate,
)
from apfcli.flow.elements import Ellipse, ellipse_polygon

CUP = [[9, 3], [14, 3], [14, 11], [9, 11], [9, 10], [13, 10], [13, 4], [9, 4]]


def is_convex(ring: np.ndarray) -> bool:
    a, b, c = ring, np.roll(ring, -1, axis=0), np.roll(ring, -2, axis=0)
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - b[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - b[:, 0])
    return bool(np.all(cross >= -1e-9))


def test_simplify_ring_orients_counter_clockwise_and_drops_collinear_and_repeated_vertices() -> None:
    ring = simplify_ring([[0, 0], [0, 2], [0, 2], [2, 2], [2, 1], [2, 0], [1, 0], [0, 0]])
    assert ring.tolist() == [[2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]]


def test_triangulation_covers_the_polygon_exactly() -> None:
    ring = simplify_ring(CUP)
    triangles = triangulate(ring)
    assert len(triangles) == len(ring) - 2  # every triangulation of a simple n-gon has n - 2 triangles
    area = sum(Polygon(ring[list(t)]).area for t in triangles)
    assert area == pytest.approx(Polygon(CUP).area, rel=1e-12)


def test_a_cup_splits_into_three_convex_pieces_and_a_convex_polygon_stays_whole() -> None:
    pieces = convex_pieces(CUP)
    assert len(pieces) == 3  # two arms and the bottom: the minimum for a U
    assert all(is_convex(p) for p in pieces)
    assert unary_union([Polygon(p) for p in pieces]).symmetric_difference(Polygon(CUP)).area < 1e-12
    square = [[0, 0], [3, 0], [3, 2], [0, 2]]
    assert len(convex_pieces(square)) == 1 and len(convex_pieces(square[::-1])) == 1


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.floats(0.3, 2.0), min_size=4, max_size=14).flatmap(
        lambda radii: st.tuples(
            st.just(radii), st.lists(st.floats(0.0, 0.8), min_size=len(radii), max_size=len(radii))
        )
    )
)
def test_convex_pieces_partition_any_star_polygon(data: tuple[list[float], list[float]]) -> None:
    radii, jitter = data
    n = len(radii)
    angles = [2 * math.pi * (k + j) / n for k, j in enumerate(jitter)]
    points = np.array([[r * math.cos(a), r * math.sin(a)] for r, a in zip(radii, angles, strict=True)])
    polygon = Polygon(points)
    if not polygon.is_valid or polygon.area < 1e-6:
        return
    pieces = convex_pieces(points)
    assert all(is_convex(p) for p in pieces)
    assert sum(Polygon(p).area for p in pieces) == pytest.approx(polygon.area, rel=1e-9, abs=1e-12)
    assert unary_union([Polygon(p) for p in pieces]).symmetric_difference(polygon).area < 1e-9
    assert len(pieces) <= max(1, n - 2)  # never more than the triangulation


def test_ellipse_overlap_separated_touching_and_contained() -> None:
    a = Ellipse(0j, 2.0, 1.0, 0.0)
    assert ellipses_overlap(a, Ellipse(2.9 + 0j, 1.0, 1.0, 0.0))  # 2 + 1 = 3 > 2.9 along the major axis
    assert not ellipses_overlap(a, Ellipse(3.1 + 0j, 1.0, 1.0, 0.0))  # 3 < 3.1
    assert not ellipses_overlap(a, Ellipse(0 + 2.5j, 1.0, 1.0, 0.0))  # 1 + 1 < 2.5 across
    assert ellipses_overlap(a, Ellipse(0.1j, 0.3, 0.2, 1.0))  # contained
    assert ellipses_overlap(a, Ellipse(0 + 2.5j, 1.0, 1.0, 0.0), margin=0.3)
    assert ellipse_contains(a, [[1.9, 0.0], [0.0, 0.99]]).all() and not ellipse_contains(a, [[0.0, 1.01]])[0]


def test_merging_encloses_both_and_respects_the_touching_and_refusal_rules() -> None:
    first, second, far = (
        Ellipse(0j, 1.5, 1.0, 0.0),
        Ellipse(2.0 + 0j, 1.5, 1.0, 0.3),
        Ellipse(10j, 1.0, 1.0, 0.0),
    )
    merged, labels = merge_ellipses([first, second, far], [[7], [8], [9]])
    assert sorted(map(sorted, labels)) == [[7, 8], [9]]
    body = merged[[sorted(m) for m in labels].index([7, 8])]
    for e in (first, second):  # the merged body encloses both ellipses
        assert ellipse_contains(body, ellipse_polygon(e, 64, circumscribed=False), margin=1e-9).all()
    assert body.semi_major * body.semi_minor < 2.0 * (1.5 + 1.5)  # and stays far below their bounding circle
    # bodies with a passage between them stay apart, and a merge that would swallow a point is refused
    apart, _ = merge_ellipses([first, second], touching=lambda a, b: False)
    assert len(apart) == 2
    kept, _ = merge_ellipses([first, second], refuse=lambda e: bool(ellipse_contains(e, [[1.0, 1.05]])[0]))
    assert len(kept) == 2
