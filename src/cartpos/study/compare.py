"""Statistics for comparing arms: point estimates, stratified bootstrap intervals, P(X > Y).

Every function takes, per arm, a list of 1-D arrays: one per stratum (the runs of one arm in
one stratum, one value per seed). The bootstrap is :func:`scipy.stats.bootstrap` with one
sample per stratum and ``paired=False``: each stratum is resampled on its own, which is the
stratified bootstrap of Agarwal et al. (2021, rliable). The IQM is
:func:`scipy.stats.trim_mean` with a quarter cut from each end. Resampling draws from a
:class:`numpy.random.Generator` seeded with a :class:`numpy.random.SeedSequence`, so the same
values and seed give the same interval, bit for bit.

NaN values (a quantity undefined on a run) are dropped before any statistic is taken.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy import stats

N_BOOT = 1000
"""Bootstrap resamples per interval."""

CONFIDENCE = 0.95
"""Coverage of the intervals."""

BATCH = 250
"""Resamples evaluated at once (bounds memory: ``BATCH x runs`` floats per stratum)."""


def median(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Median along ``axis``."""
    return np.median(x, axis=axis)


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean along ``axis``: :func:`scipy.stats.trim_mean` cutting 25% per end."""
    return stats.trim_mean(x, 0.25, axis=axis)


def mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Mean along ``axis`` (for shares of 0/1 values)."""
    return np.mean(x, axis=axis)


STATISTICS: dict[str, Callable] = {"median": median, "iqm": iqm, "mean": mean}
"""Aggregates by name."""


def _clean(strata: Sequence) -> list[np.ndarray]:
    out = []
    for s in strata:
        a = np.asarray(s, dtype=float).ravel()
        a = a[~np.isnan(a)]
        if a.size:
            out.append(a)
    return out


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(int(seed)))


def interval(strata: Sequence, stat: str = "median", seed: int = 0, n_boot: int = N_BOOT,
             confidence: float = CONFIDENCE) -> dict:
    """Aggregate ``stat`` over all runs of every stratum, with a stratified bootstrap interval.

    Parameters
    ----------
    strata : sequence of array_like
        One array of per-run values per stratum.
    stat : {"median", "iqm", "mean"}
    seed : int
        Seed of the resampling.

    Returns
    -------
    dict
        ``value``, ``low``, ``high`` (``None`` where undefined: no finite value; the interval
        also when a stratum has fewer than two runs) and ``n`` (values used).
    """
    fn = STATISTICS[stat]
    data = _clean(strata)
    n = int(sum(a.size for a in data))
    if not n:
        return {"value": None, "low": None, "high": None, "n": 0}
    pooled = np.concatenate(data)
    value = float(fn(pooled))
    if np.all(pooled == pooled[0]):
        return {"value": value, "low": value, "high": value, "n": n}
    if min(a.size for a in data) < 2:
        return {"value": value, "low": None, "high": None, "n": n}

    def pooled_stat(*xs, axis=-1):
        return fn(np.concatenate(xs, axis=axis), axis=axis)

    res = stats.bootstrap(tuple(data), pooled_stat, n_resamples=n_boot, vectorized=True,
                          paired=False, confidence_level=confidence, method="percentile",
                          batch=BATCH, rng=_rng(seed))
    lo, hi = res.confidence_interval
    return {"value": value, "low": float(lo), "high": float(hi), "n": n}


def _codes(x: Sequence, y: Sequence, lower_is_better: bool):
    """Integer codes of every value in the sorted union (ties share a code)."""
    union = np.unique(np.concatenate([*x, *y]))
    cx = [np.searchsorted(union, a).astype(float) for a in x]
    cy = [np.searchsorted(union, a).astype(float) for a in y]
    if lower_is_better:
        top = union.size - 1
        cx = [top - a for a in cx]
        cy = [top - a for a in cy]
    return cx, cy, union.size


