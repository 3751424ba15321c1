"""Statistics over many runs: the one module every report, table and claim uses.

Shaped like rliable (Agarwal et al., 2021, "Deep Reinforcement Learning at the Edge of the
Statistical Precipice"): pure functions over one array of per-run values (``(runs,)``) or one
array per stratum (a stratum is a task: the runs of one arm in one cell), returning one small
result type, :class:`Estimate`.

Point estimates
    :func:`median`, :func:`iqm` (interquartile mean: :func:`scipy.stats.trim_mean` cutting 25%
    per end, i.e. the mean of the values of sorted rank ``[floor(n/4), n - floor(n/4))``) and
    :func:`mean`; by name in :data:`STATISTICS`.
Intervals (:func:`estimate` picks one by ``method``)
    ``"stratified"``: :func:`stratified_bootstrap`, :func:`scipy.stats.bootstrap` with one
    sample per stratum (each stratum resampled on its own), percentile method, 1000 resamples;
    over several strata the aggregates are rliable's (the median: of the per-stratum means).
    ``"percentile"``: :func:`percentile_bootstrap`, the one-sample percentile bootstrap of the
    paper's claims (2000 resamples, the quantiles of the resampled statistic by
    :func:`numpy.quantile`); kept bit for bit, since ``claims.json`` is built from it.
    ``"binomial"``: :func:`binomial_median`, the distribution-free order-statistic interval of a
    median (:func:`scipy.stats.quantile_test`'s, ranks by :func:`median_order_bounds` without
    importing scipy.stats), which draws nothing and costs one sort.
    Shares (``stat="share"``): :func:`binomial_share`, the Clopper-Pearson interval, for every
    share of runs (0 of 200 has an upper end of 1.83%, not 0).
    Every bootstrap goes through one core: :func:`resample_distribution` (scipy's
    resamples, bit for bit), :func:`percentile_ends` and the guards of ``_interval``;
    :func:`resamples_for` sizes one for a small level (a Holm level).
Comparisons
    :func:`probability_of_improvement` (``P(X > Y) + P(X = Y)/2`` per stratum, averaged over
    strata, with a stratified bootstrap interval), :func:`rank_test` (its p-value without
    resampling, ties corrected, over strata), :func:`iqm_difference`, :func:`holm`,
    :func:`seeds_for_power` (from the stratified variance), :func:`ranking` (by the statistic
    shown), :func:`constant_value` ("exact" only when every run has a value and all agree)
    and :func:`performance_profile`.

Randomness (the bootstrap) comes only from a :class:`numpy.random.Generator` built from a
:class:`numpy.random.SeedSequence` of the ``seed`` argument: the same values and seed give the
same interval, bit for bit. NaN values (a quantity undefined on a run) are dropped before any
statistic; each function says how it treats infinities.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cartpos.errors import ParameterError

N_BOOT = 1000
"""Resamples of a stratified bootstrap interval (study reports)."""

N_BOOT_PERCENTILE = 2000
"""Resamples of the one-sample percentile bootstrap (the paper's claims and tables)."""

CONFIDENCE = 0.95
"""Two-sided coverage of every interval unless told otherwise."""

BATCH = 250
"""Resamples evaluated at once in scipy's bootstrap (bounds memory: ``BATCH x runs``)."""

__all__ = [
    "CONFIDENCE",
    "N_BOOT",
    "N_BOOT_PERCENTILE",
    "STATISTICS",
    "TAIL_RESAMPLES",
    "Estimate",
    "RankTest",
    "binomial_median",
    "binomial_share",
    "bootstrap_ci",
    "bootstrap_pvalue",
    "constant_value",
    "curve_band",
    "estimate",
    "finite",
    "fraction_holding",
    "holm",
    "holm_levels",
    "iqm",
    "iqm_difference",
    "iqr",
    "mean",
    "median",
    "median_ci",
    "median_order_bounds",
    "percentile_bootstrap",
    "performance_profile",
    "poi_distribution",
    "probability_of_improvement",
    "rank_test",
    "ranking",
    "resamples_for",
    "seeds_for_power",
    "stratified_bootstrap",
    "summarize",
]


@dataclass(frozen=True)
class Estimate:
    """A statistic over runs with its interval.

    Attributes
    ----------
    value : float or None
        The statistic (``None``: no finite value).
    low, high : float or None
        The interval (``None``: undefined, e.g. a stratum of one run). Equal to ``value``
        when every run has the same value (see :attr:`exact`); a zero-width interval of
        runs that are *not* all equal is possible (a bootstrap whose resamples all give the
        same statistic) and is not exact.
    n : int
        Values used (for a probability of improvement: strata used).
    method : str
        How the interval was made, in words (e.g. ``"stratified bootstrap, 1000 resamples"``).
    confidence : float
        Two-sided coverage of the interval.
    constant : bool
        Every run has a value (:attr:`missing` is 0) and all values are equal, so the
        statistic is known without error.
    missing : int
        Runs without a value (NaN, or non-finite where the method drops those), left out.
    """

    value: float | None
    low: float | None
    high: float | None
    n: int
    method: str
    confidence: float = CONFIDENCE
    constant: bool = False
    missing: int = 0

    @property
    def exact(self) -> bool:
        """True when every run has a value and all are equal (:attr:`constant`)."""
        return self.constant and self.value is not None

    @property
    def has_interval(self) -> bool:
        """True when both ends of the interval are known."""
        return self.low is not None and self.high is not None

    def holds(self, x: float) -> bool:
        """Whether ``x`` lies in the closed interval (False when it is undefined)."""
        return self.has_interval and self.low <= x <= self.high

    def to_dict(self) -> dict:
        """JSON-ready ``{"value", "low", "high", "n", "method", "exact", "missing"}``."""
        return {"value": self.value, "low": self.low, "high": self.high, "n": self.n,
                "method": self.method, "exact": self.exact, "missing": self.missing}


# ------------------------------------------------------------------------ point estimates
def finite(values) -> np.ndarray:
    """The finite entries of ``values`` as a flat float array."""
    a = np.asarray(values, dtype=float).ravel()
    return a[np.isfinite(a)]


def _not_nan(values) -> np.ndarray:
    a = np.asarray(values, dtype=float).ravel()
    return a[~np.isnan(a)]


def median(x, axis: int | None = None):
    """Median: of the non-NaN values (``axis=None``, ``nan`` if none), or along ``axis``."""
    if axis is None:
        a = _not_nan(x)
        return float(np.median(a)) if a.size else float("nan")
    return np.median(x, axis=axis)


def iqm(x, axis: int | None = None):
    """Interquartile mean (Agarwal et al. 2021): :func:`scipy.stats.trim_mean`, 25% per end.

    Of ``n`` sorted values, those with rank in ``[floor(n/4), n - floor(n/4))`` are averaged;
    for ``n < 4`` this is the plain mean. With ``axis=None`` NaN values are dropped (``nan``
    if none is left); along an ``axis`` the array is used as it is.
    """
    if axis is None:
        a = _not_nan(x)
        return float(_trim_mean(a, 0)) if a.size else float("nan")
    return _trim_mean(np.asarray(x, dtype=float), axis)


def mean(x, axis: int | None = None):
    """Mean (of 0/1 values: a share); NaN dropped with ``axis=None``."""
    if axis is None:
        a = _not_nan(x)
        return float(np.mean(a)) if a.size else float("nan")
    return np.mean(x, axis=axis)


STATISTICS: dict[str, Callable] = {"median": median, "iqm": iqm, "mean": mean}
"""Aggregates by name: each ``f(x, axis=None)``."""


def _stat_fn(stat) -> Callable:
    if callable(stat):
        return stat
    try:
        return STATISTICS[stat]
    except KeyError:
        raise ParameterError(f"statistic must be one of {sorted(STATISTICS)}, got {stat!r}") \
            from None


def _check(n_boot: int, confidence: float) -> None:
    if int(n_boot) < 1:
        raise ParameterError(f"n_boot must be >= 1, got {n_boot!r}")
    if not (0.0 < float(confidence) < 1.0):
        raise ParameterError(f"confidence must be in (0, 1), got {confidence!r}")


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(int(seed)))


