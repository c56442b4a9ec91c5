"""Seeded mutations of the bundled scenarios, and running a mutant through `apf run` with a time and memory
bound (tests/test_scenario_fuzz.py, tests/test_run_fuzz.py, benchmarks/fuzz.py).

A mutant is a bundled file with one to three line edits: a value replaced by a nasty one (tags, huge or tiny
numbers, non-finite numbers, wrong types, control bytes, merge keys), a line deleted or duplicated, a control
character inserted, a line re-indented, a digit replaced. Deterministic: the same random generator state
gives the same mutant.
"""

from __future__ import annotations

import difflib
import os
import random
import re
import resource
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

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


NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?(?![\w.])")
# Values at and near the format's limits (docs/scenario-format.md, Limits), which validate and then have to
# be simulated.
EDGE_NUMBERS = ["1.0e+6", "-1.0e+6", "9999.0", "1.0e-6", "1.0e-9", "0.001", "1.0e+5", "3.0e+4"]


def mutate(text: str, rng: random.Random, numbers: bool = False) -> str:
    """One to three line edits of ``text``; with ``numbers``, also numbers scaled by powers of ten or set to
    edge values, which tend to validate (the run fuzzer's mutants)."""
    lines = text.split("\n")
    for _ in range(rng.randint(1, 3)):
        kind = rng.randrange(8 if numbers else 6)
        if kind >= 6:
            _mutate_number(lines, rng, edge=kind == 7)
            continue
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


def _mutate_number(lines: list[str], rng: random.Random, edge: bool) -> None:
    def code(line: str) -> str:  # the line before a comment
        return line.split(" #", 1)[0] if not line.lstrip().startswith("#") else ""

    found = [(i, m) for i, line in enumerate(lines) for m in NUMBER.finditer(code(line))]
    if not found:
        return
    index, match = rng.choice(found)
    if edge:
        value = rng.choice(EDGE_NUMBERS)
    else:
        value = repr(float(match.group()) * 10.0 ** rng.choice([-12, -9, -6, -3, -2, -1, 1, 2, 3, 6, 9]))
    line = lines[index]
    lines[index] = line[: match.start()] + value + line[match.end() :]


# -- through `apf run` ----------------------------------------------------------------------------------------

# A mutant's simulated time is cut to this many steps (`--set sim.max_time`): the fuzzer looks for inputs
# that reach an internal error, hang or exhaust memory, not for long runs, which MAX_STEPS bounds by design
# (docs/scenario-format.md, Limits).
FUZZ_STEPS = 400
TIME_BOUND = 60.0  # s per mutant, on a loaded 2-core machine
MEMORY_BOUND = 3 * 2**30  # bytes of address space per mutant


@dataclass(frozen=True)
class Outcome:
    returncode: int | None  # None: killed at the time bound
    seconds: float
    stderr: str

    @property
    def ok(self) -> bool:
        """Exit 0, 1 or 2 within the bound, no traceback, not killed."""
        return self.returncode in (0, 1, 2) and "Traceback" not in self.stderr

    @property
    def what(self) -> str:
        if self.returncode is None:
            return "killed at the time bound"
        if self.returncode < 0:
            return f"killed by signal {-self.returncode}"
        if "Traceback" in self.stderr:
            return f"exit {self.returncode} with a traceback"
        return f"exit {self.returncode}"


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BOUND, MEMORY_BOUND))


def run_arguments(path: Path, planner: str | None) -> list[str]:
    """`apf run` arguments for a mutant: its own planner or ``planner``, and its time cut to FUZZ_STEPS steps
    when it validates (an invalid mutant runs as it is and must exit 2)."""
    from apfcli.scenario import ScenarioError, load_scenario

    arguments = ["run", str(path), "--no-plots"]
    if planner is not None:
        arguments += ["--planner", planner]
    try:
        scenario = load_scenario(path)
    except ScenarioError:
        return arguments
    except Exception:  # the loader's own failure: the subprocess shows it
        return arguments
    cut = FUZZ_STEPS * scenario.sim.dt
    if cut < scenario.sim.max_time:
        arguments += ["--set", f"sim.max_time={float(f'{cut:.6g}')!r}"]
    return arguments


def run_mutant(text: str, name: str, planner: str | None = None, time_bound: float = TIME_BOUND) -> Outcome:
    """``text`` as file ``name`` through `apf run --no-plots` in a subprocess with a time and memory bound."""
    import time

    with tempfile.TemporaryDirectory(prefix="apf-fuzz-") as folder:
        path = Path(folder) / name
        path.write_bytes(text.encode("utf-8", "surrogatepass"))
        command = [
            sys.executable,
            "-m",
            "apfcli",
            *run_arguments(path, planner),
            "--out",
            str(Path(folder) / "o"),
        ]
        env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
        clock = time.perf_counter()
        try:
            done = subprocess.run(
                command,
                capture_output=True,
                text=True,
                errors="replace",
                timeout=time_bound,
                env=env,
                preexec_fn=_limit_memory,
            )
        except subprocess.TimeoutExpired as expired:
            stderr = expired.stderr.decode(errors="replace") if isinstance(expired.stderr, bytes) else ""
            return Outcome(None, time.perf_counter() - clock, stderr or "")
        return Outcome(done.returncode, time.perf_counter() - clock, done.stderr)


def mutants(seed: int, sources=SOURCES):
    """(source, mutant text, planner or None) forever, round-robin over the sources, seeded."""
    from apfcli.planners import planner_names

    rng = random.Random(f"apf-run-fuzz-{seed}")
    planners = [None, *planner_names()]
    texts = [(source, source.read_text(encoding="utf-8")) for source in sources]
    while True:
        for source, text in texts:
            yield source, mutate(text, rng, numbers=True), rng.choice(planners)


def validates(text: str, name: str) -> bool:
    from apfcli.scenario import ScenarioError, load_scenario

    with tempfile.TemporaryDirectory(prefix="apf-fuzz-") as folder:
        path = Path(folder) / name
        path.write_bytes(text.encode("utf-8", "surrogatepass"))
        try:
            load_scenario(path)
        except ScenarioError:
            return False
        return True


def minimize(original: str, mutant: str, fails) -> str:
    """The mutant with as many of its line edits undone as keep ``fails(text)`` true (a greedy pass over the
    diff's change groups)."""
    a, b = original.split("\n"), mutant.split("\n")
    changes = [
        op for op in difflib.SequenceMatcher(a=a, b=b, autojunk=False).get_opcodes() if op[0] != "equal"
    ]
    kept = list(changes)
    for change in changes:
        trial = [c for c in kept if c is not change]
        text = _apply(a, b, trial)
        if fails(text):
            kept = trial
    return _apply(a, b, kept)


def _apply(a: list[str], b: list[str], changes) -> str:
    out: list[str] = []
    position = 0
    for _, i1, i2, j1, j2 in sorted(changes, key=lambda c: c[1]):
        out.extend(a[position:i1])
        out.extend(b[j1:j2])
        position = i2
    out.extend(a[position:])
    return "\n".join(out)
