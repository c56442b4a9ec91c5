"""Potential-flow elements of the `potential-flow` planner (Hu, Li & Cao 2017).

Every function here is pure, vectorized numpy over complex positions and follows docs/algorithms.md §0:

* a position is ``z = x + iy``;
* a function returning a *velocity* returns the conjugate complex velocity ``c = dW/dz = u - iv``;
  the velocity vector is ``conj(c)`` and the flow heading is ``-arg(c)``;
* ``Gamma > 0`` is clockwise;
* factors of 2*pi are absorbed into the strengths.

Arguments broadcast with numpy's rules, so many points against many obstacles is one call: points shaped
``(N, 1)`` against obstacle parameters shaped ``(M,)`` give ``(N, M)``.  :func:`superposed_velocity` does that
internally and returns one value per point.

Inside an obstacle, at its centre, or at the sink the formulas are singular or meaningless; those points give
inf/nan (quietly) and callers mask them.  :func:`superposed_velocity` returns 0 exactly at the target.

No scipy here on purpose: this module is imported by the CLI and start-up time matters (the design notes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

ComplexArray = NDArray[np.complex128]
FloatArray = NDArray[np.float64]

#: Magnitudes (speeds, distances, moduli) below this count as zero where a direction or a ratio is taken.
TINY = 1e-12

__all__ = [
    "Ellipse",
    "FlowObstacles",
    "TINY",
    "chasing_correction",
    "cylinder_induced_velocity",
    "cylinder_velocity",
    "disc_doublet_velocity",
    "ellipse_distance",
    "ellipse_doublet_velocity",
    "ellipse_doublet_velocity_zeta",
    "ellipse_induced_velocity",
    "ellipse_parameters",
    "ellipse_polygon",
    "ellipse_semi_axes",
    "ellipse_sink_velocity_zeta",
    "ellipse_velocity",
    "ellipse_vortex_velocity",
    "exterior_zeta",
    "fit_ellipse",
    "inverse_point",
    "moving_disc_ellipse",
    "obstacle_weights",
    "sink_velocity",
    "source_velocity",
    "speed_correction",
    "superposed_velocity",
    "unit_velocity",
    "vortex_velocity",
    "wrap_angle",
    "zhukovsky",
    "zhukovsky_inverse",
    "zhukovsky_jacobian",
    "zhukovsky_parameters",
]


def _c(x: ArrayLike) -> ComplexArray:
    return np.asarray(x, dtype=np.complex128)


def _f(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """``wrap(a) = mod(a + pi, 2 pi) - pi`` into ``[-pi, pi)`` (docs/algorithms.md §0)."""
    return np.mod(_f(angle) + np.pi, 2.0 * np.pi) - np.pi


def unit_velocity(c: ArrayLike) -> ComplexArray:
    """Unit velocity vectors (complex ``u + iv``) of conjugate velocities ``c``; 0 where undefined."""
    flow = np.conj(_c(c))
    size = np.abs(flow)
    good = np.isfinite(size) & (size > TINY)
    return np.where(good, flow / np.where(good, size, 1.0), 0.0)


# ------------------------------------------------------------------------------------------------------------
# Point elements (docs/algorithms.md §0 table, §2.1)
# ------------------------------------------------------------------------------------------------------------


def sink_velocity(z: ArrayLike, z_e: ArrayLike, q_e: ArrayLike) -> ComplexArray:
    """Free sink ``S'(z) = -Q_e / (z - z_e)`` at the target ``z_e`` (docs/algorithms.md §0, §2.8 eq 10).

    The flow points at ``z_e`` with speed ``Q_e / |z - z_e|``.
    """
    return -_f(q_e) / (_c(z) - _c(z_e))


def source_velocity(z: ArrayLike, z_s: ArrayLike, q_s: ArrayLike) -> ComplexArray:
    """Point source ``+Q_s / (z - z_s)`` (docs/algorithms.md §0); the panels model's compensating source (§6.9)."""
    return _f(q_s) / (_c(z) - _c(z_s))


def vortex_velocity(z: ArrayLike, z_c: ArrayLike, gamma: ArrayLike, length: ArrayLike = 1.0) -> ComplexArray:
    """Point vortex ``i Gamma / (L (z - z_c))`` of docs/algorithms.md §2.7 eq 9 (``W = (i Gamma/L) ln(z - z_c)``).

    ``Gamma > 0`` turns clockwise: at ``z_c + rho`` the velocity is ``(0, -Gamma / (L rho))``.  Placed at a
    circle's centre it keeps the circle a streamline (``psi = (Gamma/L) ln|z - z_c|`` is constant on it).
    """
    return 1j * _f(gamma) / (_f(length) * (_c(z) - _c(z_c)))


