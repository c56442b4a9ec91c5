"""Cost of the `panels` model (ALGORITHMS §6.9): set-up and per-point velocity for about 100, 1000, 5000 panels.

Run: ``python benchmarks/flow_panels.py`` (prints a table; nothing is asserted).  ``--quick`` measures the
flux mode only, once per size.

Scene: the 20 x 12 m box with three discs, cut into panels of the length that gives the wanted count.
"set-up" is the constructor's wall-clock time, split (``PanelModel.setup_seconds``) into "assembly" (the
influence matrix), "LU" (its factorisation) and "rest" (geometry, vortex points, the bodies' unit-circulation
back-substitutions), all from the same, fastest, construction.  "asm cpu" and "LU cpu" are the process CPU
times of one more assembly and factorisation (all threads: the assembly's and OpenBLAS's), a check on how
much a loaded machine slowed the wall clock down: on an idle machine the wall clock is about the CPU time
divided by the threads.  "target" is one ``set_target`` (one back-substitution); "1 point" a single-point
``conjugate_velocity`` call, as the simulator makes once per step; "batched" the per-point cost of one call
on 10 000 points (field plots).  The load average is printed first: on a shared machine the wall-clock
figures are only as good as it is quiet.
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

from apfcli.flow.panels import ASSEMBLY_THREADS, Boundary, PanelModel, _cpu_count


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


def fastest_setup(boundaries: list[Boundary], h: float, collocation: str, repeat: int) -> PanelModel:
    """The fastest of ``repeat`` constructions."""
    best: PanelModel | None = None
    for _ in range(repeat):
        model = PanelModel(boundaries, h, collocation=collocation)
        if best is None or sum(model.setup_seconds.values()) < sum(best.setup_seconds.values()):
            best = model
        del model
    assert best is not None
    return best


def cpu_split(model: PanelModel) -> tuple[float, float]:
    """Process CPU time of one assembly and of its factorisation (in place, as the constructor does)."""
    from scipy.linalg import lu_factor

    start = time.process_time()
    matrix = model.influence_matrix()
    assembled = time.process_time()
    lu_factor(matrix, overwrite_a=True, check_finite=False)
    return assembled - start, time.process_time() - assembled


def measure(collocation: str, wanted: int, batch: np.ndarray, quick: bool) -> str:
    boundaries, h = scene(wanted)
    model = fastest_setup(boundaries, h, collocation, 1 if quick else (2 if wanted >= 5000 else 5))
    times = model.setup_seconds
    assembly_cpu, lu_cpu = cpu_split(model)
    target = best_of(lambda: model.set_target(18.0 + 6.0j, 1.0, 1.0 + 6.0j), 5)
    gammas = np.array([0.1, -0.2, 0.3])
    point = np.array([3.0 + 2.0j])
    model.conjugate_velocity(point, gammas)  # fills the coefficient cache, as after a change of Γ
    calls = 2000 if wanted <= 1000 else 300

    def steps() -> None:
        for _ in range(calls):
            model.conjugate_velocity(point, gammas)

    one = best_of(steps, 1 if quick else 3) / calls
    many = best_of(lambda: model.conjugate_velocity(batch, gammas), 1 if quick else 2) / batch.size
    columns = [sum(times.values()), times["assembly"], times["lu"], times["rest"], assembly_cpu, lu_cpu]
    milliseconds = " ".join(f"{seconds * 1e3:8.1f}ms" for seconds in columns)
    return (
        f"{collocation:9s} {model.n_panels:7d} {milliseconds} {target * 1e3:7.2f}ms {one * 1e6:8.1f}us "
        f"{many * 1e6:10.2f}us"
    )


def main() -> None:
    quick = "--quick" in sys.argv[1:]
    load = ", ".join(f"{value:.1f}" for value in os.getloadavg())
    threads = min(ASSEMBLY_THREADS, _cpu_count())
    print(f"load average {load} on {_cpu_count()} usable cores; assembly threads: {threads}")
    PanelModel(*scene(100))  # imports scipy and shapely, whose first-time cost is not the set-up's
    rng = np.random.default_rng(0)
    batch = rng.uniform(0.5, 19.5, 10_000) + 1j * rng.uniform(0.5, 11.5, 10_000)
    header = ("set-up", "assembly", "LU", "rest", "asm cpu", "LU cpu", "target", "1 point", "batched")
    print(f"{'mode':9s} {'panels':>7s} " + " ".join(f"{name:>10s}" for name in header))
    for collocation in ("flux",) if quick else ("flux", "midpoint"):
        for wanted in (100, 1000, 5000):
            print(measure(collocation, wanted, batch, quick), flush=True)


if __name__ == "__main__":
    main()
