"""Checking a run's metrics against the scenario's `expect` entries (SCENARIO_FORMAT.md, "Expectations")."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from apfcli.scenario import Scenario


@dataclass(frozen=True)
class Failure:
    """One unmet expectation, with what was expected and what was measured."""

    condition: str
    expected: Any
    measured: Any

    def __str__(self) -> str:
        return f"{self.condition}: expected {_describe(self.condition, self.expected)}, measured {self.measured!r}"


def _describe(condition: str, expected: Any) -> str:
    if condition.startswith("max_"):
        return f"<= {expected!r}"
    if condition.startswith("min_"):
        return f">= {expected!r}"
    return repr(expected)


def check_expectations(scenario: Scenario, planner_name: str, metrics: dict[str, Any]) -> list[Failure]:
    """The conditions of `expect.all` and `expect.<planner>` that the run's metrics break."""
    expectation = scenario.expectation_for(planner_name)
    if expectation is None:
        return []
    failures = []
    for condition, expected in expectation.model_dump(exclude_none=True).items():
        if condition in ("reached", "collision_free", "status"):
            measured = metrics[condition]
            ok = measured == expected
        elif condition == "max_time":
            measured = metrics["time"]
            ok = measured <= expected
        elif condition == "max_path_length":
            measured = metrics["path_length"]
            ok = measured <= expected
        elif condition == "max_path_length_ratio":
            measured = metrics["path_length_ratio"]
            ok = measured is not None and measured <= expected
        elif condition == "min_clearance":
            measured = metrics["min_clearance"]
            ok = measured >= expected
        else:  # pragma: no cover - the Expectation model forbids other keys
            raise KeyError(condition)
        if not ok:
            failures.append(Failure(condition, expected, _rounded(measured)))
    return failures


def _rounded(value: Any) -> Any:
    return round(value, 4) if isinstance(value, float) else value
