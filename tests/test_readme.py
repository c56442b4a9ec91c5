"""The README's set-up commands are the ones CI runs."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def readme_commands() -> list[str]:
    blocks = re.findall(r"```bash\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    return [line.strip() for block in blocks for line in block.splitlines() if line.strip()]


def test_ci_runs_exactly_the_readme_test_command() -> None:
    commands = readme_commands()
    test_commands = [c for c in commands if "pytest" in c]
    assert len(test_commands) == 1
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert test_commands[0] in ci_lines


def test_readme_main_command_installs_and_runs_the_bundled_scenario() -> None:
    assert "pip install . && apf run" in readme_commands()


def readme_command_table() -> list[str]:
    """The commands of the README's table, in order (`| `apf NAME ...` | ... |` rows)."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Commands", 1)[1].split("\n\n", 2)[1]
    return re.findall(r"^\| `apf ([a-z-]+)", section, flags=re.M)


def test_the_readme_lists_exactly_the_commands_of_apf_help() -> None:
    from apfcli.cli import app

    commands = [c.name or c.callback.__name__ for c in app.registered_commands]
    commands += [group.name for group in app.registered_groups]  # `apf export ompl`
    assert sorted(readme_command_table()) == sorted(commands)
    assert len(commands) == 11


def test_every_command_has_help_text_and_an_example() -> None:
    from typer.testing import CliRunner

    from apfcli.cli import app

    runner = CliRunner()
    for command in readme_command_table():
        words = ["export", "ompl"] if command == "export" else [command]
        result = runner.invoke(app, [*words, "--help"], env={"COLUMNS": "200"})
        assert result.exit_code == 0, command
        assert f"Example: apf {' '.join(words)}" in result.stdout, command


def test_the_library_example_of_the_readme_runs() -> None:
    pytest.importorskip("pandas", reason="pandas is in the test extra: pip install -e '.[test]'")
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Library use") :]
    code = section[
        section.index("```python\n") + len("```python\n") : section.index("\n```", section.index("```python"))
    ]
    import contextlib
    import io
    import os

    output = io.StringIO()
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        with contextlib.redirect_stdout(output):
            exec(compile(code, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    printed = output.getvalue()
    assert printed.splitlines()[0] == "stuck"
    assert "['stuck' 'reached']" in printed
