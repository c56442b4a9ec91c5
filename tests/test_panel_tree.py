"""The panel tree (apfcli/flow/panel_tree.py): far panels by multipole expansion, near ones exactly.

Checked against the exact sum over every panel: within the stated bound (1e-12 of the far field's size,
docs/algorithms.md §6.10) on random panel sets and on the panel models of bundled scenarios; and the same
bits for a point alone or among others, on one thread or several, which is what keeps a robot of a batch
equal to its own run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apfcli.flow import panel_tree
from apfcli.flow.panel_tree import ORDER, THETA, TOLERANCE, PanelTree


def exact_sum(z: np.ndarray, z1: np.ndarray, z2: np.ndarray, kappa: np.ndarray) -> np.ndarray:
    """``Σ_j κ_j log((z - a_j)/(z - b_j))`` over every panel (principal log of the ratio)."""
    ratio = (z[:, None] - z1[None, :]) / (z[:, None] - z2[None, :])
    return (np.log(ratio) * kappa[None, :]).sum(axis=1)


def field_scale(z: np.ndarray, z1: np.ndarray, z2: np.ndarray, kappa: np.ndarray) -> np.ndarray:
    """``Σ_j |κ_j| l_j / |z - m_j|``: the sum's size if no panel's field cancelled another's."""
    middle = 0.5 * (z1 + z2)
    return (np.abs(kappa) * np.abs(z2 - z1) / np.abs(z[:, None] - middle[None, :])).sum(axis=1)


def random_panels(rng: np.random.Generator, rings: int, per_ring: int) -> tuple[np.ndarray, np.ndarray]:
    """Closed polygonal rings (circles of panels) scattered over a 40 m square."""
    z1, z2 = [], []
    for _ in range(rings):
        centre = complex(*rng.uniform(0, 40, 2))
        radius = rng.uniform(0.2, 3.0)
        angles = np.sort(rng.uniform(0, 2 * np.pi, per_ring))
        ring = centre + radius * np.exp(1j * angles)
        z1.append(ring)
        z2.append(np.roll(ring, -1))
    return np.concatenate(z1), np.concatenate(z2)


def far_points(rng: np.random.Generator, z1: np.ndarray, z2: np.ndarray, count: int) -> np.ndarray:
    """Random points at least 1e-3 m from every panel's end and middle (the sum is singular on panels)."""
    points = rng.uniform(-5, 45, count) + 1j * rng.uniform(-5, 45, count)
    ends = np.concatenate([z1, 0.5 * (z1 + z2)])
    keep = np.abs(points[:, None] - ends[None, :]).min(axis=1) > 1e-3
    return points[keep]


def test_order_meets_tolerance():
    # the order chosen for a ratio r makes the tail bound r^p / (1 - r) at most TOLERANCE
    for index, p in enumerate(panel_tree._ORDERS):
        r = (index + 1) * THETA / len(panel_tree._ORDERS)
        assert r**p / (1 - r) <= TOLERANCE * (1 + 1e-12)
        assert p == 1 or r ** (p - 1) / (1 - r) > TOLERANCE  # and is the smallest such order
    assert panel_tree._ORDERS[-1] == ORDER


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rings=st.integers(1, 12), per_ring=st.integers(3, 80))
def test_tree_matches_the_exact_sum_within_its_bound(seed, rings, per_ring):
    rng = np.random.default_rng(seed)
    z1, z2 = random_panels(rng, rings, per_ring)
    kappa = rng.normal(size=len(z1)) + 1j * rng.normal(size=len(z1))
    tree = PanelTree(z1, z2, leaf_size=int(rng.integers(2, 40)))
    k = tree.permute(kappa)[None]
    points = far_points(rng, z1, z2, 300)
    fast = tree.evaluate(points, np.zeros(len(points), dtype=np.int64), k, tree.multipoles(k))
    exact = exact_sum(points, z1, z2, kappa)
    scale = field_scale(points, z1, z2, kappa)
    # truncation: TOLERANCE (S/d) per far node, d >= |z - m|/(1 + THETA); rounding: 1e-13 of the scale
    bound = (TOLERANCE * (1 + THETA) + 1e-13) * scale
    assert np.all(np.abs(fast - exact) <= bound)


