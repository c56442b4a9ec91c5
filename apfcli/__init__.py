"""apf: a scenario runner for 2-D mobile-robot path planning with artificial potential fields.

The command-line tool is a thin shell over this library::

    from apfcli import load_scenario, simulate, compute_metrics

    scenario = load_scenario("scenarios/single-cylinder.yaml")
    run = simulate(scenario)
    print(compute_metrics(run)["status"])

Names are imported lazily so that ``apf --help`` stays fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_LAZY = {
    "load_scenario": "apfcli.scenario",
    "Scenario": "apfcli.scenario",
    "ScenarioError": "apfcli.scenario",
    "World": "apfcli.world",
    "simulate": "apfcli.sim",
    "Run": "apfcli.sim",
    "compute_metrics": "apfcli.metrics",
}

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.metrics import compute_metrics
    from apfcli.scenario import Scenario, ScenarioError, load_scenario
    from apfcli.sim import Run, simulate
    from apfcli.world import World

__all__ = ["Run", "Scenario", "ScenarioError", "World", "compute_metrics", "load_scenario", "simulate"]


def __getattr__(name: str) -> Any:
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'apfcli' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module_name), name)
