"""§6.9 "shooting" (docs/algorithms.md) for one leg or many legs at once, in lockstep.

A leg's departure is chosen by integrating ``shooting_directions`` streamlines of the static field from the
leg's compensating source (:meth:`apfcli.planners.potential_flow.panel_field.PanelField.shoot` states the
rule).  Every live streamline's step is one row of one array, and the rows of several legs (robots of a
batch, each with its own source and so its own panel strengths) are stepped together: the per-row
arithmetic is the one-leg arithmetic, so every leg gets the departure it gets alone, to the last bit.

What makes that hold (checked by tests/test_potential_flow_batch.py):

* every element-wise numpy operation gives the same bits for an element whatever else is in the array,
  and so does the panel tree (:mod:`apfcli.flow.panel_tree`), each row evaluated with its leg's own
  coefficients and expansions;
* the point singularities' matrix products (``(K, S) @ (S,)`` for a leg's K live rows) may not: OpenBLAS
  computes the last ``K mod 4`` rows of a product with other kernels, so a row's bits can depend on how
  many rows share its product.  The legs' products are therefore stacked, one slice per leg (and per chunk
  of :data:`apfcli.flow.panels.CHUNK_ELEMENTS` / P rows, as the one-leg call chunks), legs with the same
  row count in one ``np.matmul``, which gives each slice the bits of that matrix alone;
* the static distance query (``World.static.min_distance``) is row by row, so the distance of a step's end
  point, needed to reject the step, is kept as the next step's clearance rather than computed again.

Because a row's bits depend on its leg's live row count, a streamline that can no longer win cannot be
dropped early on its own (the others' products would change); a leg's whole shot stops as soon as none of
its live streamlines can still succeed (:func:`_settled`), which halves the steps of a typical shot.

Legs whose streamlines cannot be stepped together (a model other than
:class:`apfcli.flow.panels.PanelModel`, e.g. the open fluid of a local model with nothing seen) are shot
one at a time with the model's own ``conjugate_velocity``, as is a single leg.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from apfcli.flow import elements as fe

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.planners.potential_flow.panel_field import PanelField

# Legs stepped together: about this many (legs x directions x panels) kernel elements per step, so that the
# per-step Python work is shared by many legs while the per-leg state stays small.
LOCKSTEP_ELEMENTS = 1 << 19
# Streamline steps before a shot gives up (§6.9: a few dozen are usual).
MAX_STEPS = 800
# Stop a leg's shot once no live streamline can still succeed (:func:`_settled`); False only for tests.
EARLY_STOP = True


def shoot_many(field: PanelField, requests: list[tuple]) -> list[complex | None]:
    """The departure of each request ``(source, sink, gammas, tolerance)``: :meth:`PanelField.shoot` for
    each, the legs stepped in lockstep in groups of about :data:`LOCKSTEP_ELEMENTS` kernel elements."""
    count = field.planner.params.shooting_directions
    if count <= 0:
        return [None] * len(requests)
    model = field.model
    if len(requests) > 1 and not _stackable(model):
        return [shoot_many(field, [request])[0] for request in requests]
    per_leg = count * max(getattr(model, "n_panels", 1), 1)
    size = max(1, LOCKSTEP_ELEMENTS // per_leg)
    out: list[complex | None] = []
    for lo in range(0, len(requests), size):
        out.extend(_lockstep(field, requests[lo : lo + size])[0])
    return out


def _stackable(model) -> bool:
    from apfcli.flow.panels import PanelModel

    return isinstance(model, PanelModel) and model.n_panels > 0


class _Kernel:
    """``PanelModel.conjugate_velocity`` at each leg's own rows with that leg's own coefficients.

    One leg: the model's own call.  Several: the model's operations on all rows at once (element-wise),
    the matrix products stacked per leg and chunk (module docstring)."""

    def __init__(self, field: PanelField, requests: list[tuple]):
        self.field = field
        self.model = field.model
        self.single = len(requests) == 1
        self.requests = requests
        if self.single:
            source, sink, gammas, _ = requests[0]
            field.set_leg(sink, source)
            self.gammas = gammas
            return
        model = self.model
        kappa, multipoles, positions, strengths = [], [], [], []
        for source, sink, gammas, _ in requests:
            field.set_leg(sink, source)
            _, p, s = model._coefficients(gammas, True)
            k, m = model.expansions(gammas)
            kappa.append(k[0])
            multipoles.append(m[0])
            positions.append(p)
            strengths.append(s)
        self.kappa = np.stack(kappa)  # (L, P), the tree's order
        self.multipoles = np.stack(multipoles)  # (L, nodes, order)
        self.positions = np.stack(positions)  # (L, S)
        self.strengths = np.stack(strengths)  # (L, S)
        from apfcli.flow.panels import CHUNK_ELEMENTS

        self.chunk_rows = max(1, CHUNK_ELEMENTS // max(model.n_panels, 1))

    def __call__(self, z: np.ndarray, leg: np.ndarray) -> np.ndarray:
        """c at points ``z`` (N,), row i belonging to leg ``leg[i]`` (rows of a leg contiguous, in order)."""
        if self.single:
            return self.model.conjugate_velocity(z, self.gammas)
        n = len(z)
        out = np.empty(n, dtype=np.complex128)
        if not n:
            return out
        # each leg's rows are cut into chunks as the one-leg call cuts them; chunks of equal size are
        # evaluated together, each one a slice of one stacked product
        starts = np.flatnonzero(np.r_[True, leg[1:] != leg[:-1]])
        sizes = np.diff(np.r_[starts, n])
        position = np.arange(n) - np.repeat(starts, sizes)  # row within its leg
        chunk = position // self.chunk_rows
        first_of_chunk = np.flatnonzero(np.r_[True, (leg[1:] != leg[:-1]) | (chunk[1:] != chunk[:-1])])
        chunk_sizes = np.diff(np.r_[first_of_chunk, n])
        with np.errstate(divide="ignore", invalid="ignore"):
            for rows in np.unique(chunk_sizes):  # the chunks of one size in one call (one stacked product)
                firsts = first_of_chunk[chunk_sizes == rows]
                index = (firsts[:, None] + np.arange(rows)[None, :]).reshape(-1)
                out[index] = self._block(z[index], leg[firsts], int(rows))
        return out

    def _block(self, points: np.ndarray, legs: np.ndarray, rows: int) -> np.ndarray:
        """c at ``points``: ``len(legs)`` chunks of ``rows`` rows each, chunk k of leg ``legs[k]``."""
        shape = (len(legs), rows)
        # the panels by the tree, each point with its leg's own set (the same bits as the one-leg call)
        c = self.model.tree.evaluate(points, np.repeat(legs, rows), self.kappa, self.multipoles).reshape(
            shape
        )
        near = 1.0 / (points.reshape(shape)[:, :, None] - self.positions[legs][:, None, :])
        c += np.matmul(near, self.strengths[legs][:, :, None])[:, :, 0]
        return c.reshape(-1)


def _lockstep(field: PanelField, requests: list[tuple]) -> tuple[list[complex | None], np.ndarray]:
    """Departures of ``requests`` stepped together, and the shot lengths (legs, directions): a streamline's
    length when it reached the sink, inf when it failed (for tests)."""
    planner = field.planner
    count = planner.params.shooting_directions
    legs = len(requests)
    kernel = _Kernel(field, requests)
    source = np.array([complex(r[0]) for r in requests])
    sink = np.array([complex(r[1]) for r in requests])
    tolerance = np.array([float(r[3]) for r in requests])
    horizons = [field.shoot_horizon(complex(r[0])) for r in requests]
    horizon = np.array([np.inf if h is None else h for h in horizons])
    angles = 2.0 * np.pi * np.arange(count) / count
    radius = max(field.panel_length, 0.05)
    departure = np.exp(1j * angles)
    # row k * count + j: leg k, direction j
    leg_of = np.repeat(np.arange(legs), count)
    z = (source[:, None] + radius * departure[None, :]).reshape(-1)
    inflation = planner.inflation
    static = planner.world.static

    def gap(points: np.ndarray) -> np.ndarray:
        return static.min_distance(np.column_stack([points.real, points.imag])) - inflation

    h_min, h_max = max(0.1, inflation / 3.0), max(1.0, 4.0 * inflation)

    clearance = gap(z)  # the distance at each streamline's current point, kept from step to step
    alive = clearance > -1e-9
    length = np.full(legs * count, radius)
    result = np.full(legs * count, np.inf)
    previous = np.tile(departure, legs)
    xmin, ymin, xmax, ymax = planner.world.bounds
    limit = 3.0 * (xmax - xmin + ymax - ymin)
    best = np.full(legs, np.inf)
    through_possible = bool(np.isfinite(horizon).any())
    for _ in range(MAX_STEPS):
        index = np.flatnonzero(alive)
        if not len(index):
            break
        leg = leg_of[index]
        zi = z[index]
        sink_i = sink[leg]
        to_sink = np.abs(zi - sink_i)
        h = np.clip(0.5 * clearance[index], h_min, h_max)
        h = np.minimum(h, np.maximum(0.5 * to_sink, 0.02))
        d1 = fe.unit_velocity(kernel(zi, leg))
        d2 = fe.unit_velocity(kernel(zi + 0.5 * h * d1, leg))
        step = h * d2
        new = zi + step
        length[index] += h
        # success: the step passes within the tolerance of the sink
        along = np.clip(
            np.real((sink_i - zi) * np.conj(step)) / np.maximum(np.abs(step) ** 2, fe.TINY), 0.0, 1.0
        )
        reached = np.abs(zi + along * step - sink_i) <= tolerance[leg]
        turned = np.real(d2 * np.conj(previous[index])) < -0.2
        new_clearance = gap(new)
        failed = (
            ~np.isfinite(new)
            | (np.abs(d2) < 0.5)
            | turned
            | (new_clearance < -0.02)
            | (length[index] > np.minimum(limit, best[leg]))
        )
        result[index[reached]] = length[index[reached]]
        if through_possible:
            # past every panel the rest of the way to the sink is taken as straight
            through = ~reached & ~failed & (np.abs(new - source[leg]) > horizon[leg])
            result[index[through]] = length[index[through]] + np.abs(new[through] - sink_i[through])
            reached |= through
        if reached.any():
            best = np.minimum(best, result.reshape(legs, count).min(axis=1))
        alive[index[reached | failed]] = False
        z[index] = new
        clearance[index] = new_clearance
        previous[index] = d2
        if EARLY_STOP and not through_possible and np.isfinite(best).any():
            alive &= ~np.repeat(_settled(alive, z, length, sink, tolerance, best, count), count)
    lengths = result.reshape(legs, count)
    return [_choose(row, departure) for row in lengths], lengths


def _settled(alive, z, length, sink, tolerance, best, count) -> np.ndarray:
    """The legs (L,) whose shot is decided: every live streamline is *hopeless*, so stepping them further
    changes nothing (their rows' products only ever met each other's).

    A live streamline at z with length L can reach the sink in the next step only from within
    ``u = max(2 tolerance, 0.04)`` of it (a step is at most ``max(|z - sink|/2, 0.02)`` long), and later
    only if its length stays at most ``best`` until the step before; that length is at least
    ``L + |z - sink| - u`` (steps are unit directions times their length).  So it is hopeless when
    ``|z - sink| > u`` and ``L + |z - sink| - u > best``, with margins far above the rounding of the sums."""
    legs = len(best)
    reach = np.abs(z - np.repeat(sink, count))
    near = np.maximum(2.0 * np.repeat(tolerance, count), 0.04) * (1.0 + 1e-6) + 1e-9
    floor = length + (reach - near) / (1.0 + 1e-9)
    bound = np.repeat(best, count)
    hopeless = (reach > near) & (floor > bound + 1e-9 * (np.abs(bound) + 1.0))
    return (~alive | hopeless).reshape(legs, count).all(axis=1) & np.isfinite(best)


def _choose(result: np.ndarray, departure: np.ndarray) -> complex | None:
    """The shortest success whose two neighbours also succeed, else the shortest success, else None."""
    ok = np.isfinite(result)
    if not ok.any():
        return None
    safe = ok & np.roll(ok, 1) & np.roll(ok, -1)
    pool = safe if safe.any() else ok
    choice = int(np.argmin(np.where(pool, result, np.inf)))
    return complex(departure[choice])
