"""The panel tree (apfcli/flow/panel_tree.py): far panels by multipole expansion, near ones exactly.

Checked against the exact sum over every panel: within the stated bound (1e-10 of the far field's size,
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


def test_a_point_gets_the_same_bits_alone_and_among_others():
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
    assert len(points) >= panel_tree.PARALLEL_POINTS  # the threaded kernel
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
