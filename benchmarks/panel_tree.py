"""The panel tree against the exact sum over every panel (docs/algorithms.md §6.10), in the same run.

    python benchmarks/panel_tree.py [--points 4000] [--circles 10,20]

For bundled scenes and the N-circle scenes of benchmarks/engine_batch.py (100 m square): the `panels`
model's panel count and tree size, µs per point of the exact sum (numpy, all points at once) and of the
tree (all points at once, and one point per call as `apf run` asks), the expansions' cost per leg, and the
tree's largest error relative to the flow at random fluid points. Figures are for reading and comparing
within one run, never for asserting in tests.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from apfcli.engine.world import World
from apfcli.scenario import PlannerSpec, scenario_from_dict
from apfcli.scenario.loader import load_scenario
from apfcli.sim import make_planner

BUNDLED = ["u-cup", "room-door-away", "comb-dead-ends", "papers/potential-flow-fig5-complex"]


def per_point(evaluate, points: np.ndarray, one_by_one: int = 0) -> float:
    """µs per point of ``evaluate`` on all points at once, or on the first ``one_by_one`` points alone."""
    evaluate(points[:8])  # compiled and cached before the clock starts
    started = time.perf_counter()
    if one_by_one:
        for z in points[:one_by_one]:
            evaluate(np.array([z]))
        return (time.perf_counter() - started) / one_by_one * 1e6
    evaluate(points)
    return (time.perf_counter() - started) / len(points) * 1e6


def main() -> None:
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from engine_batch import circles_scene

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--points", type=int, default=4000)
    parser.add_argument("--circles", default="10,20")
    args = parser.parse_args()
    scenes = [(name, load_scenario(f"scenarios/{name}.yaml")) for name in BUNDLED]
    scenes += [(f"circles-{n}", scenario_from_dict(circles_scene(int(n)))) for n in args.circles.split(",")]
    print(
        f"{'scene':>36} {'panels':>6} {'nodes':>5} {'exact':>8} {'tree':>8} {'one':>8} {'series':>7} {'max rel':>8}"
    )
    print(f"{'':>36} {'':>6} {'':>5} {'µs/pt':>8} {'µs/pt':>8} {'µs/call':>8} {'ms/leg':>7} {'error':>8}")
    for name, scenario in scenes:
        planner = make_planner(scenario, World(scenario), PlannerSpec(name="potential-flow"))
        if planner.panels is None:
            print(f"{name:>36} (modelled near the robot: too large for max_panels)")
            continue
        model = planner.panels.model
        gammas = planner.leg.strengths
        rng = np.random.default_rng(0)
        xmin, ymin, xmax, ymax = scenario.workspace.bounds
        points = rng.uniform(xmin, xmax, 5 * args.points) + 1j * rng.uniform(ymin, ymax, 5 * args.points)
        points = points[model.contains(points)][: args.points]

        def exact(z, g=gammas, m=model):
            return m.exact_conjugate_velocity(z, g)

        def tree(z, g=gammas, m=model):
            return m.conjugate_velocity(z, g)

        exact_us, tree_us, one_us = (
            per_point(exact, points),
            per_point(tree, points),
            per_point(tree, points, 300),
        )
        kappa = model.tree_coefficients(gammas)
        started = time.perf_counter()
        model.tree.multipoles(kappa)
        series_ms = (time.perf_counter() - started) * 1e3
        reference = exact(points)
        error = float(np.max(np.abs(tree(points) - reference) / np.abs(reference)))
        print(
            f"{name:>36} {model.n_panels:6d} {model.tree.n_nodes:5d} {exact_us:8.2f} {tree_us:8.2f} "
            f"{one_us:8.1f} {series_ms:7.2f} {error:8.1e}",
            flush=True,
        )


if __name__ == "__main__":
    main()
