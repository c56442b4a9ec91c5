"""The simulator's entry points (:mod:`apfcli.engine.simulator`), under the import path of apf 0.1."""

from apfcli.engine.geometry import wrap_angle
from apfcli.engine.kinematics import apply_limits
from apfcli.engine.recorders import Collision, Outcomes, Run
from apfcli.engine.simulator import PlannerFailure, make_planner, simulate, simulate_many

__all__ = [
    "Collision",
    "Outcomes",
    "PlannerFailure",
    "Run",
    "apply_limits",
    "make_planner",
    "simulate",
    "simulate_many",
    "wrap_angle",
]
