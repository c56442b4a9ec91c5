"""A seeded mutation fuzzer over the bundled scenarios, through the loader: every mutant either loads or is
refused with located problems (ScenarioError); nothing else escapes (no KeyError, ValueError, ReaderError,
RecursionError, OverflowError, no warning). Deterministic: the same seed gives the same mutants."""

from __future__ import annotations

import random
import warnings
from pathlib import Path

import pytest

from apfcli.scenario import Scenario, ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parent.parent
SOURCES = sorted(ROOT.glob("scenarios/*.yaml")) + sorted(ROOT.glob("scenarios/papers/*.yaml"))
NASTY = [
    "!!int x",
    "!!float x",
    "!!bool x",
    "!!python/object:os.system 1",
    "9" * 5000,
    "1e400",
    "-1.0e+308",
    ".inf",
    ".nan",
    "1e-300",
    "0",
    "-1",
    "null",
    "~",
    "[]",
    "{}",
    "[1, 2, 3]",
    "[[1e300, 1e300]]",
    "'a\\nb'",
    '"\\x00"',
    "on",
    "off",
    "yes",
    "2024",
    "1e3",
    "x" * 300,
    "*missing",
    "{<<: {a: 1}, a: 2}",
]
CONTROL = ["\x00", "\x01", "\x1b", "\x7f", "\ufeff", "\u2028"]


def mutate(text: str, rng: random.Random) -> str:
    lines = text.split("\n")
    for _ in range(rng.randint(1, 3)):
        kind = rng.randrange(6)
        index = rng.randrange(len(lines))
        line = lines[index]
        if kind == 0 and ":" in line:  # replace a value
            key = line.split(":", 1)[0]
            lines[index] = f"{key}: {rng.choice(NASTY)}"
        elif kind == 1:  # delete a line
            del lines[index]
        elif kind == 2:  # duplicate a line
            lines.insert(index, line)
        elif kind == 3:  # a control character somewhere
            position = rng.randrange(len(line) + 1)
            lines[index] = line[:position] + rng.choice(CONTROL) + line[position:]
        elif kind == 4:  # re-indent
            lines[index] = " " * rng.randrange(5) + line.lstrip()
        else:  # swap a number for another
            digits = [i for i, c in enumerate(line) if c.isdigit()]
            if digits:
                i = rng.choice(digits)
                lines[index] = line[:i] + rng.choice(["0", "-", "1e9", "9" * 400]) + line[i + 1 :]
        if not lines:
            lines = [""]
    return "\n".join(lines)


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: p.name)
def test_mutants_load_or_are_refused_with_located_problems(source, tmp_path):
    rng = random.Random(f"apf-fuzz-{source.name}")
    text = source.read_text(encoding="utf-8")
    refused = 0
    for _ in range(25):
        mutant = mutate(text, rng)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                scenario = load_scenario(tmp_path / source.name, text=mutant)
            except ScenarioError as error:
                refused += 1
                assert error.problems
                assert all("\n" not in str(problem) for problem in error.problems)
            else:
                assert isinstance(scenario, Scenario)
    assert refused > 0  # the mutations do reach the refusals
