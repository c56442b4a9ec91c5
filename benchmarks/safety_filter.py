"""Static collisions of fast robots that cannot stop in time, with and without the safety filter.

    python benchmarks/safety_filter.py [--count 10] [--kinds forest,maze,polygons] [--planners classic,follow-wall,boot-point]
                                       [--moving-count 0]

Scenes from `apf generate` (seed 0), driven by a robot that cannot stop or turn at once: max_speed 3 m/s,
max_accel 1.5 m/s², max_turn_rate 90 °/s, safety_margin 0. Each planner runs with ``safety_filter``
off and on; the table counts runs that end in a collision with static geometry (and, for traffic scenes,
with moving discs), and how many reach the goal. Figures are for reading, not for tests.
"""

from __future__ import annotations

import argparse
import copy

from apfcli.generate import generate
from apfcli.scenario import PlannerSpec, scenario_from_dict
from apfcli.sim import simulate

FAST = {"max_speed": 3.0, "max_accel": 1.5, "max_turn_rate": 90.0}


def fast(data: dict) -> dict:
    data = copy.deepcopy(data)
    data["robot"].update(FAST)
    data.pop("expect", None)
    return data


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--kinds", default="forest,maze,polygons")
    parser.add_argument("--planners", default="classic,follow-wall,boot-point")
    args = parser.parse_args()
    print(
        f"{'kind':>9} {'planner':>12} {'filter':>6} {'runs':>5} {'static coll.':>12} {'moving coll.':>12} {'reached':>8}"
    )
    for kind in args.kinds.split(","):
        scenes = [scenario_from_dict(fast(d)) for d in generate(kind, 0, args.count)]
        for planner in args.planners.split(","):
            for on in (False, True):
                spec = PlannerSpec(name=planner, params={"safety_margin": 0.0, "safety_filter": on})
                static = moving = reached = 0
                for scenario in scenes:
                    run = simulate(scenario, spec)
                    if run.collision is not None:
                        if "moving_disc" in run.collision.obstacle:
                            moving += 1
                        else:
                            static += 1
                    reached += run.reached
                print(
                    f"{kind:>9} {planner:>12} {'on' if on else 'off':>6} {len(scenes):>5} {static:>12} {moving:>12} {reached:>8}"
                )


if __name__ == "__main__":
    main()
