"""YAML with locations: plain data from a scenario file, with the line and column of every value and key.

YAML is composed with PyYAML's safe composer and turned into plain data by a small walker that keeps the
line and column of every value and of the source text of every scalar. It refuses tags other than plain
data (``!!python/...``), duplicate keys (a key given explicitly may override one brought in by a merge key
``<<``, as YAML specifies), recursive anchors and alias bombs (the expanded size is computed before anything
is expanded), and values the core tags cannot read (``!!int x``, an integer of more than 4 300 digits).
Problems the walker finds are kept in ``LocatedData.problems`` so that validation can report them together
with everything else in one pass; only a file that cannot be parsed at all stops here.
"""

from __future__ import annotations

import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from apfcli.scenario.errors import Problem, ScenarioError, format_path, printable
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
    """Plain data from a YAML file, with the (line, column) of every value and mapping key (1-based), the
    source text of every scalar, the paths that ``--set`` changed, and the problems found while reading."""

    data: Any
    source: str
    value_marks: dict[Path_, tuple[int, int]]
    key_marks: dict[Path_, tuple[int, int]]
    override_paths: dict[Path_, str]
    scalar_text: dict[Path_, str] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)
    nulled_paths: set[Path_] = field(default_factory=set)  # values refused by the reader, read as null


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
        self.scalar_text: dict[Path_, str] = {}
        self.problems: list[Problem] = []
        self.nulled_paths: set[Path_] = set()
        self.data: Any = None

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

    def scalar(self, node: ScalarNode, path: Path_) -> tuple[bool, Any]:
        """(ok, value) of a plain scalar; a value its tag cannot read is a located problem, not a crash."""
        try:
            return True, self.loader.construct_object(node)
        except (ValueError, KeyError, TypeError, OverflowError, yaml.YAMLError) as error:
            tag = _short_tag(node.tag)
            if isinstance(error, ValueError) and "digits" in str(error):
                why = f"an integer of {len(node.value)} digits is longer than Python reads (4300)"
            else:
                why = f"cannot be read as {tag}"
            self.problem(node, path, f"{printable(repr(_shorten(node.value)))} {why}")
            self.nulled_paths.add(path)
            return False, None

    def walk(self, node: Node, path: Path_) -> Any:
        self.value_marks[path] = _mark(node)
        if node.tag not in _PLAIN_TAGS:
            self.problem(
                node, path, f"YAML tag {_short_tag(node.tag)} is not allowed: scenarios are plain data"
            )
            self.nulled_paths.add(path)
            return None
        if isinstance(node, ScalarNode):
            self.scalar_text[path] = node.value
            return self.scalar(node, path)[1]
        if isinstance(node, SequenceNode):
            return [self.walk(child, (*path, i)) for i, child in enumerate(node.value)]
        if isinstance(node, MappingNode):
            own_pairs = sum(1 for key, _ in node.value if key.tag != "tag:yaml.org,2002:merge")
            self.loader.flatten_mapping(node)  # resolves YAML merge keys (<<): merged pairs come first
            first_own = len(node.value) - own_pairs
            out: dict[Any, Any] = {}
            merged_keys: set[Any] = set()
            for position, (key_node, value_node) in enumerate(node.value):
                if not isinstance(key_node, ScalarNode) or key_node.tag not in _PLAIN_TAGS:
                    self.problem(key_node, path, "mapping keys must be plain scalars")
                    continue
                ok, key = self.scalar(key_node, path)
                if not ok:
                    continue
                try:
                    hash(key)
                except TypeError:  # pragma: no cover - plain scalars are hashable
                    self.problem(key_node, path, "mapping keys must be plain scalars")
                    continue
                is_merged = position < first_own
                # YAML merge: explicit keys override merged ones, and among merged mappings the one listed
                # first wins (flatten_mapping orders them so that the winner comes later).
                if key in out and key not in merged_keys:
                    self.problem(key_node, (*path, key), f"duplicate key {printable(repr(key))}")
                    continue
                if is_merged:
                    merged_keys.add(key)
                else:
                    merged_keys.discard(key)
                if key in out:  # only a merged value being replaced has marks to drop (a scan per key
                    self._forget((*path, key))  # would make reading quadratic in the file's size)
                self.key_marks[(*path, key)] = _mark(key_node)
                out[key] = self.walk(value_node, (*path, key))
            return out
        raise AssertionError(f"unexpected YAML node {node!r}")  # pragma: no cover

    def _forget(self, path: Path_) -> None:
        """Drop the marks of a merged value that an explicit key replaces."""
        for marks in (self.value_marks, self.key_marks, self.scalar_text):
            for stale in [p for p in marks if p[: len(path)] == path]:
                del marks[stale]


