"""Numbers for apfcli.flow.elements: the paper-000 elements (docs/algorithms.md §2) and their exact properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apfcli.flow import elements as fe
from apfcli.flow import moving
from apfcli.flow.moving import SpeedHistory

BOUNDARY_TOL = 1e-9
THETA = np.linspace(0.0, 2.0 * np.pi, 721)[:-1]

finite = st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False)
angles = st.floats(-math.pi, math.pi, allow_nan=False)


def circle_points(z_c: complex, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Points on ``|z - z_c| = r`` and their outward unit normals."""
    normal = np.exp(1j * THETA)
    return z_c + r * normal, normal


def ellipse_points(z_c: complex, r: float, m: complex) -> tuple[np.ndarray, np.ndarray]:
    """Points on the Zhukovsky ellipse (image of ``|ζ| = r``) and their outward unit normals ``ζ J / |ζ J|``."""
    zeta = r * np.exp(1j * THETA)
    n = zeta * fe.zhukovsky_jacobian(zeta, m)
    return z_c + fe.zhukovsky(zeta, m), n / np.abs(n)


def normal_component(c: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Fluid velocity along the normal: ``conj(c) . n = Re(c n)`` (docs/algorithms.md §0, velocity = conj(c))."""
    return np.real(c * normal)


# ----------------------------------------------------------------------------------------------------------
# §2.1 sink + cylinder, §2.7 vortex
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("gamma", [0.0, 1.55, -1.74])
def test_cylinder_boundary_is_a_streamline_with_and_without_vortex(gamma: float) -> None:
    z_c, r, z_e = 10.0 + 0.0j, 1.2, 20.0 + 0.0j
    z, normal = circle_points(z_c, r)
    c = fe.cylinder_velocity(z, z_c, r, z_e, 1.0) + fe.vortex_velocity(z, z_c, gamma, 1.8)
    assert np.max(np.abs(normal_component(c, normal))) < BOUNDARY_TOL
    assert np.max(np.abs(c)) > 0.1  # the tangential flow is not trivially zero


@settings(max_examples=60, deadline=None)
@given(cx=finite, cy=finite, r=st.floats(0.1, 5.0), distance=st.floats(1.05, 10.0), bearing=angles)
def test_cylinder_boundary_condition_holds_for_any_geometry(
    cx: float, cy: float, r: float, distance: float, bearing: float
) -> None:
    z_c = complex(cx, cy)
    z_e = z_c + distance * r * np.exp(1j * bearing)
    z, normal = circle_points(z_c, r)
    c = fe.cylinder_velocity(z, z_c, r, z_e, 2.0)
    scale = 2.0 / (distance * r - r)  # sink speed at the nearest boundary point
    assert np.max(np.abs(normal_component(c, normal))) < BOUNDARY_TOL * max(1.0, scale)


def test_cylinder_far_field_points_at_the_target() -> None:
    z_c, r, z_e = 10.0 + 0.0j, 1.2, 20.0 + 0.0j
    far = 1e4 * np.exp(1j * np.linspace(0, 2 * np.pi, 37))
    velocity = np.conj(fe.cylinder_velocity(far, z_c, r, z_e, 1.0))
    towards = (z_e - far) / np.abs(z_e - far)
    cosine = np.real(velocity * np.conj(towards)) / np.abs(velocity)
    assert np.min(cosine) > 1.0 - 1e-6
    # and the speed is the free sink's, Q/|z - z_e|, to O(r^2/|z|^2)
    assert np.allclose(np.abs(velocity), 1.0 / np.abs(far - z_e), rtol=1e-6)


def test_rear_stagnation_point_is_where_section_2_1_says() -> None:
    """Disc at (10, 0), r = 1.2, target (20, 0): the robot on the axis stalls at (8.8, 0)."""
    c = fe.cylinder_velocity(np.array([8.8 + 0.0j, 11.2 + 0.0j]), 10.0, 1.2, 20.0, 1.0)
    assert abs(c[0]) < 1e-14
    assert abs(c[1]) < 1e-14  # the front stagnation point, facing the target
    # ... and on the axis in front of the stagnation point the flow pushes towards it
    ahead = fe.cylinder_velocity(np.array([5.0 + 0j, 8.0 + 0j]), 10.0, 1.2, 20.0, 1.0)
    assert np.all(np.conj(ahead).real > 0) and np.allclose(np.conj(ahead).imag, 0.0)


def test_split_of_the_cylinder_flow_into_sink_and_induced_part() -> None:
    z = np.array([3.0 + 4.0j, -2.0 + 1.0j, 12.0 - 5.0j])
    whole = fe.cylinder_velocity(z, 1.0 + 1.0j, 0.7, 6.0 + 2.0j, 1.3)
    parts = fe.sink_velocity(z, 6.0 + 2.0j, 1.3) + fe.cylinder_induced_velocity(
        z, 1.0 + 1.0j, 0.7, 6.0 + 2.0j, 1.3
    )
    assert np.allclose(whole, parts, rtol=1e-14)
    assert fe.inverse_point(0.0, 2.0, 4.0 + 0.0j) == pytest.approx(1.0 + 0.0j)


def test_vortex_turns_clockwise_for_positive_gamma() -> None:
    """docs/algorithms.md §0 table: at a + rho the velocity of i Gamma/(z - a) is (0, -Gamma/rho)."""
    velocity = np.conj(fe.vortex_velocity(np.array([2.0 + 0j, 0.0 + 2.0j]), 0.0, 3.0, 1.0))
    assert velocity[0] == pytest.approx(0.0 - 1.5j)
    assert velocity[1] == pytest.approx(1.5 + 0.0j)  # at the top it moves east: clockwise


def integrate_heading(field, start: complex, target: complex, step: float = 0.02, steps: int = 3000):
    """Follow the field's heading at constant step (§2.9 mode B with M_W = 1); RK4 on the unit direction."""

    def direction(z: complex) -> complex:
        v = np.conj(field(np.array([z]))[0])
        return v / abs(v)

    z = start
    path = [z]
    for _ in range(steps):
        k1 = direction(z)
        k2 = direction(z + 0.5 * step * k1)
        k3 = direction(z + 0.5 * step * k2)
        k4 = direction(z + step * k3)
        heading = k1 + 2 * k2 + 2 * k3 + k4
        z = z + step * heading / abs(heading)
        path.append(z)
        if abs(z - target) < 0.1:
            break
    return np.array(path)


@pytest.mark.parametrize("gamma, side", [(1.55, 1.0), (-1.55, -1.0)])
def test_particle_passes_north_for_positive_gamma_and_south_for_negative(gamma: float, side: float) -> None:
    """T3c of docs/algorithms.md §2.10: disc (10, 0), r = 1.2, target (20, 0), L = 1.8, start on the axis."""
    obstacles = fe.FlowObstacles.build(10.0 + 0j, 1.2, gamma=gamma, length=1.8, chi=1.0)
    path = integrate_heading(lambda z: fe.superposed_velocity(z, 20.0, 1.0, obstacles), 0.0j, 20.0 + 0j)
    assert abs(path[-1] - 20.0) < 0.1
    passing = path[np.argmin(np.abs(path.real - 10.0))]
    assert side * passing.imag > 1.2  # round the disc on that side, outside it
    assert np.min(np.abs(path - 10.0)) > 1.2


def test_particle_without_vortex_stalls_at_the_rear_stagnation_point() -> None:
    obstacles = fe.FlowObstacles.build(10.0 + 0j, 1.2)
    z, step = 0.0j, 0.03
    for _ in range(1000):  # heading-following steps of constant length, stopping where the flow stops
        velocity = np.conj(fe.superposed_velocity(np.array([z]), 20.0, 1.0, obstacles)[0])
        if abs(velocity) < 1e-12:
            break
        z = z + step * velocity / abs(velocity)
    assert abs(z - 8.8) <= step  # stuck at (8.8, 0), never past it, never off the axis
    assert z.imag == 0.0


# ----------------------------------------------------------------------------------------------------------
# §2.2 translating disc
# ----------------------------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(cx=finite, cy=finite, r=st.floats(0.1, 4.0), speed=st.floats(0.0, 3.0), heading=angles)
def test_translating_disc_normal_velocity_matches_the_body(
    cx: float, cy: float, r: float, speed: float, heading: float
) -> None:
    z_c = complex(cx, cy)
    velocity = speed * np.exp(1j * heading)
    z, normal = circle_points(z_c, r)
    c = fe.disc_doublet_velocity(z, z_c, r, velocity)
    body = np.real(velocity * np.conj(normal))
    assert np.max(np.abs(normal_component(c, normal) - body)) < BOUNDARY_TOL * max(1.0, speed)


def test_sink_plus_cylinder_plus_moving_doublet_is_exact_on_the_moving_circle() -> None:
    z_c, r, velocity = 7.0 + 4.0j, 1.0, 0.8 * np.exp(-0.5j * np.pi)
    z, normal = circle_points(z_c, r)
    c = fe.cylinder_velocity(z, z_c, r, 20.0, 1.0) + fe.disc_doublet_velocity(z, z_c, r, velocity)
    body = np.real(velocity * np.conj(normal))
    assert np.max(np.abs(normal_component(c, normal) - body)) < BOUNDARY_TOL


# ----------------------------------------------------------------------------------------------------------
# §2.6 Zhukovsky ellipses
# ----------------------------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    semi_minor=st.floats(0.2, 3.0),
    extra=st.floats(0.0, 4.0),
    orientation=angles,
    radius=st.floats(1.0001, 20.0),
    bearing=angles,
)
def test_zhukovsky_inverse_round_trip_outside_the_ellipse(
    semi_minor: float, extra: float, orientation: float, radius: float, bearing: float
) -> None:
    r, m = fe.zhukovsky_parameters(semi_minor + extra, semi_minor, orientation)
    zeta = radius * r * np.exp(1j * bearing)  # a point outside |ζ| = r, hence outside the ellipse
    s = fe.zhukovsky(zeta, m)
    back = fe.zhukovsky_inverse(s, m)
    assert abs(back - zeta) < 1e-10 * abs(zeta)
    assert abs(back) >= r * (1 - 1e-12)


