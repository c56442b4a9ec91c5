"""Convex pieces of simple polygons and merged model ellipses, for the `ellipses` obstacle model (§6.3).

docs/algorithms.md §6.3: "a non-convex polygon is split into pieces, each with its own tight ellipse, rather than
swallowed by one big ellipse that closes passages", and "model shapes that overlap are merged" (the §2.8
limitation: where two model bodies overlap both weights are about ½ and the flow leaks through the union's
boundary).

* :func:`triangulate` is ear clipping on a counter-clockwise ring (O(n^3) at worst, n is a few dozen here);
* :func:`convex_pieces` is Hertel-Mehlhorn on that triangulation: a diagonal is removed whenever the two
  pieces it separates merge into a convex polygon.  The result has at most four times the minimum number of
  convex pieces, and a polygon that is convex already stays one piece;
* :func:`ellipses_overlap` tests two ellipses for intersection exactly enough for merging (boundary
  samples of each tested against the other, plus centre containment);
* :func:`merge_ellipses` fuses overlapping ellipses into the minimum-area ellipse enclosing both (through
  their circumscribed polygons, :func:`apfcli.flow.elements.ellipse_polygon`), until no two overlap.

Pure numpy; everything here runs once per scenario, off the hot path.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apfcli.flow.elements import Ellipse, ellipse_polygon, fit_ellipse

FloatArray = NDArray[np.float64]

__all__ = [
    "convex_pieces",
    "ellipse_contains",
    "ellipses_overlap",
    "merge_ellipses",
    "simplify_ring",
    "triangulate",
]

_EPS = 1e-12
#: Optimality tolerance of the minimum-area ellipses fitted here (relative area, about).
MERGE_TOLERANCE = 1e-3


def _cross(o: FloatArray, a: FloatArray, b: FloatArray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def simplify_ring(points: ArrayLike, tolerance: float = 1e-9) -> FloatArray:
    """Counter-clockwise ring ``(n, 2)`` without its closing point, repeated or collinear vertices."""
    ring = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(ring) > 1 and np.allclose(ring[0], ring[-1]):
        ring = ring[:-1]
    x, y = ring[:, 0], ring[:, 1]
    if 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
        ring = ring[::-1]
    changed = True
    while changed and len(ring) > 3:
        changed = False
        previous, following = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
        a, b = ring - previous, following - ring
        scale = np.maximum(np.hypot(*a.T) * np.hypot(*b.T), _EPS)
        turn = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) / scale
        straight = (np.abs(turn) <= tolerance) & (np.einsum("ij,ij->i", a, b) > 0)
        repeated = np.hypot(*a.T) <= tolerance
        drop = straight | repeated
        if drop.any() and len(ring) - int(drop.sum()) >= 3:
            ring = ring[~drop]
            changed = True
        elif drop.any():  # drop one at a time near degeneracy
            ring = np.delete(ring, int(np.argmax(drop)), axis=0)
            changed = True
    return ring


def triangulate(ring: ArrayLike) -> list[tuple[int, int, int]]:
    """Ear-clipping triangulation of a simple counter-clockwise ring: triangles as vertex-index triples.

    An ear is a convex vertex whose triangle with its two neighbours contains no other remaining vertex.
    Every simple polygon with more than three vertices has at least two ears (Meisters' two-ears theorem), so
    clipping one at a time always terminates; on a degenerate input (no ear found through round-off) the
    most convex vertex is clipped.
    """
    points = np.asarray(ring, dtype=np.float64)
    remaining = list(range(len(points)))
    triangles: list[tuple[int, int, int]] = []
    while len(remaining) > 3:
        n = len(remaining)
        chosen = None
        best_turn, best_k = -np.inf, 0
        for k in range(n):
            i_prev, i, i_next = remaining[k - 1], remaining[k], remaining[(k + 1) % n]
            a, b, c = points[i_prev], points[i], points[i_next]
            turn = _cross(a, b, c)
            if turn > best_turn:
                best_turn, best_k = turn, k
            if turn <= _EPS:
                continue  # reflex or flat: not an ear
            inside = False
            for j in remaining:
                if j in (i_prev, i, i_next):
                    continue
                p = points[j]
                if (
                    _cross(a, b, p) >= -_EPS
                    and _cross(b, c, p) >= -_EPS
                    and _cross(c, a, p) >= -_EPS
                    and not (np.allclose(p, a) or np.allclose(p, b) or np.allclose(p, c))
                ):
                    inside = True
                    break
            if not inside:
                chosen = k
                break
        if chosen is None:
            chosen = best_k
        i_prev, i, i_next = remaining[chosen - 1], remaining[chosen], remaining[(chosen + 1) % n]
        triangles.append((i_prev, i, i_next))
        del remaining[chosen]
    triangles.append((remaining[0], remaining[1], remaining[2]))
    return triangles


def _is_convex(points: FloatArray, cycle: Sequence[int]) -> bool:
    n = len(cycle)
    for k in range(n):
        if _cross(points[cycle[k - 1]], points[cycle[k]], points[cycle[(k + 1) % n]]) < -1e-9:
            return False
    return True


def convex_pieces(points: ArrayLike) -> list[FloatArray]:
    """Convex pieces of a simple polygon (either orientation) by Hertel-Mehlhorn: ``(k, 2)`` CCW rings.

    Triangulate, then remove every diagonal whose two pieces merge into a convex polygon (longest diagonals
    first, which tends to leave fewer, rounder pieces).  A convex polygon comes back whole.
    """
    ring = simplify_ring(points)
    if _is_convex(ring, list(range(len(ring)))):
        return [ring]
    pieces: list[list[int]] = [list(t) for t in triangulate(ring)]
    merged = True
    while merged:
        merged = False
        # every diagonal: an edge (a, b) of one piece that appears as (b, a) in another
        edges: dict[tuple[int, int], int] = {}
        for index, piece in enumerate(pieces):
            for k in range(len(piece)):
                edges[(piece[k], piece[(k + 1) % len(piece)])] = index
        diagonals = []
        for (a, b), p in edges.items():
            q = edges.get((b, a))
            if q is not None and p < q:
                diagonals.append((float(np.hypot(*(ring[a] - ring[b]))), a, b, p, q))
        for _, a, b, p, q in sorted(diagonals, reverse=True):
            first, second = pieces[p], pieces[q]
            # join: walk `first` from b round to a, then `second` from a round to b (excluding repeats)
            i = first.index(b)
            walk_first = [first[(i + k) % len(first)] for k in range(len(first))]  # starts at b, ends at a
            j = second.index(a)
            walk_second = [
                second[(j + k) % len(second)] for k in range(len(second))
            ]  # starts at a, ends at b
            joined = walk_first + walk_second[1:-1]
            if _is_convex(ring, joined):
                pieces[p] = joined
                del pieces[q]
                merged = True
                break
    return [ring[piece] for piece in pieces]


# ------------------------------------------------------------------------------------------------------------
# ellipses
# ------------------------------------------------------------------------------------------------------------


def ellipse_contains(ellipse: Ellipse, points: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
    """Whether points ``(N, 2)`` lie inside the ellipse grown by ``margin`` along both semi-axes."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    local = (p[:, 0] + 1j * p[:, 1] - ellipse.centre) * np.exp(-1j * ellipse.orientation)
    a, b = ellipse.semi_major + margin, ellipse.semi_minor + margin
    return (local.real / a) ** 2 + (local.imag / b) ** 2 <= 1.0


def ellipses_overlap(first: Ellipse, second: Ellipse, samples: int = 96, margin: float = 0.0) -> bool:
    """Whether two ellipses (each grown by ``margin``) intersect: a boundary sample of one inside the other,
    or one's centre inside the other (containment).  Sampling at 96 points misses only slivers far thinner
    than the merge needs to care about."""
    grown = [
        Ellipse(e.centre, e.semi_major + margin, e.semi_minor + margin, e.orientation)
        for e in (first, second)
    ]
    a, b = grown
    centre_a = np.array([[a.centre.real, a.centre.imag]])
    centre_b = np.array([[b.centre.real, b.centre.imag]])
    if ellipse_contains(a, centre_b)[0] or ellipse_contains(b, centre_a)[0]:
        return True
    return bool(
        ellipse_contains(b, ellipse_polygon(a, samples, circumscribed=False)).any()
        or ellipse_contains(a, ellipse_polygon(b, samples, circumscribed=False)).any()
    )


def merge_ellipses(
    ellipses: Sequence[Ellipse],
    members: Sequence[Sequence[int]] | None = None,
    refuse: Callable[[Ellipse], bool] | None = None,
    touching: Callable[[Sequence[int], Sequence[int]], bool] | None = None,
    margin: float = 0.0,
) -> tuple[list[Ellipse], list[list[int]]]:
    """Fuse overlapping ellipses into their minimum-area enclosing ellipse until none overlap (§6.3).

    ``members`` labels each input (default: its index) and the labels of fused ellipses are concatenated,
    so the caller knows which obstacles each model body stands for.  ``touching(labels_a, labels_b)``
    restricts merging to ellipses whose real shapes touch (no passage between them, where a leak of the
    weighted superposition would drive the robot into an obstacle); overlapping ellipses of bodies with a
    passage between them stay separate, so the passage stays open.  ``refuse(candidate)`` may veto a merge
    (the planner refuses merged ellipses that would swallow the start or a target); vetoed pairs stay
    separate.  ``margin`` grows the overlap test.
    """
    alive: dict[int, Ellipse] = dict(enumerate(ellipses))
    labels = {i: list(m) for i, m in enumerate(members)} if members is not None else {i: [i] for i in alive}
    next_id = len(alive)

    def candidates(index: int, others: list[int]) -> list[tuple[int, int]]:
        """Pairs (index, other) whose bounding circles overlap (vectorized prefilter)."""
        if not others:
            return []
        e = alive[index]
        centres = np.array([alive[o].centre for o in others], dtype=np.complex128)
        reach = np.array([alive[o].semi_major for o in others]) + e.semi_major + 2.0 * margin
        close = np.abs(centres - e.centre) < reach
        return [(index, o) for o, c in zip(others, close, strict=True) if c]

    ids = sorted(alive)
    queue: list[tuple[int, int]] = []
    for k, i in enumerate(ids):
        queue.extend(candidates(i, ids[k + 1 :]))
    while queue:
        i, j = queue.pop(0)
        if i not in alive or j not in alive:
            continue
        if not ellipses_overlap(alive[i], alive[j], margin=margin):
            continue
        if touching is not None and not touching(labels[i], labels[j]):
            continue
        outline = np.concatenate([ellipse_polygon(alive[i], 48), ellipse_polygon(alive[j], 48)])
        # area within 0.1 % of the optimum is tight enough for a model body (fit_ellipse rescales so that
        # every point is enclosed whatever the tolerance); points all near the optimal boundary make the
        # last digits slow to converge
        candidate = fit_ellipse(outline, tol=MERGE_TOLERANCE)
        if refuse is not None and refuse(candidate):
            continue
        merged = labels.pop(i) + labels.pop(j)
        del alive[i], alive[j]
        alive[next_id], labels[next_id] = candidate, merged
        queue.extend(candidates(next_id, sorted(k for k in alive if k != next_id)))
        next_id += 1
    order = sorted(alive)  # inputs first, then merged bodies in the order they were made
    return [alive[k] for k in order], [labels[k] for k in order]
