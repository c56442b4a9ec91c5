"""Loading a scenario: read the located YAML, apply --set overrides, validate structure and semantics."""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from apfcli.scenario.checks import validate_data
from apfcli.scenario.models import Scenario
from apfcli.scenario.overrides import apply_overrides
from apfcli.scenario.yaml_reader import LocatedData, read_yaml


def load_scenario(
    path: str | Path, overrides: Iterable[str] = (), planner: str | None = None, text: str | None = None
) -> Scenario:
    """Load and validate a scenario file.

    ``overrides`` are ``path=value`` strings (``--set``), applied before validation so that they are
    checked like the file. ``planner`` replaces the file's planner (keeping its parameters only when the
    file configures that same planner, or lists it under `compare` with parameters).
    """
    located = read_yaml(path, text)
    if planner is not None:
        _select_planner(located.data, planner)
    apply_overrides(located, overrides)
    return validate_data(located)


def scenario_from_dict(data: Mapping[str, Any], source: str = "<data>") -> Scenario:
    """Validate a scenario given as plain data (as workers receive it)."""
    # A deep copy: validation normalizes some values in place (`vortex: false` -> 'off').
    located = LocatedData(copy.deepcopy(dict(data)), source, {}, {}, {})
    return validate_data(located)


def _select_planner(data: dict[str, Any], name: str) -> None:
    current = data.get("planner")
    current_name = current.get("name") if isinstance(current, dict) else current
    if current_name == name:
        return
    params: Any = {}
    for entry in data.get("compare") or ():  # an unlabelled entry is the planner itself, not a variant
        if isinstance(entry, dict) and entry.get("name") == name and not entry.get("label"):
            params = entry.get("params", {})
            break
    data["planner"] = {"name": name, "params": params}