def test_zhukovsky_inverse_picks_the_exterior_root_on_both_sides_of_the_focal_segment() -> None:
    r, m = fe.zhukovsky_parameters(3.0, 1.0, 0.0)
    # points just above and below the focal segment's extension and the major axis
    s = np.array([0.0 + 1.0j, 0.0 - 1.0j, 3.0 + 0.0j, -3.0 + 0.0j, 2.0 + 0.75j, -2.0 - 0.75j, 2.5 - 0.56j])
    s = s * (1.0 + 1e-3)  # just outside the ellipse (A, B) = (3, 1)
    zeta = fe.zhukovsky_inverse(s, m)
    assert np.all(np.abs(zeta) > r)
    assert np.allclose(fe.zhukovsky(zeta, m), s, rtol=1e-13)


@pytest.mark.parametrize("orientation", [0.0, 0.4, -1.3, math.pi / 2])
def test_image_of_the_circle_has_semi_axes_a_and_b_along_the_orientation(orientation: float) -> None:
    semi_major, semi_minor = 3.0, 1.25
    r, b2 = fe.ellipse_parameters(semi_major, semi_minor)
    assert r == pytest.approx(0.5 * (semi_major + semi_minor))
    assert b2 == pytest.approx(0.25 * (semi_major**2 - semi_minor**2))
    assert fe.ellipse_semi_axes(r, b2) == pytest.approx((semi_major, semi_minor))
    _, m = fe.zhukovsky_parameters(semi_major, semi_minor, orientation)
    zeta = r * np.exp(1j * np.linspace(0.0, 2.0 * np.pi, 100_001))
    image = fe.zhukovsky(zeta, m)
    assert np.max(np.abs(image)) == pytest.approx(semi_major, rel=1e-9)
    assert np.min(np.abs(image)) == pytest.approx(semi_minor, rel=1e-9)
    tip = image[np.argmax(np.abs(image))]
    assert abs(math.sin(np.angle(tip) - orientation)) < 1e-4  # major axis along the orientation (mod pi)


