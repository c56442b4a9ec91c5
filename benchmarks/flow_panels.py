"""Cost of the `panels` model (ALGORITHMS §6.9): set-up and per-point velocity for about 100, 1000, 5000 panels.

Run: ``python benchmarks/flow_panels.py`` (prints a table; nothing is asserted).

Scene: the 20 x 12 m box with three discs, cut into panels of the length that gives the wanted count.
"set-up" is the constructor (assembly, LU factorisation, the bodies' unit-circulation back-substitutions),
"assembly" the influence matrix alone (the rest of the set-up is mostly the LU);
"target" one ``set_target`` (one back-substitution); "1 point" a single-point ``conjugate_velocity`` call,
as the simulator makes once per step; "batched" the per-point cost of one call on 10 000 points (field plots).
"""

from __future__ import annotations

import math
import time

import numpy as np

from apfcli.flow.panels import Boundary, PanelModel


def scene(n_panels: int) -> tuple[list[Boundary], float]:
    discs = [(6.0, 4.0, 1.0), (10.0, 8.0, 1.2), (14.0, 5.0, 0.8)]
    perimeter = 64.0 + sum(2 * math.pi * r for _, _, r in discs)
    h = perimeter / n_panels
    boundaries = [Boundary(np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 12.0], [0.0, 12.0]]), outer=True)]
    for x, y, r in discs:
        angles = np.linspace(0.0, 2.0 * np.pi, max(8, math.ceil(2 * math.pi * r / h)) + 1)[:-1]
        boundaries.append(Boundary(np.column_stack([x + r * np.cos(angles), y + r * np.sin(angles)])))
    return boundaries, h


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def measure(collocation: str, wanted: int, batch: np.ndarray) -> str:
    boundaries, h = scene(wanted)
    setup = best_of(lambda: PanelModel(boundaries, h, collocation=collocation), 2 if wanted >= 5000 else 5)
    model = PanelModel(boundaries, h, collocation=collocation)
    assembly = best_of(model.influence_matrix, 2 if wanted >= 5000 else 5)
    target = best_of(lambda: model.set_target(18.0 + 6.0j, 1.0, 1.0 + 6.0j), 5)
    gammas = np.array([0.1, -0.2, 0.3])
    point = np.array([3.0 + 2.0j])
    model.conjugate_velocity(point, gammas)  # fills the coefficient cache, as after a change of Γ
    calls = 2000 if wanted <= 1000 else 300

    def steps() -> None:
        for _ in range(calls):
            model.conjugate_velocity(point, gammas)

    one = best_of(steps, 3) / calls
    many = best_of(lambda: model.conjugate_velocity(batch, gammas), 2 if wanted >= 5000 else 5) / batch.size
    return (
        f"{collocation:9s} {model.n_panels:7d} {setup * 1e3:8.1f}ms {assembly * 1e3:8.1f}ms {target * 1e3:7.2f}ms "
        f"{one * 1e6:8.1f}us {many * 1e6:10.2f}us"
    )


def main() -> None:
    rng = np.random.default_rng(0)
    batch = rng.uniform(0.5, 19.5, 10_000) + 1j * rng.uniform(0.5, 11.5, 10_000)
    header = ("mode", "panels", "set-up", "assembly", "target", "1 point", "batched")
    print("{:9s} {:>7s} {:>10s} {:>10s} {:>9s} {:>10s} {:>12s}".format(*header))
    for collocation in ("flux", "midpoint"):
        for wanted in (100, 1000, 5000):
            print(measure(collocation, wanted, batch), flush=True)


if __name__ == "__main__":
    main()