def inverse_point(z_c: ArrayLike, r: ArrayLike, z_e: ArrayLike) -> ComplexArray:
    """Inverse point ``z* = z_c + r^2/conj(z_e - z_c)`` of ``z_e`` in the circle ``|z - z_c| = r`` (§2.1)."""
    z_c = _c(z_c)
    return z_c + _f(r) ** 2 / np.conj(_c(z_e) - z_c)


def cylinder_induced_velocity(
    z: ArrayLike, z_c: ArrayLike, r: ArrayLike, z_e: ArrayLike, q_e: ArrayLike
) -> ComplexArray:
    """Obstacle-induced part ``I_j' = -Q_e/(z - z*_j) + Q_e/(z - z_cj)`` of a fixed cylinder (§2.8 eq 10).

    The circle-theorem image system of the sink: an equal sink at the inverse point plus a source at the
    centre.  Requires the target outside the circle, ``|z_e - z_c| > r``.
    """
    z = _c(z)
    z_c = _c(z_c)
    q_e = _f(q_e)
    return -q_e / (z - inverse_point(z_c, r, z_e)) + q_e / (z - z_c)


def cylinder_velocity(
    z: ArrayLike, z_c: ArrayLike, r: ArrayLike, z_e: ArrayLike, q_e: ArrayLike
) -> ComplexArray:
    """Sink plus fixed cylinder, docs/algorithms.md §2.1 eq 1: ``W_j' = S'(z) + I_j'(z)``.

    ``W_j' = -Q_e/(z - z_e) - Q_e/(z - z*_j) + Q_e/(z - z_cj)``; ``|z - z_cj| = r_j`` is a streamline
    (Milne-Thomson circle theorem).  The rear stagnation point (the potential-flow "local minimum") lies on
    the circle, on the side facing away from the target.
    """
    return sink_velocity(z, z_e, q_e) + cylinder_induced_velocity(z, z_c, r, z_e, q_e)


def disc_doublet_velocity(z: ArrayLike, z_c: ArrayLike, r: ArrayLike, velocity: ArrayLike) -> ComplexArray:
    """Doublet of a disc translating at ``velocity = u e^{i alpha}`` in still fluid, docs/algorithms.md §2.2 eq 2.

    ``D_j' = C_j u e^{i alpha} / (z - z_cj)^2`` with ``C_j = r_j^2``, which is the exact no-penetration flow
    on the moving circle (the value of ``C_j`` is the reconstruction of §2.2).
    """
    return _f(r) ** 2 * _c(velocity) / (_c(z) - _c(z_c)) ** 2


# ------------------------------------------------------------------------------------------------------------
# Corrections (docs/algorithms.md §2.3, §2.4)
# ------------------------------------------------------------------------------------------------------------


def speed_correction(z: ArrayLike, z_e: ArrayLike, k1: float, eps: float = 0.0) -> FloatArray:
    """Sink-speed correction ``M_W = 1 - exp(-k1 |z - z_e|^(1 + eps))`` of docs/algorithms.md §2.3 eq 3.

    ``0 <= M_W <= 1``, ``M_W = O(|z - z_e|)`` at the target and ``-> 1`` far away; ``1/k1`` is the braking
    distance.  ``expm1`` keeps it accurate (and strictly increasing in the distance) close to the target.
    It multiplies the sink and its images only (§2.3 "Pitfall"); §6.5 uses it as the speed factor
    ``max_speed * M_W``.
    """
    if k1 <= 0.0 or eps < 0.0:
        raise ValueError("speed_correction needs k1 > 0 and eps >= 0")
    distance = np.abs(_c(z) - _c(z_e))
    return -np.expm1(-k1 * distance ** (1.0 + eps))