def test_inner_expansions_equal_their_panels_expansions():
    # the shift of the children's expansions (M2M) gives what the node's own panels give directly
    rng = np.random.default_rng(3)
    z1, z2 = random_panels(rng, 6, 40)
    kappa = rng.normal(size=len(z1)) + 1j * rng.normal(size=len(z1))
    tree = PanelTree(z1, z2, leaf_size=8)
    k = tree.permute(kappa)[None]
    multipoles = tree.multipoles(k)[0]
    inner = np.flatnonzero(tree.left >= 0)
    assert len(inner) > 10
    for node in inner:
        c, rho = tree.centre[node], tree.radius[node]
        lo, hi = tree.lo[node], tree.hi[node]
        alpha = (tree.z1[lo:hi] - c) / rho
        beta = (tree.z2[lo:hi] - c) / rho
        orders = np.arange(1, ORDER + 1)
        direct = (
            (beta[None, :] ** orders[:, None] - alpha[None, :] ** orders[:, None]) / orders[:, None]
        ) @ k[0, lo:hi]
        size = np.abs(k[0, lo:hi]).sum()
        assert np.abs(multipoles[node] - direct).max() <= 1e-12 * size


def test_a_point_gets_the_same_bits_alone_and_among_others(monkeypatch):
    monkeypatch.setenv("APF_KERNEL_THREADS", "2")
    monkeypatch.setattr(panel_tree, "PARALLEL_POINTS", 64)
    monkeypatch.setattr(panel_tree, "PARALLEL_SETS", 2)
    rng = np.random.default_rng(7)
    z1, z2 = random_panels(rng, 10, 60)
    sets = rng.normal(size=(5, len(z1))) + 1j * rng.normal(size=(5, len(z1)))
    tree = PanelTree(z1, z2)
    kappa = tree.permute(sets)
    together = tree.multipoles(kappa)  # several sets in one call (on every core)
    for s in range(len(sets)):
        alone = tree.multipoles(kappa[s : s + 1])
        assert np.array_equal(alone[0], together[s])
    points = far_points(rng, z1, z2, 500)
    which = rng.integers(0, len(sets), len(points))
    assert len(points) >= panel_tree.PARALLEL_POINTS  # split over the threads
    many = tree.evaluate(points, which, kappa, together)
    for i in range(0, len(points), 37):
        one = tree.evaluate(points[i : i + 1], np.zeros(1, dtype=np.int64), kappa[which[i]][None],
                            together[which[i]][None])  # fmt: skip
        assert one[0] == many[i]  # bit for bit


@pytest.mark.parametrize("name", ["u-cup", "room-door-away", "comb-dead-ends"])
def test_panel_model_field_equals_the_exact_sum(name):
    from apfcli.engine.world import World
    from apfcli.scenario import PlannerSpec
    from apfcli.scenario.loader import load_scenario
    from apfcli.sim import make_planner

    scenario = load_scenario(f"scenarios/{name}.yaml")
    planner = make_planner(scenario, World(scenario), PlannerSpec(name="potential-flow"))
    model = planner.panels.model
    rng = np.random.default_rng(0)
    xmin, ymin, xmax, ymax = scenario.workspace.bounds
    points = rng.uniform(xmin, xmax, 4000) + 1j * rng.uniform(ymin, ymax, 4000)
    points = points[model.contains(points)]
    ends = np.concatenate([model.z1, model.control_points])
    points = points[np.abs(points[:, None] - ends[None, :]).min(axis=1) > 1e-3][:1500]
    gammas = np.linspace(-0.5, 0.5, model.n_bodies)  # circulations on: their solutions are in the sum too
    fast = model.conjugate_velocity(points, gammas)
    exact = model.exact_conjugate_velocity(points, gammas)
    tree = model.tree
    scale = field_scale(points, tree.z1, tree.z2, model.tree_coefficients(gammas)[0])
    assert np.all(np.abs(fast - exact) <= (TOLERANCE * (1 + THETA) + 1e-13) * scale)
    assert np.median(np.abs(fast - exact) / np.abs(exact)) < 1e-11  # relative to the flow itself
    assert math.isfinite(float(np.abs(fast).max()))


# --------------------------------------------------------------------------------------------------------
# review of the tree (adversarial cases): the principal branch near panels and node boundaries, the tail
# bound itself, the rounding of short panels in large nodes, the same bits on every point, one compilation


