"""The scenario format (version 1): models, and a loader whose errors name file, line and field.

The format is a contract with users (docs/scenario-format.md): optional fields may be added, none renamed
or dropped. Loading has three stages, and every problem found is reported in one pass:

1. ``yaml_reader``: YAML is composed with PyYAML's safe composer and turned into plain data that keeps the
   line and column of every value; only plain-data tags, no duplicate keys, recursive anchors or alias bombs.
2. ``models``: the data is validated by pydantic models (``extra="forbid"``, strict types).
3. ``checks``: semantic rules that need geometry (simple polygons, start and targets clear and inside,
   waypoint times), the work a scenario implies (``limits``), planner names and their parameter models.

``overrides`` applies ``--set`` before validation; ``schema`` generates the JSON Schema. Problems from every
stage are reported as ``file:line:col: field.path: message``.
"""

from apfcli.scenario.checks import validate_data
from apfcli.scenario.errors import Problem, ScenarioError, format_path
from apfcli.scenario.loader import load_scenario, scenario_from_dict
from apfcli.scenario.models import (
    FORMAT_VERSIONS,
    NAME_PATTERN,
    NULLABLE_SECTIONS,
    Circle,
    Expectation,
    MovingDisc,
    Noise,
    Obstacle,
    PlannerSpec,
    Point,
    Polygon,
    Rectangle,
    Robot,
    Scenario,
    Sim,
    Target,
    Workspace,
)
from apfcli.scenario.overrides import apply_overrides, parse_override_path
from apfcli.scenario.schema import json_schema
from apfcli.scenario.yaml_reader import LocatedData, read_yaml

__all__ = [
    "FORMAT_VERSIONS",
    "NAME_PATTERN",
    "NULLABLE_SECTIONS",
    "Circle",
    "Expectation",
    "LocatedData",
    "MovingDisc",
    "Noise",
    "Obstacle",
    "PlannerSpec",
    "Point",
    "Polygon",
    "Problem",
    "Rectangle",
    "Robot",
    "Scenario",
    "ScenarioError",
    "Sim",
    "Target",
    "Workspace",
    "apply_overrides",
    "format_path",
    "json_schema",
    "load_scenario",
    "parse_override_path",
    "read_yaml",
    "scenario_from_dict",
    "validate_data",
]
