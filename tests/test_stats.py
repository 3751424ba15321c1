import numpy as np
import pytest

from cartpos.analysis.stats import bootstrap_ci, fraction_holding, iqm, iqr, summarize
from cartpos.errors import ParameterError


def test_bootstrap_of_a_constant_is_the_constant():
    assert bootstrap_ci([3.5] * 10) == (3.5, 3.5)
    assert bootstrap_ci([7.0]) == (7.0, 7.0)


def test_bootstrap_is_deterministic_for_a_seed():
    x = np.random.default_rng(np.random.SeedSequence(1)).normal(size=50)
    assert bootstrap_ci(x, seed=3) == bootstrap_ci(x, seed=3)
    assert bootstrap_ci(x, seed=3) != bootstrap_ci(x, seed=4)


def test_bootstrap_interval_contains_the_median_and_lies_in_the_data():
    x = np.arange(101.0)
    lo, hi = bootstrap_ci(x)
    assert 0 <= lo <= 50 <= hi <= 100
    lo_m, hi_m = bootstrap_ci(x, stat=np.mean, n_boot=500)
    assert lo_m < 50 < hi_m


def test_bootstrap_drops_nan_and_handles_empty():
    assert bootstrap_ci([2.0, np.nan, 2.0]) == (2.0, 2.0)
    lo, hi = bootstrap_ci([np.nan, np.nan])
    assert np.isnan(lo) and np.isnan(hi)


def test_bootstrap_with_a_stat_without_axis():
    x = [1.0, 2.0, 3.0, 10.0]
    lo, hi = bootstrap_ci(x, stat=lambda a: float(np.max(a)), n_boot=200)
    assert 1.0 <= lo <= hi <= 10.0


@pytest.mark.parametrize("kw, match", [({"n_boot": 0}, "n_boot"),
                                       ({"confidence": 1.0}, "confidence"),
                                       ({"confidence": 0.0}, "confidence")])
def test_bootstrap_bad_parameters(kw, match):
    with pytest.raises(ParameterError, match=match):
        bootstrap_ci([1.0, 2.0], **kw)


def test_iqm_known_answers():
    assert iqm([1, 2, 3, 4, 5, 6, 7, 100]) == 4.5  # mean of 3, 4, 5, 6
    assert iqm([1, 2, 3]) == 2.0  # n < 4: plain mean
    assert iqm(np.arange(1, 13)) == 6.5  # drop 3 each side: mean of 4..9
    assert iqm([5.0, np.nan, 5.0, 5.0, 5.0]) == 5.0
    assert np.isnan(iqm([]))
    np.testing.assert_array_equal(iqm(np.array([[1, 2, 3, 4], [0, 0, 4, 4]]), axis=1),
                                  [2.5, 2.0])


def test_iqr_and_fraction_holding():
    assert iqr([1, 2, 3, 4, 5]) == (2.0, 4.0)
    assert fraction_holding([True, False, True, True]) == 0.75
    assert fraction_holding([1, np.nan, 0, 1]) == 0.5  # NaN counts as not holding
    assert np.isnan(fraction_holding([]))


def test_summarize():
    s = summarize([1.0, 2.0, 3.0, np.nan])
    assert s["median"] == 2.0 and s["n"] == 3
    assert s["ci_low"] <= 2.0 <= s["ci_high"]


# ------------------------------------------------------------------ the unified module
from scipy import stats as sps  # noqa: E402

from cartpos.analysis import stats as cs  # noqa: E402


def _old_bootstrap(values, seed, n_boot=2000, confidence=0.95):
    """The claims' interval as it was written before the statistics module was unified."""
    a = np.asarray(values, float)
    a = a[np.isfinite(a)]
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    boots = np.median(a[rng.integers(0, a.size, size=(n_boot, a.size))], axis=1)
    alpha = (1.0 - confidence) / 2.0
    return tuple(float(q) for q in np.quantile(boots, [alpha, 1.0 - alpha]))


def test_percentile_bootstrap_is_the_claims_interval_bit_for_bit():
    x = np.round(np.random.default_rng(7).normal(size=37) * 3, 1)
    e = cs.percentile_bootstrap(x, "median", seed=12)
    assert (e.low, e.high) == _old_bootstrap(x, 12)
    assert e.value == float(np.median(x)) and e.n == 37 and "2000" in e.method
    assert cs.bootstrap_ci(x, seed=12) == (e.low, e.high)
    assert cs.estimate(x, method="percentile", seed=12) == e


def test_estimate_result_type_and_exact():
    e = cs.estimate([2.0, 2.0, 2.0])
    assert e.exact and e.to_dict() == {"value": 2.0, "low": 2.0, "high": 2.0, "n": 3,
                                       "method": "stratified bootstrap, 1000 resamples"}
    assert cs.estimate([[np.nan]]).value is None
    assert cs.stratified_bootstrap([[1.0, 2.0], [5.0]]).low is None  # a stratum of one run
    with pytest.raises(ParameterError, match="method"):
        cs.estimate([1.0, 2.0], method="bayes")
    with pytest.raises(ParameterError, match="statistic"):
        cs.estimate([1.0, 2.0], "mode")


