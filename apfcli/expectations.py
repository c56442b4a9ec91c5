"""Checking a run's metrics against the scenario's `expect` entries (docs/scenario-format.md, "Expectations").

Messages speak YAML, the language the conditions are written in: ``reached: expected true, measured
false``. Every condition is checked against a key of metrics.json (docs/metrics.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from apfcli.scenario import Scenario
from apfcli.scenario.errors import yaml_repr

# condition -> the metrics.json key it is checked against
MEASURED_BY = {
    "reached": "reached",
    "collision_free": "collision_free",
    "status": "status",
    "max_time": "time",
    "max_path_length": "path_length",
    "max_path_length_ratio": "path_length_ratio",
    "min_clearance": "min_clearance",
    "min_clearance_static": "min_clearance_static",
    "min_clearance_moving": "min_clearance_moving",
    "min_escapes": "escapes",
    "max_escapes": "escapes",
    "targets_reached": "targets_reached",
    "passes_north_of": "path_max_y",
    "passes_south_of": "path_min_y",
    "passes_east_of": "path_max_x",
    "passes_west_of": "path_min_x",
    "max_straightening_ratio": "straightening_ratio",
}
# The side conditions: the path's extreme point beyond a line (a paper's "goes round on the north side").
_BEYOND = {"passes_north_of": 1, "passes_east_of": 1, "passes_south_of": -1, "passes_west_of": -1}
# The max_* conditions that describe a successful run: a run that did not reach the goal breaks them,
# however short it was (a robot stuck after 5 s is not "fast"). max_escapes counts, it needs no arrival.
_NEED_ARRIVAL = frozenset({"max_time", "max_path_length", "max_path_length_ratio"})


@dataclass(frozen=True)
class Failure:
    """One unmet expectation, with what was expected and what was measured."""

    condition: str
    expected: Any
    measured: Any
    note: str = ""  # e.g. "goal not reached" when a max_* condition fails because the run did not arrive

    def __str__(self) -> str:
        note = f" ({self.note})" if self.note else ""
        return (
            f"{self.condition}: expected {describe_expected(self.condition, self.expected)}, "
            f"measured {yaml_repr(self.measured)}{note}"
        )


def bound_of(condition: str) -> str:
    """How a condition compares (``<= ``, ``>= `` or nothing: equal), as its messages write it."""
    if condition.startswith("max_") or condition in ("passes_south_of", "passes_west_of"):
        return "<= "
    if condition.startswith("min_") or condition in ("passes_north_of", "passes_east_of"):
        return ">= "
    return ""


def describe_expected(condition: str, expected: Any) -> str:
    """What a condition expects, in YAML words with its bound (``<= 70``, ``true``)."""
    return bound_of(condition) + yaml_repr(expected)


def _collided_with(metrics: dict[str, Any]) -> str | None:
    """What the run hit ("obstacles[2] (moving_disc)", "wall xmax"), "" when unknown, None without collision."""
    if metrics.get("status") != "collision" and metrics.get("collision_free", True):
        return None
    collision = metrics.get("collision")
    return str(collision.get("obstacle", "")) if isinstance(collision, dict) else ""


def _clearance_met(condition: str, expected: float, measured: float | None, hit: str | None) -> bool:
    """A clearance condition; a collision breaks it whatever the recorded clearance rounds to (the swept
    minimum of a collision can come out at +1e-15), when the collision is of the kind the condition covers."""
    moving_hit = hit is not None and "moving_disc" in hit
    if condition == "min_clearance" and hit is not None:
        return False
    if condition == "min_clearance_moving" and moving_hit:
        return False
    if condition == "min_clearance_static" and hit is not None and not moving_hit:
        return False
    if measured is None:  # min_clearance_moving without moving discs: nothing came close
        return True
    return measured >= expected


def check_expectations(
    scenario: Scenario, planner_name: str, metrics: dict[str, Any], label: str | None = None
) -> list[Failure]:
    """The conditions of `expect.all`, `expect.<planner>` and `expect.<label>` that the run's metrics break."""
    expectation = scenario.expectation_for(planner_name, label)
    if expectation is None:
        return []
    hit = _collided_with(metrics)
    failures = []
    for condition, expected in expectation.model_dump(exclude_none=True).items():
        measured = metrics.get(MEASURED_BY[condition])  # straightening_ratio: only when straightened
        note = ""
        if condition in ("reached", "collision_free", "status", "targets_reached"):
            ok = measured == expected
        elif condition in _NEED_ARRIVAL:
            ok = bool(metrics["reached"]) and measured is not None and measured <= expected
            note = "" if metrics["reached"] else "goal not reached"
        elif condition == "max_escapes":
            ok = measured <= expected
        elif condition == "min_escapes":
            ok = measured >= expected
        elif condition in _BEYOND:
            ok = measured is not None and _BEYOND[condition] * (measured - expected) >= 0
        elif condition == "max_straightening_ratio":
            ok = measured is not None and measured <= expected
            note = "" if measured is not None else "the path was not straightened"
        elif condition.startswith("min_clearance"):
            ok = _clearance_met(condition, expected, measured, hit)
            if not ok and hit is not None:
                note = f"collision with {hit}" if hit else "collision"
        else:  # pragma: no cover - the Expectation model forbids other keys
            raise KeyError(condition)
        if not ok:
            failures.append(Failure(condition, expected, _rounded(measured), note))
    return failures


def _rounded(value: Any) -> Any:
    return round(value, 4) if isinstance(value, float) else value