def test_moving_disc_ellipse_encloses_the_inflated_disc_and_points_along_the_velocity() -> None:
    velocity = 0.8 * np.exp(-0.5j * np.pi)
    r, m = fe.moving_disc_ellipse(1.0, 0.3, velocity, horizon=1.0)
    semi_major, semi_minor = fe.ellipse_semi_axes(r, abs(m))
    assert semi_minor == pytest.approx(1.3)
    assert semi_major == pytest.approx(1.3 + 0.8)
    assert np.angle(m) / 2 == pytest.approx(-0.5 * np.pi)  # major axis along alpha = -90 deg
    boundary, _ = ellipse_points(0.0, float(r), complex(m))
    assert np.min(np.abs(boundary)) >= 1.3 - 1e-12  # the inflated disc is inside
    at_rest = fe.moving_disc_ellipse(1.0, 0.3, 0.0, horizon=1.0)
    assert at_rest[1] == 0 and at_rest[0] == pytest.approx(1.3)  # a circle


@settings(max_examples=50, deadline=None)
@given(
    semi_minor=st.floats(0.3, 3.0),
    extra=st.floats(0.0, 4.0),
    orientation=angles,
    distance=st.floats(1.2, 8.0),
    bearing=angles,
    gamma=st.floats(-3.0, 3.0),
)
def test_stationary_ellipse_boundary_is_a_streamline(
    semi_minor: float, extra: float, orientation: float, distance: float, bearing: float, gamma: float
) -> None:
    z_c = 2.0 - 1.0j
    semi_major = semi_minor + extra
    r, m = fe.zhukovsky_parameters(semi_major, semi_minor, orientation)
    z_e = z_c + distance * semi_major * np.exp(1j * bearing)
    z, normal = ellipse_points(z_c, float(r), complex(m))
    c = fe.ellipse_velocity(z, z_c, r, m, z_e, 1.0, gamma=gamma, length=1.8)
    scale = np.max(np.abs(c))
    assert np.max(np.abs(normal_component(c, normal))) < BOUNDARY_TOL * max(1.0, scale)