def test_binomial_median_is_scipys_quantile_test():
    x = np.arange(30.0)
    e = cs.estimate(x, method="binomial")
    ci = sps.quantile_test(x, q=np.median(x), p=0.5).confidence_interval(0.95)
    assert (e.low, e.high) == (float(ci.low), float(ci.high)) and e.value == 14.5
    assert cs.binomial_median([1.0, 2.0, 3.0]).low is None  # fewer than 6 values


def test_probability_of_improvement_known_answers():
    # x = 3 beats 1; x = 5 beats 1 and 4 and ties 5: (1 + 2 + 0.5) / 6
    p = cs.probability_of_improvement([[3, 5]], [[1, 4, 5]])
    assert p.value == pytest.approx(3.5 / 6)
    q = cs.probability_of_improvement([[3, 5]], [[1, 4, 5]], lower_is_better=True)
    assert q.value == pytest.approx(2.5 / 6)
    rng = np.random.default_rng(3)
    x, y = rng.integers(0, 20, 200).astype(float), rng.integers(0, 20, 150).astype(float)
    u = sps.mannwhitneyu(x, y).statistic / (x.size * y.size)
    r = cs.probability_of_improvement([x], [y], seed=5)
    assert r.value == pytest.approx(u) and r.low < u < r.high
    # strata are averaged: a sure win in one, a sure loss in the other
    s = cs.probability_of_improvement([[1, 1], [0, 0]], [[0, 0], [1, 1]])
    assert s.value == pytest.approx(0.5)
    inf = cs.probability_of_improvement([[1, np.inf]], [[2, 2]], lower_is_better=True)
    assert inf.value == pytest.approx(0.5)


def test_stratified_bootstrap_is_scipys():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=40), rng.normal(3, 1, size=30)
    got = cs.stratified_bootstrap([a, b], "iqm", seed=11, n_boot=500)
    assert got.value == pytest.approx(sps.trim_mean(np.concatenate([a, b]), 0.25))
    ref = sps.bootstrap(
        (a, b), lambda *xs, axis=-1: sps.trim_mean(np.concatenate(xs, axis=axis), 0.25,
                                                   axis=axis),
        n_resamples=500, paired=False, vectorized=True, method="percentile", batch=250,
        rng=np.random.default_rng(np.random.SeedSequence(11)))
    assert (got.low, got.high) == tuple(map(float, ref.confidence_interval))
    assert cs.stratified_bootstrap([a, b], "iqm", seed=11, n_boot=500) == got
    # (runs, strata) columns are strata; a flat array is one stratum
    m = np.column_stack([a[:30], b])
    assert cs.estimate(m, "mean", seed=2) == cs.stratified_bootstrap([a[:30], b], "mean",
                                                                      seed=2)
    assert cs.estimate(b, "mean", seed=2) == cs.stratified_bootstrap([b], "mean", seed=2)


def test_performance_profile_known_answer():
    taus = np.array([0.0, 1.0, 2.0])
    got = cs.performance_profile([[0.0, 2.0, np.nan], [1.0]], taus)
    np.testing.assert_allclose(got, [(1 / 3 + 0) / 2, (1 / 3 + 1) / 2, (2 / 3 + 1) / 2])
    up = cs.performance_profile([[0.0, 2.0, np.nan]], taus, lower_is_better=False)
    np.testing.assert_allclose(up, [1 / 3, 1 / 3, 0.0])


def test_iqm_difference_holm_and_power():
    x, y = np.arange(8.0), np.arange(8.0) + 2.0
    d = cs.iqm_difference([y], [x], seed=1)
    assert d.value == pytest.approx(2.0) and d.low <= 2.0 <= d.high
    assert cs.iqm_difference([[1.0, 1.0]], [[0.0, 0.0]]).exact
    # Holm 1979: p sorted 0.01, 0.02, 0.04 against 0.05/3, 0.05/2, 0.05/1
    assert cs.holm([0.04, 0.01, 0.02]) == [True, True, True]
    assert cs.holm([0.04, 0.01, 0.03]) == [False, True, False]  # 0.03 > 0.025 stops it
    assert cs.holm_levels([0.04, 0.01, 0.03]) == pytest.approx([0.025, 0.05 / 3, 0.025])
    # Noether (1987): n = (z_.975 + z_.8)^2 / (6 (p - 1/2)^2) per arm
    z = sps.norm.ppf(0.975) + sps.norm.ppf(0.8)
    assert cs.seeds_for_power(0.6) == int(np.ceil(z * z / (6 * 0.01)))
    assert cs.seeds_for_power(0.5) is None
    assert cs.bootstrap_pvalue(np.array([0.6, 0.7, 0.4, 0.8])) == 0.5
