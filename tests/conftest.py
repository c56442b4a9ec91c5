"""Shared helpers for the world, simulator and metrics tests: scenarios from dicts, and test planners."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from apfcli.planners.base import Command, Observation, Planner, PlannerParams
from apfcli.scenario import Scenario, scenario_from_dict

# An open 20 x 10 m field; every test overrides what it is about.
BASE_SCENARIO: dict[str, Any] = {
    "version": 1,
    "name": "test",
    "workspace": {"bounds": [0.0, 0.0, 20.0, 10.0]},
    "robot": {"start": [1.0, 5.0], "max_speed": 1.0, "radius": 0.2},
    "targets": [[19.0, 5.0]],
    "obstacles": [],
    "planner": {"name": "classic"},
    "sim": {"dt": 0.05, "max_time": 60.0, "stuck_time": 15.0},
}


def _merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Nested dicts are merged key by key (so ``robot={"radius": 0.5}`` keeps the start); lists replace."""
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def make_scenario(**overrides: Any) -> Scenario:
    """A validated Scenario: BASE_SCENARIO with ``overrides`` merged in (a value of None drops the key)."""
    data = _merge(BASE_SCENARIO, overrides)
    data = {k: v for k, v in data.items() if v is not None}
    return scenario_from_dict(data)


def star_polygon(center: tuple[float, float], radii: list[float], jitter: list[float]) -> list[list[float]]:
    """A star-shaped (usually non-convex) simple polygon: vertex k at angle 2π(k + jitter_k)/n, radius radii[k].

    With jitter in [0, 0.8) the angles strictly increase and consecutive vertices are less than 2·2π/n
    apart, so for n >= 4 every vertex is visible from the centre and the polygon cannot self-intersect.
    """
    n = len(radii)
    cx, cy = center
    points = []
    for k, (radius, shift) in enumerate(zip(radii, jitter, strict=True)):
        angle = 2 * math.pi * (k + shift) / n
        points.append([cx + radius * math.cos(angle), cy + radius * math.sin(angle)])
    return points


# ---------------------------------------------------------------------------------------------------------
# Test planners (registered by name through the `register_planner` fixture)


class WildParams(PlannerParams):
    seed: int = 0
    scale: float = 30.0  # typical desired speed, far above any max_speed the tests use


class WildPlanner(Planner):
    """Asks for wild velocities: huge speeds in random directions, full reversals, dead stops.

    Each wish is held for a random number of steps (1 to 120), so that slow limits (a gentle acceleration)
    are reached too, not only the quick ones.
    """

    name = "wild"
    summary = "test planner: random, far too fast velocities"
    Params = WildParams
    params: WildParams
    last: WildPlanner | None = None  # the most recent instance, so a test can read the commands it gave

    def __init__(self, world, scenario, params):
        super().__init__(world, scenario, params)
        self.rng = np.random.default_rng(params.seed)
        self.commands: list[np.ndarray] = []
        self.wish = np.zeros(2)
        self.hold = 0
        type(self).last = self

    def field(self, points: np.ndarray, t: float, target_index: int = 0) -> np.ndarray:
        return np.zeros_like(np.atleast_2d(points), dtype=float)

    def command(self, obs: Observation) -> Command:
        if self.hold <= 0:
            kind = self.rng.integers(0, 5)
            self.hold = int(self.rng.integers(1, 121))
            if kind == 0:
                self.wish = np.zeros(2)  # stop dead
            elif kind == 1 and np.linalg.norm(obs.velocity) > 0:
                self.wish = -obs.velocity * self.params.scale  # full reversal
            else:
                angle = self.rng.uniform(-math.pi, math.pi)
                speed = self.params.scale * self.rng.uniform(0.01, 2.0)
                self.wish = speed * np.array([math.cos(angle), math.sin(angle)])
        self.hold -= 1
        velocity = self.wish.copy()
        self.commands.append(velocity)
        return Command(velocity, "attract")


class ConstantParams(PlannerParams):
    velocity: tuple[float, float] = (1.0, 0.0)


class ConstantVelocityPlanner(Planner):
    """Drives with one constant desired velocity whatever is in the way (to hit things on purpose)."""

    name = "constant"
    summary = "test planner: one constant velocity"
    Params = ConstantParams
    params: ConstantParams

    def field(self, points: np.ndarray, t: float, target_index: int = 0) -> np.ndarray:
        points = np.atleast_2d(points)
        return np.broadcast_to(np.array(self.params.velocity, dtype=float), points.shape).copy()

    def command(self, obs: Observation) -> Command:
        return Command(np.array(self.params.velocity, dtype=float), "attract")


@pytest.fixture
def register_planner(monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[str, type[Planner]], None]]:
    """Register a planner class under a name for the duration of one test.

    The registry maps names to "module:Class" strings that are imported on use; this module is importable
    under its own ``__module__`` name, so the string resolves to the very class given.
    """
    from apfcli import planners

    def register(name: str, planner_class: type[Planner]) -> None:
        monkeypatch.setitem(
            planners.BUILTIN_PLANNERS, name, f"{planner_class.__module__}:{planner_class.__qualname__}"
        )
        planners.planner_specs.cache_clear()

    yield register
    monkeypatch.undo()
    planners.planner_specs.cache_clear()
