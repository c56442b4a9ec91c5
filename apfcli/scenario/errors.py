"""Problems found in a scenario, each located by file, line, column and field path.

A problem prints as one line of plain text, ``file:line:col: field.path: message``: control characters
from the input (a key or value containing a newline, a control byte) are escaped, so that one problem
never spans several lines and a log can be searched by file and field.
"""

from __future__ import annotations

import unicodedata
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any


def printable(text: str) -> str:
    """``text`` with every control or separator character except the space escaped (``\\n``, ``\\x00``)."""
    if text.isprintable():
        return text
    out = []
    for character in text:
        if character.isprintable():
            out.append(character)
        elif unicodedata.category(character) == "Zs":  # a non-breaking or other space: visible enough
            out.append(" ")
        else:
            out.append(repr(character)[1:-1] if character != "'" else character)
    return "".join(out)


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a scenario, located as precisely as the input allows."""

    source: str
    field: str
    message: str
    line: int | None = None
    column: int | None = None

    def __str__(self) -> str:
        where = printable(self.source)
        if self.line is not None:
            where += f":{self.line}"
            if self.column is not None:
                where += f":{self.column}"
        field = f" {printable(self.field)}:" if self.field else ""
        return f"{where}:{field} {printable(self.message)}"


class ScenarioError(ValueError):
    """A scenario that cannot be loaded; ``problems`` lists everything found."""

    def __init__(self, problems: Sequence[Problem]):
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


def format_path(path: Iterable[Any]) -> str:
    """``('obstacles', 2, 'radius')`` -> ``obstacles[2].radius``."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def yaml_repr(value: Any) -> str:
    """``value`` as YAML writes it: ``true``, ``false``, ``null``, ``.inf``, ``'text'``, ``[1, 2]``."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if value != value:
            return ".nan"
        if value in (float("inf"), float("-inf")):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(yaml_repr(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{yaml_repr(k)}: {yaml_repr(v)}" for k, v in value.items()) + "}"
    return repr(value)