def chasing_correction(
    z: ArrayLike,
    z_c: ArrayLike,
    heading: ArrayLike,
    gamma: float = np.pi / 2,
    scaled: bool = True,
) -> FloatArray:
    """Chasing-domain correction ``M_D`` of docs/algorithms.md §2.4 eq 4, applied to a moving obstacle's doublet.

    With ``theta = wrap(arg(z - z_c) - heading)`` (bearing relative to the obstacle's motion):
    ``M_D = 1`` for ``|theta| <= pi/2`` (front), ``(1 + cos 2 beta)/2`` for ``pi/2 < |theta| < pi/2 + gamma``
    (cosine taper), ``0`` behind, so the doublet's attraction behind the body (the "chasing domain") is
    removed.

    ``scaled=True`` uses the recommended ``beta = (pi/(2 gamma)) (|theta| - pi/2)``, continuous for every
    ``0 < gamma <= pi/2``.  ``scaled=False`` is the paper's ``beta = arg(z - z_c) - (heading + pi/2)``; it
    jumps by 0.5 at ``|theta| = pi/2 + gamma`` unless ``gamma = pi/2`` and is kept to reproduce the paper.
    At the default ``gamma = pi/2`` both equal ``sin^2 theta`` in the rear half-plane and are exactly 0
    straight behind.
    """
    if not 0.0 < gamma <= np.pi / 2:
        raise ValueError("chasing_correction needs 0 < gamma <= pi/2")
    z = _c(z)
    bearing = np.angle(z - _c(z_c))
    abs_theta = np.abs(wrap_angle(bearing - _f(heading)))
    # the paper's beta works for both rear bands because cos 2 beta has period pi
    paper_beta = bearing - (_f(heading) + np.pi / 2)
    beta = (np.pi / (2.0 * gamma)) * (abs_theta - np.pi / 2) if scaled else paper_beta
    taper = 0.5 * (1.0 + np.cos(2.0 * beta))
    return np.where(abs_theta <= np.pi / 2, 1.0, np.where(abs_theta < np.pi / 2 + gamma, taper, 0.0))


# ------------------------------------------------------------------------------------------------------------
# Zhukovsky ellipses (docs/algorithms.md §2.6)
# ------------------------------------------------------------------------------------------------------------


