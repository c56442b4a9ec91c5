"""The project documents itself: docs/ exists, says what the code does, and the code cites it.

Meta-tests: no module cites the design documents that users do not have (a shrinking allow-list of files
still to be rewritten), every docs/ link of the README exists, the format reference's field tables are the
models', every metric and expectation condition is documented, every command has a section.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from apfcli.scenario import reference

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
DESIGN_CITATION = re.compile(r"ALGORITHMS(\.md)?\b|DESIGN\.md|SCENARIO_FORMAT(\.md)?")

# Files that still cite the design documents, to be rewritten to docs/ citations by their owners; remove a
# file from this list when it is fixed (the test below fails while a listed file is already clean).
PENDING: set[str] = set()


def package_files() -> list[Path]:
    return sorted(p for p in (ROOT / "apfcli").rglob("*") if p.is_file() and p.suffix in (".py", ".yaml"))


def test_no_module_cites_the_design_documents():
    citing = {
        str(p.relative_to(ROOT))
        for p in package_files()
        if DESIGN_CITATION.search(p.read_text(encoding="utf-8"))
    }
    assert citing - PENDING == set(), "cite docs/ (e.g. docs/algorithms.md §2.3) instead"
    assert PENDING - citing == set(), "these files are clean now: remove them from PENDING"


def test_the_schema_cites_no_design_document():
    text = (ROOT / "scenarios" / "scenario.schema.json").read_text(encoding="utf-8")
    assert not DESIGN_CITATION.search(text)
    assert not re.search(r"\bseed 00\d", text)


def test_every_docs_link_in_the_readme_exists():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    links = set(re.findall(r"\bdocs/[A-Za-z0-9_./-]*[A-Za-z0-9_/]", readme))
    assert links, "the README links no docs/ page"
    missing = sorted(link for link in links if not (ROOT / link).exists())
    assert missing == []


@pytest.mark.parametrize("page", ["scenario-format.md", "metrics.md", "algorithms.md", "cli.md"])
def test_every_docs_page_exists_and_its_relative_links_resolve(page):
    text = (DOCS / page).read_text(encoding="utf-8")
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    missing = [t for t in targets if "://" not in t and not (DOCS / t).exists()]
    assert missing == []


def test_the_format_reference_tables_are_the_models():
    text = (DOCS / "scenario-format.md").read_text(encoding="utf-8")
    assert reference.generated_block(text) == reference.field_tables().strip("\n"), (
        "regenerate with: python -m apfcli.scenario.reference docs/scenario-format.md"
    )


def test_every_field_of_the_format_has_a_description():
    undocumented = [
        f"{model.__name__}.{name}"
        for _, model, _ in reference.SECTIONS
        for name, field in model.model_fields.items()
        if not field.description
    ]
    assert undocumented == []


def test_every_model_of_the_format_has_a_table():
    import inspect

    from pydantic import BaseModel

    from apfcli.scenario import models

    defined = {
        obj
        for name, obj in vars(models).items()
        if inspect.isclass(obj)
        and issubclass(obj, BaseModel)
        and obj.__module__ == models.__name__
        and not name.startswith("_")
    }
    assert defined == {model for _, model, _ in reference.SECTIONS}


def test_render_type_reads_constraints():
    assert (
        reference.render_type({"type": "number", "exclusiveMinimum": 0, "maximum": 5}) == "number > 0, <= 5"
    )
    assert reference.render_type(
        {"type": "array", "items": {"type": "integer"}, "minItems": 2, "maxItems": 2}
    ) == ("2 × (integer)")
    assert reference.render_type({"anyOf": [{"type": "boolean"}, {"type": "null"}]}) == "boolean or null"


def test_every_expectation_condition_is_documented_and_measured():
    from apfcli.expectations import MEASURED_BY
    from apfcli.scenario import Expectation

    assert set(MEASURED_BY) == set(Expectation.model_fields)
    text = (DOCS / "scenario-format.md").read_text(encoding="utf-8")
    for condition, metric in MEASURED_BY.items():
        assert f"| `{condition}` | `{metric}` |" in text


def test_every_metric_is_documented(tmp_path):
    from apfcli.metrics import compute_metrics, timing_metrics
    from apfcli.scenario import scenario_from_dict
    from apfcli.sim import simulate

    scenario = scenario_from_dict(
        {
            "version": 1,
            "name": "docs",
            "workspace": {"bounds": [0, 0, 6, 4]},
            "robot": {"start": [1, 2], "max_speed": 1.0},
            "targets": [[5, 2]],
            "obstacles": [{"type": "moving_disc", "radius": 0.2, "start": [3, 3.5], "velocity": [0, 0]}],
            "sim": {"max_time": 10},
        }
    )
    run = simulate(scenario, "classic")
    metrics = compute_metrics(run)
    text = (DOCS / "metrics.md").read_text(encoding="utf-8")
    keys = [*metrics, "scenario_hash", "apf_version", "path_length_straightened", *timing_metrics(run)]
    assert [key for key in keys if f"| `{key}` |" not in text] == []


def test_every_command_has_a_section_with_an_example():
    import typer

    from apfcli.cli import app

    commands = typer.main.get_command(app).commands  # type: ignore[attr-defined]
    text = (DOCS / "cli.md").read_text(encoding="utf-8")
    sections = dict(re.findall(r"^## `apf (\w+)`\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S))
    assert set(sections) == set(commands)
    for name, body in sections.items():
        assert f"```bash\napf {name}" in body, f"no example for apf {name}"


def test_algorithms_keeps_its_section_numbers():
    # Code cites "docs/algorithms.md §2.3"; the numbers must not move.
    text = (DOCS / "algorithms.md").read_text(encoding="utf-8")
    for number in range(7):
        assert re.search(rf"^## {number}\. ", text, flags=re.M), f"§{number}"
    for number in range(1, 11):
        assert re.search(rf"^### 2\.{number} ", text, flags=re.M), f"§2.{number}"
    for number in range(1, 10):
        assert re.search(rf"^\*\*6\.{number} ", text, flags=re.M), f"§6.{number}"


def test_algorithms_cites_the_papers_by_authors_and_title():
    text = (DOCS / "algorithms.md").read_text(encoding="utf-8")
    assert "Hu, Li & Cao 2017" in text
    assert "A Path Planning Method Based on Artificial Potential Field Improved by" in text
    assert "Research on path planning of mobile robot based on improved artificial potential field" in text
    assert "Gao, Li & Liu" in text and "A Path Planning Algorithm Based on Setting Boot-Point" in text
    assert not re.search(r"\b[Ss]eed 00\d", text)


def test_the_flow_package_is_mathematics_only():
    # flow/ takes complex numbers and arrays, never a planner: nothing in it imports the planners
    for path in (ROOT / "apfcli" / "flow").glob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert "from apfcli.planners" not in text and "import apfcli.planners" not in text, path.name


def test_every_planner_parameter_has_a_description():
    from apfcli.planners import BUILTIN_PLANNERS, load_planner_class

    for name in BUILTIN_PLANNERS:
        params = load_planner_class(name).Params.model_fields
        missing = [field for field, info in params.items() if not (info.description or "").strip()]
        assert missing == [], f"{name}: {missing}"
