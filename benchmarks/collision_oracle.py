"""apf's collision status against an independent oracle (tests/collision_oracle.py: shapely and exact circle
geometry, moving discs recomputed from the file) over generated runs.

    python benchmarks/collision_oracle.py [--seed 0] [--count 32] [--kinds forest,polygons,traffic,maze]

``count`` scenes of each kind (`apf generate KIND --seed SEED`), a robot that cannot stop in time (3 m/s,
1.5 m/s², 90 °/s, safety margin 0), traffic discs three times as fast, every planner with the safety filter
off and on: 4 kinds x 4 planners x 2 x 32 = 1 024 runs by default. Prints the counts: runs, collisions by
apf, by the oracle, grazes (decided within 1e-9 m), missed (the oracle finds one apf did not, or an earlier
one) and invented (apf reports one the oracle does not find); exits 1 if any run disagrees.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from collision_oracle import KINDS, generated_runs, judge  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--count", type=int, default=32)
    parser.add_argument("--kinds", default=",".join(KINDS))
    args = parser.parse_args()
    counts: Counter[str] = Counter()
    by_kind: Counter[tuple[str, str]] = Counter()
    clock = time.perf_counter()
    for kind, planner, on, scenario, run in generated_runs(args.seed, args.count, args.kinds.split(",")):
        verdict = judge(scenario, run)
        counts["runs"] += 1
        counts["collisions (apf)"] += verdict.apf_collision
        counts["collisions (oracle)"] += verdict.oracle_collision or (verdict.graze and verdict.apf_collision)
        counts["moving-disc collisions (apf)"] += bool(
            run.collision is not None and "moving_disc" in run.collision.obstacle
        )
        counts["grazes"] += verdict.graze
        counts["missed"] += verdict.missed
        counts["invented"] += verdict.invented
        counts["disagree"] += not verdict.agrees
        by_kind[(kind, "runs")] += 1
        by_kind[(kind, "collisions")] += verdict.apf_collision
        if not verdict.agrees:
            print(
                f"DISAGREE {kind} seed {args.seed} {scenario.name} {planner} filter={'on' if on else 'off'}: "
                f"apf {run.status}, oracle first step {verdict.first_step}, least clearance "
                f"{verdict.least_clearance:.3e}",
                file=sys.stderr,
            )
    for key in (
        "runs",
        "collisions (apf)",
        "collisions (oracle)",
        "moving-disc collisions (apf)",
        "grazes",
        "missed",
        "invented",
        "disagree",
    ):
        print(f"{key:>30} {counts[key]:>6}")
    for kind in args.kinds.split(","):
        print(f"{kind:>30} {by_kind[(kind, 'runs')]:>6} runs, {by_kind[(kind, 'collisions')]} collisions")
    print(f"{'seconds':>30} {time.perf_counter() - clock:>6.0f}", file=sys.stderr)
    return 1 if counts["disagree"] else 0


if __name__ == "__main__":
    sys.exit(main())
