"""A sweep's statistics: the success rate with its interval, the worst sample, the spread, the influence."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["is_valid", "pass_rate_by_bins", "summarise", "wilson"]


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson interval of a success rate."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def is_valid(row: dict) -> bool:
    return row.get("valid", True) not in (False, "False")


def pass_rate_by_bins(x: np.ndarray, passed: np.ndarray, bins: int = 5) -> np.ndarray:
    """The pass rate in each of up to ``bins`` bins of x, from low x to high: x's distinct values split into
    ``bins`` runs of (nearly) equal length, so that samples with the same value (a grid's) share a bin."""
    values, which = np.unique(x, return_inverse=True)
    groups = np.array_split(np.arange(len(values)), min(bins, len(values)))
    return np.array([passed[np.isin(which, g)].mean() for g in groups])


def summarise(rows: list[dict], fields: list[str], worst_by: str = "margin") -> dict:
    """Success rate and its interval, the worst sample, the metrics' spread, and the parameters the pass rate
    depends on, strongest first.

    ``influence``: ``(field, spread, rates)`` with the pass rate in five bins across each parameter's range
    (:func:`pass_rate_by_bins`) and its spread, max − min: unlike a correlation it sees a failure at both
    ends of a range. The worst sample is the one with the smallest ``worst_by`` (the spec margin, failures
    first; ``worst_ties`` counts the samples as bad as it, itself included). Invalid samples (outside the physical range) are counted in ``invalid`` and left out of
    everything else: the rate is over the valid samples.
    """
    invalid = sum(not is_valid(r) for r in rows)
    rows = [r for r in rows if is_valid(r)]
    n = len(rows)
    ok = sum(bool(r["passed"]) for r in rows)
    lo, hi = wilson(ok, n)
    passed = np.array([float(bool(r["passed"])) for r in rows])
    influence = []
    for f in fields:
        x = np.array([r[f] for r in rows], float)
        rates = pass_rate_by_bins(x, passed) if n else np.array([])
        influence.append((f, float(np.ptp(rates)) if rates.size else 0.0, rates))
    influence.sort(key=lambda item: -item[1])

    def badness(r):
        v = r.get(worst_by, math.nan)
        v = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan
        return (not r["passed"], -v if math.isfinite(v) else math.inf)

    worst = max(rows, key=badness) if rows else None
    ties = sum(badness(r) == badness(worst) for r in rows) if rows else 0
    spread = {}
    for key in ("final_theta", "x_peak", "u_peak_commanded", "pendulum_peak", "cart_settling_time"):
        vals = np.array([r[key] for r in rows if isinstance(r.get(key), float) and math.isfinite(r[key])])
        if vals.size:
            spread[key] = (float(vals.min()), float(np.median(vals)), float(vals.max()))
    return {"samples": n, "passed": ok, "rate": ok / n if n else math.nan, "rate_ci95": (lo, hi),
            "worst": worst, "worst_ties": ties, "spread": spread, "influence": influence, "invalid": invalid,
            "fields": list(fields)}