# ------------------------------------------------------------------------- bootstrap core
CHUNK_VALUES = 1 << 20
"""Resampled values held at once per sample by :func:`resample_distribution` (memory bound:
about 8 MiB per sample and array; the statistic is evaluated on that many rows at once)."""


def _trim_mean(a: np.ndarray, axis: int) -> np.ndarray:
    """:func:`scipy.stats.trim_mean` ``(a, 0.25, axis)`` of a float array, without its wrapper.

    The same operations as scipy's (:func:`numpy.partition` at the two cuts, the mean of
    the slice between them), so the same bits; the wrapper's checks cost more than the
    statistic on the small batches of a bootstrap.
    """
    nobs = a.shape[axis]
    if nobs == 0 or np.isnan(a).any():
        from scipy import stats

        return stats.trim_mean(a, 0.25, axis=axis)
    low = int(0.25 * nobs)
    high = nobs - low
    part = np.partition(a, (low, high - 1), axis)
    sl = [slice(None)] * part.ndim
    sl[axis] = slice(low, high)
    return np.mean(part[tuple(sl)], axis=axis)


def resample_distribution(samples: Sequence[np.ndarray], statistic: Callable, *, n_boot: int,
                          seed: int, batch: int = BATCH) -> np.ndarray:
    """The bootstrap distribution of ``statistic``: the one resampling of every interval.

    The resamples of :func:`scipy.stats.bootstrap` (unpaired, ``vectorized=True``,
    ``rng`` from ``seed``), bit for bit: per batch of ``batch`` resamples, one
    ``rng.integers(0, n, (b, n))`` per sample in order, so the same seed draws the same
    indices. The statistic is then evaluated on many batches at once (up to
    :data:`CHUNK_VALUES` values per sample), which gives each resample the same value as
    scipy's batch by batch as long as ``statistic`` reduces each resample on its own (every
    statistic of this module does); what is saved is scipy's per-batch overhead.

    Parameters
    ----------
    samples : sequence of numpy.ndarray
        Each resampled along its last axis (any leading axes are kept).
    statistic : callable
        ``statistic(*resamples, axis=-1)``, resamples of shape ``(..., rows, n)``.
    n_boot : int
        Resamples (>= 1).
    seed : int
        Seed of the :class:`numpy.random.SeedSequence` of the generator.
    batch : int
        Resamples per draw (scipy's ``batch``; changing it changes the draws).

    Returns
    -------
    numpy.ndarray
        Shape ``(..., n_boot)``: the statistic of each resample.
    """
    rng = _rng(seed)
    n_boot, batch = int(n_boot), int(batch)
    samples = [np.asarray(x) for x in samples]
    sizes = [x.shape[-1] for x in samples]
    width = max(sum(int(np.prod(x.shape)) for x in samples), 1)
    rows = max(batch, (CHUNK_VALUES // width) // batch * batch)
    parts = []
    for start in range(0, n_boot, rows):
        stop = min(n_boot, start + rows)
        idx = [np.empty((stop - start, n), dtype=np.int64) for n in sizes]
        for k in range(start, stop, batch):  # scipy's batches: k is a multiple of batch
            b = min(batch, n_boot - k)
            for j, n in enumerate(sizes):
                idx[j][k - start:k - start + b] = rng.integers(0, n, size=(b, n),
                                                               dtype="int64")
        parts.append(np.asarray(statistic(*[x[..., i] for x, i in zip(samples, idx,
                                                                     strict=True)],
                                          axis=-1)))
    return np.concatenate(parts, axis=-1)


def percentile_ends(distribution: np.ndarray, confidence: float, *,
                    quantile: str = "scipy") -> tuple:
    """The ``(1 - confidence)/2`` and ``(1 + confidence)/2`` quantiles of a distribution.

    ``quantile="scipy"``: :func:`scipy.stats.quantile` as :func:`scipy.stats.bootstrap`
    takes them (its percentile method, same bits); ``"numpy"``: :func:`numpy.quantile`
    (linear), the claims' (:func:`percentile_bootstrap`). Along the last axis.
    """
    d = np.asarray(distribution, dtype=float)
    alpha = (1.0 - float(confidence)) / 2.0
    if quantile == "numpy":
        lo, hi = np.quantile(d, [alpha, 1.0 - alpha], axis=-1)
        return lo, hi
    from scipy import stats

    a = np.asarray(alpha, dtype=d.dtype)
    ci = stats.quantile(d, np.stack((a, 1 - a), axis=-1), axis=-1)
    return ci[..., 0], ci[..., 1]


def _interval(samples: Sequence[np.ndarray], statistic: Callable, value: float, *,
              constant: bool, n: int, missing: int, method: str, n_boot: int,
              confidence: float, seed: int, finite_only: bool = False) -> Estimate:
    """``value`` with the bootstrap interval of ``statistic`` over ``samples``: the guards.

    ``constant`` (the caller's test that every resample gives ``value``) gives
    ``low = high = value`` without resampling, :attr:`Estimate.constant` when nothing is
    missing; a sample of fewer than two values (or, with ``finite_only``, a non-finite value)
    gives no interval; otherwise :func:`resample_distribution` and :func:`percentile_ends`.
    """
    if constant:
        return Estimate(value, value, value, n, method, confidence, constant=not missing,
                        missing=missing)
    if min(a.size for a in samples) < 2 or (
            finite_only and not all(np.all(np.isfinite(a)) for a in samples)):
        return Estimate(value, None, None, n, method, confidence, missing=missing)
    lo, hi = percentile_ends(resample_distribution(samples, statistic, n_boot=n_boot,
                                                   seed=seed), confidence)
    return Estimate(value, float(lo), float(hi), n, method, confidence, missing=missing)


# ------------------------------------------------------------------------------ intervals
def percentile_bootstrap(values, stat="median", *, n_boot: int = N_BOOT_PERCENTILE,
                         confidence: float = CONFIDENCE, seed: int = 0) -> Estimate:
    """One-sample percentile bootstrap of ``stat`` over the finite ``values``.

    ``n_boot`` resamples of all the values are drawn at once
    (``rng.integers(0, n, (n_boot, n))``); the interval is the ``(1 - confidence)/2`` and
    ``(1 + confidence)/2`` quantiles (:func:`numpy.quantile`, linear) of the resampled
    statistic. This is the interval of the paper's claims; it is kept exactly as it was so that
    ``claims.json`` does not change (scipy's percentile differs in the last bits).

    Parameters
    ----------
    values : array_like, shape (runs,)
        One value per run (any unit; the interval has the same unit). Non-finite dropped
        (counted in :attr:`Estimate.missing`).
    stat : str or callable
        A name of :data:`STATISTICS` or a callable of a 1-D array; it is called on the
        ``(n_boot, n)`` resamples with ``axis=1`` when it accepts it, else row by row.
    n_boot : int
        Resamples (>= 1).
    confidence : float
        In (0, 1).
    seed : int
        Seed of the resampling.

    Returns
    -------
    Estimate
        ``value`` = ``stat`` of the finite values (``None`` if none); a constant sample gives
        ``low = high = value``.

    Raises
    ------
    ParameterError
        If ``n_boot < 1`` or ``confidence`` is not in (0, 1).
    """
    _check(n_boot, confidence)
    fn = np.median if stat == "median" else (np.mean if stat == "mean" else _stat_fn(stat))
    method = f"percentile bootstrap, {int(n_boot)} resamples"
    size = np.asarray(values, dtype=float).size
    a = finite(values)
    missing = int(size - a.size)
    if a.size == 0:
        return Estimate(None, None, None, 0, method, confidence, missing=missing)
    value = float(fn(a))
    if np.all(a == a[0]):
        c = float(fn(a))
        return Estimate(value, c, c, int(a.size), method, confidence, constant=not missing,
                        missing=missing)
    def vectorized(x, axis=-1):
        try:
            boots = np.asarray(fn(x, axis=axis), dtype=float)
            if boots.shape != x.shape[:-1]:
                raise TypeError
        except TypeError:
            boots = np.array([float(fn(row)) for row in x])
        return boots

    # one draw of all resamples (batch = n_boot) and numpy's quantiles: the claims' interval
    boots = resample_distribution([a], vectorized, n_boot=n_boot, seed=seed, batch=n_boot)
    lo, hi = percentile_ends(boots, confidence, quantile="numpy")
    return Estimate(value, float(lo), float(hi), int(a.size), method, confidence,
                    missing=missing)


def _clean(strata: Sequence) -> tuple[list[np.ndarray], int]:
    """The non-NaN values of each non-empty stratum, and how many NaN were dropped."""
    out, missing = [], 0
    for s in strata:
        raw = np.asarray(s, dtype=float).ravel()
        a = raw[~np.isnan(raw)]
        missing += int(raw.size - a.size)
        if a.size:
            out.append(a)
    return out, missing


def _across(stat, k: int) -> tuple[Callable, str]:
    """The aggregate of ``k`` strata for ``stat`` (``f(*strata, axis)``) and its words.

    As rliable (Agarwal et al. 2021): the IQM (and any callable) of all runs pooled; the
    median and the mean of the per-stratum means when there is more than one stratum (a
    pooled median is a run's value that the strata's sizes pick, not an aggregate of tasks).
    """
    fn = _stat_fn(stat)
    if k > 1 and stat in ("median", "mean"):
        outer = np.median if stat == "median" else np.mean

        def of_means(*xs, axis=-1):
            return outer(np.stack([np.mean(x, axis=axis) for x in xs], axis=0), axis=0)

        return of_means, f"{stat} of the {k} per-stratum means"
    if k == 1:
        return (lambda x, axis=-1: fn(x, axis=axis)), ""

    def pooled(*xs, axis=-1):
        return fn(np.concatenate(xs, axis=axis), axis=axis)

    return pooled, f"over the {k} strata's runs pooled"


def stratified_bootstrap(strata: Sequence, stat="median", *, n_boot: int = N_BOOT,
                         confidence: float = CONFIDENCE, seed: int = 0) -> Estimate:
    """``stat`` of one stratum's runs, or its aggregate over strata, with a stratified interval.

    :func:`scipy.stats.bootstrap` with one sample per stratum and ``paired=False``: each
    stratum is resampled on its own (Agarwal et al. 2021), percentile method. Give it the
    values of ONE stratum (``[values]``) for a per-task interval, or several strata of
    *normalized* scores for an aggregate: raw scores of tasks with different scales are never
    to be pooled. Over several strata the aggregates are rliable's: ``"median"`` is the median
    of the per-stratum means (``aggregate_median``), ``"mean"`` the mean of the per-stratum
    means, ``"iqm"`` the IQM of all runs pooled.

    Parameters
    ----------
    strata : sequence of array_like
        One array of per-run values per stratum (NaN dropped and counted in
        :attr:`Estimate.missing`; ``inf`` kept).
    stat : {"median", "iqm", "mean"} or callable ``f(x, axis)`` (pooled over strata)

    Returns
    -------
    Estimate
        ``low``/``high`` are ``None`` when a stratum has fewer than two runs; equal to
        ``value`` when every value is the same.
    """
    _check(n_boot, confidence)
    data, missing = _clean(strata)
    fn, words = _across(stat, len(data))
    method = f"stratified bootstrap, {int(n_boot)} resamples" + (f"; {words}" if words else "")
    n = int(sum(a.size for a in data))
    if not n:
        return Estimate(None, None, None, 0, method, confidence, missing=missing)
    value = float(fn(*data, axis=-1))
    pooled = np.concatenate(data)
    return _interval(data, fn, value, constant=bool(np.all(pooled == pooled[0])), n=n,
                     missing=missing, method=method, n_boot=n_boot, confidence=confidence,
                     seed=seed)


def binomial_share(holds, *, confidence: float = CONFIDENCE) -> Estimate:
    """The share of runs on which a statement holds, with the Clopper-Pearson interval.

    :meth:`scipy.stats.binomtest(k, n).proportion_ci <scipy.stats.binomtest>` with
    ``method="exact"`` (Clopper and Pearson 1934): coverage at least ``confidence`` for any
    true share, and a real interval where the share is 0 or 1 (0 of 200: ``[0, 0.0183]``),
    where a bootstrap would give ``[0, 0]``. The one interval of every share.

    Parameters
    ----------
    holds : array_like
        One entry per run: nonzero (or True) where the statement holds, 0 where not, NaN
        where it is undefined (dropped and counted in :attr:`Estimate.missing`).
    confidence : float
        In (0, 1).

    Returns
    -------
    Estimate
        ``value = k / n`` (a fraction in [0, 1]), ``n`` the runs with an entry; never
        :attr:`~Estimate.exact` (the interval is about the probability, not these runs).
    """
    from scipy import stats

    _check(1, confidence)
    a = np.asarray(holds, dtype=float).ravel()
    kept = a[~np.isnan(a)]
    missing = int(a.size - kept.size)
    method = "Clopper-Pearson (exact binomial) interval"
    if not kept.size:
        return Estimate(None, None, None, 0, method, confidence, missing=missing)
    k, n = int(np.count_nonzero(kept)), int(kept.size)
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=float(confidence),
                                             method="exact")
    return Estimate(k / n, float(ci.low), float(ci.high), n, method, confidence,
                    missing=missing)


def median_order_bounds(n: int, confidence: float = CONFIDENCE) -> tuple[int, int] | None:
    """0-based ranks of the sorted values bounding a median's order-statistic interval.

    The ranks of :func:`scipy.stats.quantile_test` ``(p = 0.5)``'s two-sided interval without
    importing scipy.stats (about a second of a command's start-up): with ``X ~ Binomial(n,
    1/2)`` and ``a = (1 - confidence) / 2``, the low rank ``j`` is the largest with
    ``P(X <= j) <= a`` and the high rank is ``n - 1 - j`` (the binomial's symmetry), so the
    interval ``[x_(j), x_(n-1-j)]`` covers the median with probability at least
    ``confidence``. The tail is summed in log space (``math.lgamma``), relative error about
    ``1e-13``; ``tests/test_stats.py`` checks the ranks against scipy's (levels 0.8 to 0.99,
    every ``n`` up to 150 and larger ones up to 10^6). A level whose ``a`` is a power of 2
    (0.5: ``a = 1/4 = P(X <= 0)`` at ``n = 2``) can tie a tail exactly, where scipy's float
    quantile may round the other way.

    Returns
    -------
    (int, int) or None
        ``None`` when no rank qualifies (``0.5 ** n > a``: fewer than 6 values at 95%).

    Raises
    ------
    ParameterError
        If ``confidence`` is not strictly between 0 and 1, or ``n`` is negative.
    """
    if not 0.0 < confidence < 1.0:
        raise ParameterError(f"confidence must lie strictly between 0 and 1, got {confidence!r}")
    if n < 0:
        raise ParameterError(f"n must be >= 0, got {n!r}")
    a = (1.0 - confidence) / 2.0
    if n == 0 or n * math.log(2.0) < -math.log(a):  # P(X <= 0) = 2^-n > a: no rank
        return None
    lo = max(0, int(n / 2 - 10.0 * math.sqrt(n) - 10))  # P(X < lo) < 1e-40: negligible
    hi = (n + 1) // 2
    k = np.arange(lo, hi + 1, dtype=float)
    logpmf = (math.lgamma(n + 1) - np.array([math.lgamma(x + 1) for x in k])
              - np.array([math.lgamma(n - x + 1) for x in k]) - n * math.log(2.0))
    cdf = np.cumsum(np.exp(logpmf))
    below = np.flatnonzero(cdf <= a)
    if below.size == 0:
        return None
    j = lo + int(below[-1])
    return j, n - 1 - j


def binomial_median(values, *, confidence: float = CONFIDENCE) -> Estimate:
    """Median with the exact distribution-free (binomial order-statistic) interval.

    :func:`scipy.stats.quantile_test` ``(q = median, p = 0.5)``'s interval, its ranks by
    :func:`median_order_bounds`: coverage at least ``confidence`` whatever the distribution,
    no resampling (one sort for any number of runs). With fewer than 6 finite values no
    interval reaches 95% and none is given.
    """
    method = "binomial order-statistic interval"
    size = np.asarray(values, dtype=float).size
    a = finite(values)
    missing = int(size - a.size)
    ranks = median_order_bounds(int(a.size), confidence)
    if a.size == 0:
        return Estimate(None, None, None, 0, method, confidence, missing=missing)
    med = float(np.median(a))
    if ranks is not None:
        x = np.sort(a)
        return Estimate(med, float(x[ranks[0]]), float(x[ranks[1]]), int(a.size), method,
                        confidence, constant=bool(not missing and np.all(a == a[0])),
                        missing=missing)
    return Estimate(med, None, None, int(a.size), method, confidence, missing=missing)


def estimate(values, stat="median", *, method: str = "stratified", n_boot: int | None = None,
             confidence: float = CONFIDENCE, seed: int = 0) -> Estimate:
    """``stat`` with an interval by ``method``: the one entry point.

    Parameters
    ----------
    values : array_like or sequence of array_like
        ``(runs,)`` values, or (``method="stratified"``) one array per stratum; a 2-D array
        ``(runs, strata)`` is split into its columns.
    stat : {"median", "iqm", "mean", "share"} or callable
        ``"share"``: the share of nonzero values with its Clopper-Pearson interval
        (:func:`binomial_share`), whatever ``method``.
    method : {"stratified", "percentile", "binomial"}
        See the module docstring (``binomial``: the median, or a share).
    n_boot : int, optional
        Resamples (default :data:`N_BOOT` or :data:`N_BOOT_PERCENTILE`).
    """
    if stat == "share":
        if isinstance(values, np.ndarray) or (len(values) and np.ndim(values[0]) == 0):
            return binomial_share(values, confidence=confidence)
        return binomial_share(np.concatenate([np.ravel(v) for v in values]),
                              confidence=confidence)
    if method == "stratified":
        if isinstance(values, np.ndarray) and values.ndim == 2:
            values = [values[:, j] for j in range(values.shape[1])]
        elif isinstance(values, np.ndarray) or (len(values) and np.ndim(values[0]) == 0):
            values = [values]
        return stratified_bootstrap(values, stat, n_boot=n_boot or N_BOOT,
                                    confidence=confidence, seed=seed)
    if method == "percentile":
        return percentile_bootstrap(values, stat, n_boot=n_boot or N_BOOT_PERCENTILE,
                                    confidence=confidence, seed=seed)
    if method == "binomial":
        if stat != "median":
            raise ParameterError("the binomial interval is of the median or a share, not "
                                 f"{stat!r}")
        return binomial_median(values, confidence=confidence)
    raise ParameterError("method must be 'stratified', 'percentile' or 'binomial', "
                         f"got {method!r}")


def constant_value(strata: Sequence) -> float | None:
    """The one value every run of ``strata`` has, or ``None``.

    ``None`` as soon as a run has no value (NaN) or two runs differ: "exact" is said of
    runs that all have a value and all agree, never of the subset that has one.
    """
    arrays = [np.asarray(s, dtype=float).ravel() for s in strata]
    a = np.concatenate(arrays) if arrays else np.zeros(0)
    if not a.size or np.isnan(a).any() or not np.all(a == a[0]):
        return None
    return float(a[0])


def ranking(values: dict, *, lower_is_better: bool) -> list:
    """The keys of ``values`` ordered by their value, best first (``None``/NaN last).

    Ties keep the input order. The one ordering of every "ranked by" list: rank by the
    statistic the list shows, never by another one.
    """
    def key(item):
        v = item[1]
        if v is None or math.isnan(float(v)):
            return (1, 0.0)
        return (0, float(v) if lower_is_better else -float(v))

    return [k for k, _ in sorted(values.items(), key=key)]


# ---------------------------------------------------------------------------- comparisons
def _codes(x: Sequence, y: Sequence, lower_is_better: bool):
    """Integer codes of every value in the sorted union (ties share a code)."""
    union = np.unique(np.concatenate([*x, *y]))
    cx = [np.searchsorted(union, a).astype(np.intp) for a in x]
    cy = [np.searchsorted(union, a).astype(np.intp) for a in y]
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
    hx = np.bincount((cx.reshape(b, n).astype(np.intp, copy=False) + off).ravel(),
                     minlength=b * u)
    hy = np.bincount((cy.reshape(b, m).astype(np.intp, copy=False) + off).ravel(),
                     minlength=b * u)
    hx, hy = hx.reshape(b, u), hy.reshape(b, u)
    below = np.cumsum(hy, axis=1) - hy
    wins = (hx * (below + 0.5 * hy)).sum(axis=1)
    return (wins / (n * m)).reshape(lead)


def _pairs(x_strata: Sequence, y_strata: Sequence) -> list[tuple[np.ndarray, np.ndarray]]:
    pairs = [(_not_nan(a), _not_nan(b)) for a, b in zip(x_strata, y_strata, strict=True)]
    return [(a, b) for a, b in pairs if a.size and b.size]


def _coded(pairs, lower_is_better: bool):
    """Per stratum: the codes of X, of Y, and the number of codes (ties share a code)."""
    cx, cy, us = [], [], []
    for a, b in pairs:
        (x,), (y,), u = _codes([a], [b], lower_is_better)
        cx.append(x)
        cy.append(y)
        us.append(u)
    return cx, cy, us


def _poi(x_strata, y_strata, lower_is_better, seed, n_boot):
    """(value, bootstrap distribution or None, strata, constant) of the probability of improvement.

    ``constant``: every stratum of each arm holds one value, so every resample gives the
    value; the distribution is then ``n_boot`` copies of it, drawn from no generator.
    """
    pairs = _pairs(x_strata, y_strata)
    if not pairs:
        return None, None, 0, False
    cx, cy, us = _coded(pairs, lower_is_better)
    k = len(pairs)

    def stat(*codes, axis=-1):
        assert axis == -1
        return np.mean([_beats(codes[j], codes[k + j], us[j]) for j in range(k)], axis=0)

    value = float(stat(*cx, *cy))
    if min(min(a.size, b.size) for a, b in pairs) < 2:
        return value, None, k, False
    if all(np.all(c == c[0]) for c in (*cx, *cy)):  # every resample gives the value
        return value, np.full(int(n_boot), value), k, True
    return value, resample_distribution((*cx, *cy), stat, n_boot=n_boot, seed=seed), k, False


def probability_of_improvement(x_strata: Sequence, y_strata: Sequence, *,
                               lower_is_better: bool = False, seed: int = 0,
                               n_boot: int = N_BOOT, confidence: float = CONFIDENCE
                               ) -> Estimate:
    """Probability that a run of arm X does better than a run of arm Y, with an interval.

    Per stratum ``P(X better than Y) + P(X = Y) / 2`` (the Mann-Whitney U statistic over
    ``n m``), averaged over the strata both arms have (Agarwal et al. 2021). Strata are paired
    by position; ``+inf`` counts as worst when ``lower_is_better`` (``-inf`` otherwise). The
    interval is a stratified bootstrap (each arm's runs resampled within each stratum).

    Returns
    -------
    Estimate
        ``n`` is the number of strata used; ``low``/``high`` are ``None`` when a stratum has
        fewer than two runs of an arm.
    """
    _check(n_boot, confidence)
    method = f"stratified bootstrap, {int(n_boot)} resamples"
    value, dist, k, constant = _poi(x_strata, y_strata, lower_is_better, seed, n_boot)
    if dist is None:
        return Estimate(value, None, None, k, method, confidence)
    if constant:
        return Estimate(value, value, value, k, method, confidence,
                        constant=not _any_nan(x_strata, y_strata))
    lo, hi = percentile_ends(dist, confidence)
    return Estimate(value, float(lo), float(hi), k, method, confidence)


def _any_nan(*groups) -> bool:
    return any(np.isnan(np.asarray(s, dtype=float)).any() for g in groups for s in g)


def poi_distribution(x_strata: Sequence, y_strata: Sequence, *, lower_is_better: bool = False,
                     seed: int = 0, n_boot: int = N_BOOT) -> tuple[float | None, np.ndarray | None]:
    """The probability of improvement and its bootstrap distribution (``n_boot`` values).

    The same resamples as :func:`probability_of_improvement` with the same seed; used to
    take intervals at several levels (multiple-comparison corrections) and p-values.
    ``(None, None)`` without data; ``(value, None)`` when a stratum has fewer than 2 runs.
    """
    value, dist, _, _ = _poi(x_strata, y_strata, lower_is_better, seed, n_boot)
    return value, dist


@dataclass(frozen=True)
class RankTest:
    """The stratified rank test of "X and Y score alike" (van Elteren-style, equal weights).

    Attributes
    ----------
    value : float or None
        The probability of improvement ``P(X better) + P(X = Y)/2`` averaged over strata.
    pvalue : float
        Two-sided, normal approximation with the tie-corrected null variance (1 without
        data, or where every value of every stratum ties).
    variance : float
        The null variance of ``value``: ``sum_k var_k / K^2`` with ``var_k =
        (N_k + 1) c_k / (12 n_k m_k)`` (Mann-Whitney's, ties corrected).
    tie_factors : tuple of float
        Per stratum ``c_k = 1 - sum(t^3 - t) / (N_k^3 - N_k)`` over the tie groups of the
        stratum's pooled values (1: no ties; 0: every value equal).
    sizes : tuple of (int, int)
        Runs of X and of Y per stratum used.
    """

    value: float | None
    pvalue: float
    variance: float
    tie_factors: tuple[float, ...]
    sizes: tuple[tuple[int, int], ...]

    def seeds_for_power(self, *, alpha: float = 1.0 - CONFIDENCE, power: float = 0.8
                        ) -> int | None:
        """Runs per arm per stratum to detect :attr:`value` (:func:`seeds_for_power`)."""
        if self.value is None:
            return None
        return seeds_for_power(self.value, alpha=alpha, power=power,
                               tie_factors=self.tie_factors)


def rank_test(x_strata: Sequence, y_strata: Sequence, *, lower_is_better: bool = False
              ) -> RankTest:
    """Whether X and Y differ: a rank test over strata, with no resampling.

    The statistic is the stratified probability of improvement (the mean over strata of
    ``U_k / (n_k m_k)``); under "no difference" it has mean 1/2 and the variance in
    :class:`RankTest`, and ``z = (value - 1/2) / sqrt(variance)`` is compared with the normal
    distribution. With one stratum this is :func:`scipy.stats.mannwhitneyu` with
    ``method="asymptotic", use_continuity=False``. A decision taken on its p-value (Holm's
    included) rests on no bootstrap tail. NaN dropped; ``+inf`` counts as worst when
    ``lower_is_better`` (``-inf`` otherwise).
    """
    from scipy import stats

    pairs = _pairs(x_strata, y_strata)
    if not pairs:
        return RankTest(None, 1.0, 0.0, (), ())
    cx, cy, us = _coded(pairs, lower_is_better)
    ps, variances, ties = [], [], []
    for a, b, u in zip(cx, cy, us, strict=True):
        n, m = a.size, b.size
        big_n = n + m
        t = np.bincount(np.concatenate([a, b]).astype(np.intp), minlength=u).astype(float)
        c = 1.0 - float(np.sum(t ** 3 - t)) / (big_n ** 3 - big_n) if big_n > 1 else 0.0
        ps.append(float(_beats(a, b, u)))
        variances.append((big_n + 1) * c / (12.0 * n * m))
        ties.append(c)
    k = len(pairs)
    value = float(np.mean(ps))
    var = float(np.sum(variances)) / (k * k)
    if var <= 0.0:
        pvalue = 1.0 if abs(value - 0.5) < 1e-12 else 0.0
    else:
        pvalue = float(min(1.0, 2.0 * stats.norm.sf(abs(value - 0.5) / math.sqrt(var))))
    return RankTest(value, pvalue, var, tuple(ties),
                    tuple((int(a.size), int(b.size)) for a, b in pairs))


def iqm_difference(x_strata: Sequence, y_strata: Sequence, *, seed: int = 0,
                   n_boot: int = N_BOOT, confidence: float = CONFIDENCE) -> Estimate:
    """``IQM(X) - IQM(Y)`` over the pooled runs of each arm, with a stratified interval.

    Each arm's runs are resampled within each stratum (the arms independently). In the
    values' unit: give one stratum each for a per-task difference, or normalized scores.
    NaN dropped; a non-finite IQM gives no value.
    """
    _check(n_boot, confidence)
    method = f"stratified bootstrap, {int(n_boot)} resamples"
    (xs, mx), (ys, my) = _clean(x_strata), _clean(y_strata)
    if not xs or not ys:
        return Estimate(None, None, None, 0, method, confidence, missing=mx + my)
    nx = len(xs)
    n = int(sum(a.size for a in (*xs, *ys)))
    value = float(iqm(np.concatenate(xs), axis=-1) - iqm(np.concatenate(ys), axis=-1))
    if not math.isfinite(value):
        return Estimate(None, None, None, n, method, confidence, missing=mx + my)

    def diff(*parts, axis=-1):
        return (iqm(np.concatenate(parts[:nx], axis=axis), axis=axis)
                - iqm(np.concatenate(parts[nx:], axis=axis), axis=axis))

    return _interval([*xs, *ys], diff, value,
                     constant=all(np.all(a == a[0]) for a in (*xs, *ys)), n=n,
                     missing=mx + my, method=method, n_boot=n_boot, confidence=confidence,
                     seed=seed, finite_only=True)


def holm(pvalues: Sequence[float], alpha: float = 1.0 - CONFIDENCE) -> list[bool]:
    """Holm's step-down procedure: which hypotheses are rejected at family-wise ``alpha``.

    Sort the p-values, ``p_(1) <= ... <= p_(m)``; reject ``H_(1) .. H_(k-1)`` where ``k`` is
    the first rank with ``p_(k) > alpha / (m - k + 1)`` (Holm 1979). Returns one bool per
    input, in input order.
    """
    p = np.asarray(pvalues, dtype=float)
    m = p.size
    order = np.argsort(p, kind="stable")
    out = [False] * m
    for rank, i in enumerate(order):
        if not p[i] <= alpha / (m - rank):
            break
        out[int(i)] = True
    return out


def holm_levels(pvalues: Sequence[float], alpha: float = 1.0 - CONFIDENCE) -> list[float]:
    """The level ``alpha / (m - k + 1)`` at which Holm tests each hypothesis (input order).

    A hypothesis past the first one Holm keeps is given the level of that step (the
    procedure stops there).
    """
    p = np.asarray(pvalues, dtype=float)
    m = p.size
    order = np.argsort(p, kind="stable")
    levels = [alpha / m] * m
    stopped = None
    for rank, i in enumerate(order):
        level = alpha / (m - rank) if stopped is None else stopped
        levels[int(i)] = level
        if stopped is None and not p[i] <= level:
            stopped = level
    return levels


TAIL_RESAMPLES = 25
"""Resamples each tail of a bootstrap interval holds at least (:func:`resamples_for`)."""


def resamples_for(level: float, *, tail: int = TAIL_RESAMPLES, least: int = N_BOOT) -> int:
    """Resamples for a two-sided percentile interval of coverage ``1 - level``.

    ``max(least, ceil(2 tail / level))``: each end of the interval is then a quantile with at
    least ``tail`` resamples beyond it (at Holm's level 0.05/15: 15,000 resamples, where
    1000 would leave under 2).
    """
    if not (0.0 < float(level) < 1.0):
        raise ParameterError(f"level must be in (0, 1), got {level!r}")
    return max(int(least), math.ceil(2.0 * int(tail) / float(level) - 1e-9))


def bootstrap_pvalue(boots: np.ndarray, null: float = 0.5) -> float:
    """Two-sided percentile-bootstrap p-value of ``null``: ``2 min(P(b <= null), P(b >= null))``.

    The smallest ``a`` at which the percentile interval of level ``1 - a`` excludes ``null``
    (capped at 1).
    """
    b = np.asarray(boots, dtype=float)
    if not b.size:
        return float("nan")
    return float(min(1.0, 2.0 * min(np.mean(b <= null), np.mean(b >= null))))


def seeds_for_power(p: float, *, alpha: float = 1.0 - CONFIDENCE, power: float = 0.8,
                    tie_factors: Sequence[float] | None = None) -> int | None:
    """Runs per arm (per stratum) for the rank test to detect ``P(X > Y) = p`` with ``power``.

    Noether's (1987) normal approximation for the Wilcoxon-Mann-Whitney test with equal arms,
    ``n = (z_{1 - alpha/2} + z_{power})^2 / (6 (p - 1/2)^2)`` per arm, generalised to the
    stratified statistic of :func:`rank_test`: with ``K`` strata of ``n`` runs per arm and
    tie factors ``c_k``, ``var = sum_k c_k / (6 n K^2)``, so
    ``n = z^2 sum_k c_k / (6 K^2 (p - 1/2)^2)`` runs per arm in each stratum (one seed runs
    in every stratum), rounded up. ``tie_factors=None`` is one stratum without ties.
    ``None`` when ``p = 1/2`` or every stratum ties entirely (nothing to detect).
    """
    from scipy import stats

    d = abs(float(p) - 0.5)
    c = [1.0] if tie_factors is None else [float(x) for x in tie_factors]
    if not c:
        raise ParameterError("tie_factors must name at least one stratum")
    spread = sum(c)
    if not math.isfinite(d) or d < 1e-12 or spread <= 0.0:
        return None
    z = stats.norm.ppf(1.0 - alpha / 2.0) + stats.norm.ppf(power)
    return math.ceil(z * z * spread / (6.0 * len(c) ** 2 * d * d) - 1e-9)


def performance_profile(strata: Sequence, taus, *, lower_is_better: bool = True) -> np.ndarray:
    """Performance profile: per ``tau``, the share of runs scoring at most (or at least) it.

    ``lower_is_better``: the share with a value ``<= tau`` (NaN counts as never); otherwise
    rliable's score distribution, the share with a value ``> tau`` (NaN counts as never).
    Strata weigh equally (the mean over strata of each stratum's share).
    """
    taus = np.asarray(taus, dtype=float)
    shares = []
    for s in strata:
        a = np.asarray(s, dtype=float).ravel()
        if not a.size:
            continue
        if lower_is_better:
            a = np.where(np.isnan(a), np.inf, a)
            shares.append((a[:, None] <= taus[None, :]).mean(axis=0))
        else:
            a = np.where(np.isnan(a), -np.inf, a)
            shares.append((a[:, None] > taus[None, :]).mean(axis=0))
    return np.mean(shares, axis=0) if shares else np.full(taus.shape, np.nan)


def curve_band(strata: Sequence, seed: int = 0, n_boot: int = 200,
               confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median learning curve over runs with a pointwise stratified bootstrap band.

    Parameters
    ----------
    strata : sequence of array_like, each ``(runs, samples)``
        Give one stratum for a per-task curve.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, numpy.ndarray)
        Median, low and high per sample (the band collapses onto the median when a stratum
        has fewer than two runs or every run is the same).
    """
    data = [np.asarray(s, dtype=float) for s in strata if np.asarray(s).shape[0]]
    pooled = np.concatenate(data, axis=0)
    med = np.median(pooled, axis=0)
    if min(a.shape[0] for a in data) < 2 or np.all(pooled == pooled[:1]):
        return med, med.copy(), med.copy()

    def stat(*xs, axis=-1):
        return np.median(np.concatenate(xs, axis=axis), axis=axis)

    dist = resample_distribution([a.T for a in data], stat, n_boot=n_boot, seed=seed, batch=20)
    lo, hi = percentile_ends(dist, confidence)
    return med, np.asarray(lo, float), np.asarray(hi, float)


# ----------------------------------------------------------------------------- shares
def fraction_holding(holds) -> float:
    """Fraction of runs on which a statement holds (NaN entries count as not holding).

    Returns ``nan`` for an empty input.
    """
    a = np.asarray(holds, dtype=float).ravel()
    if a.size == 0:
        return float("nan")
    return float(np.mean(np.where(np.isfinite(a), a != 0, False)))


def iqr(values) -> tuple[float, float]:
    """The 25th and 75th percentiles of the finite values (``(nan, nan)`` if none)."""
    f = finite(values)
    if f.size == 0:
        return (float("nan"), float("nan"))
    q1, q3 = np.quantile(f, [0.25, 0.75])
    return (float(q1), float(q3))


# ------------------------------------------------------------- the older call shapes
def bootstrap_ci(values, stat: Callable = np.median, n_boot: int = N_BOOT_PERCENTILE,
                 confidence: float = CONFIDENCE, seed: int = 0) -> tuple[float, float]:
    """``(low, high)`` of :func:`percentile_bootstrap` (``(nan, nan)`` without a finite value).

    The tuple shape older callers use; same numbers, bit for bit.
    """
    e = percentile_bootstrap(values, stat, n_boot=n_boot, confidence=confidence, seed=seed)
    if e.value is None:
        return (float("nan"), float("nan"))
    return (e.low, e.high)


def median_ci(values, stat="median", *, n_boot: int = N_BOOT_PERCENTILE,
              confidence: float = CONFIDENCE, seed: int = 0) -> dict:
    """:func:`percentile_bootstrap` as the tables' dict: the one "median [interval]" record.

    Returns
    -------
    dict
        ``{"median", "ci_low", "ci_high", "n", "n_defined"}``: ``median`` is ``stat`` of the
        finite values (``None`` if there is none), the interval ends ``nan`` where undefined,
        ``n`` the values given and ``n_defined`` the finite ones used.
    """
    size = int(np.asarray(values, dtype=float).size)
    e = percentile_bootstrap(values, stat, n_boot=n_boot, confidence=confidence, seed=seed)
    nan = float("nan")
    return {"median": e.value, "ci_low": nan if e.low is None else e.low,
            "ci_high": nan if e.high is None else e.high, "n": size, "n_defined": e.n}


def summarize(values, stat: Callable = np.median, n_boot: int = N_BOOT_PERCENTILE,
              confidence: float = CONFIDENCE, seed: int = 0) -> dict[str, float | int]:
    """:func:`median_ci` as ``{"median", "ci_low", "ci_high", "iqm", "n"}``.

    ``median`` holds ``stat`` of the finite values (``nan`` if none); ``n`` counts those.
    """
    d = median_ci(values, stat, n_boot=n_boot, confidence=confidence, seed=seed)
    return {"median": float("nan") if d["median"] is None else d["median"],
            "ci_low": d["ci_low"], "ci_high": d["ci_high"], "iqm": iqm(finite(values)),
            "n": d["n_defined"]}