@pytest.mark.parametrize("relative_heading", [0.0, math.pi, 0.7, math.pi / 2, -2.0])
def test_translating_ellipse_along_and_oblique_to_its_axis(relative_heading: float) -> None:
    """The general-direction doublet (§2.6) makes the normal fluid velocity equal the body's, exactly."""
    z_c, orientation = 1.0 + 3.0j, 0.6
    r, m = fe.zhukovsky_parameters(2.5, 1.0, orientation)
    velocity = 1.3 * np.exp(1j * (orientation + relative_heading))
    z, normal = ellipse_points(z_c, float(r), complex(m))
    body = np.real(velocity * np.conj(normal))
    zeta = fe.zhukovsky_inverse(z - z_c, m)
    doublet = fe.ellipse_doublet_velocity_zeta(zeta, r, m, velocity) / fe.zhukovsky_jacobian(zeta, m)
    assert np.max(np.abs(normal_component(doublet, normal) - body)) < BOUNDARY_TOL
    # with the sink and a vortex as well (eq 8 without corrections)
    full = fe.ellipse_velocity(z, z_c, r, m, 15.0 + 2.0j, 1.0, velocity=velocity, gamma=0.9)
    assert np.max(np.abs(normal_component(full, normal) - body)) < BOUNDARY_TOL


def test_naive_mapped_doublet_with_c_equal_r_squared_violates_the_boundary_condition() -> None:
    """§2.6: the printed/naive C = r^2 is wrong for an ellipse; C = r^2 - b^2 is right (along the axis)."""
    z_c, orientation = 0.0j, 0.0
    r, m = fe.zhukovsky_parameters(3.0, 1.0, orientation)
    velocity = 1.0 + 0.0j
    z, normal = ellipse_points(z_c, float(r), complex(m))
    zeta = fe.zhukovsky_inverse(z, m)
    jac = fe.zhukovsky_jacobian(zeta, m)
    body = np.real(velocity * np.conj(normal))
    naive = r**2 * velocity / (zeta**2 * jac)
    right = (r**2 - abs(m)) * velocity / (zeta**2 * jac)
    assert np.max(np.abs(normal_component(naive, normal) - body)) > 0.1
    assert np.max(np.abs(normal_component(right, normal) - body)) < BOUNDARY_TOL


def test_ellipse_induced_part_equals_the_naive_difference_and_is_bounded_at_the_target() -> None:
    z_c, z_e, q_e = 0.0j, 6.0 + 1.0j, 1.0
    r, m = fe.zhukovsky_parameters(2.0, 1.0, 0.3)
    zeta_e = fe.zhukovsky_inverse(z_e - z_c, m)
    z = np.array([4.0 + 4.0j, -3.0 + 0.5j, 0.5 - 3.0j])
    zeta = fe.zhukovsky_inverse(z - z_c, m)
    naive = fe.ellipse_sink_velocity_zeta(zeta, zeta_e, r, q_e) / fe.zhukovsky_jacobian(zeta, m) + q_e / (
        z - z_e
    )
    assert np.allclose(fe.ellipse_induced_velocity(zeta, zeta_e, r, m, q_e), naive, rtol=1e-12)
    near = z_e + np.array([1e-9, 1e-9j, -1e-12])
    values = fe.ellipse_induced_velocity(fe.zhukovsky_inverse(near - z_c, m), zeta_e, r, m, q_e)
    assert np.all(np.isfinite(values)) and np.ptp(np.abs(values)) < 1e-6
    # m = 0 is the cylinder of §2.1
    circle = fe.ellipse_induced_velocity(z - z_c, z_e - z_c, 1.5, 0.0, q_e)
    assert np.allclose(circle, fe.cylinder_induced_velocity(z, z_c, 1.5, z_e, q_e), rtol=1e-13)


