"""The field tables of docs/scenario-format.md, generated from the models so that the reference cannot
drift from the code (tests/test_docs.py checks the committed tables).

``python -m apfcli.scenario.reference docs/scenario-format.md`` rewrites the generated block of that file;
without an argument the tables are printed.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from apfcli.scenario.errors import yaml_repr
from apfcli.scenario.models import (
    Circle,
    Expectation,
    MovingDisc,
    Noise,
    PlannerSpec,
    Polygon,
    Rectangle,
    Robot,
    Scenario,
    Sim,
    Target,
    Workspace,
)

BEGIN = "<!-- BEGIN GENERATED FIELD TABLES (python -m apfcli.scenario.reference docs/scenario-format.md) -->"
END = "<!-- END GENERATED FIELD TABLES -->"

# (heading, model, how the section is written in a file)
SECTIONS: list[tuple[str, type[BaseModel], str]] = [
    ("Top level", Scenario, "the file itself"),
    ("`workspace`", Workspace, "`workspace:`"),
    ("`robot`", Robot, "`robot:`"),
    ("A target", Target, "an item of `targets:`; `[x, y]` is short for `{position: [x, y]}`"),
    ("`circle`", Circle, "an item of `obstacles:`"),
    ("`polygon`", Polygon, "an item of `obstacles:`"),
    ("`rectangle`", Rectangle, "an item of `obstacles:`"),
    ("`moving_disc`", MovingDisc, "an item of `obstacles:`"),
    (
        "A planner entry",
        PlannerSpec,
        "`planner:` or an item of `compare:`; a bare name is short for `{name: NAME}`",
    ),
    ("`sim`", Sim, "`sim:`"),
    ("`noise`", Noise, "`noise:`"),
    ("An expectation", Expectation, "`expect.all:`, `expect.PLANNER:` or `expect.LABEL:`"),
]

# Fields whose accepted short forms the generated schema does not show.
_TYPE_OVERRIDES = {
    (Scenario, "targets"): "list of `[x, y]` or target, at least 1",
    (Scenario, "obstacles"): "list of `circle`, `polygon`, `rectangle`, `moving_disc`",
    (Scenario, "planner"): "planner name or planner entry, or null",
    (Scenario, "compare"): "list of planner names or planner entries, or null",
    (Scenario, "expect"): "map of `all`, a planner name or a label to an expectation",
    (Scenario, "workspace"): "`workspace`",
    (Scenario, "robot"): "`robot`",
    (Scenario, "sim"): "`sim`",
    (Scenario, "noise"): "`noise`, or null",
    (Scenario, "repeat"): "integer >= 1, or null",
}


def _number(value: float) -> str:
    return f"{value:g}"


def render_type(schema: dict[str, Any]) -> str:
    """A JSON Schema fragment as a short type description: ``number > 0, <= 1e+06``."""
    if "anyOf" in schema:
        return " or ".join(render_type(option) for option in schema["anyOf"])
    if "const" in schema:
        return f"`{schema['const']}`"
    if "enum" in schema:
        return "one of " + ", ".join(f"`{value}`" for value in schema["enum"])
    if "$ref" in schema:
        return f"`{schema['$ref'].rsplit('/', 1)[-1]}`"
    kind = schema.get("type")
    if kind in ("number", "integer"):
        bounds = []
        if "exclusiveMinimum" in schema:
            bounds.append(f"> {_number(schema['exclusiveMinimum'])}")
        if "minimum" in schema and "maximum" in schema and schema["minimum"] == -schema["maximum"]:
            bounds.append(f"within ±{_number(schema['maximum'])}")
        else:
            if "minimum" in schema:
                bounds.append(f">= {_number(schema['minimum'])}")
            if "maximum" in schema:
                bounds.append(f"<= {_number(schema['maximum'])}")
        word = "number" if kind == "number" else "integer"
        return word + (" " + ", ".join(bounds) if bounds else "")
    if kind == "array":
        items = render_type(schema.get("items", {}))
        low, high = schema.get("minItems"), schema.get("maxItems")
        if low is not None and low == high:
            return f"{low} × ({items})"
        return f"list of ({items})" + (f", at least {low}" if low else "")
    if kind == "string":
        extra = []
        if "maxLength" in schema:
            extra.append(f"at most {schema['maxLength']} characters")
        return "text" + (", " + ", ".join(extra) if extra else "")
    if kind == "boolean":
        return "boolean"
    if kind == "object":
        return "map"
    if kind == "null":
        return "null"
    return "any"


def _default(model: type[BaseModel], name: str) -> str:
    field = model.model_fields[name]
    if field.is_required():
        return "required"
    value = field.get_default(call_default_factory=True)
    if isinstance(value, BaseModel):
        return "the section's defaults"
    return f"`{yaml_repr(value)}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def model_table(model: type[BaseModel]) -> str:
    properties = model.model_json_schema(ref_template="#/definitions/{model}")["properties"]
    rows = ["| field | type | default | meaning |", "|---|---|---|---|"]
    for name, field in model.model_fields.items():
        kind = _TYPE_OVERRIDES.get((model, name)) or render_type(properties[name])
        meaning = field.description or ""
        rows.append(f"| `{name}` | {_cell(kind)} | {_cell(_default(model, name))} | {_cell(meaning)} |")
    return "\n".join(rows)


def field_tables() -> str:
    """Every section of the format as a markdown table: field, type, default, meaning."""
    parts = []
    for heading, model, where in SECTIONS:
        parts.append(f"### {heading}\n\n{where[0].upper() + where[1:]}.\n\n{model_table(model)}\n")
    return "\n".join(parts)


def generated_block(text: str) -> str:
    """The generated part of a document (between the markers), or '' when it has none."""
    if BEGIN not in text or END not in text:
        return ""
    return text[text.index(BEGIN) + len(BEGIN) : text.index(END)].strip("\n")


def rewrite(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{path}: no generated block ({BEGIN} ... {END})")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    path.write_text(f"{head}{BEGIN}\n\n{field_tables()}\n{END}{tail}", encoding="utf-8")


if __name__ == "__main__":  # pragma: no cover - a maintenance command
    if len(sys.argv) > 1:
        rewrite(Path(sys.argv[1]))
    else:
        sys.stdout.write(field_tables())
