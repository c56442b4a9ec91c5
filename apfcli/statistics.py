"""Statistics over repeated runs: success rates with Wilson intervals, medians with IQRs and bootstrap
intervals, aggregated per scenario x planner (docs/metrics.md gives the formulas).

Everything is deterministic: the bootstrap draws from a generator seeded by the caller (default 0), so the
same runs give the same bytes in aggregate.csv and aggregate.json.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

Z_95 = 1.959963984540054  # the standard normal's 97.5 % quantile
BOOTSTRAP_RESAMPLES = 2000
STATUSES = ("reached", "collision", "stuck", "timeout")


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson's score interval for a binomial proportion (95 % by default); (0, 1) when n = 0.

    Unlike the normal approximation it stays inside [0, 1] and is sensible for 0 or n successes, which
    small repetition counts produce all the time.
    """
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    # at 0 (or n) successes the bound is exactly 0 (or 1); the subtraction would leave a rounding residue
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def median_iqr(values: Sequence[float]) -> tuple[float | None, float | None]:
    """The median and the interquartile range (numpy's linear quantiles); None for no values."""
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return None, None
    q1, median, q3 = np.quantile(data, [0.25, 0.5, 0.75])
    return float(median), float(q3 - q1)


def bootstrap_interval(
    values: Sequence[float], seed: int = 0, resamples: int = BOOTSTRAP_RESAMPLES, level: float = 0.95
) -> tuple[float | None, float | None]:
    """Percentile bootstrap interval of the median: the median of ``resamples`` resamples with
    replacement, their ``(1 - level)/2`` and ``(1 + level)/2`` quantiles. None for no values."""
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return None, None
    rng = np.random.default_rng(seed)
    medians = np.median(data[rng.integers(0, data.size, size=(resamples, data.size))], axis=1)
    low, high = np.quantile(medians, [(1 - level) / 2, (1 + level) / 2])
    return float(low), float(high)


@dataclass(frozen=True)
class Summary:
    """Median, IQR and bootstrap 95 % interval of one metric over the runs that have it."""

    n: int
    median: float | None
    iqr: float | None
    ci_low: float | None
    ci_high: float | None


def summarize(values: Iterable[float | None], seed: int = 0) -> Summary:
    data = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    median, iqr = median_iqr(data)
    low, high = bootstrap_interval(data, seed)
    return Summary(len(data), median, iqr, low, high)


@dataclass(frozen=True)
class Aggregate:
    """One scenario x planner over its runs (repetitions)."""

    scenario: str
    planner: str
    n: int
    success_rate: float
    success_low: float  # Wilson 95 %
    success_high: float
    collision_rate: float
    stuck_rate: float
    timeout_rate: float
    path_length_ratio: Summary  # over reached runs
    time: Summary  # over reached runs
    min_clearance: Summary  # over every run

    def flat(self) -> dict:
        """One flat row (for CSV): nested summaries as ``metric_median``, ``metric_iqr``, ..."""
        row = {k: v for k, v in asdict(self).items() if not isinstance(v, dict)}
        for name in ("path_length_ratio", "time", "min_clearance"):
            for key, value in asdict(getattr(self, name)).items():
                row[f"{name}_{key}"] = value
        return row


AGGREGATE_COLUMNS = tuple(
    ["scenario", "planner", "n", "success_rate", "success_low", "success_high"]
    + ["collision_rate", "stuck_rate", "timeout_rate"]
    + [
        f"{m}_{k}"
        for m in ("path_length_ratio", "time", "min_clearance")
        for k in ("n", "median", "iqr", "ci_low", "ci_high")
    ]
)


def aggregate(rows: Sequence[Mapping], seed: int = 0) -> list[Aggregate]:
    """Aggregates per (scenario, planner), in order of first appearance, from run rows that carry
    ``scenario``, ``planner``, ``status``, ``path_length_ratio``, ``time`` and ``min_clearance``."""
    groups: dict[tuple[str, str], list[Mapping]] = {}
    for row in rows:
        groups.setdefault((str(row["scenario"]), str(row["planner"])), []).append(row)
    out = []
    for (scenario, planner), runs in groups.items():
        n = len(runs)
        counts = {status: sum(1 for r in runs if r["status"] == status) for status in STATUSES}
        low, high = wilson_interval(counts["reached"], n)
        reached = [r for r in runs if r["status"] == "reached"]
        out.append(
            Aggregate(
                scenario=scenario,
                planner=planner,
                n=n,
                success_rate=counts["reached"] / n,
                success_low=low,
                success_high=high,
                collision_rate=counts["collision"] / n,
                stuck_rate=counts["stuck"] / n,
                timeout_rate=counts["timeout"] / n,
                path_length_ratio=summarize((r.get("path_length_ratio") for r in reached), seed),
                time=summarize((r.get("time") for r in reached), seed),
                min_clearance=summarize((r.get("min_clearance") for r in runs), seed),
            )
        )
    return out
