"""Numbers for apfcli.flow.panels: the `panels` obstacle model of ALGORITHMS.md §6.3 and §6.9."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon, box

from apfcli.flow import elements as fe
from apfcli.flow import panels
from apfcli.flow.panels import (
    Boundary,
    PanelModel,
    boundaries_from_polygon,
    chord_sag,
    free_space,
    graded_ring,
    refine_ring,
    round_concave_corners,
    suggest_circulations,
)

BOX = (0.0, 0.0, 20.0, 12.0)
BOX_RING = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 12.0], [0.0, 12.0]])
SQUARE_HOLE = np.array([[8.0, 5.0], [12.0, 5.0], [12.0, 8.0], [8.0, 8.0]])
# a cup opening to the west (-x), the target behind its back wall (east): a deep potential-flow trap
CUP = Polygon([(7, 3), (13, 3), (13, 9), (7, 9), (7, 8), (12, 8), (12, 4), (7, 4)])
H = 0.1


def disc_ring(centre: complex, radius: float, n: int) -> np.ndarray:
    angles = np.linspace(0.0, 2.0 * np.pi, n + 1)[:-1]
    return np.column_stack([centre.real + radius * np.cos(angles), centre.imag + radius * np.sin(angles)])


def cup_space() -> object:
    space = free_space(BOX, [CUP], inflation=0.3, panel_length=H)
    rounded, used = round_concave_corners(space, 0.4, keep_points=[9 + 6j, 18 + 6j], panel_length=H)
    assert used == 0.4
    return rounded


def discs_space() -> object:
    circles = [(6, 4, 1.0), (10, 8, 1.2), (14, 5, 0.8)]
    space = free_space(BOX, [], inflation=0.3, circles=circles, panel_length=H)
    return round_concave_corners(space, 0.4, panel_length=H)[0]  # the box corners


# (boundaries, start = compensating source, target, panel length)
SCENES = {
    "square-hole": (lambda: [Boundary(BOX_RING, outer=True), Boundary(SQUARE_HOLE)], 2 + 3j, 18 + 9j, 0.1),
    "cup": (lambda: boundaries_from_polygon(cup_space()), 9 + 6j, 18 + 6j, H),
    "three-bodies": (lambda: boundaries_from_polygon(discs_space()), 1 + 6j, 19 + 6j, H),
}


@pytest.fixture(scope="module", params=sorted(SCENES))
def scene(request: pytest.FixtureRequest) -> tuple[str, list[Boundary], complex, complex, float]:
    make, start, target, h = SCENES[request.param]
    return request.param, make(), start, target, h


@pytest.fixture(scope="module")
def flux_models(scene) -> tuple[str, PanelModel, np.ndarray]:
    name, boundaries, start, target, h = scene
    model = PanelModel(boundaries, h)
    model.set_target(target, 1.0, start)
    gammas = suggest_circulations(model, start, target) + 0.1  # some circulation on every body
    return name, model, gammas


def speed_scale(model: PanelModel, gammas: np.ndarray) -> float:
    """Median flow speed just off the control points: the scale the boundary errors are measured against."""
    near = model.control_points + 1e-6 * model.panel_length * model.normals
    return float(np.median(np.abs(model.conjugate_velocity(near, gammas))))


# ----------------------------------------------------------------------------------------------------------
# geometry
# ----------------------------------------------------------------------------------------------------------


def test_refine_ring_keeps_the_polygon_and_bounds_the_panel_length() -> None:
    ring = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0], [0.0, 0.7], [0.0, 0.0]])
    vertices = refine_ring(ring, 0.25)
    edges = np.roll(vertices, -1, axis=0) - vertices
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    assert lengths.max() <= 0.25 + 1e-12
    assert Polygon(vertices).area == pytest.approx(Polygon(ring).area, rel=1e-12)
    assert Polygon(ring).exterior.distance(Point(*vertices[7])) < 1e-12
    assert len(vertices) == 12 + 4 + 13 + 3  # ceil(3/.25), ceil(1/.25), ceil(3.015/.25), ceil(.7/.25)


def test_graded_ring_is_fine_at_the_corners_coarse_along_long_edges_and_keeps_the_polygon() -> None:
    """§6.9 cost: panels of h at every vertex, growing by at most the factor 1.25 (up to 8h) along an edge."""
    ring = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 0.05], [0.0, 20.0]])
    h = 0.1
    vertices = graded_ring(ring, h, 8 * h)
    edges = np.roll(vertices, -1, axis=0) - vertices
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    assert Polygon(vertices).area == pytest.approx(Polygon(ring).area, rel=1e-12)
    assert all(Polygon(ring).exterior.distance(Point(*v)) < 1e-9 for v in vertices)
    assert lengths.max() <= 8 * h + 1e-9 and lengths.min() > 0.04  # the 5 cm edge stays one panel
    at_corners = [lengths[np.argmin(np.hypot(*(vertices - corner).T))] for corner in ring[:2]]
    assert max(at_corners) <= h + 1e-9
    ratio = lengths[1:] / lengths[:-1]
    regular = (lengths[1:] > 0.06) & (lengths[:-1] > 0.06)  # leave out the 5 cm edge's own junctions
    assert np.max(np.maximum(ratio, 1 / ratio)[regular]) < 1.3  # smooth grading along the edges
    assert len(vertices) < 0.25 * len(refine_ring(ring, h))  # a quarter of the uniform count here


def test_panels_are_oriented_with_the_fluid_on_the_left(flux_models) -> None:
    _, model, _ = flux_models
    probe = model.control_points + 1e-4 * model.normals
    assert np.all(model.contains(probe))
    assert not np.any(model.contains(model.control_points - 1e-4 * model.normals))


def test_contains_matches_shapely() -> None:
    space = cup_space()
    model = PanelModel(boundaries_from_polygon(space), 0.5)
    rng = np.random.default_rng(5)
    z = rng.uniform(0, 20, 3000) + 1j * rng.uniform(0, 12, 3000)
    expected = np.array([space.contains(Point(p.real, p.imag)) for p in z])
    assert np.array_equal(model.contains(z), expected)


def test_free_space_merges_overlaps_and_fuses_obstacles_with_walls() -> None:
    touching_wall = box(0.0, 5.0, 3.0, 6.0)  # reaches the west wall: part of the outer boundary
    overlapping = [box(8.0, 4.0, 10.0, 6.0), box(9.5, 5.5, 11.0, 7.0)]  # one body after the union
    space = free_space(BOX, [touching_wall, *overlapping], inflation=0.2)
    boundaries = boundaries_from_polygon(space)
    assert [b.outer for b in boundaries] == [True, False]
    model = PanelModel(boundaries, 0.25)
    assert model.n_bodies == 1
    body = Polygon(model.body_rings[0])
    assert body.contains(Point(model.vortex_points[0].real, model.vortex_points[0].imag))
    assert body.exterior.distance(Point(model.vortex_points[0].real, model.vortex_points[0].imag)) > 0.5
    # the chord sag is added to the inflation when a panel length is given
    plain = free_space(BOX, [box(8, 4, 10, 6)], inflation=0.3)
    sagged = free_space(BOX, [box(8, 4, 10, 6)], inflation=0.3, panel_length=0.2)
    perimeter = box(8, 4, 10, 6).buffer(0.3).length
    # ...the sag of a chord of 2h (GEOS's filler chord at the end of an arc can be that long)
    assert plain.area - sagged.area == pytest.approx(perimeter * chord_sag(2 * 0.2, 0.3), rel=0.1)


def test_rounding_keeps_the_topology_and_refuses_to_close_passages() -> None:
    space = cup_space()
    original = free_space(BOX, [CUP], inflation=0.3, panel_length=H)
    assert space.area < original.area  # fillets took the inner corners
    assert len(space.interiors) == len(original.interiors) == 1
    # a 0.6 m gap between two blocks would close with radius 0.4: the radius is halved until it stays open
    blocks = free_space(BOX, [box(5, 0.2, 9, 6.0), box(5, 6.6, 9, 11.8)], inflation=0.0)
    rounded, used = round_concave_corners(blocks, 0.4)
    assert 0 < used < 0.3
    assert rounded.geom_type == "Polygon" and len(rounded.interiors) == len(blocks.interiors)
    _, none = round_concave_corners(blocks, 0.4, keep_points=[7 + 6.3j + 0.29j], min_radius=0.39)
    assert none == 0.0


def test_boundaries_from_polygon_picks_the_robots_component() -> None:
    split = free_space(BOX, [box(9, -1, 11, 13)], inflation=0.1)  # a wall across the box: two rooms
    with pytest.raises(ValueError):
        boundaries_from_polygon(split)
    west = boundaries_from_polygon(split, point=2 + 6j)
    assert Polygon(west[0].coords).bounds[2] < 9.0
    with pytest.raises(ValueError):
        boundaries_from_polygon(split, point=10 + 6j)


# ----------------------------------------------------------------------------------------------------------
# accuracy against exact solutions
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("collocation, order", [("flux", 2.0), ("midpoint", 1.0)])
def test_unbounded_disc_converges_to_the_circle_theorem(collocation: str, order: float) -> None:
    """A disc in unbounded fluid (no outer boundary, no source) vs §2.1 + §2.7, as the polygon is refined."""
    z_c, r, z_e, gamma = 10.0 + 0.0j, 1.2, 20.0 + 0.0j, 1.5
    points = np.array([5.0 + 0j, 8.0 + 2.0j, 10.0 + 2.0j, 12.0 - 1.5j, 0.0j, 30.0 + 5.0j])
    exact = fe.cylinder_velocity(points, z_c, r, z_e, 1.0) + fe.vortex_velocity(points, z_c, gamma)
    errors = []
    for n in (128, 256, 512):
        model = PanelModel([Boundary(disc_ring(z_c, r, n), vortex_point=z_c)], 1.0, collocation=collocation)
        model.set_target(z_e, 1.0)
        assert model.slack([gamma]) == 0.0
        errors.append(np.max(np.abs(model.conjugate_velocity(points, [gamma]) - exact) / np.abs(exact)))
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(rates > order - 0.2)
    assert errors[-1] < (1e-5 if collocation == "flux" else 1e-3)


def test_interior_disc_domain_matches_the_image_solution() -> None:
    """Source and sink inside a circular wall: images at R^2/conj(a); the closed-domain machinery."""
    radius, source, sink = 5.0, 1.0 + 1.0j, -2.0 + 0.5j

    def exact(z: np.ndarray) -> np.ndarray:
        return (
            1.0 / (z - source)
            - 1.0 / (z - sink)
            + 1.0 / (z - radius**2 / np.conj(source))
            - 1.0 / (z - radius**2 / np.conj(sink))
        )

    model = PanelModel([Boundary(disc_ring(0j, radius, 512), outer=True)], 1.0)
    model.set_target(sink, 1.0, source)
    z = np.array([0.0j, 3.0 + 1.0j, -4.0 + 0.5j, -4.5j, 4.8 * np.exp(0.3j)])
    assert np.max(np.abs(model.conjugate_velocity(z) - exact(z)) / np.abs(exact(z))) < 1e-4
    assert abs(model.slack()) < 1e-14


# ----------------------------------------------------------------------------------------------------------
# boundary conditions
# ----------------------------------------------------------------------------------------------------------


def test_midpoint_collocation_zero_normal_velocity_at_control_points(scene) -> None:
    name, boundaries, start, target, h = scene
    model = PanelModel(boundaries, h, collocation="midpoint")
    model.set_target(target, 1.0, start)
    gammas = suggest_circulations(model, start, target) + 0.1
    scale = speed_scale(model, gammas)
    # evaluated independently of the matrix: the field just (1e-11 h) inside the fluid
    near = model.control_points + 1e-11 * h * model.normals
    normal = np.real(model.conjugate_velocity(near, gammas) * model.normals)
    slack = model.slack(gammas)
    # holes: zero; outer boundary: the uniform slack velocity -s, nothing else
    residual = normal + slack * model.is_outer
    assert np.max(np.abs(residual)) < 1e-9 * scale
    # the slack absorbs the collocation's compatibility error: small, but not round-off (measured:
    # square hole 1e-6, three bodies 1e-5, the cup ~1e-2 of the median speed)
    assert abs(slack) < {"square-hole": 1e-4, "three-bodies": 1e-3, "cup": 5e-2}[name] * scale


def panel_mean_normal_velocity(model: PanelModel, panels: np.ndarray, gammas, nodes: int = 96) -> np.ndarray:
    """Mean normal velocity over each panel by Gauss-Legendre after ``s = sin^2(pi tau / 2)``, which clusters
    the nodes at the ends where the velocity has its log singularities (independent of the matrix)."""
    tau, weight = np.polynomial.legendre.leggauss(nodes)
    tau = 0.5 * (tau + 1.0)
    s = np.sin(0.5 * np.pi * tau) ** 2
    ds = 0.5 * np.pi * np.sin(np.pi * tau) * 0.5 * weight  # ds/dtau times the [0, 1] weights
    z1, z2, n = (a[panels, None] for a in (model.z1, model.z2, model.normals))
    z = z1 + s * (z2 - z1) + 1e-12 * n  # a hair inside the fluid, so each panel is seen from its side
    normal = np.real(model.conjugate_velocity(z, gammas) * n)
    return normal @ ds


def test_flux_collocation_zero_flux_through_every_panel(flux_models) -> None:
    name, model, gammas = flux_models
    scale = speed_scale(model, gammas)
    assert abs(model.slack(gammas)) < 1e-12 * scale  # exactly compatible: the slack is round-off
    panels = np.random.default_rng(11).choice(model.n_panels, 200, replace=False)
    mean = np.abs(panel_mean_normal_velocity(model, panels, gammas)) / scale
    # zero to the quadrature's precision (measured: median 4e-13, worst 8e-8 next to corners)
    assert np.median(mean) < 1e-10
    assert np.max(mean) < 1e-6
    # whereas midpoint collocation leaves a net flux through the panels (zero normal velocity at midpoints;
    # measured median 2e-5 to 2e-2 of the speed, worst 0.04 to 0.8)
    midpoint = PanelModel(SCENES[name][0](), model.panel_length, collocation="midpoint")
    midpoint.set_target(model.target, 1.0, model.source_point)
    assert np.max(np.abs(panel_mean_normal_velocity(midpoint, panels, gammas))) > 1e-3 * scale


def test_flux_through_panels_from_the_matrix_and_gamma_superposition_equal_a_fresh_solve(flux_models) -> None:
    _, model, gammas = flux_models
    matrix = model.influence_matrix()
    fresh = np.linalg.solve(matrix, model.right_hand_side(gammas))
    assert np.allclose(model.solution(gammas), fresh, rtol=0, atol=1e-10 * np.max(np.abs(fresh)))
    # a change of circulation reuses the factorisation and the stored unit solutions
    other = -2.0 * gammas
    fresh_other = np.linalg.solve(matrix, model.right_hand_side(other))
    assert np.allclose(model.solution(other), fresh_other, rtol=0, atol=1e-10 * np.max(np.abs(fresh_other)))
    z = model.control_points[::37] + 0.3 * model.normals[::37]
    direct = model.conjugate_velocity(z, other)
    sigma = fresh_other[: model.n_panels]
    log_ratio, angle = model._panel_terms(z)
    by_hand = (log_ratio + 1j * angle) @ (sigma * np.conj(model.tangents))
    by_hand += -1.0 / (z - model.target) + 1.0 / (z - model.source_point)
    by_hand += (1j / (z[:, None] - model.vortex_points)) @ other
    assert np.allclose(direct, by_hand, rtol=1e-10)
    assert np.max(np.abs(matrix[: model.n_panels, : model.n_panels].sum(axis=0))) < 1e-10  # columns: 0 flux


def test_between_control_points_the_normal_velocity_is_small(flux_models) -> None:
    """Quarter points of every panel, 1e-6 h inside: constant panels leave a normal velocity there."""
    name, model, gammas = flux_models
    scale = speed_scale(model, gammas)
    quarter = np.concatenate([model.z1 + f * (model.z2 - model.z1) for f in (0.25, 0.75)])
    normals = np.concatenate([model.normals, model.normals])
    normal = np.abs(np.real(model.conjugate_velocity(quarter + 1e-6 * H * normals, gammas) * normals))
    median, p95, worst = np.percentile(normal, [50, 95, 100]) / scale
    # measured (h = 0.1): median 0.3-0.6 %, 95th percentile 2.5 % (smooth bodies) to 12 % (fillets
    # of the cup's inner corners, where the fictitious flow inside the thin wall bends), max at sharp corners
    assert median < 0.01
    assert p95 < {"three-bodies": 0.04, "square-hole": 0.08, "cup": 0.2}[name]
    if name == "three-bodies":  # smooth boundaries: no corner singularities
        assert worst < 0.1


def test_circulation_round_each_body_is_its_gamma(flux_models) -> None:
    """∮ c dz = -2 pi Gamma round a body (the vortex of §2.7, Γ > 0 clockwise), and no net flux out of it.

    The contour is the body's outline pushed 5 cm into the fluid (any shape, a cup's too), densely sampled.
    """
    import shapely

    _, model, gammas = flux_models
    checked = 0
    for k, ring in enumerate(model.body_rings):
        outline = shapely.segmentize(Polygon(ring).buffer(0.05, quad_segs=32).exterior, 0.002)
        points = np.asarray(outline.coords)
        contour = points[:, 0] + 1j * points[:, 1]
        if not np.all(model.contains(contour)):
            continue  # the pushed outline would cross another boundary
        c = model.conjugate_velocity(contour, gammas)
        dz = np.diff(contour)
        integral = np.sum(0.5 * (c[:-1] + c[1:]) * dz)  # trapezoid rule along the closed polyline
        sign = 1.0 if Polygon(points).exterior.is_ccw else -1.0
        assert sign * integral.real == pytest.approx(-2.0 * np.pi * gammas[k], abs=2e-4)
        assert abs(integral.imag) < 2e-4
        checked += 1
    assert checked == len(model.body_rings)  # every body, none skipped


def test_without_compensating_source_the_slack_is_the_uniform_inflow() -> None:
    model = PanelModel([Boundary(BOX_RING, outer=True), Boundary(SQUARE_HOLE)], 0.25)
    model.set_target(18 + 9j, 2.0)
    assert model.slack() == pytest.approx(-2.0 * np.pi * 2.0 / 64.0, rel=1e-12)


def test_regular_part_at_the_compensating_source_gives_the_departure_direction() -> None:
    model = PanelModel([Boundary(BOX_RING, outer=True), Boundary(SQUARE_HOLE)], 0.25)
    model.set_target(18 + 9j, 1.0, 2 + 3j)
    regular = model.conjugate_velocity(np.array([2 + 3j]), include_source=False)[0]
    assert np.isfinite(regular) and abs(regular) > 0
    near = 2 + 3j + 1e-6 * np.exp(1j * np.linspace(0, 2 * np.pi, 9)[:-1])
    around = model.conjugate_velocity(near) - 1.0 / (near - (2 + 3j))  # the source's own term, as rounded
    assert np.allclose(around, regular, rtol=1e-4)


# ----------------------------------------------------------------------------------------------------------
# assembly: the blocked, threaded assembly against the direct formulas, row by row
# ----------------------------------------------------------------------------------------------------------


def reference_flux_row(model: PanelModel, i: int) -> np.ndarray:
    """Row ``i`` of the flux system by the direct formulas (module docstring of `_flux_columns`): the flux
    through panel ``i`` due to every unit panel, ``-Im(conj(t_j) ∫_i Log((z - z1_j)/(z - z2_j)) dz)``, with
    the antiderivative's branch referenced to panel ``i``'s midpoint."""
    x1, y1 = model.z1.real, model.z1.imag
    mid = model.control_points[i]
    nxt = model._next
    ends = np.array([i, nxt[i]])  # panel i runs from vertex i to vertex next(i)
    dx = x1[ends, None] - x1[None, :]
    dy = y1[ends, None] - y1[None, :]
    square = dx * dx + dy * dy
    log_size = 0.5 * np.log(np.where(square == 0.0, 1.0, square)) - 1.0
    angle = np.arctan2(dy, dx)
    theta_mid = np.arctan2(mid.imag - y1, mid.real - x1)
    delta = angle - theta_mid
    branch = angle - 2.0 * np.pi * ((delta > np.pi).astype(np.float64) - (delta <= -np.pi))
    a_re = dx * log_size - dy * branch  # u (ln u - 1), u = vertex of panel i minus every vertex
    a_im = dy * log_size + dx * branch
    across_re, across_im = a_re[1] - a_re[0], a_im[1] - a_im[0]
    gap = theta_mid - theta_mid[nxt]
    correction = (np.mod(gap + np.pi, 2.0 * np.pi) - np.pi) - gap
    chord = model.z2[i] - model.z1[i]
    integral_re = across_re - across_re[nxt] - correction * chord.imag
    integral_im = across_im - across_im[nxt] + correction * chord.real
    row = model.tangents.imag * integral_re - model.tangents.real * integral_im
    row[i] = np.pi * model.lengths[i]
    return row


def reference_midpoint_row(model: PanelModel, i: int) -> np.ndarray:
    """Row ``i`` of the midpoint system: ``Re(n_i c_j)`` at panel ``i``'s midpoint for every unit panel."""
    nx, ny = model.normals[i].real, model.normals[i].imag
    tx, ty = model.tangents.real, model.tangents.imag
    ratio = (model.control_points[i] - model.z1) / (model.control_points[i] - model.z2)
    row = (nx * tx + ny * ty) * np.log(np.abs(ratio)) - (ny * tx - nx * ty) * np.angle(ratio)
    row[i] = np.pi
    return row


