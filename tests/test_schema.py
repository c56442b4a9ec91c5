"""The committed JSON Schema is the generated one, is Draft-07, and accepts every bundled scenario."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest
import yaml

from apfcli.scenario import json_schema

ROOT = Path(__file__).resolve().parent.parent
SCHEMA_FILE = ROOT / "scenarios" / "scenario.schema.json"
SCENARIO_FILES = sorted(ROOT.glob("scenarios/**/*.yaml")) + [ROOT / "apfcli" / "data" / "showcase.yaml"]


def test_committed_schema_equals_the_generated_one() -> None:
    committed = json.loads(SCHEMA_FILE.read_text())
    assert committed == json_schema(), "regenerate with: apf schema > scenarios/scenario.schema.json"


def test_schema_is_draft_07() -> None:
    schema = json_schema()
    assert schema["$schema"] == "http://json-schema.org/draft-07/schema#"
    jsonschema.Draft7Validator.check_schema(schema)
    assert "$defs" not in json.dumps(schema)


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.name)
def test_every_bundled_scenario_satisfies_the_schema(path: Path) -> None:
    jsonschema.Draft7Validator(json_schema()).validate(yaml.safe_load(path.read_text()))


def test_schema_rejects_a_misspelt_field_and_an_unknown_planner_parameter() -> None:
    data = yaml.safe_load((ROOT / "scenarios" / "u-cup.yaml").read_text())
    data["robot"]["radiu"] = 1.0
    data["planner"] = {"name": "classic", "params": {"kk": 1}}
    errors = list(jsonschema.Draft7Validator(json_schema()).iter_errors(data))
    assert len(errors) == 2


def test_schema_knows_the_limits_and_the_added_expectation_conditions() -> None:
    validator = jsonschema.Draft7Validator(json_schema())
    data = yaml.safe_load((ROOT / "scenarios" / "u-cup.yaml").read_text())
    data["expect"]["all"] = {
        "min_escapes": 1,
        "max_escapes": 3,
        "targets_reached": 1,
        "min_clearance_moving": 0.2,
    }
    assert list(validator.iter_errors(data)) == []
    data["robot"]["start"] = [3, 1.0e7]  # beyond the coordinate limit of 1e6 m
    data["name"] = "n" * 101  # beyond the name limit
    paths = sorted(tuple(str(part) for part in error.path) for error in validator.iter_errors(data))
    assert paths == [("name",), ("robot", "start", "1")]


def test_schema_descriptions_cite_the_shipped_docs() -> None:
    text = json.dumps(json_schema())
    assert "docs/algorithms.md" in text
    assert "ALGORITHMS" not in text and "seed 00" not in text
