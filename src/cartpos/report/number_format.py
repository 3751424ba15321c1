"""Number formatting shared by the report's markdown writers.

One way to print an estimate: :func:`estimate_text` (``value [low, high]``, or
``value (exact: all N runs equal)``); :func:`med_ci` and :func:`med_ci_values` are its forms
for the ``median``/``ci_low``/``ci_high`` dicts of the paper's tables.
"""

from __future__ import annotations

import math

import numpy as np

from cartpos.analysis.stats import Estimate, percentile_bootstrap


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


def pct_end(x) -> str:
    """A fraction as a percentage, with one decimal within 10% of 0 or 1 (``1.8%``, ``98.2%``).

    For the ends of a share's interval, where a whole percent would hide that 0 of 200 is
    bounded by 1.8%, not 2%.
    """
    if x is None or not np.isfinite(x):
        return "–"
    f = float(x)
    return f"{100 * f:.1f}%" if 0 < f < 0.1 or 0.9 < f < 1 else f"{100 * f:.0f}%"


def share_text(e: Estimate | dict | None) -> str:
    """A share and its interval: ``0% [0%, 1.8%]`` (:func:`pct` and :func:`pct_end`)."""
    if e is None:
        return "–"
    if isinstance(e, Estimate):
        e = e.to_dict()
    if e.get("value") is None:
        return "–"
    if e.get("low") is None or e.get("high") is None:
        return pct(e["value"])
    return f"{pct(e['value'])} [{pct_end(e['low'])}, {pct_end(e['high'])}]"


def estimate_text(e: Estimate | dict | None, form=fmt, *, exact_words: bool = False) -> str:
    """``value [low, high]`` of a :class:`~cartpos.analysis.stats.Estimate` or its dict, or a dash.

    An exact estimate (every run has a value and all are equal, the dict's ``exact``) prints
    the value alone, or with ``exact_words`` as ``value (exact: all N runs equal)``; any other
    interval prints its ends, a zero-width one too (``5 [5, 5]``), so that it never reads
    like "every run equal". A dict without ``exact`` (the paper's tables) prints a zero-width
    interval as its value alone, as before.
    """
    if e is None:
        return "–"
    if isinstance(e, Estimate):
        e = e.to_dict()
    v, lo, hi = e.get("value"), e.get("low"), e.get("high")
    if v is None:
        return "–"
    if lo is None or hi is None:
        return form(v)
    if e.get("exact", lo == hi == v) and lo == hi == v:
        n = e.get("n")
        return f"{form(v)} (exact: all {n} runs equal)" if exact_words and n else form(v)
    return f"{form(v)} [{form(lo)}, {form(hi)}]"


def med_ci(summary: dict) -> str:
    """``median [lo, hi]`` from a dict with ``median``, ``ci_low``, ``ci_high``."""
    if summary.get("median") is None:
        return "–"
    return estimate_text({"value": summary["median"], "low": summary.get("ci_low"),
                          "high": summary.get("ci_high")})


def med_ci_values(values, seed: int = 0) -> str:
    """``median [lo, hi]`` of the finite entries of ``values`` (95% percentile bootstrap)."""
    return estimate_text(percentile_bootstrap(values, "median", seed=seed))