def ellipse_parameters(semi_major: ArrayLike, semi_minor: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """ζ-plane circle radius and ``b^2`` of the ellipse with semi-axes ``(A, B)``, ``A >= B > 0`` (§2.6).

    ``r = (A + B)/2`` and ``b^2 = (A^2 - B^2)/4``, the inverse of ``A = r + b^2/r``, ``B = r - b^2/r``.
    """
    a = _f(semi_major)
    b = _f(semi_minor)
    if np.any(b <= 0.0) or np.any(a < b):
        raise ValueError("ellipse_parameters needs A >= B > 0")
    return 0.5 * (a + b), 0.25 * (a * a - b * b)


def ellipse_semi_axes(r: ArrayLike, b2: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Semi-axes ``A = r + b^2/r`` (major), ``B = r - b^2/r`` (minor) of the image of ``|ζ| = r`` (§2.6)."""
    r = _f(r)
    b2 = _f(b2)
    return r + b2 / r, r - b2 / r


def zhukovsky_parameters(
    semi_major: ArrayLike, semi_minor: ArrayLike, orientation: ArrayLike
) -> tuple[FloatArray, ComplexArray]:
    """``(r, m)`` of the map ``z - z_c = ζ + m/ζ``, ``m = b^2 e^{2 i phi}``, major axis along ``orientation``.

    docs/algorithms.md §2.6 "Orienting the ellipse": the ``e^{2 i phi}`` is the natural origin of the paper's
    ``R(2 alpha)``; no further rotation is needed.
    """
    r, b2 = ellipse_parameters(semi_major, semi_minor)
    return r, b2 * np.exp(2j * _f(orientation))


def zhukovsky(zeta: ArrayLike, m: ArrayLike) -> ComplexArray:
    """Zhukovsky map ``T(ζ) = ζ + m/ζ`` (§2.6 eq 6); the circle ``|ζ| = r`` maps to the ellipse about 0."""
    zeta = _c(zeta)
    return zeta + _c(m) / zeta


def zhukovsky_inverse(s: ArrayLike, m: ArrayLike) -> ComplexArray:
    """Exterior inverse of :func:`zhukovsky`: the root of ``ζ^2 - s ζ + m = 0`` of larger modulus (§2.6).

    The two roots ``(s ± sqrt(s^2 - 4m))/2`` multiply to ``m``, so for ``s`` outside the ellipse exactly one
    of them lies outside ``|ζ| = r``.  Picking by modulus (rather than by a fixed branch of the square root)
    is what makes the choice right on both sides of the focal segment; taking the larger root also avoids
    cancellation.  For ``m = 0`` it returns ``s``.
    """
    s = _c(s)
    q = np.sqrt(s * s - 4.0 * _c(m))
    plus = s + q
    minus = s - q
    return 0.5 * np.where(np.abs(plus) >= np.abs(minus), plus, minus)


def zhukovsky_jacobian(zeta: ArrayLike, m: ArrayLike) -> ComplexArray:
    """``J(ζ) = dz/dζ = 1 - m/ζ^2`` (§2.6); nonzero outside ``|ζ| = sqrt|m| = b``, hence on the whole flow."""
    zeta = _c(zeta)
    return 1.0 - _c(m) / (zeta * zeta)


def moving_disc_ellipse(
    radius: ArrayLike, inflation: ArrayLike, velocity: ArrayLike, horizon: float
) -> tuple[FloatArray, ComplexArray]:
    """``(r, m)`` of the Zhukovsky ellipse enclosing an inflated moving disc, elongated along its velocity.

    docs/algorithms.md §2.6 "The ellipse must enclose the disc" and §6.3: ``B = radius + inflation``,
    ``A = B + |velocity| * horizon`` (look-ahead time ``T_h``), major axis along the velocity, centred on the
    disc.  ``B`` equal to the inflated radius makes the ellipse contain the inflated disc; a disc at rest gets
    ``b = 0``, a circle.
    """
    velocity = _c(velocity)
    semi_minor = _f(radius) + _f(inflation)
    semi_major = semi_minor + np.abs(velocity) * horizon
    return zhukovsky_parameters(semi_major, semi_minor, np.angle(velocity))


def exterior_zeta(
    zp: ComplexArray, centre: ComplexArray, r: FloatArray, m: ComplexArray, depth_limit: float
) -> tuple[ComplexArray, NDArray[np.bool_]]:
    """ζ of points ``zp`` (N, 1) for bodies (M,), and which (point, body) pairs are usable.

    A point slightly inside a body (by less than ``depth_limit``, first-order distance) is evaluated at its
    mirror image in the ζ-plane circle, ``r^2/conj(ζ)``, just outside: a robot that a discrete step took
    just inside sees the flow of the nearby exterior, which near the front stagnation point leaves the
    body (evaluating on the boundary itself would keep only the tangential flow and pin the robot there).
    Deeper points are marked unusable (the caller drops that body for them): inside a body the images are
    in the fluid.
    """
    zeta = zhukovsky_inverse(zp - centre, m)
    modulus = np.abs(zeta)
    inside = modulus < r
    depth = (r - modulus) * np.abs(zhukovsky_jacobian(zeta, m))
    shallow = inside & (depth <= depth_limit) & (modulus > TINY)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(shallow, r * r / np.conj(np.where(shallow, zeta, 1.0)), zeta)
    usable = ~inside | shallow
    return zeta, usable


def ellipse_sink_velocity_zeta(
    zeta: ArrayLike, zeta_e: ArrayLike, r: ArrayLike, q_e: ArrayLike
) -> ComplexArray:
    """ζ-plane derivative of sink plus stationary ellipse, docs/algorithms.md §2.6 (circle theorem in the ζ-plane).

    ``W^ell'(ζ) = -Q_e [1/(ζ - ζ_e) + 1/(ζ - r^2/conj ζ_e) - 1/ζ]`` with ``ζ_e = T^{-1}(z_e - z_c)``.  Divide
    by the Jacobian for the z-plane conjugate velocity (:func:`ellipse_velocity`).
    """
    zeta = _c(zeta)
    zeta_e = _c(zeta_e)
    q_e = _f(q_e)
    return -q_e * (1.0 / (zeta - zeta_e) + 1.0 / (zeta - _f(r) ** 2 / np.conj(zeta_e)) - 1.0 / zeta)


def ellipse_doublet_velocity_zeta(
    zeta: ArrayLike, r: ArrayLike, m: ArrayLike, velocity: ArrayLike
) -> ComplexArray:
    """ζ-plane derivative of the doublet of an ellipse translating at ``velocity``, any direction (§2.6 eq 7).

    ``D^ell(ζ) = (m conj(V) - r^2 V)/ζ``, hence ``D^ell'(ζ) = (r^2 V - m conj V)/ζ^2``.  Along the major axis
    (``V = u e^{i phi}``) this is ``-(r^2 - b^2) u e^{i phi}/ζ``, i.e. ``C^ell = r^2 - b^2``; in the body
    frame ``ζ' = e^{-i phi} ζ`` it is docs/algorithms.md's ``-u[(r^2 - b^2) cos a' + i (r^2 + b^2) sin a']/ζ'``.
    Derivation: on ``|ζ| = r`` the body's stream function must be ``Im(conj(V) z)``, and there
    ``z = ζ + m conj(ζ)/r^2``.
    With ``m = 0`` it is the disc doublet of §2.2.
    """
    zeta = _c(zeta)
    return _doublet_numerator(r, m, velocity) / (zeta * zeta)


def ellipse_doublet_velocity(
    zeta: ArrayLike, r: ArrayLike, m: ArrayLike, velocity: ArrayLike
) -> ComplexArray:
    """z-plane conjugate velocity of that doublet, ``D^ell'(ζ)/J(ζ) = (r^2 V - m conj V)/(ζ^2 J)`` (§2.6).

    With ``V`` a uniform stream instead of the body's velocity, ``-D^ell'/J`` is the disturbance of the fixed
    ellipse in that stream (circle theorem in the ζ-plane).
    """
    zeta = _c(zeta)
    return _doublet_numerator(r, m, velocity) / (zeta * zeta * zhukovsky_jacobian(zeta, m))


def _doublet_numerator(r: ArrayLike, m: ArrayLike, velocity: ArrayLike) -> ComplexArray:
    """``r^2 V - m conj V`` of the ellipse doublet (§2.6 eq 7)."""
    velocity = _c(velocity)
    return _f(r) ** 2 * velocity - _c(m) * np.conj(velocity)


def ellipse_vortex_velocity(
    zeta: ArrayLike, m: ArrayLike, gamma: ArrayLike, length: ArrayLike = 1.0
) -> ComplexArray:
    """z-plane conjugate velocity of the ellipse's vortex ``i Gamma / (L ζ J(ζ))`` (docs/algorithms.md §2.7 eq 9).

    ``W = (i Gamma / L) ln ζ``: ``|ζ| = r`` (the ellipse) is a streamline and ``Gamma > 0`` is clockwise.
    """
    zeta = _c(zeta)
    return 1j * _f(gamma) / (_f(length) * zeta * zhukovsky_jacobian(zeta, m))


def ellipse_induced_velocity(
    zeta: ArrayLike, zeta_e: ArrayLike, r: ArrayLike, m: ArrayLike, q_e: ArrayLike
) -> ComplexArray:
    """Obstacle-induced part of a stationary ellipse, ``I^ell' = W^ell'(ζ)/J + Q_e/(z - z_e)`` (§2.8 eq 10).

    Evaluated without the cancellation of that difference near the target:
    ``z - z_e = (ζ - ζ_e)(1 - m/(ζ ζ_e))`` gives
    ``-Q_e/((ζ - ζ_e) J) + Q_e/(z - z_e) = Q_e m / (ζ J (ζ ζ_e - m))``, so

    ``I^ell' = (Q_e/J) [1/ζ - 1/(ζ - r^2/conj ζ_e) + m/(ζ (ζ ζ_e - m))]``,

    bounded at the target; with ``m = 0`` it is :func:`cylinder_induced_velocity`.
    """
    zeta = _c(zeta)
    zeta_e = _c(zeta_e)
    m = _c(m)
    q_e = _f(q_e)
    bracket = 1.0 / zeta - 1.0 / (zeta - _f(r) ** 2 / np.conj(zeta_e)) + m / (zeta * (zeta * zeta_e - m))
    return q_e * bracket / zhukovsky_jacobian(zeta, m)


def ellipse_velocity(
    z: ArrayLike,
    z_c: ArrayLike,
    r: ArrayLike,
    m: ArrayLike,
    z_e: ArrayLike,
    q_e: ArrayLike,
    velocity: ArrayLike = 0.0,
    gamma: ArrayLike = 0.0,
    length: ArrayLike = 1.0,
) -> ComplexArray:
    """Exact z-plane conjugate velocity of sink + one ellipse (+ its translation, + its vortex), §2.6 eq 8.

    ``V^ell(z) = [W^ell'(ζ) + D^ell'(ζ) + i Gamma/(L ζ)] / J(ζ)`` with ``ζ = T^{-1}(z - z_c)``, i.e. eq 8
    without the corrections (``M_W = M_D = 1``), for which the boundary condition is exact: zero normal
    velocity on a stationary ellipse, the body's normal velocity on a translating one.
    """
    z_c = _c(z_c)
    m = _c(m)
    zeta = zhukovsky_inverse(_c(z) - z_c, m)
    zeta_e = zhukovsky_inverse(_c(z_e) - z_c, m)
    total = (
        ellipse_sink_velocity_zeta(zeta, zeta_e, r, q_e)
        + ellipse_doublet_velocity_zeta(zeta, r, m, velocity)
        + 1j * _f(gamma) / (_f(length) * zeta)
    )
    return total / zhukovsky_jacobian(zeta, m)


def ellipse_distance(zeta: ArrayLike, r: ArrayLike, m: ArrayLike) -> FloatArray:
    """First-order distance from a point to the ellipse ``|ζ| = r``: ``(|ζ| - r) |J(ζ)|`` (used by §2.8's λ).

    Exact for circles (``m = 0``, ``J = 1``), exact to first order at the boundary (a radial step ``dζ`` is a
    normal step ``|J| dζ``), and ``|z - z_c| - r`` far away; zero on the ellipse and positive outside, which
    is all eq 11 needs.  An exact distance to an ellipse needs an iterative root and is not worth it for a
    weight.
    """
    zeta = _c(zeta)
    return (np.abs(zeta) - _f(r)) * np.abs(zhukovsky_jacobian(zeta, m))


# ------------------------------------------------------------------------------------------------------------
# Superposition of several obstacles (docs/algorithms.md §2.8)
# ------------------------------------------------------------------------------------------------------------


def obstacle_weights(distance: ArrayLike, delta: float = 1e-3, nearest_only: bool = False) -> FloatArray:
    """Weights ``λ_j = (1/d_j) / Σ_k (1/d_k)``, ``d_k = max(distance_k, δ)`` over the last axis (§2.8 eq 11).

    ``0 <= λ <= 1``, ``Σ λ = 1``, and ``λ_j -> 1`` on obstacle ``j``'s boundary (the floor ``δ`` keeps it
    finite there).  Written as ``(d_min/d_j) / Σ (d_min/d_k)`` so no term overflows.  ``nearest_only=True``
    is the paper's "λ_1 = 1 (nearest obstacle)" override, discontinuous between obstacles (chattering; kept
    as an option).
    """
    d = np.maximum(_f(distance), delta)
    if d.shape[-1] == 0:
        return d
    if nearest_only:
        return (np.arange(d.shape[-1]) == np.argmin(d, axis=-1)[..., None]).astype(np.float64)
    inverse = np.min(d, axis=-1, keepdims=True) / d
    return inverse / np.sum(inverse, axis=-1, keepdims=True)


@dataclass(frozen=True)
class FlowObstacles:
    """All obstacles of the `ellipses` model at one instant, packed as arrays of shape ``(M,)``.

    Every obstacle is a Zhukovsky ellipse ``z - centre = ζ + m/ζ`` with ζ-plane radius ``r``; a circle has
    ``m = 0`` (and ``r`` its radius).  ``velocity`` is ``u e^{i alpha}`` (0 for a fixed obstacle), ``gamma``
    the vortex strength (``> 0`` clockwise), ``length`` the paper's ``L_j`` and ``chi`` the 0/1 vortex switch
    (§2.7).  Build it with :meth:`build`, which broadcasts scalars and fills defaults.
    """

    centre: ComplexArray
    r: FloatArray
    m: ComplexArray
    velocity: ComplexArray
    gamma: FloatArray
    length: FloatArray
    chi: FloatArray

    @classmethod
    def build(
        cls,
        centre: ArrayLike,
        r: ArrayLike,
        m: ArrayLike = 0.0,
        velocity: ArrayLike = 0.0,
        gamma: ArrayLike = 0.0,
        length: ArrayLike = 1.0,
        chi: ArrayLike = 0.0,
    ) -> FlowObstacles:
        centre = np.atleast_1d(_c(centre)).ravel()
        shape = centre.shape
        return cls(
            centre=centre,
            r=np.broadcast_to(_f(r), shape).copy(),
            m=np.broadcast_to(_c(m), shape).copy(),
            velocity=np.broadcast_to(_c(velocity), shape).copy(),
            gamma=np.broadcast_to(_f(gamma), shape).copy(),
            length=np.broadcast_to(_f(length), shape).copy(),
            chi=np.broadcast_to(_f(chi), shape).copy(),
        )

    @classmethod
    def empty(cls) -> FlowObstacles:
        return cls.build(np.zeros(0, dtype=np.complex128), np.zeros(0))

    def __len__(self) -> int:
        return int(self.centre.shape[0])


def superposed_velocity(
    z: ArrayLike,
    z_e: complex,
    q_e: float,
    obstacles: FlowObstacles,
    *,
    k1: float | None = None,
    eps: float = 0.0,
    chasing: bool = True,
    chasing_gamma: float = np.pi / 2,
    chasing_scaled: bool = True,
    delta: float = 1e-3,
    nearest_only: bool = False,
) -> ComplexArray:
    """Weighted superposition of docs/algorithms.md §2.8 eq 12 at every point of ``z``, all obstacles at once.

    ``c(z) = M_W [S'(z) + Σ_j λ_j I_j'(z)] + Σ_j λ_j [M_D,j D_j'(z) + χ_j i Gamma_j / (L_j ζ_j J_j)]``

    with ζ-plane forms for every obstacle (a circle is the ``m = 0`` case, where they reduce to §2.1, §2.2 and
    §2.7 exactly).  The sink is counted once because the λ are normalised; ``M_W`` multiplies the sink and its
    images only (§2.3 "Pitfall"); ``M_D`` multiplies the doublets and is skipped with ``chasing=False``.

    ``k1=None`` means ``M_W = 1``, which is what §6.5 uses for the heading (the speed is ``max_speed * M_W``).
    With one obstacle ``λ = 1`` exactly, so with ``M_D = 1`` the field is the exact flow of §2.6 eq 8.
    The value at ``z = z_e`` is 0 (the sink singularity; the heading there is irrelevant).  The target must
    lie outside every obstacle (§2.1 "Requirement"); points inside an obstacle are meaningless.
    """
    z = _c(z)
    zp = z.reshape(-1, 1)  # (N, 1) against the obstacles' (M,)
    delta_e = zp[:, 0] - z_e
    at_target = delta_e == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        sink = -q_e / np.where(at_target, 1.0, delta_e)
        if len(obstacles):
            centre = obstacles.centre
            m = obstacles.m
            zeta = zhukovsky_inverse(zp - centre, m)
            jac = zhukovsky_jacobian(zeta, m)
            zeta_e = zhukovsky_inverse(z_e - centre, m)
            lam = obstacle_weights(ellipse_distance(zeta, obstacles.r, m), delta, nearest_only)

            induced = ellipse_induced_velocity(zeta, zeta_e, obstacles.r, m, q_e)
            attract = sink + np.sum(lam * induced, axis=1)

            # doublets and vortices are skipped when absent: most scenes have few moving or swirling bodies
            other = np.zeros_like(sink)
            velocity = obstacles.velocity
            if np.any(velocity != 0):
                moving = (obstacles.r**2 * velocity - m * np.conj(velocity)) / (zeta * zeta * jac)
                if chasing:
                    heading = np.angle(velocity)
                    moving = moving * chasing_correction(zp, centre, heading, chasing_gamma, chasing_scaled)
                other = other + np.sum(lam * moving, axis=1)
            strength = obstacles.chi * obstacles.gamma / obstacles.length
            if np.any(strength != 0):
                other = other + np.sum(lam * (1j * strength / (zeta * jac)), axis=1)
        else:
            attract = sink
            other = np.zeros_like(sink)
    if k1 is not None:
        attract = attract * speed_correction(zp[:, 0], z_e, k1, eps)
    result = np.where(at_target, 0.0, attract + other)
    return result.reshape(z.shape)


# ------------------------------------------------------------------------------------------------------------
# Ellipses for static polygons (docs/algorithms.md §6.3 `ellipses` model)
# ------------------------------------------------------------------------------------------------------------


class Ellipse(NamedTuple):
    """Ellipse: centre (complex), semi-axes ``semi_major >= semi_minor > 0``, major-axis direction (rad)."""

    centre: complex
    semi_major: float
    semi_minor: float
    orientation: float

    def zhukovsky(self) -> tuple[float, complex]:
        """``(r, m)`` of its Zhukovsky map (:func:`zhukovsky_parameters`)."""
        r, m = zhukovsky_parameters(self.semi_major, self.semi_minor, self.orientation)
        return float(r), complex(m)


def fit_ellipse(
    points: ArrayLike, tol: float = 1e-7, max_iter: int = 10_000, min_semi_axis: float = 1e-6
) -> Ellipse:
    """Minimum-area ellipse enclosing a point set (Khachiyan), for static polygons in `ellipses` (§6.3).

    ``points`` is an ``(n, 2)`` array (a convex piece of an already inflated polygon: enclosing its vertices
    encloses the piece, because an ellipse is convex).  Khachiyan's barycentric coordinate ascent with
    Todd-Yildirim away steps converges to the minimum-volume enclosing ellipse (MVEE; the area is within
    about ``tol`` relative of the optimum); it is then scaled by the largest Mahalanobis radius so that
    every point is enclosed exactly, whatever the tolerance.  The MVEE is the tightest choice of centre,
    orientation and axes together (a PCA box fit is tight only for symmetric shapes).  A degenerate set
    (one point, collinear points) gets ``min_semi_axis`` across.  Off the hot path.

    Note: if the vertices come from a buffered (rounded) polygon, its chords cut inside the arcs by up to
    ``h^2/(8 rho)`` (§6.9 "Corners"); add that to the inflation.
    """
    p = np.unique(np.asarray(points, dtype=np.float64).reshape(-1, 2), axis=0)
    if len(p) == 0:
        raise ValueError("fit_ellipse needs at least one point")
    mean = p.mean(axis=0)
    spread = p - mean
    scale = float(np.max(np.abs(spread))) if len(p) > 1 else 0.0
    _, singular, vt = (
        np.linalg.svd(spread, full_matrices=False) if len(p) > 1 else (None, np.zeros(2), np.eye(2))
    )
    if len(p) < 3 or singular.shape[0] < 2 or singular[1] <= 1e-12 * max(scale, 1e-300) * np.sqrt(len(p)):
        # degenerate: a segment (or a point) along the principal direction
        axis = vt[0]
        along = spread @ axis
        half = 0.5 * float(np.ptp(along)) if len(p) > 1 else 0.0
        centre = mean + axis * 0.5 * (along.max() + along.min()) if len(p) > 1 else mean
        semi_major = max(half * np.sqrt(2.0), min_semi_axis)  # sqrt 2 so the end points are strictly inside
        return Ellipse(
            complex(centre[0], centre[1]), semi_major, min_semi_axis, float(np.arctan2(axis[1], axis[0]))
        )

    # Khachiyan in lifted coordinates q = (x, y, 1), with Todd-Yildirim "away" steps that take weight off
    # interior points (plain Khachiyan needs thousands of iterations on elongated sets); centred and scaled
    # units for conditioning.  Optimality: every lifted Mahalanobis radius M_i <= 3, with equality on the
    # support; stop when both violations are below tol.
    x = spread / scale
    n = len(x)
    q = np.vstack([x.T, np.ones(n)])  # (3, n)
    u = np.full(n, 1.0 / n)
    # M^-1 = (Q diag(u) Q^T)^-1 and the radii q_i^T M^-1 q_i are updated by Sherman-Morrison at each step
    # (u moves along one coordinate, so M changes by a rank-one term): O(n) per iteration instead of an
    # inverse and an O(9n) product; recomputed exactly every 64 iterations against drift.
    inverse = np.linalg.inv((q * u) @ q.T)
    radius = np.einsum("in,ij,jn->n", q, inverse, q)
    for iteration in range(max_iter):
        if iteration % 64 == 63:
            inverse = np.linalg.inv((q * u) @ q.T)
            radius = np.einsum("in,ij,jn->n", q, inverse, q)
        up = int(radius.argmax())
        down = int(np.where(u > 0.0, radius, np.inf).argmin())
        gain, loss = radius[up] / 3.0 - 1.0, 1.0 - radius[down] / 3.0
        if max(gain, loss) <= tol:
            break
        j = up if gain >= loss else down
        step = (radius[j] - 3.0) / (3.0 * (radius[j] - 1.0))
        if j == down:
            step = max(step, -u[j] / (1.0 - u[j]))  # an away step may at most drop the point
        u *= 1.0 - step
        u[j] += step
        u[u < 0.0] = 0.0
        # M' = (1 - s)(M + t q_j q_j^T) with t = s/(1 - s)
        t = step / (1.0 - step)
        w = inverse @ q[:, j]
        denominator = 1.0 + t * radius[j]
        if denominator <= 1e-12:  # a point dropped exactly: recompute instead of dividing by ~0
            inverse = np.linalg.inv((q * u) @ q.T)
            radius = np.einsum("in,ij,jn->n", q, inverse, q)
            continue
        projection = w @ q
        inverse = (inverse - (t / denominator) * (w[:, None] * w[None, :])) / (1.0 - step)
        radius = (radius - (t / denominator) * projection**2) / (1.0 - step)
    centre = x.T @ u
    d = x - centre
    shape = np.linalg.inv(d.T @ (d * u[:, None]))  # (x-c)^T shape (x-c) <= 2 at the optimum; rescale exactly:
    shape /= np.max(np.einsum("ni,ij,nj->n", d, shape, d))
    eigval, eigvec = np.linalg.eigh(shape)  # ascending: the smallest eigenvalue is the major axis
    semi_major = scale / np.sqrt(eigval[0])
    semi_minor = max(scale / np.sqrt(eigval[1]), min_semi_axis)
    direction = eigvec[:, 0]
    orientation = float(wrap_angle(2.0 * np.arctan2(direction[1], direction[0])) / 2.0)  # the axis mod pi
    centre_world = mean + scale * centre
    return Ellipse(
        complex(centre_world[0], centre_world[1]), float(semi_major), float(semi_minor), orientation
    )


def ellipse_polygon(ellipse: Ellipse, n: int = 32, circumscribed: bool = True) -> FloatArray:
    """``(n, 2)`` vertices of a polygon approximating ``ellipse``, counter-clockwise.

    ``circumscribed=True`` scales the vertices by ``1/cos(pi/n)`` so that every edge is tangent to the ellipse
    (the affine image of a regular polygon circumscribed about a circle), hence the polygon contains the
    ellipse: fitting :func:`fit_ellipse` to the polygons of two overlapping ellipses gives one ellipse that
    encloses both (§6.3 "model shapes that overlap are merged").  ``False`` gives points on the ellipse.
    """
    t = (2.0 * np.pi / n) * np.arange(n)
    factor = 1.0 / np.cos(np.pi / n) if circumscribed else 1.0
    local = factor * (ellipse.semi_major * np.cos(t) + 1j * ellipse.semi_minor * np.sin(t))
    world = ellipse.centre + np.exp(1j * ellipse.orientation) * local
    return np.column_stack([world.real, world.imag])
