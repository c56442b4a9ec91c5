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
    note: str = ""  # e.g. "goal not reached" when a max_* condition fails because the run did not arrive

    def __str__(self) -> str:
        note = f" ({self.note})" if self.note else ""
        return f"{self.condition}: expected {_describe(self.condition, self.expected)}, measured {self.measured!r}{note}"


def _describe(condition: str, expected: Any) -> str:
    if condition.startswith("max_"):
        return f"<= {expected!r}"
    if condition.startswith("min_"):
        return f">= {expected!r}"
    return repr(expected)


def check_expectations(
    scenario: Scenario, planner_name: str, metrics: dict[str, Any], label: str | None = None
) -> list[Failure]:
    """The conditions of `expect.all`, `expect.<planner>` and `expect.<label>` that the run's metrics break."""
    expectation = scenario.expectation_for(planner_name, label)
    if expectation is None:
        return []
    failures = []
    for condition, expected in expectation.model_dump(exclude_none=True).items():
        if condition in ("reached", "collision_free", "status"):
            measured = metrics[condition]
            ok = measured == expected
        # The max_* conditions describe a successful run: a run that did not reach the goal breaks them,
        # however short it was (a robot stuck after 5 s is not "fast").
        elif condition == "max_time":
            measured = metrics["time"]
            ok = metrics["reached"] and measured <= expected
        elif condition == "max_path_length":
            measured = metrics["path_length"]
            ok = metrics["reached"] and measured <= expected
        elif condition == "max_path_length_ratio":
            measured = metrics["path_length_ratio"]
            ok = metrics["reached"] and measured is not None and measured <= expected
        elif condition == "min_clearance":
            measured = metrics["min_clearance"]
            ok = measured >= expected
        else:  # pragma: no cover - the Expectation model forbids other keys
            raise KeyError(condition)
        if not ok:
            note = "goal not reached" if condition.startswith("max_") and not metrics["reached"] else ""
            failures.append(Failure(condition, expected, _rounded(measured), note))
    return failures


def _rounded(value: Any) -> Any:
    return round(value, 4) if isinstance(value, float) else value
