"""apf: a scenario runner for 2-D mobile-robot path planning with artificial potential fields.

The command-line tool is a thin shell over this library::

    from apfcli import load_scenario, simulate, compute_metrics

    scenario = load_scenario("scenarios/single-cylinder.yaml")
    run = simulate(scenario)
    print(compute_metrics(run)["status"])

and the commands' workflows are functions with typed results (files written as the commands write them)::

    from apfcli import batch, compare, run_scenario

    result = batch(["scenarios/benchmark"], "results")
    frame = result.to_dataframe()  # needs pandas

Names are imported lazily so that ``apf --help`` stays fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

# 0.2.0: the lockstep engine computes the same runs in a different order of floating-point operations, so
# results can differ from 0.1's in the last bits; `apf batch --resume` never mixes the two.
# 0.3.0: trajectory.csv gains the commanded and applied velocities, run folders discs.csv and the time
# series, and potential-flow models a scene too large for max_panels near the robot instead of coarsening
# its panels without bound; a resumed batch reruns what 0.2 wrote.
# 0.4.0: potential-flow's `panels` field sums far panels by multipole expansion (to 1e-12 of the far field,
# docs/algorithms.md §6.10), which changes its results in the last digits, and a leg without a shot departs
# along the field's regular part instead of sitting on its source; a resumed batch reruns what 0.3 wrote.
__version__ = "0.4.0"

_LAZY = {
    "load_scenario": "apfcli.scenario",
    "Scenario": "apfcli.scenario",
    "ScenarioError": "apfcli.scenario",
    "World": "apfcli.world",
    "simulate": "apfcli.sim",
    "Run": "apfcli.sim",
    "compute_metrics": "apfcli.metrics",
    "run_scenario": "apfcli.app.run",
    "compare": "apfcli.app.comparison",
    "batch": "apfcli.app.batch_run",
    "RunOptions": "apfcli.app.common",
    "ExecutionOptions": "apfcli.app.common",
    "simulate_many": "apfcli.sim",
    "Outcomes": "apfcli.sim",
    "basin": "apfcli.app.basin",
    "repeat": "apfcli.app.repetitions",
    "Noise": "apfcli.scenario",
}

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.app.basin import basin
    from apfcli.app.batch_run import batch
    from apfcli.app.common import ExecutionOptions, RunOptions
    from apfcli.app.comparison import compare
    from apfcli.app.repetitions import repeat
    from apfcli.app.run import run_scenario
    from apfcli.metrics import compute_metrics
    from apfcli.scenario import Noise, Scenario, ScenarioError, load_scenario
    from apfcli.sim import Outcomes, Run, simulate, simulate_many
    from apfcli.world import World

__all__ = [
    "ExecutionOptions",
    "Noise",
    "Outcomes",
    "Run",
    "RunOptions",
    "Scenario",
    "ScenarioError",
    "World",
    "basin",
    "batch",
    "compare",
    "compute_metrics",
    "load_scenario",
    "repeat",
    "run_scenario",
    "simulate",
    "simulate_many",
]


def __getattr__(name: str) -> Any:
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'apfcli' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module_name), name)
