"""The one bootstrap core of cartpos.analysis.stats against its oracle, scipy.stats.bootstrap.

`resample_distribution` draws scipy's resamples itself and evaluates the statistic on many
batches at once; every interval of the study report goes through it, so it must give
scipy's numbers to the bit (the study report's numbers did not change when it replaced the
scipy calls).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from cartpos.analysis import stats


def _scipy(samples, statistic, n_boot, confidence, seed, batch=stats.BATCH, axis=-1):
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    return sps.bootstrap(tuple(samples), statistic, n_resamples=n_boot, vectorized=True,
                         paired=False, confidence_level=confidence, method="percentile",
                         batch=batch, rng=rng, axis=axis)


def _iqm_pooled(*xs, axis=-1):
    return sps.trim_mean(np.concatenate(xs, axis=axis), 0.25, axis=axis)


def _median_diff(x, y, axis=-1):
    return np.median(x, axis=axis) - np.median(y, axis=axis)


@pytest.mark.parametrize("n_boot", [2, 249, 250, 1013, 3000])
@pytest.mark.parametrize("statistic", [_iqm_pooled, _median_diff])
def test_distribution_and_interval_are_scipys_to_the_bit(n_boot, statistic):
    rng = np.random.default_rng(n_boot)
    samples = [rng.normal(size=37), np.round(rng.normal(size=12), 1)]
    ref = _scipy(samples, statistic, n_boot, 0.99, seed=7)
    dist = stats.resample_distribution(samples, statistic, n_boot=n_boot, seed=7)
    assert dist.tobytes() == np.asarray(ref.bootstrap_distribution).tobytes()
    if n_boot > 1:
        lo, hi = stats.percentile_ends(dist, 0.99)
        assert (float(lo), float(hi)) == (float(ref.confidence_interval.low),
                                          float(ref.confidence_interval.high))


def test_many_batches_at_once_match_batch_by_batch(monkeypatch):
    """A chunk of many batches gives each resample the value its own batch gives."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=50)
    big = stats.resample_distribution([x], stats.iqm, n_boot=2000, seed=1)
    monkeypatch.setattr(stats, "CHUNK_VALUES", 1)  # one batch per chunk
    small = stats.resample_distribution([x], stats.iqm, n_boot=2000, seed=1)
    assert big.tobytes() == small.tobytes()


def test_leading_axes_are_kept_as_scipys_axis_zero():
    """curve_band's shape: (runs, samples) resampled along the runs."""
    rng = np.random.default_rng(4)
    data = [rng.normal(size=(9, 5)), rng.normal(size=(6, 5))]

    def stat(*xs, axis=-1):
        return np.median(np.concatenate(xs, axis=axis), axis=axis)

    ref = _scipy(data, stat, 200, 0.95, seed=2, batch=20, axis=0)
    dist = stats.resample_distribution([a.T for a in data], stat, n_boot=200, seed=2,
                                       batch=20)
    assert dist.shape == (5, 200)
    assert dist.tobytes() == np.asarray(ref.bootstrap_distribution).tobytes()


@pytest.mark.parametrize("values", [
    [1.0, 2.0, 3.0, 5.0],
    [np.inf, 1.0, 2.0, -np.inf, 3.0, 4.0, 5.0, 9.0],
    [2.0, 2.0, 2.0, 1.0, 7.0, 7.0, 0.5],
])
def test_iqm_is_scipys_trim_mean(values):
    a = np.asarray(values)
    assert stats.iqm(a) == float(sps.trim_mean(a, 0.25))
    rows = np.tile(a, (3, 1))
    assert stats.iqm(rows, axis=-1).tobytes() == sps.trim_mean(rows, 0.25, axis=-1).tobytes()
    assert stats.iqm([1.0, 2.0, 3.0, 5.0]) == 2.5  # the mean of ranks 1..2


def test_probability_of_improvement_interval_is_scipys():
    rng = np.random.default_rng(8)
    x, y = rng.integers(0, 6, 40).astype(float), rng.integers(0, 6, 30).astype(float)
    e = stats.probability_of_improvement([x], [y], seed=5, n_boot=1500, confidence=0.99)
    union = np.unique(np.concatenate([x, y]))
    cx, cy = np.searchsorted(union, x), np.searchsorted(union, y)

    def poi(a, b, axis=-1):
        return (np.mean(a[..., :, None] > b[..., None, :], axis=(-2, -1))
                + 0.5 * np.mean(a[..., :, None] == b[..., None, :], axis=(-2, -1)))

    ref = _scipy([cx.astype(float), cy.astype(float)], poi, 1500, 0.99, seed=5)
    assert e.value == pytest.approx(float(poi(cx, cy)), abs=1e-15)
    assert e.low == pytest.approx(float(ref.confidence_interval.low), abs=1e-12)
    assert e.high == pytest.approx(float(ref.confidence_interval.high), abs=1e-12)


def test_always_winning_arms_are_not_called_constant():
    """Every resample gives P = 1, but the runs differ: an interval, not "exact"."""
    e = stats.probability_of_improvement([[5.0, 6.0, 7.0]], [[1.0, 2.0]], seed=0)
    assert (e.value, e.low, e.high, e.constant) == (1.0, 1.0, 1.0, False)
    c = stats.probability_of_improvement([[5.0, 5.0]], [[1.0, 1.0]], seed=0)
    assert (c.value, c.low, c.high, c.constant) == (1.0, 1.0, 1.0, True)


def test_percentile_bootstrap_is_one_draw_of_all_resamples():
    """The claims' interval: rng.integers(0, n, (n_boot, n)) and numpy's quantiles."""
    rng = np.random.default_rng(11)
    x = rng.normal(size=25)
    e = stats.percentile_bootstrap(x, "median", n_boot=2000, seed=4)
    g = np.random.default_rng(np.random.SeedSequence(4))
    boots = np.median(x[g.integers(0, 25, size=(2000, 25))], axis=1)
    lo, hi = np.quantile(boots, [0.025, 0.975])
    assert (e.low, e.high) == (float(lo), float(hi))
