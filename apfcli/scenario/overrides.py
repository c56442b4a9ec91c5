"""``--set path=value`` overrides, applied to the located data before validation so that they are checked
like the file and their problems are located as "(from --set ...)"."""

from __future__ import annotations

import re
from collections.abc import Iterable
from typing import Any

from apfcli.scenario.errors import Problem, ScenarioError, format_path
from apfcli.scenario.yaml_reader import LocatedData, Path_, parse_value

_OVERRIDE_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*(\[\d+\])*(\.[A-Za-z_][A-Za-z0-9_-]*(\[\d+\])*)*$")


def parse_override_path(text: str) -> Path_:
    """``planner.params.k`` -> ('planner', 'params', 'k'); ``obstacles[2].radius`` -> ('obstacles', 2, 'radius')."""
    if not _OVERRIDE_PATH.fullmatch(text):
        raise ValueError(f"{text!r} is not a field path like robot.max_speed or obstacles[2].radius")
    path: list[Any] = []
    for part in text.split("."):
        name, *indices = part.split("[")
        path.append(name)
        path.extend(int(index.rstrip("]")) for index in indices)
    return tuple(path)


def apply_overrides(located: LocatedData, overrides: Iterable[str]) -> None:
    """Apply ``path=value`` overrides in place; values are YAML scalars or flow lists, read by the file's
    rules (plain data only). An override that cannot be applied is a usage error, raised at once."""
    problems = []
    for override in overrides:
        origin = f"--set {override if len(override) <= 80 else override[:70] + '...'}"
        path_text, sep, value_text = override.partition("=")
        try:
            if not sep:
                raise ValueError("expected path=value, e.g. --set planner.params.k=2")
            path = parse_override_path(path_text.strip())
            value = parse_value(value_text, origin)
            if isinstance(value, dict):
                raise ValueError("a --set value must be a number, string, boolean, null or a [list]")
            _set_path(located.data, path, value)
        except ScenarioError as error:  # the value is not plain YAML data (before ValueError: a subclass)
            problems.extend(
                Problem(origin, "", f"cannot parse value {value_text!r}: {p.message}") for p in error.problems
            )
            continue
        except ValueError as error:
            problems.append(Problem(origin, "", str(error)))
            continue
        located.override_paths[path] = origin
        # The file's marks and text below this path describe a value that is gone.
        for marks in (located.value_marks, located.key_marks, located.scalar_text):
            for stale in [p for p in marks if p[: len(path)] == path]:
                del marks[stale]
        if not isinstance(value, list):
            located.scalar_text[path] = value_text.strip()
    if problems:
        raise ScenarioError(problems)


def _is_planner_entry(path: Path_) -> bool:
    """``planner`` or ``compare[i]``: entries that have a short form (a bare planner name)."""
    return path == ("planner",) or (len(path) == 2 and path[0] == "compare" and isinstance(path[1], int))


def _set_path(data: Any, path: Path_, value: Any) -> None:
    node = data
    for depth, key in enumerate(path[:-1]):
        following = path[depth + 1]
        prefix = path[: depth + 1]
        if isinstance(key, int):
            if not isinstance(node, list) or key >= len(node):
                raise ValueError(f"{format_path(prefix)} does not exist")
        else:
            if not isinstance(node, dict):
                raise ValueError(f"{format_path(path[:depth])} is not a mapping")
            if key not in node or node[key] is None:
                if isinstance(following, int):
                    raise ValueError(f"{format_path(prefix)} does not exist")
                # `--set planner.params.k=2` on a file without a planner sets the default planner's k.
                node[key] = {}
                if prefix == ("planner",):
                    from apfcli.planners import default_planner_name

                    node[key] = {"name": default_planner_name()}
        # `planner: classic` is short for `{name: classic}`; expand it so that `planner.params.k` can be set.
        if _is_planner_entry(prefix) and isinstance(node[key], str):
            node[key] = {"name": node[key]}
        # `[x, y]` is short for `{position: [x, y]}`; expand it so that `targets[0].tolerance` can be set.
        is_target = len(prefix) == 2 and prefix[0] == "targets"
        if is_target and isinstance(node[key], list) and isinstance(following, str):
            node[key] = {"position": node[key]}
        node = node[key]
    last = path[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ValueError(f"{format_path(path)} does not exist")
    elif not isinstance(node, dict):
        raise ValueError(f"{format_path(path[:-1])} is not a mapping")
    node[last] = value