def reference_sum(z: np.ndarray, z1: np.ndarray, z2: np.ndarray, kappa: np.ndarray) -> np.ndarray:
    """:func:`exact_sum` in extended precision (np.clongdouble: 64-bit mantissa on x86-64, else double)."""
    ld = np.clongdouble
    ratio = (z.astype(ld)[:, None] - z1.astype(ld)[None, :]) / (
        z.astype(ld)[:, None] - z2.astype(ld)[None, :]
    )
    return (np.log(ratio) * kappa.astype(ld)[None, :]).sum(axis=1)


def rim_panel(rng: np.random.Generator, length: float, offset: complex = 0j):
    """A node whose only field is one short panel (κ = 1) on the rim of its disc (the rest κ = 0): where
    ``|(β^k - α^k)/k| <= l ρ^{k-1}`` is tight, so the tail bound is nearly attained; and points just past
    the opening distance in the panel's direction."""
    n = 40
    angle = rng.uniform(0, 2 * np.pi)
    ring = offset + np.exp(1j * np.linspace(0, 2 * np.pi, n, endpoint=False))
    start = offset + 0.999 * np.exp(1j * angle)
    z1 = np.concatenate([ring, [start]])
    z2 = np.concatenate([offset + (ring - offset) * 1.0001, [start + length * 1j * np.exp(1j * angle)]])
    kappa = np.zeros(n + 1, dtype=complex)
    kappa[-1] = np.exp(1j * rng.uniform(0, 2 * np.pi))
    tree = PanelTree(z1, z2, leaf_size=64)
    directions = np.exp(1j * (angle + rng.normal(0, 0.05, 200)))
    points = tree.centre[0] + directions * tree.radius[0] / THETA * (1 + rng.uniform(0, 1e-3, 200))
    return tree, z1, z2, kappa, points


def test_the_principal_branch_near_panels_and_at_node_boundaries():
    # points 1e-9 m off panels on either side, on their lines' extensions, near their ends, at node centres
    # and exactly at the opening distance: the tree's sum is the principal log of every ratio (a wrong
    # branch would be off by 2π|κ_j|, a truncation at a node's boundary by far more than 1e-12)
    rng = np.random.default_rng(17)
    z1, z2 = random_panels(rng, 10, 50)
    kappa = rng.normal(size=len(z1)) + 1j * rng.normal(size=len(z1))
    tree = PanelTree(z1, z2, leaf_size=8)
    d = z2 - z1
    n = 1j * d / np.abs(d)
    m = 0.5 * (z1 + z2)
    points = np.concatenate(
        [m + 1e-9 * n, m - 1e-9 * n, z1 + 1e-9 * (n - d / np.abs(d)), z2 + 0.3 * d, z1 - 0.3 * d,
         tree.centre, tree.centre + tree.radius / THETA, tree.centre - 1j * tree.radius / THETA]
    )  # fmt: skip
    k = tree.permute(kappa)[None]
    fast = tree.evaluate(points, np.zeros(len(points), dtype=np.int64), k, tree.multipoles(k))
    error = np.abs(fast - reference_sum(points, z1, z2, kappa)).astype(float)
    # truncation (1e-12 of the scale away from panels) and rounding (about ε per panel's log near them)
    bound = TOLERANCE * (1 + THETA) * field_scale(points, z1, z2, kappa) + 1e-13 * np.abs(kappa).sum()
    assert np.all(error <= bound)
    assert np.all(error <= 1e-13 * np.abs(kappa).sum())  # in absolute terms: nowhere a branch's 2π|κ|


def test_the_tail_bound_holds_and_is_nearly_attained(monkeypatch):
    # with a looser tolerance the truncation dominates the rounding: the error stays under TOLERANCE S/|w|
    # and comes within a factor 2 of it on a rim panel (one term fewer, p - 1, would double it)
    tolerance = 1e-6
    monkeypatch.setattr(panel_tree, "TOLERANCE", tolerance)
    orders = np.array(
        [panel_tree._order((i + 1) * THETA / panel_tree._BINS) for i in range(panel_tree._BINS)]
    )
    monkeypatch.setattr(panel_tree, "_ORDERS", orders.astype(np.int64))
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(10):
        tree, z1, z2, kappa, points = rim_panel(rng, 1e-2)
        k = tree.permute(kappa)[None]
        fast = tree.evaluate(points, np.zeros(len(points), dtype=np.int64), k, tree.multipoles(k))
        error = np.abs(fast - reference_sum(points, z1, z2, kappa)).astype(float)
        size = (np.abs(kappa) * np.abs(z2 - z1)).sum() / np.abs(points - tree.centre[0])  # S/|w|
        assert np.all(error <= tolerance * size)
        worst = max(worst, float(np.max(error / size)))
    assert worst > 0.5 * tolerance


