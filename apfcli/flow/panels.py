"""The `panels` obstacle model of the `potential-flow` planner (docs/algorithms.md §6.3 and §6.9; beyond the paper).

Free space is a polygon: an outer boundary (the workspace box shrunk by the inflation, with obstacles that
touch a wall fused into it) minus holes (the free bodies).  The field is

    c(z) = sink(z_e) + source(z_s) + Σ_k Gamma_k vortex_k(z) + Σ_p sigma_p panel_p(z)

with constant-strength **source** panels on every boundary, **one point vortex inside each free body** (the
body's circulation, §2.7), and a **compensating source** of the sink's strength at ``z_s`` (the robot's
position at the start of a leg), so that the sink's flux has somewhere to come from in the closed box and
every streamline leaving the robot ends at the sink or at a saddle.  Conventions are those of docs/algorithms.md §0
and :mod:`apfcli.flow.elements`: conjugate velocities ``c = u - iv``, ``Gamma > 0`` clockwise, 2*pi absorbed
(the vortex is ``i Gamma/(z - a)``, i.e. ``L = 1``), so a panel of strength ``sigma`` per unit length is the
integral of point sources ``sigma ds / (z - ζ)``.

Boundary condition, one equation per panel (``collocation``):

* ``"flux"`` (default): zero flux through every panel, with the panel-to-panel fluxes integrated exactly.
  Flux compatibility of the closed box then holds exactly (the slack below is round-off), and the field
  converges like ``h^2`` (measured on a disc: 3e-6 relative error with 512 panels, against 7e-4 for
  midpoints, which converge like ``h``).
* ``"midpoint"``: zero normal velocity at each panel's midpoint (the textbook choice and §6.9's prototype).
  Its compatibility error goes into the slack: 1e-6 to 1e-5 of the flow speed in a box with a square hole
  or discs, but ~1e-2 with a cup-shaped cavity (a uniform leak of that size through the walls).

Between those points constant panels leave a normal velocity of a few per mille of the flow speed (median;
95th percentile 2-12 %, worst at corners and fillets), within about one panel length of the wall.

The linear system depends only on the geometry, so it is assembled and LU-factored once
(:class:`PanelModel`); each body's unit-circulation solution is one back-substitution done at construction
(it does not depend on the target); each target costs one more back-substitution
(:meth:`PanelModel.set_target`), and a change of circulation is a ``(P, B)`` matrix-vector product, never a
new solve.

Inside a closed outer boundary the interior Neumann problem has a one-dimensional null space (the outer
boundary's equilibrium density, whose field vanishes inside): the constraint ``Σ sigma_p l_p = 0`` removes it
and one slack unknown ``s``, a uniform normal velocity through the outer boundary, absorbs any violation of
flux compatibility.  ``s`` is a consistency check (:meth:`PanelModel.slack`); without a compensating source
it is the uniform inflow ``-2 pi Q / perimeter`` that feeds the sink.

numpy only at import; scipy and shapely are imported inside the functions that use them (start-up time).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:  # pragma: no cover
    from shapely.geometry.base import BaseGeometry

    from apfcli.flow.panel_tree import PanelTree

ComplexArray = NDArray[np.complex128]
FloatArray = NDArray[np.float64]

__all__ = [
    "Boundary",
    "PanelModel",
    "boundaries_from_polygon",
    "chord_sag",
    "free_space",
    "graded_ring",
    "refine_ring",
    "round_concave_corners",
    "suggest_circulations",
]

#: Elements of the (points x panels) work arrays per chunk; about five float arrays of this size live at once.
CHUNK_ELEMENTS = 1 << 18

#: Same for the influence-matrix assembly, whose work arrays are more numerous: smaller chunks stay in cache.
ASSEMBLY_CHUNK_ELEMENTS = 1 << 15

#: Threads that assemble the influence matrix's column blocks (at most the usable cores), from this many panels.
ASSEMBLY_THREADS = 4
THREADED_ASSEMBLY_PANELS = 1000


class _Workspace:
    """Work arrays reused from block to block of an assembly thread, or from call to call of the velocity
    kernel: ``array(name, rows)`` is the first ``rows`` rows (contiguous) of a ``(max_rows, columns)`` array
    allocated on first use, ``planes(name, planes)`` a ``(planes, max_rows, columns)`` array.  ``geometry``,
    ``coincident_vertices`` and ``ring_ends_before`` (the number of ring ends below each panel index) are the
    assembly's shared inputs."""

    def __init__(
        self,
        max_rows: int,
        columns: int,
        geometry: tuple[FloatArray, ...] = (),
        coincident_vertices: bool = False,
        ring_ends_before: NDArray[np.intp] | None = None,
    ) -> None:
        self.max_rows, self.columns = max_rows, columns
        self.geometry = geometry
        self.coincident_vertices = coincident_vertices
        self.ring_ends_before = ring_ends_before
        self.carried_vertex: int | None = None  # flux assembly: the vertex whose rows are in row 0
        self._arrays: dict[str, NDArray[Any]] = {}

    def array(self, name: str, rows: int, dtype: type = np.float64) -> NDArray[Any]:
        if name not in self._arrays:
            self._arrays[name] = np.empty((self.max_rows, self.columns), dtype=dtype)
        return self._arrays[name][:rows]

    def planes(self, name: str, planes: int, dtype: type = np.float64) -> NDArray[Any]:
        if name not in self._arrays:
            self._arrays[name] = np.empty((planes, self.max_rows, self.columns), dtype=dtype)
        return self._arrays[name]


@dataclass(frozen=True)
class Boundary:
    """One closed boundary of the free space: ``coords`` is a ``(K, 2)`` ring (closing point optional).

    ``outer=True`` for the outer boundary (fluid inside), ``False`` for a hole (a free body, fluid outside).
    Orientation does not matter: :class:`PanelModel` orients rings so that the fluid is on the left.
    ``vortex_point`` places the body's vortex (holes only); by default the hole's pole of inaccessibility, the
    interior point farthest from its boundary, so the vortex's own velocity is smallest on the panels.
    """

    coords: FloatArray
    outer: bool = False
    vortex_point: complex | None = None


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _angle(values: ComplexArray) -> FloatArray:
    """``np.angle(values)``, the same numbers: arctan2 of contiguous copies of the parts runs numpy's vector
    loop several times faster than on the strided parts that ``np.angle`` passes (measured 5-10x)."""
    return np.arctan2(np.ascontiguousarray(values.imag), np.ascontiguousarray(values.real))


def _wrap(angle: FloatArray) -> FloatArray:
    return np.mod(angle + np.pi, 2.0 * np.pi) - np.pi


def _near(angle: FloatArray, reference: FloatArray) -> FloatArray:
    """``angle`` shifted by a multiple of 2 pi into ``(reference - pi, reference + pi]``; both principal, so a
    single shift of ±2 pi suffices (cheaper than ``np.mod`` on the assembly's hot arrays)."""
    delta = angle - reference
    return angle - 2.0 * np.pi * ((delta > np.pi).astype(np.float64) - (delta <= -np.pi))


