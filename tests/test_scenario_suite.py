"""Every bundled scenario loads, and every planner its expectations name meets them."""

from __future__ import annotations

from pathlib import Path

import pytest

from apfcli.expectations import check_expectations
from apfcli.metrics import compute_metrics
from apfcli.planners import load_planner_class
from apfcli.scenario import load_scenario
from apfcli.sim import simulate
from apfcli.straighten import straighten_run, straightening_metrics

ROOT = Path(__file__).resolve().parent.parent
SCENARIO_FILES = sorted(ROOT.glob("scenarios/**/*.yaml")) + [ROOT / "apfcli" / "data" / "showcase.yaml"]


def cases() -> list[tuple[Path, str]]:
    out = []
    for path in SCENARIO_FILES:
        scenario = load_scenario(path)
        planners = {scenario.planner_spec.name} | {key for key in scenario.expect if key != "all"}
        out.extend((path, name) for name in sorted(planners))
    return out


@pytest.mark.parametrize(("path", "planner"), cases(), ids=lambda v: v.stem if isinstance(v, Path) else v)
def test_bundled_scenario_meets_its_expectations(path: Path, planner: str) -> None:
    scenario = load_scenario(path)
    spec = scenario.spec_named(planner)  # a planner name, or the label of a compare entry
    run = simulate(scenario, spec)
    metrics = compute_metrics(run)
    if load_planner_class(spec.name).straighten_by_default:  # as apf run and compare do
        metrics.update(straightening_metrics(straighten_run(run), metrics["path_length"]))
    failures = check_expectations(scenario, spec.name, metrics, spec.label)
    assert not failures, [str(f) for f in failures]
    # Whatever is expected, a collision is never acceptable in a bundled scenario.
    assert run.status != "collision", run.collision