def test_short_panels_in_a_large_node_keep_the_bound():
    # β - α is formed from the panel's ends, not from the rounded α and β (which lost ε ρ/l)
    rng = np.random.default_rng(5)
    for offset in (0j, 1e6 - 1e6j):
        tree, z1, z2, kappa, points = rim_panel(rng, 1e-6, offset)
        k = tree.permute(kappa)[None]
        fast = tree.evaluate(points, np.zeros(len(points), dtype=np.int64), k, tree.multipoles(k))
        error = np.abs(fast - reference_sum(points, z1, z2, kappa)).astype(float)
        size = (np.abs(kappa) * np.abs(z2 - z1)).sum() / np.abs(points - tree.centre[0])
        assert np.all(error <= 2 * TOLERANCE * size)  # truncation and a few ε of rounding


def test_every_point_gets_the_same_bits_from_either_kernel(monkeypatch):
    # all points (not a sample), several sets, the serial and the threaded kernels called directly; the
    # expansions of sets passed as the batch passes them (a non-contiguous slice of a wider array)
    rng = np.random.default_rng(23)
    z1, z2 = random_panels(rng, 12, 70)
    tree = PanelTree(z1, z2, leaf_size=16)
    p = len(z1)
    wide = np.zeros((9, p + 13), dtype=complex)
    wide[:, :p] = tree.permute(rng.normal(size=(9, p)) + 1j * rng.normal(size=(9, p)))
    together = tree.multipoles(wide[:, :p])
    for s in range(9):
        assert np.array_equal(tree.multipoles(wide[s, :p]), together[s : s + 1])
    points = rng.uniform(-5, 45, 4000) + 1j * rng.uniform(-5, 45, 4000)
    which = rng.integers(0, 9, len(points))
    arguments = (tree.z1, tree.z2, tree.lo, tree.hi, tree.left, tree.right, tree.centre, tree.radius, THETA,
                 panel_tree._ORDERS)  # fmt: skip
    serial = np.empty(len(points), dtype=complex)
    panel_tree._evaluate(points, which, wide, together, *arguments, serial)
    monkeypatch.setenv("APF_KERNEL_THREADS", "3")  # three parts of the points on three threads
    threaded = tree.evaluate(points, which, wide, together)
    assert np.array_equal(serial.view(np.float64), threaded.view(np.float64))


def test_the_kernels_compile_once_for_the_shapes_the_planners_pass():
    # the model's (1, P) sets, the batch's (robots, width) array and non-contiguous slices of it, the
    # shooting's stacked sets: one compiled signature per kernel (another one costs seconds per process)
    rng = np.random.default_rng(29)
    z1, z2 = random_panels(rng, 4, 40)
    tree = PanelTree(z1, z2)
    p = len(z1)
    wide = np.zeros((5, p + 7), dtype=complex)
    wide[:, :p] = tree.permute(rng.normal(size=(5, p)) + 0j)
    expansions = np.zeros((5, tree.n_nodes + 2, ORDER), dtype=complex)
    expansions[:, : tree.n_nodes] = tree.multipoles(wide[[0, 2, 4, 1, 3], :p])[[0, 3, 1, 4, 2]]
    alone = tree.multipoles(tree.permute(rng.normal(size=p) + 0j)[None])
    points = rng.uniform(0, 40, 100) + 1j * rng.uniform(0, 40, 100)
    tree.evaluate(points, np.arange(100) % 5, wide, expansions)
    tree.evaluate(points[:1], np.zeros(1, dtype=np.int32), wide[:1, :p].copy(), alone)
    tree.evaluate(
        points[:70].reshape(7, 10), np.repeat(np.arange(7) % 5, 10), np.stack(list(wide)), expansions
    )
    tree.evaluate(rng.uniform(0, 40, 3000) + 0j, np.arange(3000) % 5, wide, expansions)  # on threads
    for kernel in (panel_tree._evaluate, panel_tree._multipoles):
        assert len(kernel.signatures) == 1, kernel.signatures