# ----------------------------------------------------------------------------------------------------------
# §2.3 M_W and §2.4 M_D
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("eps", [0.0, 0.2])
def test_speed_correction_is_in_unit_interval_and_brakes_towards_the_target(eps: float) -> None:
    z_e = 3.0 + 1.0j
    z = z_e + np.geomspace(1e-9, 1e3, 2001)
    distance = np.abs(z - z_e)  # as rounded, not as asked for
    m_w = fe.speed_correction(z, z_e, k1=0.7, eps=eps)
    assert np.all((m_w >= 0.0) & (m_w <= 1.0))
    assert np.all(np.diff(m_w) >= 0.0)  # increasing outwards (it saturates at 1 in floating point)
    assert np.all(np.diff(m_w[distance < 20.0]) > 0.0)
    # so the mode-B speed max_speed * M_W falls monotonically on the way in, to 0 at the target
    assert fe.speed_correction(z_e, z_e, 0.7, eps) == 0.0
    assert m_w[-1] == pytest.approx(1.0)
    # the corrected sink stays finite at the target: |M_W Q/r| <= Q k1 r^eps
    corrected = m_w / distance
    assert np.all(np.isfinite(corrected)) and np.all(corrected <= 0.7 * distance**eps * (1 + 1e-12))
    if eps > 0:
        assert corrected[0] < 1e-1  # vanishes at the sink like k1 r^eps
    else:
        assert corrected[0] == pytest.approx(0.7, rel=1e-6)


def test_speed_correction_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError):
        fe.speed_correction(1.0, 0.0, k1=0.0)
    with pytest.raises(ValueError):
        fe.speed_correction(1.0, 0.0, k1=1.0, eps=-0.1)


@pytest.mark.parametrize("gamma", [math.pi / 2, 1.0, 0.5, 0.1])
def test_chasing_correction_is_continuous_bounded_zero_behind_one_ahead(gamma: float) -> None:
    heading = 0.9
    z_c = 1.0 - 2.0j
    bearings = heading + np.linspace(-np.pi, np.pi, 200_001)
    z = z_c + 2.0 * np.exp(1j * bearings)
    m_d = fe.chasing_correction(z, z_c, heading, gamma)
    assert np.all((m_d >= 0.0) & (m_d <= 1.0))
    step = bearings[1] - bearings[0]
    # slope of the cosine taper is (pi/2gamma) sin(2 beta) <= pi/(2 gamma): no jump anywhere
    assert np.max(np.abs(np.diff(m_d))) <= (np.pi / (2 * gamma)) * step * 1.01
    ahead = fe.chasing_correction(
        z_c + 3.0 * np.exp(1j * (heading + np.array([0.0, 1.0, -1.5]))), z_c, heading
    )
    assert np.all(ahead == 1.0)
    behind = fe.chasing_correction(np.array([z_c - 3.0 * np.exp(1j * heading)]), z_c, heading, gamma)
    assert behind[0] < 1e-15
    exactly_behind = fe.chasing_correction(np.array([-5.0 + 0j]), 0.0, 0.0, gamma)
    assert exactly_behind[0] == 0.0


@pytest.mark.parametrize("gamma", [math.pi / 4, 1.0, 0.3])
def test_paper_chasing_correction_jumps_unless_gamma_is_half_pi(gamma: float) -> None:
    """§2.4: the printed beta gives sin^2 theta in the band, so it jumps by cos^2 gamma at |theta| = pi/2 + gamma
    (0.5 at gamma = pi/4); at gamma = pi/2 it is continuous and equals the scaled form."""
    z = np.exp(1j * np.linspace(-np.pi, np.pi, 200_001))
    paper = fe.chasing_correction(z, 0.0, 0.0, gamma, scaled=False)
    assert np.max(np.abs(np.diff(paper))) == pytest.approx(math.cos(gamma) ** 2, abs=1e-3)
    half_pi_paper = fe.chasing_correction(z, 0.0, 0.0, np.pi / 2, scaled=False)
    half_pi_scaled = fe.chasing_correction(z, 0.0, 0.0, np.pi / 2)
    assert np.allclose(half_pi_paper, half_pi_scaled, atol=1e-12)
    rear = np.abs(np.angle(z)) > np.pi / 2
    assert np.allclose(half_pi_scaled[rear], np.sin(np.angle(z[rear])) ** 2, atol=1e-12)
    with pytest.raises(ValueError):
        fe.chasing_correction(z, 0.0, 0.0, 2.0)


# ----------------------------------------------------------------------------------------------------------
# §2.8 weights and superposition
# ----------------------------------------------------------------------------------------------------------


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(-1.0, 50.0), min_size=1, max_size=8))
def test_weights_are_a_partition_of_unity(distances: list[float]) -> None:
    lam = fe.obstacle_weights(np.array(distances), delta=1e-3)
    assert np.all((lam >= 0.0) & (lam <= 1.0))
    assert lam.sum() == pytest.approx(1.0, abs=1e-12)
    d = np.maximum(distances, 1e-3)
    assert lam[np.argmin(d)] == pytest.approx(lam.max())  # the nearest obstacle has the largest weight


