"""The `ellipses` obstacle model of the `potential-flow` planner, the paper's own (docs/algorithms.md §2.1, §2.6-8).

Circles stay cylinders (circle theorem, §2.1); a static polygon is split into convex pieces (Hertel-Mehlhorn,
:mod:`apfcli.flow.decompose`) and each inflated piece gets its minimum-area enclosing ellipse (§2.6, a
Zhukovsky ellipse).  Model ellipses whose real shapes touch once inflated (no passage between them) are
merged into one enclosing ellipse (§2.8 limitation: otherwise the flow leaks through the union) unless the
merge would swallow the start or a target; ellipses with a real passage between them stay apart, so the
passage stays open.  The pieces of one polygon always touch, so in practice a polygon ends up as one
ellipse, and stays in pieces only where that ellipse would swallow the start or a target (a cup round the
robot): the split is what makes that exception possible.

The bodies, static and moving (:mod:`apfcli.flow.moving`), are superposed with the weights λ of §2.8
eq 11-12 (the sink counted once); a moving body adds the sink's image and the exact translating-ellipse
doublet of eq 7-8 times the chasing-domain correction ``M_D``.  Walls (§6.2): a short-range barrier
removes the flow's component towards a wall within ``wall_range`` of it (the sink alone always points into
the box, so only obstacle and vortex terms are ever cut; images of the sink would change nothing at a plain
wall and leak where obstacles touch it).  A point just inside a body (a discrete step) sees the flow of its
mirror point outside; deeper points leave that body out (:func:`apfcli.flow.elements.exterior_zeta`).

The `paper` variant (``planner.paper``) is the paper's model and nothing more: every static obstacle is one
body (a circle its cylinder, a polygon the one minimum-area ellipse round its inflated outline), bodies are
never merged (each keeps its own Γ_j and L_j, so Fig. 3's Γ1 ≠ Γ2 stay two vortices), there is no wall
barrier, no mirror point and no circle fallback inside a moving ellipse (a point inside a body sees the
analytic continuation of its formula, which is continuous across the boundary; the weights then give that
body λ ≈ 1), and ``M_W`` multiplies the sink and its images in the field itself, as eq 12 writes it.  The
only rule kept is that a body containing the target is left out of the leg (its image system has no
meaning then; the paper requires the target outside every obstacle).  ``weighting: nearest`` (λ = 1 for
the nearest body) and ``chasing_beta: paper`` (the unscaled β of eq 4) are options of both variants.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from apfcli.flow import elements as fe
from apfcli.flow.bodies import Bodies

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.flow.moving import MovingEllipses
    from apfcli.planners.potential_flow import PotentialFlowPlanner

# Segments per quarter circle when inflated pieces are drawn for their ellipses (vertices on the arcs are
# pushed out by 1/cos(pi/(4*_QUAD)), 2 % of the inflation, so the chords lie outside the true rounded shape).
_QUAD = 4


class EllipseModel:
    """The paper's model: static circles/ellipses + moving ellipses, weighted superposition (§2.8 eq 12)."""

    def __init__(self, planner: PotentialFlowPlanner):
        from shapely.geometry import Point
        from shapely.geometry import Polygon as ShapelyPolygon

        from apfcli.flow.decompose import MERGE_TOLERANCE, convex_pieces, ellipse_contains, merge_ellipses

        self.planner = planner
        self.params = planner.params
        world, inflation = planner.world, planner.inflation
        static = world.static
        ellipses: list[fe.Ellipse] = []
        members: list[list[int]] = []
        for k in range(static.n_circles):
            c = static.circle_centers[k]
            radius = float(static.circle_radii[k]) + inflation
            ellipses.append(fe.Ellipse(complex(c[0], c[1]), radius, radius, 0.0))
            members.append([int(static.circle_sources[k])])
        grow = inflation / math.cos(math.pi / (4 * _QUAD))  # chords of the buffered arcs outside the arcs
        self.paper = bool(getattr(planner, "paper", False))
        for k, polygon in enumerate(static.polygons):
            # the paper: one ellipse per obstacle; apf: one per convex piece, merged below where they touch
            pieces = [polygon] if self.paper else convex_pieces(polygon)
            for piece in pieces:
                outline = ShapelyPolygon(piece).buffer(grow, quad_segs=_QUAD)
                ellipses.append(fe.fit_ellipse(np.asarray(outline.exterior.coords)[:-1], tol=MERGE_TOLERANCE))
                members.append([int(static.polygon_sources[k])])
        keep_out = np.vstack([planner.start[None], planner.targets])

        def swallows(candidate: fe.Ellipse) -> bool:
            return bool(ellipse_contains(candidate, keep_out).any())

        # real shapes that touch once inflated leave no passage: those bodies are merged (§2.8 limitation)
        shapes = {
            int(static.circle_sources[k]): Point(*static.circle_centers[k]).buffer(static.circle_radii[k])
            for k in range(static.n_circles)
        }
        shapes.update(
            {int(static.polygon_sources[k]): ShapelyPolygon(p) for k, p in enumerate(static.polygons)}
        )

        def touching(first: list[int], second: list[int]) -> bool:
            return any(
                a == b or shapes[a].distance(shapes[b]) < 2.0 * inflation for a in first for b in second
            )

        if not self.paper:
            ellipses, members = merge_ellipses(ellipses, members, refuse=swallows, touching=touching)
        self.ellipses = ellipses
        count = len(ellipses)
        self.centre = np.array([e.centre for e in ellipses], dtype=np.complex128).reshape(count)
        rm = [e.zhukovsky() for e in ellipses]
        self.r = np.array([v[0] for v in rm], dtype=float).reshape(count)
        self.m = np.array([v[1] for v in rm], dtype=np.complex128).reshape(count)
        rings = [fe.ellipse_polygon(e, 64, circumscribed=False) for e in ellipses]
        axes = tuple(
            np.array([getattr(e, name) for e in ellipses], dtype=float).reshape(count)
            for name in ("semi_major", "semi_minor", "orientation")
        )
        self.bodies = Bodies(
            self.centre.copy(), rings, [sorted(set(m)) for m in members], planner.column_of, axes
        )
        self.bounds = world.bounds
        self.depth_limit = 0.5 * inflation

    def target_mask(self, z_e: complex) -> np.ndarray:
        """Static bodies usable for a leg to ``z_e``: those that do not contain it (§2.1 requirement)."""
        if not len(self.centre):
            return np.zeros(0, dtype=bool)
        zeta_e = fe.zhukovsky_inverse(z_e - self.centre, self.m)
        return np.abs(zeta_e) > self.r

    def conjugate_velocity(
        self,
        z: np.ndarray,
        z_e: complex,
        strengths: np.ndarray,
        usable_static: np.ndarray,
        moving: MovingEllipses,
    ) -> np.ndarray:
        """``c(z)`` of §2.8 eq 12 with ``M_W = 1`` (the heading field, §6.5), walls' barrier applied.

        ``c = S' + Σ_j λ_j [I_j' + M_D,j D_j' + i G_j/(ζ_j J_j)]`` over the static and moving ellipses, with
        the ζ-plane forms of :mod:`apfcli.flow.elements` (:func:`~apfcli.flow.elements.superposed_velocity`
        is the same sum; here points inside a body or a target inside one are handled, see
        :func:`~apfcli.flow.elements.exterior_zeta`).  The `paper` variant returns eq 12 as printed instead:
        ``M_W [S' + Σ_j λ_j I_j'] + Σ_j λ_j [M_D,j D_j' + i G_j/(ζ_j J_j)]``, no barrier, no mirror points
        (module docstring).
        """
        if self.paper:
            return self._paper_velocity(z, z_e, strengths, usable_static, moving)
        params = self.params
        q = params.q_e
        zp = z.reshape(-1, 1)
        n_static = len(self.centre)
        centre = np.concatenate([self.centre, moving.centre])
        r = np.concatenate([self.r, moving.r])
        m = np.concatenate([self.m, moving.m])
        velocity = np.concatenate([np.zeros(n_static, dtype=np.complex128), moving.velocity])
        strength = np.concatenate([strengths, np.zeros(len(moving))])
        with np.errstate(divide="ignore", invalid="ignore"):
            delta_e = zp[:, 0] - z_e
            at_target = delta_e == 0
            sink = -q / np.where(at_target, 1.0, delta_e)
            if len(centre) == 0:
                c = sink
            else:
                # Moving ellipses: points inside the elongated ellipse but outside its inflated disc see the
                # disc as a plain circle of radius B (the ellipse is a look-ahead, not a body).
                n = zp.shape[0]
                r_eff = np.broadcast_to(r, (n, len(r))).copy()
                m_eff = np.broadcast_to(m, (n, len(m))).copy()
                if len(moving):
                    zeta_m = fe.zhukovsky_inverse(zp - moving.centre, moving.m)
                    in_ellipse = np.abs(zeta_m) < moving.r
                    r_eff[:, n_static:] = np.where(in_ellipse, moving.b, moving.r)
                    m_eff[:, n_static:] = np.where(in_ellipse, 0.0, moving.m)
                zeta, usable = fe.exterior_zeta(zp, centre, r_eff, m_eff, self.depth_limit)
                zeta_e = fe.zhukovsky_inverse(z_e - centre, m_eff)
                usable &= np.abs(zeta_e) > r_eff  # a target inside a body breaks its image system
                usable[:, :n_static] &= usable_static
                jac = fe.zhukovsky_jacobian(zeta, m_eff)
                distance = np.where(usable, fe.ellipse_distance(zeta, r_eff, m_eff), np.inf)
                nearest = params.weighting == "nearest"
                weights = fe.obstacle_weights(distance, params.weight_floor, nearest)
                lam = np.nan_to_num(np.where(usable, weights, 0.0))
                terms = fe.ellipse_induced_velocity(zeta, zeta_e, r_eff, m_eff, q)
                if len(moving):
                    doublet = fe.ellipse_doublet_velocity(zeta, r_eff, m_eff, velocity)
                    if params.chasing_domain:
                        doublet = doublet * fe.chasing_correction(
                            zp,
                            centre,
                            np.angle(velocity),
                            math.radians(params.chasing_taper),
                            scaled=params.chasing_beta == "scaled",
                        )
                    terms = terms + np.where(velocity != 0, doublet, 0.0)
                if np.any(strength != 0):
                    terms = terms + 1j * strength / (zeta * jac)
                terms = np.where(usable, terms, 0.0)
                c = sink + np.sum(lam * terms, axis=1)
            c = np.where(at_target, 0.0, c)
        return self._wall_barrier(zp[:, 0], c)

    def _paper_velocity(
        self,
        z: np.ndarray,
        z_e: complex,
        strengths: np.ndarray,
        usable_static: np.ndarray,
        moving: MovingEllipses,
    ) -> np.ndarray:
        """Eq 12 of §2.8 as the paper writes it, for the `paper` variant (module docstring)."""
        params = self.params
        q = params.q_e
        zp = z.reshape(-1, 1)
        centre = np.concatenate([self.centre, moving.centre])
        r = np.concatenate([self.r, moving.r])
        m = np.concatenate([self.m, moving.m])
        n_static = len(self.centre)
        velocity = np.concatenate([np.zeros(n_static, dtype=np.complex128), moving.velocity])
        strength = np.concatenate([strengths, np.zeros(len(moving))])
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            delta_e = zp[:, 0] - z_e
            at_target = delta_e == 0
            sink = -q / np.where(at_target, 1.0, delta_e)
            braking = fe.speed_correction(zp[:, 0], z_e, params.k1, params.eps)
            if len(centre) == 0:
                c = braking * sink
            else:
                zeta = fe.zhukovsky_inverse(zp - centre, m)
                zeta_e = fe.zhukovsky_inverse(z_e - centre, m)
                usable = np.broadcast_to(np.abs(zeta_e) > r, zeta.shape).copy()
                usable[:, :n_static] &= usable_static
                jac = fe.zhukovsky_jacobian(zeta, m)
                distance = np.where(usable, fe.ellipse_distance(zeta, r, m), np.inf)
                lam = fe.obstacle_weights(distance, params.weight_floor, params.weighting == "nearest")
                lam = np.nan_to_num(np.where(usable, lam, 0.0))
                induced = np.where(usable, fe.ellipse_induced_velocity(zeta, zeta_e, r, m, q), 0.0)
                other = np.zeros_like(induced)
                if len(moving):
                    doublet = fe.ellipse_doublet_velocity(zeta, r, m, velocity)
                    if params.chasing_domain:
                        doublet = doublet * fe.chasing_correction(
                            zp,
                            centre,
                            np.angle(velocity),
                            math.radians(params.chasing_taper),
                            scaled=params.chasing_beta == "scaled",
                        )
                    other = other + np.where(velocity != 0, doublet, 0.0)
                if np.any(strength != 0):
                    other = other + 1j * strength / (zeta * jac)
                other = np.where(usable, other, 0.0)
                c = braking * (sink + np.sum(lam * induced, axis=1)) + np.sum(lam * other, axis=1)
            c = np.where(at_target, 0.0, c)
        return c

    def _wall_barrier(self, z: np.ndarray, c: np.ndarray) -> np.ndarray:
        """§6.2, short-range barrier: within ``wall_range`` of a wall (inflated), the flow's component into
        that wall is scaled by ``(gap/range)^2`` (0 at the wall, so the robot slides along it)."""
        inflation = self.planner.inflation
        xmin, ymin, xmax, ymax = self.bounds
        reach = self.params.wall_range
        u, v = c.real.copy(), -c.imag
        for gap, sign, axis in (
            (z.real - (xmin + inflation), -1.0, 0),
            ((xmax - inflation) - z.real, 1.0, 0),
            (z.imag - (ymin + inflation), -1.0, 1),
            ((ymax - inflation) - z.imag, 1.0, 1),
        ):
            keep = np.clip(gap / reach, 0.0, 1.0) ** 2
            component = u if axis == 0 else v
            scaled = np.where(component * sign > 0, component * keep, component)
            if axis == 0:
                u = scaled
            else:
                v = scaled
        return u - 1j * v
