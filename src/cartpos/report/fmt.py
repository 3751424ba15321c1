"""Number formatting shared by the report's markdown writers."""

from __future__ import annotations

import math

import numpy as np

from cartpos.stats import bootstrap_ci


def fmt(x, digits: int = 4) -> str:
    """Format a number compactly (``digits`` significant digits); None/NaN/inf as a dash."""
    if x is None:
        return "–"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (list, tuple)):
        return ", ".join(fmt(v, digits) for v in x)
    try:
        f = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(f):
        return "–"
    if f == int(f) and abs(f) < 1e12:
        return str(int(f))
    whole = len(str(int(abs(f)))) if abs(f) >= 1 else 0
    return f"{f:.{max(digits, whole)}g}"


def pct(x) -> str:
    """Format a fraction in [0, 1] as a percentage."""
    if x is None or not np.isfinite(x):
        return "–"
    return f"{100 * float(x):.0f}%"


def med_ci(summary: dict) -> str:
    """``median [lo, hi]`` from a dict with ``median``, ``ci_low``, ``ci_high``."""
    if summary.get("median") is None:
        return "–"
    lo, hi = summary.get("ci_low"), summary.get("ci_high")
    if lo is None or hi is None or lo == hi == summary["median"]:
        return fmt(summary["median"])
    return f"{fmt(summary['median'])} [{fmt(lo)}, {fmt(hi)}]"


def med_ci_values(values, seed: int = 0) -> str:
    """``median [lo, hi]`` of the finite entries of ``values`` (95% bootstrap)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return "–"
    lo, hi = bootstrap_ci(v, seed=seed)
    return med_ci({"median": float(np.median(v)), "ci_low": lo, "ci_high": hi})