def test_nearest_obstacle_dominates_near_its_boundary() -> None:
    centres = np.array([0.0 + 0j, 5.0 + 0j, 0.0 + 6.0j])
    radii = np.array([1.0, 1.5, 0.8])
    for gap in (1e-1, 1e-2, 1e-4):
        z = np.array([[1.0 + gap]])
        lam = fe.obstacle_weights(np.abs(z - centres) - radii, delta=1e-6)[0]
        assert lam[0] > 1.0 - 2.0 * gap  # -> 1 on the boundary, like 1 - O(d)
        assert lam[1:].sum() < 2.0 * gap
    nearest = fe.obstacle_weights(np.array([[3.0, 0.5, 2.0]]), nearest_only=True)
    assert nearest.tolist() == [[0.0, 1.0, 0.0]]


def test_superposition_of_one_obstacle_is_the_exact_flow() -> None:
    z_c, z_e = 2.0 + 1.0j, 12.0 - 3.0j
    r, m = fe.zhukovsky_parameters(2.0, 1.0, 0.8)
    velocity = 0.5 * np.exp(1j * 0.8)
    obstacles = fe.FlowObstacles.build(z_c, r, m, velocity=velocity, gamma=0.7, length=1.8, chi=1.0)
    z = np.array([[5.0 + 5.0j, -4.0 + 0.0j], [8.0 - 6.0j, 2.0 + 4.0j]])  # any shape
    got = fe.superposed_velocity(z, z_e, 1.0, obstacles, chasing=False)
    want = fe.ellipse_velocity(z, z_c, r, m, z_e, 1.0, velocity=velocity, gamma=0.7, length=1.8)
    assert got.shape == z.shape
    assert np.allclose(got, want, rtol=1e-12)
    boundary, normal = ellipse_points(z_c, float(r), complex(m))
    stationary = fe.FlowObstacles.build(z_c, r, m, gamma=0.7, length=1.8, chi=1.0)
    for k1 in (None, 0.3):  # M_W multiplies the sink and images only: the boundary stays a streamline
        c = fe.superposed_velocity(boundary, z_e, 1.0, stationary, k1=k1)
        assert np.max(np.abs(normal_component(c, normal))) < BOUNDARY_TOL


def test_superposition_counts_the_sink_once_and_applies_m_w_to_the_sink_only() -> None:
    centres, radii = np.array([5.0 + 0j, 9.0 + 4.0j, 2.0 - 6.0j]), np.array([1.0, 0.5, 1.5])
    obstacles = fe.FlowObstacles.build(centres, radii, gamma=[0.0, 1.0, 0.0], chi=1.0)
    z_e = 20.0 + 0j
    far = np.array([3000.0 + 1000.0j])  # the images decay like 1/|z|^2: only the (single) sink is left
    without_vortex = fe.superposed_velocity(far, z_e, 1.0, fe.FlowObstacles.build(centres, radii))
    assert without_vortex[0] == pytest.approx(fe.sink_velocity(far, z_e, 1.0)[0], rel=1e-3)
    z = np.array([9.0 + 6.0j])
    plain = fe.superposed_velocity(z, z_e, 1.0, obstacles)
    braked = fe.superposed_velocity(z, z_e, 1.0, obstacles, k1=0.05)
    no_vortex = fe.FlowObstacles.build(obstacles.centre, obstacles.r)
    attract = fe.superposed_velocity(z, z_e, 1.0, no_vortex)
    swirl = plain - attract
    m_w = fe.speed_correction(z, z_e, 0.05)
    assert braked == pytest.approx(m_w * attract + swirl, rel=1e-12)
    assert fe.superposed_velocity(np.array([z_e]), z_e, 1.0, obstacles)[0] == 0.0
    assert fe.superposed_velocity(z, z_e, 1.0, fe.FlowObstacles.empty()) == pytest.approx(
        fe.sink_velocity(z, z_e, 1.0)
    )


def test_chasing_domain_removed_behind_a_moving_disc() -> None:
    """Behind the disc the doublet pulls the fluid along (the chasing domain); M_D removes exactly that."""
    moving = fe.FlowObstacles.build(0.0j, 1.0, velocity=1.0 + 0j)
    still = fe.FlowObstacles.build(0.0j, 1.0)
    behind, ahead = np.array([-1.5 + 0j]), np.array([1.5 + 0j])
    z_e = 0.0 + 30.0j
    with_md = fe.superposed_velocity(behind, z_e, 1.0, moving)
    without_md = fe.superposed_velocity(behind, z_e, 1.0, moving, chasing=False)
    assert with_md == pytest.approx(fe.superposed_velocity(behind, z_e, 1.0, still))
    assert np.conj(without_md - with_md)[0].real > 0.3  # the removed doublet dragged the robot along +x
    assert fe.superposed_velocity(ahead, z_e, 1.0, moving) == pytest.approx(
        fe.superposed_velocity(ahead, z_e, 1.0, moving, chasing=False)
    )


