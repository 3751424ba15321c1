"""Summaries of many runs: the median of each metric with a distribution-free 95% interval.

Used by ``cartpos train --seeds``, where the number of runs may be large (10^5 and more): the
interval of a median is the exact binomial (order-statistic) interval
(:func:`cartpos.stats.binomial_median`, through :func:`scipy.stats.quantile_test`), which
needs no resampling, so it costs one sort whatever the number of runs and draws no random
numbers. Its coverage is at least the confidence level; with fewer than 6 finite values no
interval reaches 95% and none is given.
"""

from __future__ import annotations

import numpy as np

from cartpos import criteria

CONFIDENCE = 0.95
"""Two-sided confidence of the intervals."""

def _greedy(metric: str) -> tuple[str, str]:
    c = criteria.BY_METRIC[metric]
    unit = "" if c.unit == "reward" else c.unit
    return (f"greedy rollout: {c.label.removeprefix('greedy ')}", unit)


SUMMARY_METRICS: dict[str, tuple[str, str]] = {
    "final_average_reward": ("average reward of the last sample", ""),
    "converged_after": ("samples until the learning curve stays final", "samples"),
    "total_reward": _greedy("total_reward"),
    "settle_step": _greedy("settle_step"),
    "steady_start": _greedy("steady_start"),
    "steady_width": _greedy("steady_width"),
    "distance_to_target": _greedy("distance_to_target"),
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
    from cartpos.stats import binomial_median

    e = binomial_median(values, confidence=confidence)
    return {"median": e.value, "ci_low": e.low, "ci_high": e.high, "runs": e.n}


def summarize_runs(table: dict[str, np.ndarray]) -> dict[str, dict]:
    """Summarise every metric of :data:`SUMMARY_METRICS` found in ``table`` (one value a run).

    NaN marks a run on which the metric is undefined; ``runs`` counts the others.
    """
    out = {}
    for name, (label, unit) in SUMMARY_METRICS.items():
        if name in table:
            out[name] = {**median_interval(table[name]), "label": label, "unit": unit}
    return out
