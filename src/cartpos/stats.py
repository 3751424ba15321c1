"""Summary statistics over many seeds: bootstrap intervals, IQM, fraction holding.

Every function here is pure: it takes an array whose first axis is the seeds (one value per
run, or one row per run) and returns numbers. Randomness (the bootstrap) comes only from a
:class:`numpy.random.Generator` built from a :class:`numpy.random.SeedSequence`, so the same
inputs and seed give the same interval, bit for bit.

Missing values (NaN) are dropped before any statistic is taken: a run for which a quantity is
undefined (for example a trajectory that never settles) does not count towards the median.
Functions say how they treat them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cartpos.errors import ParameterError

__all__ = [
    "bootstrap_ci",
    "fraction_holding",
    "iqm",
    "iqr",
    "summarize",
]


def _finite(values) -> np.ndarray:
    """Return the finite entries of ``values`` as a flat float array."""
    a = np.asarray(values, dtype=float).ravel()
    return a[np.isfinite(a)]


def bootstrap_ci(
    values,
    stat: Callable[[np.ndarray], float] = np.median,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap interval of a statistic over seeds.

    Parameters
    ----------
    values : array_like, shape (n,)
        One value per seed (any unit; the interval has the same unit). NaN entries are dropped.
    stat : callable, default numpy.median
        Statistic of a 1-D sample. It is called on arrays of shape ``(n_boot, n)`` with
        ``axis=1`` when it accepts an ``axis`` keyword (fast path), else row by row.
    n_boot : int, default 2000
        Number of bootstrap resamples (>= 1).
    confidence : float, default 0.95
        Two-sided coverage, in (0, 1).
    seed : int, default 0
        Seed of the resampling generator (``numpy.random.default_rng(SeedSequence(seed))``).

    Returns
    -------
    (float, float)
        ``(lo, hi)``: the ``(1 - confidence)/2`` and ``(1 + confidence)/2`` quantiles of the
        bootstrap distribution of ``stat``. ``(nan, nan)`` if no finite value is given; a
        single value ``c`` (or a constant sample) gives ``(c, c)``.

    Raises
    ------
    ParameterError
        If ``n_boot < 1`` or ``confidence`` is not in (0, 1).
    """
    if int(n_boot) < 1:
        raise ParameterError(f"n_boot must be >= 1, got {n_boot!r}")
    if not (0.0 < float(confidence) < 1.0):
        raise ParameterError(f"confidence must be in (0, 1), got {confidence!r}")
    a = _finite(values)
    if a.size == 0:
        return (float("nan"), float("nan"))
    if np.all(a == a[0]):
        c = float(stat(a))
        return (c, c)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    idx = rng.integers(0, a.size, size=(int(n_boot), a.size))
    samples = a[idx]
    try:
        boots = np.asarray(stat(samples, axis=1), dtype=float)
        if boots.shape != (int(n_boot),):
            raise TypeError
    except TypeError:
        boots = np.array([float(stat(row)) for row in samples])
    alpha = (1.0 - float(confidence)) / 2.0
    lo, hi = np.quantile(boots, [alpha, 1.0 - alpha])
    return (float(lo), float(hi))


def iqm(values, axis: int | None = None) -> float | np.ndarray:
    """Interquartile mean: the mean of the values between the 25th and 75th percentiles.

    The middle 50% is taken by sorted position, as in Agarwal et al. (2021): of ``n`` sorted
    values, those with rank in ``[floor(n/4), n - floor(n/4))`` are averaged. For ``n < 4`` this
    is the plain mean. NaN entries are dropped (1-D) or make the slice NaN-aware (``axis``).

    Parameters
    ----------
    values : array_like
        Values (one per seed along ``axis``).
    axis : int or None, default None
        Axis over which to average; ``None`` flattens.

    Returns
    -------
    float or numpy.ndarray
        The IQM (``nan`` when no finite value).
    """
    a = np.asarray(values, dtype=float)
    if axis is None:
        f = np.sort(_finite(a))
        if f.size == 0:
            return float("nan")
        k = f.size // 4
        return float(np.mean(f[k : f.size - k]))
    return np.apply_along_axis(lambda row: iqm(row), axis, a)


def iqr(values) -> tuple[float, float]:
    """Return the 25th and 75th percentiles of the finite values (``(nan, nan)`` if none)."""
    f = _finite(values)
    if f.size == 0:
        return (float("nan"), float("nan"))
    q1, q3 = np.quantile(f, [0.25, 0.75])
    return (float(q1), float(q3))


def fraction_holding(holds) -> float:
    """Fraction of seeds for which a statement holds.

    Parameters
    ----------
    holds : array_like of bool (or 0/1, NaN for "undefined")
        One entry per seed. NaN entries count as not holding (the statement could not be
        checked on that run, so it did not hold there).

    Returns
    -------
    float
        In [0, 1]; ``nan`` for an empty input.
    """
    a = np.asarray(holds, dtype=float).ravel()
    if a.size == 0:
        return float("nan")
    return float(np.mean(np.where(np.isfinite(a), a != 0, False)))


def summarize(
    values,
    stat: Callable[[np.ndarray], float] = np.median,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> dict[str, float | int]:
    """Median (or ``stat``), bootstrap interval, IQM and count of finite values.

    Returns
    -------
    dict
        ``{"median", "ci_low", "ci_high", "iqm", "n"}``; ``median`` holds ``stat`` of the
        finite values (``nan`` if none).
    """
    f = _finite(values)
    lo, hi = bootstrap_ci(f, stat=stat, n_boot=n_boot, confidence=confidence, seed=seed)
    return {
        "median": float(stat(f)) if f.size else float("nan"),
        "ci_low": lo,
        "ci_high": hi,
        "iqm": iqm(f),
        "n": int(f.size),
    }
