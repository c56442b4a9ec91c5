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
VALID_MUTANTS = 5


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
def test_a_kept_finding_stays_fixed(finding, tmp_path):
    planner = finding.stem.rsplit("__", 1)[-1]  # NNN-SOURCE__PLANNER (own: the file's)
    planner = None if planner == "own" else planner
    text = finding.read_text(encoding="utf-8")
    if validates(text, finding.name):  # it runs: in a subprocess, with the time and memory bounds
        outcome = run_mutant(text, finding.name, planner)
        assert outcome.ok and outcome.returncode != 2, (outcome.what, outcome.stderr[-2000:])
        return
    # refused at validation, which is bounded: in process, through the command line
    from typer.testing import CliRunner

    from apfcli.cli import app

    arguments = ["run", str(finding), "--no-plots", "--out", str(tmp_path)] + (
        ["--planner", planner] if planner else []
    )
    result = CliRunner().invoke(app, arguments)
    assert result.exit_code == 2 and isinstance(result.exception, SystemExit), result.output
    assert f"{finding}:" in result.stderr and "Traceback" not in result.stderr