def test_elements_broadcast_points_against_obstacles() -> None:
    z = np.array([0.0 + 5.0j, 3.0 - 4.0j, -6.0 + 1.0j])[:, None]
    centres = np.array([10.0 + 0j, 0.0 + 0j])
    radii = np.array([1.0, 2.0])
    table = fe.cylinder_induced_velocity(z, centres, radii, 20.0, 1.0)
    assert table.shape == (3, 2)
    assert table[1, 1] == pytest.approx(
        fe.cylinder_induced_velocity(z[1, 0], centres[1], radii[1], 20.0, 1.0)
    )


# ----------------------------------------------------------------------------------------------------------
# ellipses for static polygons
# ----------------------------------------------------------------------------------------------------------


def mahalanobis(ellipse: fe.Ellipse, points: np.ndarray) -> np.ndarray:
    local = ((points[:, 0] + 1j * points[:, 1]) - ellipse.centre) * np.exp(-1j * ellipse.orientation)
    return (local.real / ellipse.semi_major) ** 2 + (local.imag / ellipse.semi_minor) ** 2


def test_fit_ellipse_of_a_rectangle_is_its_minimum_area_ellipse() -> None:
    angle = 0.4
    rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    rectangle = np.array([[-2.0, -0.5], [2.0, -0.5], [2.0, 0.5], [-2.0, 0.5]]) @ rotation.T + [3.0, 1.0]
    ellipse = fe.fit_ellipse(rectangle)
    assert ellipse.centre == pytest.approx(3.0 + 1.0j, abs=1e-6)
    assert ellipse.semi_major == pytest.approx(2.0 * math.sqrt(2.0), rel=1e-5)
    assert ellipse.semi_minor == pytest.approx(0.5 * math.sqrt(2.0), rel=1e-5)
    assert math.sin(ellipse.orientation - angle) == pytest.approx(0.0, abs=1e-5)
    assert np.max(mahalanobis(ellipse, rectangle)) <= 1.0 + 1e-12


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(finite, finite), min_size=3, max_size=3))
def test_fit_ellipse_of_a_triangle_is_the_steiner_circumellipse(corners: list[tuple[float, float]]) -> None:
    """The minimum-area ellipse of a triangle has area 4 pi / (3 sqrt 3) times the triangle's."""
    p = np.array(corners)
    area = 0.5 * abs((p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[2, 0] - p[0, 0]) * (p[1, 1] - p[0, 1]))
    sides = np.linalg.norm(p - np.roll(p, 1, axis=0), axis=1)
    if area <= 0.05 * sides.max() ** 2:  # nearly degenerate: not the point of this test
        return
    if sides.max() < 1e-6:  # a micrometre triangle (hypothesis found 1e-38): below any scene's geometry
        return
    ellipse = fe.fit_ellipse(p)
    assert np.max(mahalanobis(ellipse, p)) <= 1.0 + 1e-9
    ratio = math.pi * ellipse.semi_major * ellipse.semi_minor / area
    assert ratio == pytest.approx(4 * math.pi / (3 * math.sqrt(3)), rel=1e-4)
    assert ellipse.centre == pytest.approx(complex(*p.mean(axis=0)), abs=1e-4 * sides.max())


def test_fit_ellipse_encloses_convex_pieces_and_is_tighter_than_the_bounding_circle() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        angles = np.sort(rng.uniform(0, 2 * np.pi, 9))
        radii = rng.uniform(0.5, 1.0, 9)
        stretch = rng.uniform(1.0, 4.0)
        points = np.column_stack([stretch * radii * np.cos(angles), radii * np.sin(angles)])
        ellipse = fe.fit_ellipse(points)
        assert np.max(mahalanobis(ellipse, points)) <= 1.0 + 1e-9
        assert ellipse.semi_major >= ellipse.semi_minor > 0
        centred = np.linalg.norm(points - points.mean(axis=0), axis=1).max()
        assert ellipse.semi_major * ellipse.semi_minor <= centred**2 * 1.0001
    segment = fe.fit_ellipse(np.array([[0.0, 0.0], [2.0, 2.0], [1.0, 1.0]]))
    assert segment.semi_major == pytest.approx(2.0)  # sqrt 2 times the half length sqrt 2
    assert segment.orientation == pytest.approx(math.pi / 4)


