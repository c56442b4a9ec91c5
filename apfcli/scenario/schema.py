"""The JSON Schema of the scenario format, generated from the models (``apf schema``)."""

from __future__ import annotations

from typing import Any

from apfcli.scenario.models import NULLABLE_SECTIONS, PlannerSpec, Scenario


def json_schema() -> dict[str, Any]:
    """The JSON Schema of the format, in the Draft-07 subset that editors' YAML language servers read.

    Besides the pydantic-generated schema: `$defs` become `definitions`, targets and planner entries accept
    their short forms, and `planner.params` is described per planner (name -> its own parameter model).
    """
    from apfcli.planners import load_planner_class, planner_names

    schema = Scenario.model_json_schema(ref_template="#/definitions/{model}")
    definitions = schema.pop("$defs", {})
    point = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
    properties = schema["properties"]
    properties["targets"]["items"] = {"anyOf": [point, {"$ref": "#/definitions/Target"}]}

    label_schema = {
        "type": "string",
        "pattern": "^(?!.*\\.\\.)[A-Za-z0-9._-]+$",
        "description": PlannerSpec.model_fields["label"].description,
    }
    planner_variants = []
    for name in planner_names():
        params_schema = load_planner_class(name).Params.model_json_schema(
            ref_template="#/definitions/{model}"
        )
        definitions.update(params_schema.pop("$defs", {}))
        params_schema["title"] = f"{name} parameters"
        planner_variants.append(
            {
                "type": "object",
                "properties": {"name": {"const": name}, "params": params_schema, "label": label_schema},
                "required": ["name"],
                "additionalProperties": False,
            }
        )
    names_schema = {"type": "string", "enum": planner_names()}
    entry = {"anyOf": [names_schema, *planner_variants]}
    properties["planner"] = {"description": properties["planner"].get("description", ""), **entry}
    properties["compare"] = {
        "description": properties["compare"].get("description", ""),
        "type": "array",
        "items": entry,
    }
    definitions.pop("PlannerSpec", None)
    for key in NULLABLE_SECTIONS:
        section = properties[key]
        description = section.pop("description", None)
        properties[key] = {
            "anyOf": [section, {"type": "null"}],
            **({"description": description} if description else {}),
        }
    schema = {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "$id": "https://apf.invalid/scenario.schema.json",
        **schema,
        "definitions": definitions,
    }
    return _drop_keys(schema, {"discriminator"})


def _drop_keys(value: Any, keys: set[str]) -> Any:
    """Remove keywords outside Draft-07 (pydantic's OpenAPI `discriminator`)."""
    if isinstance(value, dict):
        return {k: _drop_keys(v, keys) for k, v in value.items() if k not in keys}
    if isinstance(value, list):
        return [_drop_keys(v, keys) for v in value]
    return value
