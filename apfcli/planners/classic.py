"""`classic`: Khatib's artificial potential field (docs/algorithms.md §1), the baseline that gets stuck.

    U_a = ½ k ||X − X_a||²                          F_a = −k (X − X_a)
    U_i = ½ η (1/ρ_i − 1/ρ_0)²  for ρ_i ≤ ρ_0       F_i = η (1/ρ_i − 1/ρ_0) (1/ρ_i²) ∇ρ_i

ρ_i is the clearance to obstacle i inflated by the robot radius plus the safety margin (§6.1); the four
walls and the moving discs (at their present positions) are obstacles like any other. The total force is
used as the desired velocity (gradient flow), which the simulator saturates at the robot's maximum speed: far
from everything the robot drives at full speed, it slows into the goal, and at a local minimum of U it comes
to rest, which the simulator reports as `stuck`.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from apfcli.planners.base import (
    BatchCommand,
    BatchObservation,
    BatchPlanner,
    Command,
    Observation,
    Planner,
    PlannerParams,
)
from apfcli.scenario.limits import MAX_COORDINATE, MAX_GAIN

# Below this clearance (m) the repulsion is evaluated as if at this clearance, to keep it finite.
_RHO_FLOOR = 1e-3


class ClassicParams(PlannerParams):
    k: float = Field(
        1.0,
        gt=0,
        le=MAX_GAIN,
        description="Attractive gain k (1/s): F_a = -k (X - X_goal). At most 1e6 /s: a metre from the goal "
        "that already asks for 1e6 m/s, a hundred times the speed limit.",
    )
    eta: float = Field(
        1.0,
        gt=0,
        le=MAX_GAIN,
        description="Repulsive gain η (m³/s): scales F_rep = η(1/ρ - 1/ρ0)/ρ² ∇ρ. At most 1e6 m³/s (as k).",
    )
    rho0: float = Field(
        2.0,
        gt=0,
        le=MAX_COORDINATE,
        description="Influence distance ρ0 (m): obstacles further away do not repel. At most 1e6 m, the "
        "coordinate limit.",
    )


class ClassicPlanner(Planner, BatchPlanner):
    """Stateless, so one instance commands a whole batch (:meth:`command_many`)."""

    name = "classic"
    summary = "Khatib's attractive/repulsive potential field: the baseline that gets stuck in local minima."
    Params = ClassicParams
    params: ClassicParams

    def repulsion(self, points: np.ndarray, t: float) -> np.ndarray:
        """Sum of Khatib's repulsive forces (N, 2) of every obstacle and wall."""
        return self._repulsion(*self.world.distances(points, t))

    def _repulsion(self, distance: np.ndarray, gradient: np.ndarray) -> np.ndarray:
        """Khatib's repulsion (N, 2) from signed distances (N, K) and unit gradients (N, K, 2); obstacles
        beyond ``sensing_range`` do not repel (:meth:`~apfcli.planners.base.Planner.unseen_as_far`)."""
        rho = np.maximum(self.unseen_as_far(distance) - self.inflation, _RHO_FLOOR)
        rho0, eta = self.params.rho0, self.params.eta
        closeness = 1.0 / rho - 1.0 / rho0
        if eta != 1.0:  # (the default gain: eta * x is x to the bit, one numpy call less)
            closeness = eta * closeness
        # Zero beyond rho0: there 1/rho <= 1/rho0 (division rounds monotonically), so closeness <= 0, and
        # max(closeness, 0) / rho² is +0.0, as is the textbook where(rho <= rho0, closeness / rho², 0);
        # within rho0 the two are the same division (rho**2 is rho * rho to the bit). One call fewer.
        magnitude = np.maximum(closeness, 0.0) / (rho * rho)
        return np.einsum("nk,nkj->nj", magnitude, gradient)

    def field(self, points: np.ndarray, t: float, target_index: int = 0) -> np.ndarray:
        points = np.atleast_2d(np.asarray(points, dtype=float))
        attraction = -self.params.k * (points - self.targets[target_index])
        return attraction + self.repulsion(points, t)

    def command(self, obs: Observation) -> Command:
        force = self.field(obs.position[None], obs.t, obs.target_index)[0]
        return Command(force, "attract")

    @classmethod
    def for_batch(cls, world, scenario, params, starts, headings) -> BatchPlanner:
        # The vectorized path reproduces ClassicPlanner.command; a subclass with its own (stateful) command
        # gets the per-robot adapter.
        if cls.command is not ClassicPlanner.command:
            return super().for_batch(world, scenario, params, starts, headings)
        return cls(world, scenario, params)

    def command_many(self, obs: BatchObservation) -> BatchCommand:
        """Every robot's force at once, from the step's shared static distance table."""
        distance, gradient = obs.static_distances()
        if len(obs.moving_positions):
            distance, gradient = self.world.with_moving(
                obs.positions, distance, gradient, obs.moving_positions
            )
        force = -self.params.k * (obs.positions - obs.targets) + self._repulsion(distance, gradient)
        if self._filtered:  # off by default for classic: the baseline as Khatib wrote it
            force = self.filtered_many(obs, force)
        return BatchCommand(force, ["attract"] * len(obs))

    @property
    def _filtered(self) -> bool:
        """uses_safety_filter, looked up once (the parameters do not change during a run)."""
        filtered = self.__dict__.get("_uses_safety_filter")
        if filtered is None:
            filtered = self._uses_safety_filter = self.uses_safety_filter
        return filtered