def _beats(cx: np.ndarray, cy: np.ndarray, u: int) -> np.ndarray:
    """``P(X > Y) + P(X = Y) / 2`` along the last axis, from integer codes in ``[0, u)``."""
    lead = cx.shape[:-1]
    n, m = cx.shape[-1], cy.shape[-1]
    b = int(np.prod(lead)) if lead else 1
    off = (np.arange(b, dtype=np.intp) * u)[:, None]
    hx = np.bincount((cx.reshape(b, n).astype(np.intp) + off).ravel(), minlength=b * u)
    hy = np.bincount((cy.reshape(b, m).astype(np.intp) + off).ravel(), minlength=b * u)
    hx, hy = hx.reshape(b, u), hy.reshape(b, u)
    below = np.cumsum(hy, axis=1) - hy
    wins = (hx * (below + 0.5 * hy)).sum(axis=1)
    return (wins / (n * m)).reshape(lead)


def probability_of_improvement(x_strata: Sequence, y_strata: Sequence, *,
                               lower_is_better: bool = False, seed: int = 0,
                               n_boot: int = N_BOOT, confidence: float = CONFIDENCE) -> dict:
    """Probability that a run of arm X does better than a run of arm Y, with an interval.

    Per stratum, ``P(X better than Y) + P(X = Y) / 2`` (the Mann-Whitney U statistic over
    ``n m``), averaged over the strata both arms have (rliable's "probability of
    improvement"). Strata are paired by position; ``+inf`` counts as worst when
    ``lower_is_better`` (and best otherwise).

    Returns
    -------
    dict
        ``value``, ``low``, ``high`` (``None`` where undefined) and ``strata`` used.
    """
    pairs = [(np.asarray(a, float), np.asarray(b, float)) for a, b in zip(x_strata, y_strata,
                                                                           strict=True)]
    pairs = [(a[~np.isnan(a)], b[~np.isnan(b)]) for a, b in pairs]
    pairs = [(a, b) for a, b in pairs if a.size and b.size]
    if not pairs:
        return {"value": None, "low": None, "high": None, "strata": 0}
    cx, cy, u = _codes([a for a, _ in pairs], [b for _, b in pairs], lower_is_better)
    k = len(pairs)

    def stat(*codes, axis=-1):
        assert axis == -1
        return np.mean([_beats(codes[j], codes[k + j], u) for j in range(k)], axis=0)

    value = float(stat(*cx, *cy))
    if min(min(a.size, b.size) for a, b in pairs) < 2:
        return {"value": value, "low": None, "high": None, "strata": k}
    res = stats.bootstrap((*cx, *cy), stat, n_resamples=n_boot, vectorized=True, paired=False,
                          confidence_level=confidence, method="percentile", batch=BATCH,
                          rng=_rng(seed))
    lo, hi = res.confidence_interval
    return {"value": value, "low": float(lo), "high": float(hi), "strata": k}


def profile(strata: Sequence, taus: np.ndarray) -> np.ndarray:
    """Performance profile: the share of runs with a value at most ``tau``, for each ``tau``.

    Strata weigh equally (the mean over strata of each stratum's share); NaN counts as never.
    """
    taus = np.asarray(taus, dtype=float)
    shares = []
    for s in strata:
        a = np.asarray(s, dtype=float).ravel()
        if not a.size:
            continue
        a = np.where(np.isnan(a), np.inf, a)
        shares.append((a[:, None] <= taus[None, :]).mean(axis=0))
    return np.mean(shares, axis=0) if shares else np.full(taus.shape, np.nan)


def curve_band(strata: Sequence, seed: int = 0, n_boot: int = 200,
               confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median learning curve over runs with a pointwise stratified bootstrap band.

    Parameters
    ----------
    strata : sequence of array_like, each ``(runs, samples)``

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, numpy.ndarray)
        Median, low and high per sample (the band is the median's when every stratum has at
        least two runs, else the band collapses onto the median).
    """
    data = [np.asarray(s, dtype=float) for s in strata if np.asarray(s).shape[0]]
    pooled = np.concatenate(data, axis=0)
    med = np.median(pooled, axis=0)
    if min(a.shape[0] for a in data) < 2 or np.all(pooled == pooled[:1]):
        return med, med.copy(), med.copy()

    def stat(*xs, axis=-1):
        return np.median(np.concatenate(xs, axis=axis), axis=axis)

    res = stats.bootstrap(tuple(data), stat, n_resamples=n_boot, vectorized=True, paired=False,
                          confidence_level=confidence, method="percentile", axis=0, batch=20,
                          rng=_rng(seed))
    lo, hi = res.confidence_interval
    return med, np.asarray(lo, float), np.asarray(hi, float)
