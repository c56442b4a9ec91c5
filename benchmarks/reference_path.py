"""Time and peak memory of the reference shortest path (``apfcli.metrics``) on stress scenes of 10, 100,
1 000 and 9 000 circles (``apf generate stress``: 0.1 circles per m², radii 0.3 to 1 m, a route across the
square), and of the implementation it replaced, which tests every pair of nodes (kept in
``tests/test_reference_path.py``), where that fits in memory.

Each measurement runs in a fresh subprocess, so that its peak resident memory (``ru_maxrss``) is its own;
"added" is that peak minus the process's resident memory just before the call (Python, numpy, shapely,
scipy and the scene). Wall time and CPU time are both printed: on a shared machine the wall time also
counts the waiting.

    python benchmarks/reference_path.py              # 10, 100, 1000, 9000 circles
    python benchmarks/reference_path.py 1000 --dense-up-to 300
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_CHILD = r"""
import json, resource, sys, time
sys.path.insert(0, {tests!r})
import numpy as np
from apfcli import metrics
from apfcli.generate import stress
from apfcli.scenario import scenario_from_dict

circles, which = {circles}, {which!r}
scenario = scenario_from_dict(stress(np.random.default_rng([0, 0, 0]), "bench", circles))
if which == "dense":
    from test_reference_path import dense_reference_path as compute
else:
    compute = metrics._compute_reference_path
compute(scenario_from_dict(stress(np.random.default_rng([1, 0, 0]), "warm", 5)))  # imports, caches
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
wall, cpu = time.perf_counter(), time.process_time()
reference = compute(scenario)
wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
free = metrics.free_space(scenario)
nodes = len(metrics._reflex_corners(free)[0]) + 1 + len(scenario.targets)
print(json.dumps(dict(wall=wall, cpu=cpu, peak_mb=peak / 1024, added_mb=(peak - before) / 1024,
                      nodes=nodes, length=reference.length)))
"""


def measure(circles: int, which: str) -> dict | None:
    code = _CHILD.format(tests=str(ROOT / "tests"), circles=circles, which=which)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        print(f"  {which} at {circles} circles failed:\n{done.stderr[-2000:]}", file=sys.stderr)
        return None
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("circles", nargs="*", type=int, default=[10, 100, 1000, 9000])
    parser.add_argument(
        "--dense-up-to",
        type=int,
        default=100,
        help="run the every-pair implementation up to this many circles (300 takes about 4 GB)",
    )
    args = parser.parse_args()

    print(
        f"{'circles':>7} {'nodes':>7} | {'wall s':>7} {'cpu s':>7} {'peak MB':>8} {'added MB':>8} |"
        f" {'dense wall':>10} {'dense cpu':>9} {'dense MB':>8} | {'cpu ratio':>9}  length"
    )
    for circles in args.circles:
        new = measure(circles, "pruned")
        dense = measure(circles, "dense") if circles <= args.dense_up_to else None
        if new is None:
            continue
        row = (
            f"{circles:>7} {new['nodes']:>7} | {new['wall']:>7.2f} {new['cpu']:>7.2f} {new['peak_mb']:>8.0f}"
            f" {new['added_mb']:>8.0f} |"
        )
        if dense is not None:
            same = "same" if dense["length"] == new["length"] else f"DIFFERS: {dense['length']!r}"
            row += (
                f" {dense['wall']:>10.2f} {dense['cpu']:>9.2f} {dense['peak_mb']:>8.0f} |"
                f" {dense['cpu'] / new['cpu']:>8.1f}x  {new['length']:.6f} ({same})"
            )
        else:
            row += f" {'-':>10} {'-':>9} {'-':>8} | {'-':>9}  {new['length']:.6f}"
        print(row, flush=True)


if __name__ == "__main__":
    main()
