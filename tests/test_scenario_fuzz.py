"""A seeded mutation fuzzer over the bundled scenarios, through the loader: every mutant either loads or is
refused with located problems (ScenarioError); nothing else escapes (no KeyError, ValueError, ReaderError,
RecursionError, OverflowError, no warning). Deterministic: the same seed gives the same mutants."""

from __future__ import annotations

import random
import warnings

import pytest
from fuzzing import SOURCES, mutate

from apfcli.scenario import Scenario, ScenarioError, load_scenario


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
