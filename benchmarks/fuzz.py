"""The mutation fuzzer through `apf run`, long mode (tests/fuzzing.py; the CI budget: tests/test_run_fuzz.py).

    python benchmarks/fuzz.py [--count 200] [--seed 0] [--jobs 2] [--findings DIR]

Mutants of the bundled scenarios (scenarios/, scenarios/papers/) that validate are run through
`apf run --no-plots` (their simulated time cut to 400 steps, a planner drawn among the file's and every
built-in one) in a subprocess with a time bound (60 s) and a memory bound (3 GiB): every one must end in
exit 0, 1 or 2, never 3, never a traceback, never killed. Mutants that do not validate are run too, one in
five (they must exit 2). Prints the counts; each failure is minimized (its line edits undone while it still
fails) and written to DIR (default outputs/fuzz-findings) as a file to keep as a regression test.
Exits 1 if any mutant failed.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from fuzzing import minimize, mutants, run_mutant, validates  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--count", type=int, default=200, help="mutants that validate to run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--findings", type=Path, default=Path("outputs/fuzz-findings"))
    args = parser.parse_args()
    counts: Counter[str] = Counter()
    work = []
    generated = 0
    for source, text, planner in mutants(args.seed):
        generated += 1
        valid = validates(text, source.name)
        if valid or generated % 5 == 0:
            work.append((source, text, planner, valid))
        if sum(1 for w in work if w[3]) >= args.count:
            break
    counts["mutants generated"] = generated
    counts["validated"] = sum(1 for w in work if w[3])
    clock = time.perf_counter()

    def one(item):
        source, text, planner, valid = item
        return item, run_mutant(text, source.name, planner)

    failures = []
    with ThreadPoolExecutor(args.jobs) as pool:
        for (source, text, planner, valid), outcome in pool.map(one, work):
            counts["run"] += 1
            counts[f"{'valid' if valid else 'invalid'}: {outcome.what}"] += 1
            counts["slowest (s)"] = max(counts["slowest (s)"], round(outcome.seconds))
            if not outcome.ok or (not valid and outcome.returncode != 2):
                failures.append((source, text, planner, outcome))
    for key in sorted(counts):
        print(f"{key:>40} {counts[key]:>6}")
    print(f"{'failures':>40} {len(failures):>6}")
    print(f"{'seconds':>40} {time.perf_counter() - clock:>6.0f}")
    args.findings.mkdir(parents=True, exist_ok=True)
    for number, (source, text, planner, outcome) in enumerate(failures):
        original = source.read_text(encoding="utf-8")
        small = minimize(original, text, lambda t, p=planner, n=source.name: not run_mutant(t, n, p).ok)
        target = args.findings / f"{number:03d}-{source.stem}__{planner or 'own'}.yaml"
        target.write_bytes(small.encode("utf-8", "surrogatepass"))
        last = outcome.stderr.strip().splitlines()[-1:] or [""]
        print(
            f"FAILED {source.name} planner={planner}: {outcome.what}: {last[0][:200]} -> {target}",
            file=sys.stderr,
        )
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