def _ring(coords: ArrayLike) -> FloatArray:
    """``(K, 2)`` ring without its closing point and without repeated consecutive vertices."""
    ring = np.asarray(coords, dtype=np.float64).reshape(-1, 2)
    if len(ring) > 1 and np.all(ring[0] == ring[-1]):
        ring = ring[:-1]
    keep = np.any(ring != np.roll(ring, 1, axis=0), axis=1)
    ring = ring[keep]
    if len(ring) < 3:
        raise ValueError("a boundary ring needs at least 3 distinct vertices")
    return ring


def _signed_area(ring: FloatArray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def refine_ring(coords: ArrayLike, panel_length: float) -> FloatArray:
    """Vertices of the ring with every edge split into ``ceil(length / panel_length)`` equal panels (§6.9).

    The polygon is unchanged (new vertices lie on the edges); returns ``(P, 2)``, not closed, same
    orientation as the input.
    """
    if panel_length <= 0.0:
        raise ValueError("panel_length must be > 0")
    ring = _ring(coords)
    start = ring
    end = np.roll(ring, -1, axis=0)
    edge_length = np.hypot(*(end - start).T)
    pieces = np.maximum(1, np.ceil(edge_length / panel_length - 1e-9)).astype(np.int64)
    edge = np.repeat(np.arange(len(ring)), pieces)
    # fraction along the edge of each new vertex: 0, 1/n, ..., (n-1)/n for an edge cut into n pieces
    first = np.cumsum(pieces) - pieces
    fraction = (np.arange(int(pieces.sum())) - first[edge]) / pieces[edge]
    return start[edge] + fraction[:, None] * (end[edge] - start[edge])


def graded_ring(
    coords: ArrayLike, panel_length: float, max_length: float, growth: float = 1.25
) -> FloatArray:
    """Vertices of the ring with panels of ``panel_length`` at every vertex, growing geometrically by
    ``growth`` along long edges up to ``max_length`` (§6.9 cost: fine where the boundary turns, coarse in
    the middle of long straight walls).

    Constant panels err within about one panel length of the wall and worst at corners, so grading keeps
    the accuracy where the robot turns round things while a 30 m wall costs tens of panels, not hundreds.
    Each edge is cut symmetrically: lengths ``h, h g, h g^2, ...`` from both ends, capped at ``max_length``,
    then scaled to fit the edge exactly; neighbouring panels differ by at most about the factor ``growth``.
    The polygon is unchanged; returns ``(P, 2)``, not closed, same orientation as the input.
    """
    if panel_length <= 0.0 or max_length < panel_length or growth < 1.0:
        raise ValueError("graded_ring needs 0 < panel_length <= max_length and growth >= 1")
    ring = _ring(coords)
    start = ring
    end = np.roll(ring, -1, axis=0)
    out: list[FloatArray] = []
    for a, b in zip(start, end, strict=True):
        length = float(np.hypot(*(b - a)))
        if length <= panel_length * (1.0 + 1e-9):
            out.append(a[None])
            continue
        # half the edge from each end: h, h g, ... capped, until the half is covered
        half = 0.5 * length
        sizes: list[float] = []
        covered = 0.0
        size = panel_length
        while covered + 1e-12 < half:
            sizes.append(size)
            covered += size
            size = min(size * growth, max_length)
        sizes_arr = np.array(sizes) * (half / covered)  # fit the half exactly (shrinks the last ones a bit)
        cuts = np.concatenate([[0.0], np.cumsum(sizes_arr)[:-1]])
        fractions = np.concatenate([cuts, length - np.cumsum(sizes_arr)[::-1]]) / length
        fractions = np.unique(np.round(fractions, 12))
        fractions = fractions[(fractions >= 0.0) & (fractions < 1.0)]
        out.append(a[None] + fractions[:, None] * (b - a)[None])
    return np.concatenate(out)


def chord_sag(panel_length: float, radius: float) -> float:
    """Depth ``h^2 / (8 rho)`` by which a straight panel of length h cuts inside an arc of radius rho (§6.9).

    Add it to the inflation so that panels approximating convex arcs of the inflated obstacles stay outside
    the true inflated shape.
    """
    return panel_length**2 / (8.0 * radius)


class PanelModel:
    """Source panels + one vortex per free body + sink + compensating source (docs/algorithms.md §6.3, §6.9).

    Parameters
    ----------
    boundaries:
        The free space's boundaries: at most one with ``outer=True`` (none: unbounded fluid around the holes,
        where no compensating source and no slack are needed).
    panel_length:
        Largest panel length ``h``; every edge is cut into equal panels no longer than that.
    collocation:
        ``"flux"`` (default) or ``"midpoint"``, see the module docstring.

    Attributes for callers: ``z1``, ``z2`` (panel ends), ``control_points``, ``normals`` (into the fluid),
    ``lengths``, ``is_outer``, ``vortex_points`` and ``body_rings`` (one per hole, in the order of the
    circulations), ``outer_ring``; ``setup_seconds``: the constructor's wall-clock time split into
    ``assembly`` (the influence matrix), ``lu`` (its factorisation) and ``rest`` (geometry, the bodies' vortex
    points, the unit-circulation solves).

    After construction, call :meth:`set_target` (one back-substitution), then :meth:`conjugate_velocity`.
    """

    def __init__(
        self, boundaries: Sequence[Boundary], panel_length: float, collocation: str = "flux"
    ) -> None:
        started = time.perf_counter()
        if collocation not in ("flux", "midpoint"):
            raise ValueError("collocation must be 'flux' or 'midpoint'")
        self.setup_seconds: dict[str, float] = {}
        self.collocation = collocation
        outer = [b for b in boundaries if b.outer]
        if len(outer) > 1:
            raise ValueError("a free-space component has at most one outer boundary")
        self.panel_length = float(panel_length)
        self.has_outer = bool(outer)

        rings: list[FloatArray] = []
        owner: list[NDArray[np.int64]] = []
        vortex_points: list[complex] = []
        self.body_rings: list[FloatArray] = []
        self.outer_ring: FloatArray | None = None
        for index, boundary in enumerate(boundaries):
            ring = _ring(boundary.coords)
            area = _signed_area(ring)
            if area == 0.0:
                raise ValueError("a boundary ring has zero area")
            # fluid on the left of every panel: the outer ring counter-clockwise, holes clockwise
            if (area > 0.0) != boundary.outer:
                ring = ring[::-1]
            if boundary.outer:
                self.outer_ring = ring
            else:
                self.body_rings.append(ring)
                vortex_points.append(
                    complex(boundary.vortex_point) if boundary.vortex_point is not None else _pole(ring)
                )
            vertices = refine_ring(ring, panel_length)
            rings.append(vertices)
            owner.append(np.full(len(vertices), index))

        start = np.concatenate(rings)
        end = np.concatenate([np.roll(v, -1, axis=0) for v in rings])
        self.boundary_index = np.concatenate(owner).astype(np.int64)
        self.is_outer = np.array([b.outer for b in boundaries], dtype=bool)[self.boundary_index]
        self.z1: ComplexArray = start[:, 0] + 1j * start[:, 1]
        self.z2: ComplexArray = end[:, 0] + 1j * end[:, 1]
        delta = self.z2 - self.z1
        self.lengths: FloatArray = np.abs(delta)
        self.tangents: ComplexArray = delta / self.lengths
        self.normals: ComplexArray = 1j * self.tangents  # left normal = into the fluid
        self.control_points: ComplexArray = 0.5 * (self.z1 + self.z2)
        self.vortex_points: ComplexArray = np.array(vortex_points, dtype=np.complex128)
        # index of the panel that starts where panel j ends (its end vertex), ring by ring
        sizes = np.array([len(v) for v in rings])
        offsets = np.repeat(np.cumsum(sizes) - sizes, sizes)
        self._next = offsets + (np.arange(len(start)) - offsets + 1) % np.repeat(sizes, sizes)
        self._ring_ends = np.cumsum(sizes) - 1  # the panels whose next vertex is not the next index

        self._factor = self._factorize()
        # unit-circulation solutions: target-independent, so solved once here (one back-substitution each)
        self._circulation_solutions = self._solve(self._vortex_rhs())  # (P + slack, B)
        self.setup_seconds["rest"] = (
            time.perf_counter() - started - self.setup_seconds["assembly"] - self.setup_seconds["lu"]
        )
        self._target_solution: FloatArray | None = None
        self._target_rhs: FloatArray | None = None
        self.target: complex | None = None
        self.sink_strength = 0.0
        self.source_point: complex | None = None
        self._coefficient_cache: tuple[Any, FloatArray, ComplexArray, ComplexArray] | None = None
        self._expansion_cache: tuple[Any, ComplexArray, ComplexArray] | None = None
        self._kernel_workspace: _Workspace | None = None
        self._tree: Any = None

    # --------------------------------------------------------------------------------------------------------
    # sizes
    # --------------------------------------------------------------------------------------------------------

    @property
    def n_panels(self) -> int:
        return int(self.z1.shape[0])

    @property
    def n_bodies(self) -> int:
        return int(self.vortex_points.shape[0])

    @property
    def n_unknowns(self) -> int:
        return self.n_panels + int(self.has_outer)

    # --------------------------------------------------------------------------------------------------------
    # assembly and solve
    # --------------------------------------------------------------------------------------------------------

    def influence_matrix(self) -> FloatArray:
        """The ``(P+1, P+1)`` system (``(P, P)`` without an outer boundary) of §6.9, assembled vectorized.

        Row ``i < P`` is panel ``i``'s boundary condition, column ``j < P`` a unit-strength panel ``j``:

        * ``collocation="flux"`` (default): the flux through panel ``i`` (integral of the normal velocity over
          the panel, exact, :meth:`_flux_columns`); the diagonal is the fluid-side limit ``pi l_i`` (half the
          ``2 pi sigma`` jump of a source sheet).  The columns then sum to zero exactly (divergence theorem),
          so the compatibility of the closed-box problem holds exactly and the slack is round-off.
        * ``collocation="midpoint"``: the normal velocity at the control point (the panel's midpoint);
          diagonal ``pi``.  Compatibility then holds only to discretisation error, and the slack absorbs it
          (measured: ~1e-5 of the flow speed around discs and squares, ~1e-2 with a cup-shaped cavity).

        The slack column is the outer rows' response to a uniform normal velocity (``l_i``, resp. 1) and the
        last row is ``Σ sigma_p l_p = 0``.

        The matrix is Fortran-ordered, the layout LAPACK factors in place (``lu_factor`` would copy a
        C-ordered one whole).  It is built by blocks of columns, whose transposes are rows of that layout, in
        work arrays of ``O(ASSEMBLY_CHUNK_ELEMENTS)`` that are reused from block to block (fresh arrays cost
        more than the arithmetic on them).  The blocks are independent and numpy releases the GIL in its
        loops, so they are shared among up to ``ASSEMBLY_THREADS`` threads.  Every entry is computed by the
        same floating-point operations whatever the block or the thread.
        """
        n, size = self.n_panels, self.n_unknowns
        # np.empty, not np.zeros: numpy asks the kernel for huge pages only for the former (measured: the first
        # touch of a fresh 200 MB matrix costs 0.07 s instead of 0.25-0.4 s); every entry is written below
        matrix = np.empty((size, size), order="F")
        by_column = matrix.T  # C-ordered view: row j is column j of the matrix
        width = max(1, ASSEMBLY_CHUNK_ELEMENTS // max(n, 1))
        blocks = [(lo, min(n, lo + width)) for lo in range(0, n, width)]
        columns = self._flux_columns if self.collocation == "flux" else self._midpoint_columns

        chord = self.z2 - self.z1
        # contiguous copies (the real and imaginary parts of complex arrays are strided views), stacked as the
        # planes that `_flux_columns` computes with: receiving points (vertices, midpoints), source vertices,
        # the chords as (im, -re) and the tangents as (im, re)
        x1, y1 = np.ascontiguousarray(self.z1.real), np.ascontiguousarray(self.z1.imag)
        x_mid, y_mid = self.control_points.real, self.control_points.imag
        geometry = (
            np.stack([x1, y1, x_mid, y_mid]),
            np.stack([x1, y1, x1, y1]),
            np.stack([chord.imag, -chord.real])[:, None, :],
            np.stack([self.tangents.imag, self.tangents.real]),
        )
        ring_ends_before = np.zeros(n + 1, dtype=np.intp)
        np.cumsum(np.isin(np.arange(n), self._ring_ends), out=ring_ends_before[1:])

        # distinct vertices at the same place (rings that touch), or so close that their squared distance
        # underflows: their logs need the guard that A(0) = 0 needs at a vertex against itself
        tiny = [(np.abs(c) < 1e-140) & (c != 0.0) for c in (self.z1.real, self.z1.imag)]
        coincident = len(np.unique(self.z1)) < n or bool(np.any(tiny[0] | tiny[1]))

        def fill(group: Sequence[tuple[int, int]]) -> None:
            work = _Workspace(2 * width, n, geometry, coincident, ring_ends_before)
            for lo, hi in group:
                columns(lo, hi, by_column[lo:hi, :n], work)

        threads = min(ASSEMBLY_THREADS, _cpu_count(), len(blocks)) if n >= THREADED_ASSEMBLY_PANELS else 1
        if threads > 1:
            from concurrent.futures import ThreadPoolExecutor

            share = -(-len(blocks) // threads)  # contiguous runs of blocks, one per thread
            with ThreadPoolExecutor(max_workers=threads) as pool:
                list(pool.map(fill, [blocks[k : k + share] for k in range(0, len(blocks), share)]))
        else:
            fill(blocks)
        diagonal = np.arange(n)
        matrix[diagonal, diagonal] = np.pi * self.lengths if self.collocation == "flux" else np.pi
        if self.has_outer:
            matrix[:n, n] = self.is_outer * (self.lengths if self.collocation == "flux" else 1.0)
            matrix[n, :n] = self.lengths
            matrix[n, n] = 0.0
        return matrix

    def _midpoint_columns(self, lo: int, hi: int, out: FloatArray, work: _Workspace) -> None:
        """Normal velocity at every control point due to unit panels ``lo:hi``, ``Re(n_i c_j)``, into ``out``
        transposed (``(hi - lo, P)``: row ``j - lo`` is column ``j``); the caller sets the diagonal."""
        nx, ny = self.normals.real[None, :], self.normals.imag[None, :]
        tx, ty = self.tangents.real[lo:hi, None], self.tangents.imag[lo:hi, None]
        points = self.control_points[None, :]
        ratio = (points - self.z1[lo:hi, None]) / (points - self.z2[lo:hi, None])
        log_ratio, angle = np.log(np.abs(ratio)), _angle(ratio)
        # Re(n_i conj(t_j) (ln|d1/d2| + i angle)), conj(t_j) being the panel's e^{-i theta}
        np.multiply(nx * tx + ny * ty, log_ratio, out=out)
        out -= (ny * tx - nx * ty) * angle

    def _flux_columns(self, lo: int, hi: int, out: FloatArray, work: _Workspace) -> None:
        """Exact flux through every panel (towards the fluid) due to unit panels ``lo:hi``, into ``out``
        transposed (``(hi - lo, P)``: row ``j - lo`` is column ``j``); the caller sets the diagonal.

        The flux through panel ``i`` towards its left normal is ``-Im ∫_i c_j dz``, with
        ``c_j = e^{-i theta_j} Log((z - z1_j)/(z - z2_j))`` continuous along panel ``i`` (its cut is panel
        ``j``).  Antiderivative: ``∫ ln(z - a) dz = A(z - a) = (z - a)(ln(z - a) - 1)`` with a branch
        continuous along panel ``i``: referenced to the principal branch at ``i``'s midpoint, since a segment
        subtends less than pi from any point off it.  The difference of the two branches from the principal
        ``Log`` of the ratio is a constant ``2 pi i k`` along the panel, read off at the midpoint.  ``A(0) = 0``
        covers panels that share a vertex.  Vertex ``k`` starts panel ``k``; panel ``j`` takes vertices ``j``
        and ``next(j)``, panel ``i`` is integrated from vertex ``i`` to vertex ``next(i)``.

        Cost: ``A`` is evaluated once per pair of vertices with the principal angle (a block's end vertex is
        the next block's first: its rows are kept in ``work``), and the difference across panel ``i`` is a
        shift along the receiving vertices (the next vertex is the next one but at the ends of the rings).  The
        few pairs where a branch differs from the principal angle (panel ``i`` crosses the cut, the horizontal
        ray left of the vertex) or where the ends of panel ``j`` straddle the cut seen from ``i``'s midpoint
        are found by a superset test and recomputed as the direct formula does, so that every entry equals
        the direct formula's to the last bit (tested).

        Pairs of arrays that take the same operation (x and y, real and imaginary parts, the two angles) are
        planes of one work array, so that one numpy call does both: the same operations on the same numbers,
        in about half the calls (each call costs Python overhead and, with several assembly threads, a
        hand-over of the GIL).
        """
        width = hi - lo
        assert work.ring_ends_before is not None
        second: NDArray[np.intp] | None = None
        if work.ring_ends_before[hi] == work.ring_ends_before[lo]:
            # no ring ends inside: the source vertices are lo..hi and panel j's end vertex is the row after j
            vertices = np.arange(lo, hi + 1)
        else:
            # the block's start vertices lo..hi-1, then the end vertices outside the block; `second` is the
            # row of each panel's end vertex
            ends = self._next[lo:hi]
            outside = (ends < lo) | (ends >= hi)
            extra = np.unique(ends[outside])
            vertices = np.concatenate([np.arange(lo, hi), extra])
            second = ends - lo
            second[outside] = width + np.searchsorted(extra, ends[outside])
        count = len(vertices)
        receiving, source, chord_planes, tangent_planes = work.geometry

        def ahead(values: FloatArray) -> FloatArray:
            """Rows (last axis but one) of the panels' end vertices: a view when they follow the start
            vertices."""
            if second is None:
                return values[..., 1 : width + 1, :]
            return values[..., second, :]

        # Vertex lo's rows are the previous block's end-vertex rows when this thread did that block: they
        # were kept in row 0 (the same numbers), and only the other rows are computed.
        first = 1 if work.carried_vertex == lo else 0
        fresh = slice(first, count)
        computed = vertices[first:]
        # (source vertex, receiving vertex or panel) arrays, planes [dx, dy, mid_dx, mid_dy]: receiving vertex
        # (x1, y1) or receiving panel's midpoint (x_mid, y_mid) minus the source vertex (x1, y1)
        offsets = work.planes("offsets", 4)[:, :count]
        np.subtract(receiving[:, None, :], source[:, computed, None], out=offsets[:, fresh])
        dx_dy = offsets[:2]
        squares = work.planes("squares", 2)[:, :count]
        np.multiply(dx_dy[:, fresh], dx_dy[:, fresh], out=squares[:, fresh])
        log_size = work.planes("log_size", 1)[0, :count]
        square = np.add(squares[0, fresh], squares[1, fresh], out=log_size[fresh])
        # u ln u -> 0 at a shared vertex: a finite log there makes A(0) = 0 without a mask
        square[np.arange(len(computed)), computed] = 1.0  # a vertex against itself
        if work.coincident_vertices:  # rings that touch: other zero distances (rare)
            square[square == 0.0] = 1.0
        np.log(square, out=square)
        square *= 0.5
        square -= 1.0
        # planes [angle, theta_mid]: arctan2 of (dy, mid_dy) over (dx, mid_dx)
        angles = work.planes("angles", 2)[:, :count]
        np.arctan2(offsets[1::2, fresh], offsets[0::2, fresh], out=angles[:, fresh])
        angle, theta_mid = angles[0], angles[1]

        # A(u) with the principal angle, u = receiving vertex minus source vertex: planes [re, im]
        a = offsets[2:]  # mid_dx and mid_dy are used up: fewer work arrays stay in cache
        products = squares  # used up
        np.multiply(dx_dy[:, fresh], log_size[fresh], out=a[:, fresh])  # [dx ln, dy ln]
        np.multiply(dx_dy[:, fresh], angle[fresh], out=products[:, fresh])  # [dx angle, dy angle]
        a[0, fresh] -= products[1, fresh]
        a[1, fresh] += products[0, fresh]
        # across panel i: A(vertex next(i)) - A(vertex i), with the branches of i's midpoint
        across = work.planes("across", 2)[:, :count]
        self._along_next(np.subtract, a[:, fresh], a[:, fresh], across[:, fresh])
        # Where a branch differs from the principal angle (`_near` shifts it: |angle - theta_mid| > pi, or
        # = pi after rounding), recompute exactly.  Seen from the source vertex, panel i subtends less than
        # pi, so a shift at either end means that its two ends' principal angles differ by more than pi (the
        # cut runs between them), or by about pi if the vertex is on the panel's line (where rounding can
        # shift): |angle(end) - angle(start)| >= pi - 1e-6 is a superset of both ends' shifts, in one test.
        scratch = products[0, fresh]
        shifted = work.planes("shifted", 1, np.bool_)[0, fresh]
        np.abs(self._along_next(np.subtract, angle[fresh], angle[fresh], scratch), out=scratch)
        np.greater_equal(scratch, np.pi - 1e-6, out=shifted)
        rows, panels = np.divmod(np.flatnonzero(shifted), self.n_panels)  # (np.nonzero is slower in 2-D)
        if rows.size:
            rows += first
            reference = theta_mid[rows, panels]
            dx, dy = dx_dy[0], dx_dy[1]

            def exact(index: NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
                branch = _near(angle[rows, index], reference)
                x, y, log = dx[rows, index], dy[rows, index], log_size[rows, index]
                return x * log - y * branch, y * log + x * branch

            end_re, end_im = exact(self._next[panels])
            start_re, start_im = exact(panels)
            across[0, rows, panels] = end_re - start_re
            across[1, rows, panels] = end_im - start_im

        # (source panel, receiving panel) arrays
        gap = np.subtract(theta_mid[:width], ahead(theta_mid), out=offsets[0, :width])
        # _wrap(gap) - gap: 0 (to round-off) or ±2 pi.  For gap + pi in [0, 2 pi), which |gap| < 3 ensures,
        # np.mod returns gap + pi itself; the others are recomputed with _wrap
        correction = np.add(gap, np.pi, out=offsets[1, :width])
        correction -= np.pi
        correction -= gap
        scratch = np.abs(gap, out=offsets[2, :width])
        wrapped = np.greater_equal(scratch, 3.0, out=work.planes("shifted", 1, np.bool_)[0, :width])
        wrapped_rows, wrapped_panels = np.divmod(np.flatnonzero(wrapped), self.n_panels)
        if wrapped_rows.size:
            wrapped = gap[wrapped_rows, wrapped_panels]
            correction[wrapped_rows, wrapped_panels] = _wrap(wrapped) - wrapped
        # planes [re, im]: across[j] - across[next(j)] - correction * (chord_im, -chord_re); subtracting
        # the product with -chord_re is adding the product with chord_re, bit for bit
        integral = np.subtract(across[:, :width], ahead(across), out=a[:, :width])
        integral -= np.multiply(correction, chord_planes, out=squares[:, :width])
        # -Im(conj(t_j) * integral) = t_im integral_re - t_re integral_im
        terms = np.multiply(tangent_planes[:, lo:hi, None], integral, out=squares[:, :width])
        np.subtract(terms[0], terms[1], out=out)
        # keep the end vertex's rows (untouched by the (source panel, ...) part above) for the next block:
        # those that the next block reads (theta_mid and across; its shift test covers only its fresh rows)
        work.carried_vertex = None
        if count == width + 1 and vertices[-1] == hi:
            angles[1, 0] = angles[1, -1]
            across[:, 0] = across[:, -1]
            work.carried_vertex = hi

    def _along_next(self, op: np.ufunc, ahead: FloatArray, here: FloatArray, out: FloatArray) -> FloatArray:
        """``op(ahead[..., next(i)], here[..., i])`` for every column ``i`` (last axis) into ``out``: a shifted
        slice, the ends of the rings (whose next vertex is their ring's first) fixed after."""
        op(ahead[..., 1:], here[..., :-1], out=out[..., :-1])
        ends = self._ring_ends
        out[..., ends] = op(ahead[..., self._next[ends]], here[..., ends])
        return out

    def _factorize(self) -> Any:
        from scipy.linalg import lu_factor

        started = time.perf_counter()
        matrix = self.influence_matrix()  # Fortran-ordered: factored in place, no copy
        assembled = time.perf_counter()
        factor = lu_factor(matrix, overwrite_a=True, check_finite=False)
        self.setup_seconds["assembly"] = assembled - started
        self.setup_seconds["lu"] = time.perf_counter() - assembled
        return factor

    def _solve(self, rhs: FloatArray) -> FloatArray:
        from scipy.linalg import lu_solve

        return lu_solve(self._factor, rhs, check_finite=False)

    def _element_rhs(self, points: ComplexArray, strengths: FloatArray, vortex: bool) -> FloatArray:
        """``(P + slack, columns)`` right-hand sides: minus the boundary condition's value for point sources
        (``vortex=False``, ``c = Q/(z - a)``) or point vortices (``c = i Gamma/(z - a)``), one column per point.

        Flux mode, exact: a source's flux through panel ``i`` is ``-Q`` times the angle the panel subtends at
        ``a`` (summing to ``-2 pi Q`` round a ring enclosing ``a``, 0 otherwise, exactly); a vortex's is
        ``-Gamma ln(|z2_i - a| / |z1_i - a|)`` (telescoping to 0 round every ring).
        """
        out = np.zeros((self.n_unknowns, points.shape[0]))
        if points.shape[0] == 0:
            return out
        if self.collocation == "flux":
            start = self.z1[:, None] - points[None, :]
            end = self.z2[:, None] - points[None, :]
            ratio = end / start
            flux = -np.log(np.abs(ratio)) if vortex else -np.angle(ratio)
        else:
            c = 1.0 / (self.control_points[:, None] - points[None, :])
            flux = np.real((1j * c if vortex else c) * self.normals[:, None])
        out[: self.n_panels] = -flux * strengths[None, :]
        return out

    def _vortex_rhs(self) -> FloatArray:
        return self._element_rhs(self.vortex_points, np.ones(self.n_bodies), vortex=True)

    def _kernel_work(self, rows: int) -> _Workspace:
        """The velocity kernel's work arrays for chunks of up to ``rows`` points, kept between calls (fresh
        arrays for every call cost about a third of the kernel's time at 36 points and 5000 panels)."""
        if self._kernel_workspace is None or self._kernel_workspace.max_rows < rows:
            self._kernel_workspace = _Workspace(rows, self.n_panels)
        return self._kernel_workspace

    def _panel_terms(self, z: ComplexArray, work: _Workspace | None = None) -> tuple[FloatArray, FloatArray]:
        """``ln|(z - z1)/(z - z2)|`` and ``arg((z - z1)/(z - z2))`` for points ``z`` (n,) against all panels.

        A unit constant-source panel from ``z1`` to ``z2`` has ``c(z) = e^{-i theta} ln((z - z1)/(z - z2))``,
        the integral of ``ds/(z - ζ(s))``.  The principal log of the ratio has its cut exactly on the panel.
        ``log|r|`` and ``angle(r)`` of the ratio are measured faster than a complex ``log`` and than a
        real-arithmetic version (fewer numpy calls, which matter at one point per call).  With ``work`` the
        results are views into its arrays, overwritten by the next call.
        """
        column = z[:, None]
        if work is None:
            ratio = (column - self.z1) / (column - self.z2)
            return np.log(np.abs(ratio)), _angle(ratio)
        rows = z.shape[0]

        def array(name: str, dtype: type) -> NDArray[Any]:
            return work.array(name, rows, dtype)

        ratio = np.subtract(column, self.z1, out=array("ratio", np.complex128))
        ratio /= np.subtract(column, self.z2, out=array("denominator", np.complex128))
        log_ratio = np.log(np.abs(ratio, out=array("size", np.float64)), out=array("log_ratio", np.float64))
        real, imag = array("real", np.float64), array("imag", np.float64)
        np.copyto(real, ratio.real)
        np.copyto(imag, ratio.imag)
        return log_ratio, np.arctan2(imag, real, out=array("angle", np.float64))  # = np.angle(ratio)

    # --------------------------------------------------------------------------------------------------------
    # targets and circulation
    # --------------------------------------------------------------------------------------------------------

    def set_target(self, z_e: complex, q_e: float = 1.0, z_source: complex | None = None) -> None:
        """Sink of strength ``q_e`` at the target ``z_e`` and the compensating source (one back-substitution).

        ``z_source`` is the compensating source of the same strength (§6.9 "Walls"): the robot's position at
        the start of the leg.  ``None`` leaves the sink's flux to the slack, i.e. a uniform inflow through
        the outer boundary (the variant §6.9 found failing in cavities; exact for unbounded fluid without an
        outer boundary).  Both points must lie in the fluid.
        """
        self.target = complex(z_e)
        self.sink_strength = float(q_e)
        self.source_point = None if z_source is None else complex(z_source)
        points = [self.target] + ([] if self.source_point is None else [self.source_point])
        strengths = [-self.sink_strength] + ([] if self.source_point is None else [self.sink_strength])
        self._target_rhs = self._element_rhs(np.array(points), np.array(strengths), vortex=False).sum(axis=1)
        self._target_solution = self._solve(self._target_rhs)
        self.forget_coefficients()

    def forget_coefficients(self) -> None:
        """Drop the cached kernel coefficients and expansions (after the leg's solution changed)."""
        self._coefficient_cache = None
        self._expansion_cache = None

    def _gammas(self, gammas: ArrayLike | None) -> FloatArray:
        if gammas is None:
            return np.zeros(self.n_bodies)
        g = np.asarray(gammas, dtype=np.float64).reshape(-1)
        if g.shape != (self.n_bodies,):
            raise ValueError(f"expected {self.n_bodies} circulations, got {g.shape[0]}")
        return g

    def right_hand_side(self, gammas: ArrayLike | None = None) -> FloatArray:
        """The system's right-hand side for the current target and circulations ``gammas`` (for checks: the
        model itself never solves with it, it superposes the stored solutions)."""
        if self.target is None:
            raise RuntimeError("call set_target first")
        if self._target_rhs is None:  # a leg restored without it (the batch keeps solutions only)
            points = [self.target] + ([] if self.source_point is None else [self.source_point])
            strengths = [-self.sink_strength] + ([] if self.source_point is None else [self.sink_strength])
            self._target_rhs = self._element_rhs(np.array(points), np.array(strengths), vortex=False).sum(
                axis=1
            )
        return self._target_rhs + self._vortex_rhs() @ self._gammas(gammas)

    def solution(self, gammas: ArrayLike | None = None) -> FloatArray:
        """Unknowns ``[sigma_1..sigma_P, (slack)]`` for circulations ``gammas`` (superposed, no solve)."""
        if self._target_solution is None:
            raise RuntimeError("call set_target first")
        return self._target_solution + self._circulation_solutions @ self._gammas(gammas)

    def strengths(self, gammas: ArrayLike | None = None) -> FloatArray:
        """Panel source strengths ``sigma`` (per unit length) for circulations ``gammas``."""
        return self.solution(gammas)[: self.n_panels]

    def slack(self, gammas: ArrayLike | None = None) -> float:
        """The slack unknown: the uniform normal velocity left on the outer boundary (0 without one)."""
        return float(self.solution(gammas)[self.n_panels]) if self.has_outer else 0.0

    def _coefficients(
        self, gammas: ArrayLike | None, include_source: bool
    ) -> tuple[FloatArray, ComplexArray, ComplexArray]:
        """Kernel coefficients for circulations ``gammas``, cached (the simulator asks with the same Γ each step).

        ``(P, 2)`` real and imaginary parts of ``sigma_j e^{-i theta_j}``, and the point singularities (sink,
        compensating source, vortices) as positions and complex strengths ``s_k`` with ``c = s_k/(z - a_k)``.
        """
        g = self._gammas(gammas)
        key = (tuple(g.tolist()), include_source)
        if self._coefficient_cache is None or self._coefficient_cache[0] != key:
            if self.target is None:
                raise RuntimeError("call set_target first")
            panel = self.strengths(g) * np.conj(self.tangents)
            points = [self.target]
            weights = [-self.sink_strength + 0j]
            if include_source and self.source_point is not None:
                points.append(self.source_point)
                weights.append(self.sink_strength + 0j)
            positions = np.concatenate([np.array(points), self.vortex_points])
            strengths = np.concatenate([np.array(weights), 1j * g])
            self._coefficient_cache = (key, np.column_stack([panel.real, panel.imag]), positions, strengths)
        return self._coefficient_cache[1:]

    # --------------------------------------------------------------------------------------------------------
    # evaluation
    # --------------------------------------------------------------------------------------------------------

    @property
    def tree(self) -> PanelTree:
        """The panels sorted into a tree for the fast evaluation of the field (built on first use)."""
        if self._tree is None:
            from apfcli.flow.panel_tree import PanelTree

            self._tree = PanelTree(self.z1, self.z2)
        return self._tree

    def expansions(self, gammas: ArrayLike | None = None) -> tuple[ComplexArray, ComplexArray]:
        """The panels' coefficients ``σ_j e^{-iθ_j}`` (1, P) in the tree's order and every tree node's
        multipole expansion (1, nodes, order) for circulations ``gammas``: what
        :meth:`PanelTree.evaluate <apfcli.flow.panel_tree.PanelTree.evaluate>` needs, cached until the
        circulations or the leg change."""
        g = self._gammas(gammas)
        key = tuple(g.tolist())
        if self._expansion_cache is None or self._expansion_cache[0] != key:
            kappa = self.tree_coefficients(g)
            self._expansion_cache = (key, kappa, self.tree.multipoles(kappa))
        return self._expansion_cache[1:]

    def tree_coefficients(self, gammas: ArrayLike | None = None) -> ComplexArray:
        """The panels' coefficients ``σ_j e^{-iθ_j}`` (1, P) in the tree's order, not cached."""
        if self.target is None:
            raise RuntimeError("call set_target first")
        return self.tree.permute(self.strengths(self._gammas(gammas)) * np.conj(self.tangents))[None]

    def conjugate_velocity(
        self, z: ArrayLike, gammas: ArrayLike | None = None, include_source: bool = True
    ) -> ComplexArray:
        """Conjugate velocity ``c = u - iv`` of the whole model at points ``z`` (any shape), vectorized.

        ``gammas`` are the bodies' circulations (``> 0`` clockwise; order of the hole boundaries).
        ``include_source=False`` drops the compensating source's own term: at the leg's start, where the
        source sits, that is the regular part of the field, i.e. the direction the robot departs in.  The
        panels' sum is evaluated by the tree (:mod:`apfcli.flow.panel_tree`: near panels exactly, far groups
        by their multipole expansions, to 1e-12 of the far field's size); :meth:`exact_conjugate_velocity`
        sums every panel.  Points must lie in the fluid (on a panel the value is one side's limit; inside a
        body it is meaningless).
        """
        z = np.asarray(z, dtype=np.complex128)
        flat = z.reshape(-1)
        _, positions, strengths = self._coefficients(gammas, include_source)
        kappa, multipoles = self.expansions(gammas)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = self.tree.evaluate(flat, np.zeros(flat.shape, dtype=np.int64), kappa, multipoles)
            # the point singularities in chunks of CHUNK_ELEMENTS / P points, as the batch and the shooting
            # cut them (a matrix product's bits can depend on its number of rows)
            rows = max(1, CHUNK_ELEMENTS // max(self.n_panels, 1))
            for lo in range(0, flat.shape[0], rows):
                chunk = flat[lo : lo + rows]
                out[lo : lo + rows] += (1.0 / (chunk[:, None] - positions)) @ strengths
        return out.reshape(z.shape)

    def exact_conjugate_velocity(
        self, z: ArrayLike, gammas: ArrayLike | None = None, include_source: bool = True
    ) -> ComplexArray:
        """:meth:`conjugate_velocity` with every panel summed exactly (for checks of the tree: about 30 ns a
        panel and a point)."""
        z = np.asarray(z, dtype=np.complex128)
        flat = z.reshape(-1)
        coefficients, positions, strengths = self._coefficients(gammas, include_source)
        out = np.empty(flat.shape, dtype=np.complex128)
        rows = max(1, CHUNK_ELEMENTS // max(self.n_panels, 1))
        with np.errstate(divide="ignore", invalid="ignore"):
            for lo in range(0, flat.shape[0], rows):
                chunk = flat[lo : lo + rows]
                log_ratio, angle = self._panel_terms(chunk, self._kernel_work(min(rows, flat.shape[0])))
                a = log_ratio @ coefficients
                b = angle @ coefficients
                c = (a[:, 0] - b[:, 1]) + 1j * (a[:, 1] + b[:, 0])  # (a0 + i a1) + i (b0 + i b1)
                c += (1.0 / (chunk[:, None] - positions)) @ strengths
                out[lo : lo + rows] = c
        return out.reshape(z.shape)

    def velocity(
        self, points: ArrayLike, gammas: ArrayLike | None = None, include_source: bool = True
    ) -> FloatArray:
        """Velocity vectors ``(N, 2)`` at ``(N, 2)`` points: ``conj(c)`` as ``(u, v)``."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        c = self.conjugate_velocity(p[:, 0] + 1j * p[:, 1], gammas, include_source)
        return np.column_stack([c.real, -c.imag])

    def normal_velocity(
        self, z: ArrayLike, normals: ArrayLike, gammas: ArrayLike | None = None
    ) -> FloatArray:
        """``Re(c n)``: the fluid's velocity component along unit ``normals`` at points ``z``."""
        return np.real(self.conjugate_velocity(z, gammas) * np.asarray(normals, dtype=np.complex128))

    def contains(self, z: ArrayLike) -> NDArray[np.bool_]:
        """Whether points lie in the fluid (even-odd rule over all panels), vectorized; on a panel: either."""
        z = np.asarray(z, dtype=np.complex128)
        flat = z.reshape(-1)
        inside = np.zeros(flat.shape, dtype=bool)
        rows = max(1, CHUNK_ELEMENTS // max(self.n_panels, 1))
        y1, y2 = self.z1.imag, self.z2.imag
        x1, x2 = self.z1.real, self.z2.real
        for lo in range(0, flat.shape[0], rows):
            x = flat[lo : lo + rows].real[:, None]
            y = flat[lo : lo + rows].imag[:, None]
            straddle = (y1 > y) != (y2 > y)
            with np.errstate(divide="ignore", invalid="ignore"):
                x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            crossings = np.count_nonzero(straddle & (x < x_cross), axis=1)
            inside[lo : lo + rows] = crossings % 2 == 1
        if not self.has_outer:
            inside = ~inside  # crossing holes only: inside a hole means an odd count
        return inside.reshape(z.shape)


# ------------------------------------------------------------------------------------------------------------
# geometry preprocessing (shapely, off the hot path)
# ------------------------------------------------------------------------------------------------------------


def _pole(ring: FloatArray) -> complex:
    """Pole of inaccessibility of a ring (shapely's polylabel), falling back to the centroid."""
    from shapely.geometry import Polygon
    from shapely.ops import polylabel

    polygon = Polygon(ring)
    if not polygon.is_valid:
        polygon = polygon.buffer(0)
    size = math.sqrt(max(polygon.area, 1e-300))
    point = polylabel(polygon, tolerance=1e-3 * size) if polygon.area > 0 else polygon.centroid
    return complex(point.x, point.y)


def free_space(
    bounds: tuple[float, float, float, float],
    obstacles: Sequence[BaseGeometry] = (),
    inflation: float = 0.0,
    circles: Sequence[tuple[float, float, float]] = (),
    panel_length: float | None = None,
) -> BaseGeometry:
    """Free space of the `panels` model (§6.1, §6.9 "Domain"): shrunk box minus inflated obstacles.

    ``obstacles`` are shapely polygons, ``circles`` ``(x, y, radius)``.  Overlapping obstacles are merged by
    the union (unmerged overlaps put control points inside other bodies); obstacles that reach the shrunk
    box's edge merge into the outer boundary.  With ``panel_length`` the arcs are drawn with chords about one
    panel long and the sag of a chord twice that long, ``(2h)^2/(8 rho)``, is added to the inflation (§6.9
    "Corners") so that straight panels stay outside the true inflated shapes (GEOS ends an arc with one
    longer filler chord).  Returns a shapely (Multi)Polygon.
    """
    from shapely import box, union_all
    from shapely.geometry import Point

    xmin, ymin, xmax, ymax = bounds
    smallest_radius = min([inflation] + [r + inflation for (_, _, r) in circles]) if circles else inflation
    # GEOS closes an arc with a filler chord that can be up to twice as long as the others: allow for 2h.
    extra = chord_sag(2 * panel_length, smallest_radius) if panel_length and smallest_radius > 0 else 0.0

    def quad_segs(radius: float) -> int:
        if not panel_length or radius <= 0:
            return 8
        return max(2, math.ceil(0.5 * math.pi * radius / panel_length))

    grown = inflation + extra
    shapes = [g.buffer(grown, quad_segs=quad_segs(grown)) if grown > 0 else g for g in obstacles]
    shapes += [Point(x, y).buffer(r + grown, quad_segs=quad_segs(r + grown)) for (x, y, r) in circles]
    room = box(xmin + inflation, ymin + inflation, xmax - inflation, ymax - inflation)
    return room.difference(union_all(shapes)) if shapes else room


def _topology(geometry: BaseGeometry) -> tuple[int, ...]:
    parts = list(getattr(geometry, "geoms", [geometry]))
    parts = [p for p in parts if not p.is_empty and p.area > 0]
    return tuple(sorted(len(p.interiors) for p in parts))


def round_concave_corners(
    space: BaseGeometry,
    radius: float,
    keep_points: Sequence[complex] = (),
    panel_length: float | None = None,
    min_radius: float | None = None,
) -> tuple[BaseGeometry, float]:
    """Round the free space's inner corners by a morphological opening of ``radius`` (§6.9 "Corners").

    ``space.buffer(-radius).buffer(radius)`` fills every corner of the free space whose interior angle is
    below pi (box corners, the inside of a cup) with a fillet of that radius, where constant panels give
    their worst spurious velocities; convex obstacle corners are untouched (they are rounded by the inflation
    already).  The opening also closes passages narrower than ``2 radius``, so the topology (components and
    holes) is checked, and every point of ``keep_points`` (start, targets) must stay inside; on failure the
    radius is halved down to ``min_radius`` (default ``radius/8``) and then the space is returned unchanged
    with radius 0.  Returns ``(geometry, radius used)``.  Use panels no longer than a quarter of the radius.
    """
    from shapely.geometry import Point

    reference = _topology(space)
    floor = radius / 8.0 if min_radius is None else min_radius
    current = radius
    while current >= floor and current > 0:
        segments = max(2, math.ceil(0.5 * math.pi * current / panel_length)) if panel_length else 8
        opened = space.buffer(-current, quad_segs=segments).buffer(current, quad_segs=segments)
        ok = not opened.is_empty and _topology(opened) == reference
        ok = ok and all(opened.contains(Point(p.real, p.imag)) for p in keep_points)
        if ok:
            return opened, current
        current /= 2.0
    return space, 0.0


def boundaries_from_polygon(space: BaseGeometry, point: complex | None = None) -> list[Boundary]:
    """:class:`Boundary` list of one free-space component: its exterior (outer) and interiors (holes).

    A MultiPolygon needs ``point`` to choose the component that contains it (the robot's).
    """
    from shapely.geometry import Point

    parts = [p for p in getattr(space, "geoms", [space]) if not p.is_empty]
    if len(parts) > 1:
        if point is None:
            raise ValueError("the free space has several components: pass the point whose component to use")
        chosen = [p for p in parts if p.covers(Point(point.real, point.imag))]
        if not chosen:
            raise ValueError("the point is not in the free space")
        parts = chosen[:1]
    if not parts:
        raise ValueError("the free space is empty")
    polygon = parts[0]
    result = [Boundary(np.asarray(polygon.exterior.coords), outer=True)]
    result += [Boundary(np.asarray(ring.coords), outer=False) for ring in polygon.interiors]
    return result


# ------------------------------------------------------------------------------------------------------------
# circulation choice (§6.9 "Symmetry")
# ------------------------------------------------------------------------------------------------------------


def suggest_circulations(
    model: PanelModel,
    z_from: complex,
    z_to: complex,
    q_e: float = 1.0,
    fraction: float = 0.5,
    tie_tolerance: float = 1e-6,
) -> FloatArray:
    """Circulation per free body that breaks the symmetric stagnation of §6.9 "Symmetry" (one per hole).

    Only bodies that the straight segment ``z_from -> z_to`` crosses get circulation; the others get 0
    (circulation on every body made the robot spiral near the goal).  Magnitude ``fraction * 2 U a`` in this
    module's units, where ``U = q_e / |z_body - z_to|`` is the sink's speed at the body and ``a`` its
    half-width across the line.  ``2 U a`` (= ``4 pi U a`` in the textbook convention
    ``W = -i Gamma/(2 pi) ln z``, which is how §6.9's "f * 4 pi U a" reads) is the circulation at which a
    cylinder's two stagnation points merge, so ``fraction = 0.5`` keeps them on the body and no closed
    streamline forms (§6.3 "no stronger than keeps the flow free of closed streamlines").

    The sign sends the robot round the more open side: ``Gamma > 0`` (clockwise) passes the body on the left
    of the travel direction (docs/algorithms.md §2.7, checked).  The openness of a side is the gap between the body
    and the nearest other boundary inside the strip beside the body on that side; equal gaps (within
    ``tie_tolerance`` relative) choose the left, ``Gamma > 0``, so symmetric scenes are deterministic.
    """
    from shapely.geometry import LineString, Polygon
    from shapely.ops import unary_union

    gammas = np.zeros(model.n_bodies)
    travel = complex(z_to) - complex(z_from)
    if abs(travel) == 0.0 or model.n_bodies == 0:
        return gammas
    direction = travel / abs(travel)
    segment = LineString([(z_from.real, z_from.imag), (z_to.real, z_to.imag)])
    bodies = [Polygon(ring) for ring in model.body_rings]
    walls = [Polygon(model.outer_ring).exterior] if model.outer_ring is not None else []
    reach = 1e6 if model.outer_ring is None else 2.0 * float(np.ptp(model.outer_ring, axis=0).max())

    def frame(ring: FloatArray) -> tuple[FloatArray, FloatArray]:
        w = ((ring[:, 0] + 1j * ring[:, 1]) - complex(z_from)) * np.conj(direction)
        return w.real, w.imag  # along the travel, and to its left

    for k, body in enumerate(bodies):
        if not segment.intersects(body):
            continue
        along, left = frame(model.body_rings[k])
        half_width = 0.5 * float(left.max() - left.min())
        speed = q_e / max(abs(model.vortex_points[k] - complex(z_to)), 1e-12)
        magnitude = fraction * 2.0 * speed * half_width

        others = unary_union([b.exterior for i, b in enumerate(bodies) if i != k] + walls)
        gaps = []
        for lo, hi in ((left.max(), left.max() + reach), (left.min() - reach, left.min())):
            corners = np.array(
                [
                    complex(along.min(), lo),
                    complex(along.max(), lo),
                    complex(along.max(), hi),
                    complex(along.min(), hi),
                ]
            )
            world = complex(z_from) + corners * direction
            strip = Polygon(np.column_stack([world.real, world.imag]))
            near = others.intersection(strip)
            gaps.append(float(body.distance(near)) if not near.is_empty else reach)
        left_gap, right_gap = gaps
        scale = max(left_gap, right_gap, 1e-300)
        sign = 1.0 if left_gap >= right_gap - tie_tolerance * scale else -1.0
        gammas[k] = sign * magnitude
    return gammas
