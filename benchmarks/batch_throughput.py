"""Wall time of `apf batch` on a folder with 1 and 2 loky workers and on a local Dask cluster, in one go.

    python benchmarks/batch_throughput.py [FOLDER] [--planners scenario|all|a,b]

Default folder: scenarios/benchmark. Each configuration runs the real command in a subprocess (start-up
and worker start included) into a fresh temporary output folder; the ratios are what to read.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def timed_batch(folder: Path, planners: str, extra: list[str]) -> float:
    with tempfile.TemporaryDirectory() as out:
        command = [
            sys.executable,
            "-m",
            "apfcli",
            "batch",
            str(folder),
            "--out",
            out,
            "--planners",
            planners,
            *extra,
        ]
        start = time.perf_counter()
        result = subprocess.run(command, capture_output=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
        elapsed = time.perf_counter() - start
    if result.returncode not in (0, 1):  # 1: an expectation failed, still a complete batch
        sys.exit(f"{' '.join(command)} failed ({result.returncode}):\n{result.stderr.decode()}")
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("folder", nargs="?", type=Path, default=ROOT / "scenarios" / "benchmark")
    parser.add_argument("--planners", default="scenario")
    args = parser.parse_args()
    runs = [
        ("loky -j 1", ["-j", "1"]),
        ("loky -j 2", ["-j", "2"]),
        ("dask, local cluster of 2", ["--backend", "dask", "-j", "2"]),
    ]
    times = {label: timed_batch(args.folder, args.planners, extra) for label, extra in runs}
    base = times["loky -j 1"]
    print(f"apf batch {args.folder} --planners {args.planners} (cores: {os.cpu_count()})")
    for label, seconds in times.items():
        print(f"  {label:<26} {seconds:7.2f} s   throughput ×{base / seconds:4.2f} of one worker")


if __name__ == "__main__":
    main()
