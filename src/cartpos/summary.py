"""Summaries of many runs: the median of each metric with a distribution-free 95% interval.

Used by ``cartpos train --seeds``, where the number of runs may be large (10^5 and more): the
interval of a median is the exact binomial (order-statistic) interval of
:func:`scipy.stats.quantile_test`, which needs no resampling, so it costs one sort whatever
the number of runs and draws no random numbers. Its coverage is at least the confidence
level; with fewer than 6 finite values no interval reaches 95% and none is given.
"""

from __future__ import annotations

import numpy as np

CONFIDENCE = 0.95
"""Two-sided confidence of the intervals."""

SUMMARY_METRICS: dict[str, tuple[str, str]] = {
    "final_average_reward": ("average reward of the last sample", ""),
    "converged_after": ("samples until the learning curve stays final", "samples"),
    "total_reward": ("greedy rollout: total reward", ""),
    "settle_step": ("greedy rollout: steps until it stays within r ± 1 m", "steps"),
    "steady_start": ("greedy rollout: steps until steady state", "steps"),
    "steady_width": ("greedy rollout: steady-state width", "m"),
    "distance_to_target": ("greedy rollout: steady state's distance to r", "m"),
    "n_states": ("Q-table states", ""),
}
"""Per-run metrics summarised, with their label and unit (``""``: reward units)."""


def median_interval(values, confidence: float = CONFIDENCE) -> dict:
    """Median, its distribution-free interval and the count of the finite ``values``.

    Returns
    -------
    dict
        ``median``, ``ci_low``, ``ci_high`` (``None`` when undefined) and ``runs`` (how many
        values were finite: a metric can be undefined for a run, e.g. no steady state).
    """
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    out: dict = {"median": None, "ci_low": None, "ci_high": None, "runs": int(a.size)}
    if a.size == 0:
        return out
    from scipy import stats  # imported here: it takes a second, and most commands never need it

    med = float(np.median(a))
    out["median"] = med
    ci = stats.quantile_test(a, q=med, p=0.5).confidence_interval(confidence)
    if np.isfinite(ci.low) and np.isfinite(ci.high):
        out["ci_low"], out["ci_high"] = float(ci.low), float(ci.high)
    return out


def summarize_runs(table: dict[str, np.ndarray]) -> dict[str, dict]:
    """Summarise every metric of :data:`SUMMARY_METRICS` found in ``table`` (one value a run).

    NaN marks a run on which the metric is undefined; ``runs`` counts the others.
    """
    out = {}
    for name, (label, unit) in SUMMARY_METRICS.items():
        if name in table:
            out[name] = {**median_interval(table[name]), "label": label, "unit": unit}
    return out
