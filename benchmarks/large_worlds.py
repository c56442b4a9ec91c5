"""Large worlds (``apf generate stress``: 0.1 circles per m², radii 0.3 to 1 m, a route across the square):
the reference path's time and peak memory at 10, 100, 1 000 and 9 000 circles, and potential-flow with
``sensing_range`` on the 1 000-circle route, its step and rebuild costs (docs/algorithms.md §6.8).

Each reference-path measurement runs in a fresh subprocess (``benchmarks/reference_path.py``'s child), so
that its peak resident memory is its own. The potential-flow run is one ``simulate`` of the generated
scene (seed 0, as ``apf generate stress`` writes it); "rebuild" is building the inner planner of a new
seen set, split into the panel model's set-up (assembly, LU and the unit-circulation solves:
``PanelModel.setup_seconds``) and the rest (free-space geometry, bodies, the leg's launch by shooting);
"switch" counts every change of seen set, "cached" those served by the LRU. Wall times on a shared machine
count the waiting too: the load average is printed first.

    python benchmarks/large_worlds.py                      # both parts
    python benchmarks/large_worlds.py --skip-reference --sensing-range 3 4
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))


def reference_table(sizes: list[int]) -> None:
    from reference_path import measure

    print(f"{'circles':>7} {'nodes':>7} | {'wall s':>7} {'cpu s':>7} {'peak MB':>8} {'added MB':>8}")
    for circles in sizes:
        row = measure(circles, "pruned")
        if row is not None:
            print(
                f"{circles:>7} {row['nodes']:>7} | {row['wall']:>7.2f} {row['cpu']:>7.2f} {row['peak_mb']:>8.0f}"
                f" {row['added_mb']:>8.0f}",
                flush=True,
            )


def potential_flow_route(sensing_range: float, max_time: float | None) -> None:
    from apfcli.generate import generate
    from apfcli.metrics import reference_path
    from apfcli.planners.potential_flow import local_field
    from apfcli.scenario import PlannerSpec, scenario_from_dict
    from apfcli.sim import simulate

    scenario = scenario_from_dict(generate("stress", 0, 1)[0])
    if max_time is not None:
        scenario = scenario.model_copy(update={"sim": scenario.sim.model_copy(update={"max_time": max_time})})
    flows: list[local_field.LocalFlow] = []
    original = local_field.LocalFlow.__init__

    def recording(self, planner):  # the planner the simulator builds, kept to read its costs
        original(self, planner)
        flows.append(self)

    local_field.LocalFlow.__init__ = recording
    try:
        began = time.perf_counter()
        run = simulate(scenario, PlannerSpec(name="potential-flow", params={"sensing_range": sensing_range}))
        wall = time.perf_counter() - began
    finally:
        local_field.LocalFlow.__init__ = original
    flow = flows[-1]
    length = float(np.hypot(*np.diff(run.positions, axis=0).T).sum())
    shortest = reference_path(scenario).length
    costs = np.array(flow.rebuilds)
    builds, cpus, setups, panels = costs[:, 0] * 1e3, costs[:, 1] * 1e3, costs[:, 2] * 1e3, costs[:, 3]
    per_step = run.planner_time / max(run.steps, 1) * 1e3
    rebuild_total = builds.sum() / 1e3
    steady = (run.planner_time - rebuild_total) / max(run.steps, 1) * 1e3
    print(
        f"sensing_range {sensing_range:g} m: {run.status}, {run.steps} steps, path {length:.1f} m / shortest "
        f"{shortest:.1f} m = ratio {length / shortest:.3f}; wall {wall:.1f} s"
    )
    print(
        f"  planner per step {per_step:.2f} ms (without rebuilds {steady:.2f} ms); switches {flow.switches}, "
        f"rebuilds {len(costs)}, cached {flow.switches - len(costs)}"
    )
    print(
        f"  rebuild: panel set-up median {np.median(setups):.1f} ms (p90 {np.percentile(setups, 90):.1f}, max "
        f"{setups.max():.1f}); whole rebuild median {np.median(builds):.1f} ms (p90 "
        f"{np.percentile(builds, 90):.1f}, max {builds.max():.1f}; CPU median {np.median(cpus):.1f}); panels "
        f"median {np.median(panels):.0f}, max {panels.max():.0f}",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--circles", nargs="*", type=int, default=[10, 100, 1000, 9000])
    parser.add_argument("--sensing-range", nargs="*", type=float, default=[3.0])
    parser.add_argument("--max-time", type=float, default=None, help="cap the potential-flow run (s)")
    parser.add_argument("--skip-reference", action="store_true")
    parser.add_argument("--skip-flow", action="store_true")
    args = parser.parse_args()
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"load average {load} on {os.cpu_count()} cores")
    if not args.skip_reference:
        reference_table(args.circles)
    if not args.skip_flow:
        for reach in args.sensing_range:
            potential_flow_route(reach, args.max_time)


if __name__ == "__main__":
    main()
