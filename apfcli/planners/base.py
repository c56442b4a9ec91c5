"""What every planner is: a parameter model, a vectorized velocity field, and a per-step command.

A planner never moves the robot (the simulator does, within the robot's limits), never reads YAML (it gets
a validated Scenario and its own validated Params) and never draws (plots call ``field``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

if TYPE_CHECKING:  # pragma: no cover
    from apfcli.scenario import Scenario
    from apfcli.world import World

# Modes in which a planner has left plain attraction to get out of a trap; `escapes` counts entries.
ESCAPE_MODES = frozenset({"vortex", "follow_wall", "boot_point"})


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


class PlannerParams(BaseModel):
    """Parameters every planner shares; each planner's own Params extends this."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    safety_margin: float = Field(
        0.1,
        ge=0,
        description="Planning inflation beyond the robot radius (m): the planner keeps the robot centre "
        "this much further from obstacles than contact (ALGORITHMS.md 6.1).",
    )


@dataclass(frozen=True)
class Observation:
    """What a planner may know at one instant: the robot's state and the present state of moving discs."""

    t: float
    position: np.ndarray  # (2,)
    velocity: np.ndarray  # (2,)
    heading: float  # rad
    target_index: int
    target: np.ndarray  # (2,) active target
    moving_positions: np.ndarray  # (M, 2) now, never the future
    moving_velocities: np.ndarray  # (M, 2)


@dataclass(frozen=True)
class Command:
    """A desired velocity (m/s, world frame) and the name of what the planner is doing."""

    velocity: np.ndarray
    mode: str = "attract"
    readings: np.ndarray | None = None  # range-sensor readings, recorded when a planner uses sensors


class Planner(ABC):
    """Base class of planners (the Planner protocol of DESIGN.md with shared helpers)."""

    name: ClassVar[str]
    summary: ClassVar[str]
    Params: ClassVar[type[PlannerParams]] = PlannerParams
    escape_modes: ClassVar[frozenset[str]] = ESCAPE_MODES
    # Column names for Command.readings in trajectory.csv, or () when the planner uses no sensors.
    reading_names: tuple[str, ...] = ()
    # Whether `apf run` straightens this planner's path unless told otherwise (boot-point, as in its paper).
    straighten_by_default: ClassVar[bool] = False

    def __init__(self, world: World, scenario: Scenario, params: PlannerParams):
        self.world = world
        self.scenario = scenario
        self.params = params
        self.inflation = scenario.robot.radius + params.safety_margin
        self.targets = np.array([t.position for t in scenario.targets], dtype=float)
        self.max_speed = scenario.robot.max_speed

    @classmethod
    def from_spec(cls, world: World, scenario: Scenario, params: dict | None = None) -> Planner:
        return cls(world, scenario, cls.Params.model_validate(params or {}))

    @classmethod
    def scenario_problems(cls, scenario: Scenario, params: PlannerParams) -> list[tuple[tuple, str]]:
        """Problems of ``params`` that only the scenario reveals (e.g. an obstacle index that does not
        exist), as (path under ``params``, message); the loader reports them located, exit 2."""
        return []

    @abstractmethod
    def field(self, points: np.ndarray, t: float, target_index: int = 0) -> np.ndarray:
        """The planner's velocity field (N, 2) at many points at once, for target ``target_index``."""

    @abstractmethod
    def command(self, obs: Observation) -> Command:
        """The desired velocity for one robot at one instant; stateful behaviour lives here."""
