"""The mutation fuzzer through `apf run`, small budget (the long mode: benchmarks/fuzz.py): seeded mutants
of the bundled scenarios that validate run through `apf run --no-plots` in a subprocess with a time and
memory bound, and each ends in exit 0, 1 or 2, never 3, never a traceback, never killed; a mutant that does
not validate exits 2. The minimized findings of the long mode are kept in tests/fuzz_findings/ and must
stay fixed."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from fuzzing import mutants, run_mutant, validates

FINDINGS = sorted((Path(__file__).resolve().parent / "fuzz_findings").glob("*.yaml"))
VALID_MUTANTS = 6


def test_mutants_that_validate_run_to_an_ordinary_exit():
    valid = invalid = 0
    for source, text, planner in itertools.islice(mutants(seed=14), 400):
        ok = validates(text, source.name)
        if ok and valid < VALID_MUTANTS:
            valid += 1
        elif not ok and invalid < 2:
            invalid += 1
        else:
            continue
        outcome = run_mutant(text, source.name, planner)
        assert outcome.ok, (source.name, planner, outcome.what, outcome.stderr[-2000:])
        assert (outcome.returncode == 2) == (not ok), (source.name, outcome.what, outcome.stderr[-500:])
        if valid == VALID_MUTANTS and invalid == 2:
            break
    assert (valid, invalid) == (VALID_MUTANTS, 2)


@pytest.mark.parametrize("finding", FINDINGS, ids=lambda p: p.stem)
def test_a_kept_finding_stays_fixed(finding):
    planner = finding.stem.rsplit("__", 1)[-1]  # NNN-SOURCE__PLANNER (own: the file's)
    outcome = run_mutant(finding.read_text(encoding="utf-8"), finding.name, None if planner == "own" else planner)
    assert outcome.ok, (outcome.what, outcome.stderr[-2000:])