def _shorten(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


class _RecursiveAnchor(Exception):
    def __init__(self, node: Node):
        self.node = node


def read_text(path: str | Path) -> str:
    """The text of a scenario file, read with a byte bound whatever the file is; refuses what is not a
    regular file (a device such as /dev/zero reads forever, a FIFO blocks) before opening it."""
    source = str(path)

    def refuse(message: str) -> ScenarioError:
        return ScenarioError([Problem(source, "", message)])

    try:
        mode = os.stat(path).st_mode
        if stat.S_ISDIR(mode):
            raise refuse("is a directory, not a scenario file")
        if not stat.S_ISREG(mode):
            raise refuse("is not a regular file (a device, FIFO or socket); give a scenario file")
        with open(path, "rb") as file:
            content = file.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise refuse("no such file") from None
    except OSError as error:
        raise refuse(f"cannot read: {error.strerror or error}") from None
    if len(content) > MAX_FILE_BYTES:
        raise refuse(f"file is larger than {MAX_FILE_BYTES} bytes")
    try:
        return content.decode("utf-8")
    except UnicodeDecodeError as error:
        raise refuse(f"not UTF-8 text ({error.reason})") from None


def _line_column(text: str, position: int) -> tuple[int, int]:
    line = text.count("\n", 0, position) + 1
    return line, position - (text.rfind("\n", 0, position) + 1) + 1


def _compose(text: str, source: str) -> tuple[_ScenarioLoader, Node | None]:
    """Parse ``text`` into one YAML node tree; every parse failure is a located ScenarioError."""

    def fail(message: str, line: int | None = None, column: int | None = None) -> ScenarioError:
        return ScenarioError([Problem(source, "", message, line, column)])

    if len(text.encode("utf-8")) > MAX_FILE_BYTES:
        raise fail(f"the text is larger than {MAX_FILE_BYTES} bytes")
    loader: _ScenarioLoader | None = None
    try:
        loader = _ScenarioLoader(text)  # the reader checks for control characters here already
        return loader, loader.get_single_node()
    except yaml.reader.ReaderError as error:
        line, column = _line_column(text, error.position)
        character = chr(error.character) if isinstance(error.character, int) else str(error.character)
        raise fail(
            f"invalid YAML: the control character {printable(character)} is not allowed", line, column
        ) from None
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        line = mark.line + 1 if mark else None
        column = mark.column + 1 if mark else None
        message = " ".join(str(part) for part in (error.context, error.problem) if part)
        raise fail(f"invalid YAML: {printable(message)}", line, column) from None
    except yaml.YAMLError as error:
        raise fail(f"invalid YAML: {printable(str(error))}") from None
    except RecursionError:
        raise fail("YAML nesting is too deep") from None
    finally:
        if loader is not None:
            loader.dispose()


def _walk(loader: _ScenarioLoader, root: Node, source: str) -> _Walker:
    walker = _Walker(loader, source)
    try:
        if walker.expanded_size(root) > MAX_EXPANDED_NODES:
            raise ScenarioError(
                [Problem(source, "", f"YAML expands to more than {MAX_EXPANDED_NODES} nodes (alias bomb?)")]
            )
        walker.data = walker.walk(root, ())
    except _RecursiveAnchor as error:
        line, column = _mark(error.node)
        raise ScenarioError([Problem(source, "", "recursive YAML anchor", line, column)]) from None
    except RecursionError:
        raise ScenarioError([Problem(source, "", "YAML nesting is too deep")]) from None
    except yaml.YAMLError as error:
        raise ScenarioError([Problem(source, "", f"invalid YAML: {printable(str(error))}")]) from None
    return walker


def read_yaml(path: str | Path, text: str | None = None) -> LocatedData:
    """Read a YAML scenario file into plain data with locations; raises ScenarioError when the file cannot
    be read or parsed, and keeps the problems of single values (tags, duplicates) in ``problems``."""
    source = str(path)
    if text is None:
        text = read_text(path)
    loader, root = _compose(text, source)
    if root is None:
        raise ScenarioError(
            [Problem(source, "", "the file is empty; a scenario is a mapping (see `apf schema`)")]
        )
    walker = _walk(loader, root, source)
    data = walker.data
    if not isinstance(data, dict):
        line, column = _mark(root)
        raise ScenarioError(
            [*walker.problems, Problem(source, "", "a scenario must be a YAML mapping", line, column)]
        )
    return LocatedData(
        data,
        source,
        walker.value_marks,
        walker.key_marks,
        {},
        walker.scalar_text,
        walker.problems,
        walker.nulled_paths,
    )


def parse_value(text: str, source: str) -> Any:
    """One ``--set`` value: a YAML scalar or flow list read by the same rules as a file (plain data only);
    raises ScenarioError located at ``source``."""
    if not text.strip():
        return None
    try:
        loader, root = _compose(text, source)
    except ScenarioError as error:
        raise ScenarioError([Problem(source, "", p.message) for p in error.problems]) from None
    if root is None:
        return None
    walker = _walk(loader, root, source)
    if walker.problems:
        raise ScenarioError([Problem(source, "", p.message) for p in walker.problems])
    return walker.data