def test_circumscribed_polygon_contains_the_ellipse_and_merging_encloses_both() -> None:
    first = fe.Ellipse(0.0j, 2.0, 1.0, 0.3)
    second = fe.Ellipse(2.5 + 0.5j, 1.5, 0.7, -0.8)
    polygon = fe.ellipse_polygon(first, 24)
    inscribed = fe.ellipse_polygon(first, 24, circumscribed=False)
    assert np.allclose(mahalanobis(first, inscribed), 1.0)
    assert np.all(mahalanobis(first, polygon) >= 1.0)
    merged = fe.fit_ellipse(np.vstack([fe.ellipse_polygon(first, 48), fe.ellipse_polygon(second, 48)]))
    for ellipse in (first, second):
        assert np.max(mahalanobis(merged, fe.ellipse_polygon(ellipse, 400, circumscribed=False))) <= 1.0
    r, m = merged.zhukovsky()
    assert fe.ellipse_semi_axes(r, abs(m)) == pytest.approx((merged.semi_major, merged.semi_minor))


# ----------------------------------------------------------------------------------------------------------
# §2.6 eq 8's du/dt term on an accelerating ellipse (apfcli.flow.moving)
# ----------------------------------------------------------------------------------------------------------


def test_du_dt_term_satisfies_the_boundary_condition_of_the_accelerating_ellipse_tau_a_ahead() -> None:
    """The condition, derived: a rigid body's boundary moves with its centre, so the fluid's normal velocity
    on it must equal ``(d z_c/dt) . n`` at the same instant; the acceleration enters the pressure (added
    mass), not the velocity field.  So the exact flow at ``t`` is the doublet of the present velocity, and the
    du/dt term, ``u~ = u + τ_a du/dt`` (= ``u(t + τ_a)`` for a constant acceleration), gives the exact flow of
    the same ellipse moving as it will ``τ_a`` later, off the present condition by ``τ_a a (e^{iα} . n)``.
    Everything is checked against the body's motion by finite differences of its centre; ``du/dt`` is what
    the planner estimates from two successive calls."""
    z0, alpha, u0, accel = 3.0 - 2.0j, 0.5, 0.6, 0.4
    tau, dt, t = 0.8, 0.05, 2.0
    heading = np.exp(1j * alpha)

    def centre(time: float) -> complex:
        return z0 + heading * (u0 * time + 0.5 * accel * time**2)

    def body_velocity(time: float, h: float = 1e-3) -> complex:
        return (centre(time + h) - centre(time - h)) / (2.0 * h)

    def seen(time: float) -> np.ndarray:  # the disc's velocity as an observation (M, 2)
        v = body_velocity(time)
        return np.array([[v.real, v.imag]])

    history = SpeedHistory()
    assert history.rate(t - dt, seen(t - dt)).tolist() == [0.0]  # nothing seen before
    rate = history.rate(t, seen(t))
    assert rate[0] == pytest.approx(accel, rel=1e-8)
    present = np.array([body_velocity(t)])
    r, m = fe.moving_disc_ellipse(0.7, 0.3, present, 1.0)  # the planner's look-ahead ellipse, a rigid shape
    z, normal = ellipse_points(centre(t), float(r[0]), complex(m[0]))
    zeta = fe.zhukovsky_inverse(z - centre(t), m)

    def boundary_error(doublet_velocity: np.ndarray, body: complex) -> np.ndarray:
        flow = fe.ellipse_doublet_velocity(zeta, r, m, doublet_velocity)
        return normal_component(flow, normal) - np.real(body * np.conj(normal))

    assert np.max(np.abs(boundary_error(present, body_velocity(t)))) < 1e-8  # τ_a = 0: exact now
    effective = moving.effective_velocity(present, rate, tau)
    assert effective[0] == pytest.approx((u0 + accel * (t + tau)) * heading, rel=1e-8)
    assert np.max(np.abs(boundary_error(effective, body_velocity(t + tau)))) < 1e-8  # exact τ_a ahead
    now = boundary_error(effective, body_velocity(t))
    assert np.allclose(now, tau * accel * np.real(heading * np.conj(normal)), atol=1e-8)
    assert np.max(np.abs(now)) == pytest.approx(tau * accel, rel=1e-3)


def test_du_dt_effective_speed_is_never_negative_and_a_disc_at_rest_stays_at_rest() -> None:
    velocity = np.array([0.5 + 0.0j, 0.0j, -0.3j])
    rate = np.array([-2.0, 1.0, 0.5])
    effective = moving.effective_velocity(velocity, rate, 0.5)
    assert effective.tolist() == [
        0.0,
        0.0,
        pytest.approx(-0.55j),
    ]  # max(0, 0.5 - 1), no direction, 0.3 + 0.25
    history = SpeedHistory()
    history.rate(1.0, np.array([[0.3, 0.4]]))
    assert history.rate(1.0, np.array([[0.6, 0.8]])).tolist() == [0.0]  # same instant (a plot): no estimate
    assert history.rate(1.5, np.array([[0.0, -1.5]])).tolist() == [pytest.approx(1.0)]  # speed 1 -> 1.5