def reference_matrix(model: PanelModel) -> np.ndarray:
    n = model.n_panels
    matrix = np.zeros((model.n_unknowns, model.n_unknowns))
    row = reference_flux_row if model.collocation == "flux" else reference_midpoint_row
    for i in range(n):
        matrix[i, :n] = row(model, i)
    if model.has_outer:
        matrix[:n, n] = model.is_outer * (model.lengths if model.collocation == "flux" else 1.0)
        matrix[n, :n] = model.lengths
    return matrix


def small_rings() -> list[Boundary]:
    """The box and 24 small bodies of 3 to 6 sides, both orientations: rings of a few panels, so that blocks
    of columns contain ring ends (whose next vertex is the ring's first)."""
    rng = np.random.default_rng(3)
    boundaries = [Boundary(BOX_RING, outer=True)]
    for k in range(24):
        centre = complex(2.0 + 3.2 * (k % 6), 2.0 + 2.6 * (k // 6)) + complex(*rng.uniform(-0.4, 0.4, 2))
        sides = 3 + k % 4
        angles = rng.uniform(0, 2 * np.pi) + 2 * np.pi * np.arange(sides)[:: 1 if k % 2 else -1] / sides
        corners = centre + 0.5 * np.exp(1j * angles)
        boundaries.append(Boundary(np.column_stack([corners.real, corners.imag])))
    return boundaries


ASSEMBLY_SCENES = {
    "square-hole": (SCENES["square-hole"][0], 0.1),
    "cup": (SCENES["cup"][0], H),
    "three-bodies": (SCENES["three-bodies"][0], H),
    "small-rings": (small_rings, 0.25),
    # no outer boundary (no slack), discs of a few panels
    "holes-only": (lambda: [Boundary(disc_ring(c, 0.7, 9)) for c in (3 + 2j, 6 + 2.5j, 4 + 5j)], 0.3),
    # two squares that touch at a corner: two distinct vertices at the same place
    "touching": (
        lambda: [Boundary(BOX_RING, outer=True), Boundary(SQUARE_HOLE), Boundary(SQUARE_HOLE + 4.0)],
        0.5,
    ),
}


@pytest.mark.parametrize("collocation", ["flux", "midpoint"])
@pytest.mark.parametrize("name", sorted(ASSEMBLY_SCENES))
def test_blocked_assembly_equals_the_direct_formulas_to_the_last_bit(
    name: str, collocation: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every entry of the fast assembly is the direct formula's, bit for bit (signed zeros included), whatever
    the block width and the number of threads: the outputs of the planner do not depend on them."""
    make, h = ASSEMBLY_SCENES[name]
    model = PanelModel(make(), h, collocation=collocation)
    if name == "touching":
        assert len(np.unique(model.z1)) < model.n_panels  # the case is exercised
    reference = reference_matrix(model)
    # sanity of the reference itself (divergence theorem): a unit panel's flux through all panels into the
    # fluid is zero in the closed box, and in unbounded fluid its whole output 2 pi l_j (which leaves to infinity)
    if collocation == "flux":
        sums = reference[: model.n_panels, : model.n_panels].sum(axis=0)
        expected = 0.0 if model.has_outer else 2.0 * np.pi * model.lengths
        assert np.max(np.abs(sums - expected)) < 1e-10
    monkeypatch.setattr(panels, "THREADED_ASSEMBLY_PANELS", 1)
    # the default, one column per block, and small blocks shared by four threads
    for chunk, threads in ((panels.ASSEMBLY_CHUNK_ELEMENTS, 1), (1, 1), (8 * model.n_panels, 4)):
        monkeypatch.setattr(panels, "ASSEMBLY_CHUNK_ELEMENTS", chunk)
        monkeypatch.setattr(panels, "ASSEMBLY_THREADS", threads)
        monkeypatch.setattr(panels, "_cpu_count", lambda: 4)
        matrix = model.influence_matrix()
        assert matrix.flags.f_contiguous
        assert np.array_equal(matrix, reference), np.max(np.abs(matrix - reference))
        assert np.array_equal(np.signbit(matrix), np.signbit(reference))


# ----------------------------------------------------------------------------------------------------------
# the flux assembly as it was before it computed in planes (commit b0fe790), kept to check bit-identity
# ----------------------------------------------------------------------------------------------------------

near, wrap = panels._near, panels._wrap  # unchanged helpers
_LEGACY_CARRIED = ("dx", "dy", "log_size", "angle", "theta_mid", "across_re", "across_im")


class LegacyWorkspace:
    def __init__(self, max_rows: int, columns: int, geometry: tuple, coincident_vertices: bool) -> None:
        self.max_rows, self.columns = max_rows, columns
        self.geometry = geometry
        self.coincident_vertices = coincident_vertices
        self.carried_vertex: int | None = None
        self._arrays: dict[str, np.ndarray] = {}

    def array(self, name: str, rows: int, dtype: type = np.float64) -> np.ndarray:
        if name not in self._arrays:
            self._arrays[name] = np.empty((self.max_rows, self.columns), dtype=dtype)
        return self._arrays[name][:rows]


def legacy_flux_matrix(model: PanelModel, chunk_elements: int = 1 << 15) -> np.ndarray:
    """The ``(P, P)`` panel block of the flux system by the b0fe790 assembly (one thread, its default
    blocks), the diagonal included."""
    n = model.n_panels
    matrix = np.empty((n, n), order="F")
    width = max(1, chunk_elements // n)
    chord = model.z2 - model.z1
    geometry = tuple(
        np.ascontiguousarray(a)
        for a in (model.z1.real, model.z1.imag, model.control_points.real, model.control_points.imag)
    ) + (np.ascontiguousarray(chord.real), np.ascontiguousarray(chord.imag))
    tiny = [(np.abs(c) < 1e-140) & (c != 0.0) for c in (model.z1.real, model.z1.imag)]
    coincident = len(np.unique(model.z1)) < n or bool(np.any(tiny[0] | tiny[1]))
    work = LegacyWorkspace(2 * width, n, geometry, coincident)
    for lo in range(0, n, width):
        hi = min(n, lo + width)
        legacy_flux_columns(model, lo, hi, matrix.T[lo:hi], work)
    matrix[np.arange(n), np.arange(n)] = np.pi * model.lengths
    return matrix


def legacy_flux_columns(self: PanelModel, lo: int, hi: int, out: np.ndarray, work: LegacyWorkspace) -> None:
    """`PanelModel._flux_columns` as of commit b0fe790 (before the assembly computed in planes)."""
    width = hi - lo
    # source vertices: the block's start vertices lo..hi-1, then the end vertices outside the block
    # (usually just hi); `second` is the row of each panel's end vertex
    ends = self._next[lo:hi]
    outside = (ends < lo) | (ends >= hi)
    extra = np.unique(ends[outside])
    vertices = np.concatenate([np.arange(lo, hi), extra])
    second = ends - lo
    second[outside] = width + np.searchsorted(extra, ends[outside])
    count = len(vertices)
    x1, y1, x_mid, y_mid, chord_re, chord_im = work.geometry

    def array(name: str, rows: int = count, dtype: type = np.float64) -> np.ndarray:
        return work.array(name, rows, dtype)

    def ahead(values: np.ndarray) -> np.ndarray:
        """Rows of the panels' end vertices: a view when they follow the start vertices (no ring ends)."""
        if second[0] == 1 and second[-1] == width and (width < 2 or np.all(np.diff(second) == 1)):
            return values[1 : width + 1]
        return values[second]

    # (source vertex, receiving vertex or panel) arrays; a buffer is reused once its content is used up.
    # Vertex lo's rows are the previous block's end-vertex rows when this thread did that block: they
    # were kept in row 0 (the same numbers), and only the other rows are computed.
    fresh = slice(1 if work.carried_vertex == lo else 0, None)
    computed = vertices[fresh]
    dx, dy, log_size, angle, theta_mid, across_re, across_im = (array(name) for name in _LEGACY_CARRIED)
    scratch = array("scratch")
    np.subtract(x1[None, :], x1[computed, None], out=dx[fresh])
    np.subtract(y1[None, :], y1[computed, None], out=dy[fresh])
    square = np.multiply(dx[fresh], dx[fresh], out=log_size[fresh])
    square += np.multiply(dy[fresh], dy[fresh], out=scratch[fresh])
    # u ln u -> 0 at a shared vertex: a finite log there makes A(0) = 0 without a mask
    square[np.arange(len(computed)), computed] = 1.0  # a vertex against itself
    if work.coincident_vertices:  # rings that touch: other zero distances (rare)
        square[square == 0.0] = 1.0
    np.log(square, out=square)
    square *= 0.5
    square -= 1.0
    np.arctan2(dy[fresh], dx[fresh], out=angle[fresh])
    mid_dx = np.subtract(x_mid[None, :], x1[computed, None], out=across_re[fresh])
    mid_dy = np.subtract(y_mid[None, :], y1[computed, None], out=across_im[fresh])
    np.arctan2(mid_dy, mid_dx, out=theta_mid[fresh])

    # A(u) with the principal angle, u = receiving vertex minus source vertex
    a_re = np.multiply(dx[fresh], log_size[fresh], out=array("a_re")[fresh])
    a_re -= np.multiply(dy[fresh], angle[fresh], out=scratch[fresh])
    a_im = np.multiply(dy[fresh], log_size[fresh], out=array("a_im")[fresh])
    a_im += np.multiply(dx[fresh], angle[fresh], out=scratch[fresh])
    # across panel i: A(vertex next(i)) - A(vertex i), with the branches of i's midpoint
    legacy_along_next(self, np.subtract, a_re, a_re, across_re[fresh])
    legacy_along_next(self, np.subtract, a_im, a_im, across_im[fresh])
    # Where a branch differs from the principal angle (`_near` shifts it: |angle - theta_mid| > pi, or
    # = pi after rounding), recompute exactly.  Seen from the source vertex, panel i subtends less than
    # pi, so a shift at either end means that its two ends' principal angles differ by more than pi (the
    # cut runs between them), or by about pi if the vertex is on the panel's line (where rounding can
    # shift): |angle(end) - angle(start)| >= pi - 1e-6 is a superset of both ends' shifts, in one test.
    shifted = array("shifted", dtype=np.bool_)
    np.abs(legacy_along_next(self, np.subtract, angle, angle, scratch), out=scratch)
    np.greater_equal(scratch, np.pi - 1e-6, out=shifted)
    rows, panels = np.divmod(np.flatnonzero(shifted), self.n_panels)  # (np.nonzero is slower in 2-D)
    if rows.size:
        reference = theta_mid[rows, panels]

        def exact(index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            branch = near(angle[rows, index], reference)
            x, y, log = dx[rows, index], dy[rows, index], log_size[rows, index]
            return x * log - y * branch, y * log + x * branch

        end_re, end_im = exact(self._next[panels])
        start_re, start_im = exact(panels)
        across_re[rows, panels] = end_re - start_re
        across_im[rows, panels] = end_im - start_im

    # (source panel, receiving panel) arrays
    scratch = array("a_re", width)
    gap = np.subtract(theta_mid[:width], ahead(theta_mid), out=array("a_im", width))
    # wrap(gap) - gap: 0 (to round-off) or ±2 pi.  For gap + pi in [0, 2 pi), which |gap| < 3 ensures,
    # np.mod returns gap + pi itself; the others are recomputed with _wrap
    correction = np.add(gap, np.pi, out=dx[:width])
    correction -= np.pi
    correction -= gap
    np.abs(gap, out=scratch)
    wrapped = np.greater_equal(scratch, 3.0, out=shifted[:width])
    wrapped_rows, wrapped_panels = np.divmod(np.flatnonzero(wrapped), self.n_panels)
    if wrapped_rows.size:
        wrapped = gap[wrapped_rows, wrapped_panels]
        correction[wrapped_rows, wrapped_panels] = wrap(wrapped) - wrapped
    integral_re = np.subtract(across_re[:width], ahead(across_re), out=dy[:width])
    integral_re -= np.multiply(correction, chord_im, out=scratch)
    integral_im = np.subtract(across_im[:width], ahead(across_im), out=angle[:width])
    integral_im += np.multiply(correction, chord_re, out=scratch)
    # -Im(conj(t_j) * integral)
    np.multiply(self.tangents.imag[lo:hi, None], integral_re, out=out)
    out -= np.multiply(self.tangents.real[lo:hi, None], integral_im, out=scratch)
    # keep the end vertex's rows (untouched by the (source panel, ...) part above) for the next block
    work.carried_vertex = None
    if count == width + 1 and vertices[-1] == hi:
        for name in _LEGACY_CARRIED:
            rows_of_vertices = array(name)
            rows_of_vertices[0] = rows_of_vertices[-1]
        work.carried_vertex = hi


def legacy_along_next(
    self: PanelModel, op: np.ufunc, ahead: np.ndarray, here: np.ndarray, out: np.ndarray
) -> np.ndarray:
    """``op(ahead[:, next(i)], here[:, i])`` for every column ``i`` into ``out``: a shifted slice, the ends
    of the rings (whose next vertex is their ring's first) fixed after."""
    op(ahead[:, 1:], here[:, :-1], out=out[:, :-1])
    ends = self._ring_ends
    out[:, ends] = op(ahead[:, self._next[ends]], here[:, ends])
    return out


def many_discs() -> list[Boundary]:
    """The box and 40 discs of 7 to 40 panels: many rings, so many blocks contain ring ends."""
    rng = np.random.default_rng(11)
    boundaries = [Boundary(BOX_RING, outer=True)]
    for k in range(40):
        centre = complex(1.2 + 2.2 * (k % 8), 1.5 + 2.2 * (k // 8)) + complex(*rng.uniform(-0.2, 0.2, 2))
        boundaries.append(Boundary(disc_ring(centre, rng.uniform(0.3, 0.7), int(rng.integers(7, 41)))))
    return boundaries


LEGACY_SCENES = {
    # (boundaries, panel length): from about 100 to 3 000 panels
    "small-rings-140": (small_rings, 2.0),
    "three-bodies-600": (SCENES["three-bodies"][0], 1.0),
    "cup-1000": (SCENES["cup"][0], 0.1),
    "many-discs-1800": (many_discs, 0.12),
    "square-hole-3000": (SCENES["square-hole"][0], 0.026),
}


@pytest.mark.parametrize("name", sorted(LEGACY_SCENES))
def test_flux_assembly_equals_the_previous_implementation_bit_for_bit(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The flux matrix of the current assembly (threaded, default blocks, and single-column blocks) is the
    b0fe790 assembly's (kept above), bit for bit: the planner's outputs did not change with the speed-up."""
    make, h = LEGACY_SCENES[name]
    model = PanelModel(make(), h)
    n = model.n_panels
    assert abs(n / int(name.rsplit("-", 1)[1]) - 1.0) < 0.1  # the size in the name
    expected = legacy_flux_matrix(model)
    monkeypatch.setattr(panels, "THREADED_ASSEMBLY_PANELS", 1)
    monkeypatch.setattr(panels, "_cpu_count", lambda: 4)
    for chunk, threads in ((panels.ASSEMBLY_CHUNK_ELEMENTS, 2), (3 * n, 4), (1, 1)):
        monkeypatch.setattr(panels, "ASSEMBLY_CHUNK_ELEMENTS", chunk)
        monkeypatch.setattr(panels, "ASSEMBLY_THREADS", threads)
        matrix = model.influence_matrix()[:n, :n]
        assert np.array_equal(matrix, expected), np.max(np.abs(matrix - expected))
        assert np.array_equal(np.signbit(matrix), np.signbit(expected))


def test_angle_of_contiguous_parts_is_numpys_angle_bit_for_bit() -> None:
    """The velocity kernel's `_angle` (arctan2 of contiguous copies, faster) returns ``np.angle``'s numbers."""
    rng = np.random.default_rng(8)
    values = (rng.standard_normal(200_000) + 1j * rng.standard_normal(200_000)) * np.exp(
        rng.uniform(-30, 30, 200_000)
    )
    special = [0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan]
    values = np.concatenate([values, [complex(a, b) for a in special for b in special]])
    expected = np.angle(values)
    got = panels._angle(values)
    assert np.array_equal(got, expected, equal_nan=True)
    assert np.array_equal(np.signbit(got), np.signbit(expected))


def test_the_matrix_is_factored_in_place_and_the_setup_time_is_split() -> None:
    from scipy.linalg import lu_factor

    model = PanelModel(boundaries_from_polygon(discs_space()), H)
    assert set(model.setup_seconds) == {"assembly", "lu", "rest"}
    assert all(seconds >= 0.0 for seconds in model.setup_seconds.values())
    matrix = model.influence_matrix()
    lu, pivots = lu_factor(matrix, overwrite_a=True, check_finite=False)
    assert np.shares_memory(lu, matrix)  # Fortran order: LAPACK worked on the matrix itself, no copy
    assert np.array_equal(lu, model._factor[0]) and np.array_equal(pivots, model._factor[1])


# ----------------------------------------------------------------------------------------------------------
# circulation choice and streamlines
# ----------------------------------------------------------------------------------------------------------


def streamline(
    model: PanelModel, start: complex, target: complex, gammas, step: float = 0.05, steps: int = 3000
):
    """Constant-step RK4 along the flow heading from the compensating source, as a robot would go."""

    def heading(z: complex, regular: bool = False) -> complex:
        v = np.conj(model.conjugate_velocity(np.array([z]), gammas, include_source=not regular)[0])
        return v / abs(v)

    z = start + step * heading(start, regular=True)  # leave the source along the regular part
    path = [start, z]
    for _ in range(steps):
        k1 = heading(z)
        k2 = heading(z + 0.5 * step * k1)
        k3 = heading(z + 0.5 * step * k2)
        k4 = heading(z + step * k3)
        direction = k1 + 2 * k2 + 2 * k3 + k4
        z = z + step * direction / abs(direction)
        path.append(z)
        if abs(z - target) < 0.15:
            break
    return np.array(path)


def test_streamline_from_inside_a_cup_reaches_the_target_without_crossing_a_boundary() -> None:
    space = cup_space()
    model = PanelModel(boundaries_from_polygon(space), H)
    start, target = 9 + 6j, 18 + 6j
    model.set_target(target, 1.0, start)
    gammas = suggest_circulations(model, start, target)
    assert gammas[0] > 0  # symmetric cup, symmetric room: the tie-break sends it north (left)
    path = streamline(model, start, target, gammas)
    assert abs(path[-1] - target) < 0.15
    line = LineString(np.column_stack([path.real, path.imag]))
    assert space.contains(line)
    assert space.boundary.distance(line) > 0.15  # clearance from the inflated boundary
    assert np.max(path.imag) > 9.3  # over the top of the cup
    assert path.real.min() < 7.0  # out through the mouth first


@pytest.mark.parametrize("gamma, side", [(0.4, 1.0), (-0.4, -1.0)])
def test_panel_vortex_sign_passes_north_for_positive_gamma(gamma: float, side: float) -> None:
    model = PanelModel([Boundary(BOX_RING, outer=True), Boundary(disc_ring(10 + 6j, 1.5, 64))], 0.25)
    start, target = 2 + 6j, 18 + 6j
    model.set_target(target, 1.0, start)
    path = streamline(model, start, target, [gamma])
    assert abs(path[-1] - target) < 0.15
    passing = path[np.argmin(np.abs(path.real - 10.0))]
    assert side * (passing.imag - 6.0) > 1.5


def test_suggested_circulations_only_for_blocking_bodies_towards_the_open_side() -> None:
    near_north_wall = disc_ring(10 + 8.5j, 1.0, 48)  # blocks the line; the south side is the open one
    aside = disc_ring(5 + 2j, 0.7, 32)  # off the line: no circulation
    model = PanelModel(
        [Boundary(BOX_RING, outer=True), Boundary(near_north_wall), Boundary(aside)],
        0.3,
        collocation="midpoint",
    )
    start, target = 2 + 8.5j, 18 + 8.5j
    gammas = suggest_circulations(model, start, target, q_e=1.0, fraction=0.5)
    assert gammas[1] == 0.0
    assert gammas[0] < 0.0  # Γ < 0 passes on the right of the travel, i.e. south here
    half_width = 1.0  # the 48-gon's extent across the line
    speed = 1.0 / abs(model.vortex_points[0] - target)
    assert abs(gammas[0]) == pytest.approx(0.5 * 2.0 * speed * half_width, rel=1e-3)
    # a symmetric scene is a tie: deterministic, Γ > 0 (north, the left of the travel)
    centred = PanelModel([Boundary(BOX_RING, outer=True), Boundary(disc_ring(10 + 6j, 1.0, 48))], 0.3)
    assert suggest_circulations(centred, 2 + 6j, 18 + 6j)[0] > 0
    assert suggest_circulations(centred, 18 + 6j, 2 + 6j)[0] > 0  # reversed travel: its left is south
