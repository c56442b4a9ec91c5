"""YAML with locations: plain data from a scenario file, with the line and column of every value and key.

YAML is composed with PyYAML's safe composer and turned into plain data by a small walker that keeps the
line and column of every value, refuses tags other than plain data (``!!python/...``), duplicate keys,
recursive anchors and alias bombs (the expanded size is computed before anything is expanded).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from apfcli.scenario.errors import Problem, ScenarioError, format_path
from apfcli.scenario.limits import MAX_EXPANDED_NODES, MAX_FILE_BYTES

_PLAIN_TAGS = {
    "tag:yaml.org,2002:null",
    "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float",
    "tag:yaml.org,2002:str",
    "tag:yaml.org,2002:seq",
    "tag:yaml.org,2002:map",
}

Path_ = tuple[Any, ...]


class _ScenarioLoader(yaml.SafeLoader):
    """PyYAML's safe loader, also reading YAML 1.2 floats without a dot or exponent sign (``1e-3``, ``2E5``),
    which PyYAML's YAML 1.1 resolver reads as strings: a strict float field would refuse ``max_speed: 1e3``."""


_ScenarioLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


@dataclass
class LocatedData:
    """Plain data from a YAML file, with the (line, column) of every value and mapping key (1-based)."""

    data: Any
    source: str
    value_marks: dict[Path_, tuple[int, int]]
    key_marks: dict[Path_, tuple[int, int]]
    override_paths: dict[Path_, str]


def _mark(node: Node) -> tuple[int, int]:
    return node.start_mark.line + 1, node.start_mark.column + 1


def _short_tag(tag: str) -> str:
    return "!!" + tag.removeprefix("tag:yaml.org,2002:") if tag.startswith("tag:yaml.org,2002:") else tag


class _Walker:
    """Turns composed YAML nodes into plain data while recording where every value came from."""

    def __init__(self, loader: _ScenarioLoader, source: str):
        self.loader = loader
        self.source = source
        self.value_marks: dict[Path_, tuple[int, int]] = {}
        self.key_marks: dict[Path_, tuple[int, int]] = {}
        self.problems: list[Problem] = []

    def problem(self, node: Node, path: Path_, message: str) -> None:
        line, column = _mark(node)
        self.problems.append(Problem(self.source, format_path(path), message, line, column))

    def expanded_size(self, root: Node) -> int:
        """Number of nodes after expanding aliases, computed without expanding (alias-bomb guard)."""
        sizes: dict[int, int] = {}
        in_progress: set[int] = set()

        def size(node: Node) -> int:
            key = id(node)
            if key in sizes:
                return sizes[key]
            if key in in_progress:
                raise _RecursiveAnchor(node)
            in_progress.add(key)
            if isinstance(node, SequenceNode):
                total = 1 + sum(size(child) for child in node.value)
            elif isinstance(node, MappingNode):
                total = 1 + sum(size(k) + size(v) for k, v in node.value)
            else:
                total = 1
            in_progress.discard(key)
            sizes[key] = min(total, MAX_EXPANDED_NODES + 1)
            return sizes[key]

        return size(root)

    def walk(self, node: Node, path: Path_) -> Any:
        self.value_marks[path] = _mark(node)
        if node.tag not in _PLAIN_TAGS:
            self.problem(
                node, path, f"YAML tag {_short_tag(node.tag)} is not allowed: scenarios are plain data"
            )
            return None
        if isinstance(node, ScalarNode):
            return self.loader.construct_object(node)
        if isinstance(node, SequenceNode):
            return [self.walk(child, (*path, i)) for i, child in enumerate(node.value)]
        if isinstance(node, MappingNode):
            self.loader.flatten_mapping(node)  # resolves YAML merge keys (<<)
            out: dict[Any, Any] = {}
            for key_node, value_node in node.value:
                if not isinstance(key_node, ScalarNode) or key_node.tag not in _PLAIN_TAGS:
                    self.problem(key_node, path, "mapping keys must be plain scalars")
                    continue
                key = self.loader.construct_object(key_node)
                if key in out:
                    self.problem(key_node, (*path, key), f"duplicate key {key!r}")
                    continue
                self.key_marks[(*path, key)] = _mark(key_node)
                out[key] = self.walk(value_node, (*path, key))
            return out
        raise AssertionError(f"unexpected YAML node {node!r}")  # pragma: no cover


class _RecursiveAnchor(Exception):
    def __init__(self, node: Node):
        self.node = node


def read_yaml(path: str | Path, text: str | None = None) -> LocatedData:
    """Read a YAML scenario file into plain data with locations; raises ScenarioError."""
    path = Path(path)
    source = str(path)
    if text is None:
        try:
            if path.stat().st_size > MAX_FILE_BYTES:
                raise ScenarioError([Problem(source, "", f"file is larger than {MAX_FILE_BYTES} bytes")])
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ScenarioError([Problem(source, "", "no such file")]) from None
        except IsADirectoryError:
            raise ScenarioError([Problem(source, "", "is a directory, not a scenario file")]) from None
        except UnicodeDecodeError as error:
            raise ScenarioError([Problem(source, "", f"not UTF-8 text ({error.reason})")]) from None
        except OSError as error:
            raise ScenarioError([Problem(source, "", f"cannot read: {error.strerror}")]) from None
    loader = _ScenarioLoader(text)
    try:
        root = loader.get_single_node()
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        line = mark.line + 1 if mark else None
        column = mark.column + 1 if mark else None
        message = " ".join(str(part) for part in (error.context, error.problem) if part)
        raise ScenarioError([Problem(source, "", f"invalid YAML: {message}", line, column)]) from None
    except yaml.YAMLError as error:
        raise ScenarioError([Problem(source, "", f"invalid YAML: {error}")]) from None
    except RecursionError:
        raise ScenarioError([Problem(source, "", "YAML nesting is too deep")]) from None
    finally:
        loader.dispose()
    if root is None:
        raise ScenarioError(
            [Problem(source, "", "the file is empty; a scenario is a mapping (see `apf schema`)")]
        )
    walker = _Walker(loader, source)
    try:
        if walker.expanded_size(root) > MAX_EXPANDED_NODES:
            raise ScenarioError(
                [Problem(source, "", f"YAML expands to more than {MAX_EXPANDED_NODES} nodes (alias bomb?)")]
            )
        data = walker.walk(root, ())
    except _RecursiveAnchor as error:
        line, column = _mark(error.node)
        raise ScenarioError([Problem(source, "", "recursive YAML anchor", line, column)]) from None
    except RecursionError:
        raise ScenarioError([Problem(source, "", "YAML nesting is too deep")]) from None
    except yaml.YAMLError as error:
        raise ScenarioError([Problem(source, "", f"invalid YAML: {error}")]) from None
    if walker.problems:
        raise ScenarioError(walker.problems)
    if not isinstance(data, dict):
        line, column = _mark(root)
        raise ScenarioError([Problem(source, "", "a scenario must be a YAML mapping", line, column)])
    return LocatedData(data, source, walker.value_marks, walker.key_marks, {})
