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
                                       "method": "stratified bootstrap, 1000 resamples",
                                       "exact": True, "missing": 0}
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


# ------------------------------------------------------- shares, aggregates, tests, power
def test_share_of_none_of_200_has_a_clopper_pearson_upper_bound_near_1_8_percent():
    e = cs.binomial_share(np.zeros(200))
    assert e.value == 0.0 and e.low == 0.0 and 0.017 < e.high < 0.019
    # Clopper-Pearson by its definition: the beta quantiles of the binomial's confidence set
    assert e.high == pytest.approx(sps.beta.ppf(0.975, 1, 200), rel=1e-9)
    assert not e.exact and "Clopper-Pearson" in e.method
    full = cs.binomial_share(np.ones(200))
    assert full.high == 1.0 and full.low == pytest.approx(1.0 - e.high, rel=1e-9)
    # 7 of 40: the two beta quantiles
    some = cs.binomial_share([1.0] * 7 + [0.0] * 33)
    assert (some.low, some.high) == pytest.approx((sps.beta.ppf(0.025, 7, 34),
                                                   sps.beta.ppf(0.975, 8, 33)), rel=1e-9)
    # undefined entries are dropped and counted; the entry point says "share"
    assert cs.binomial_share([1.0, 0.0, np.nan]).to_dict()["missing"] == 1
    assert cs.estimate([np.zeros(100), np.zeros(100)], "share") == e
    assert cs.binomial_share([np.nan]).value is None


def test_share_text_prints_the_bound_of_a_rare_event():
    from cartpos.report.number_format import share_text

    assert share_text(cs.binomial_share(np.zeros(200))) == "0% [0%, 1.8%]"
    assert share_text(cs.binomial_share(np.ones(200))) == "100% [98.2%, 100%]"


def test_across_strata_median_is_the_median_of_per_stratum_means():
    a, b, c = np.array([0.0, 0.0, 1.0]), np.ones(4), np.array([0.5, 0.7])
    e = cs.stratified_bootstrap([a, b, c], "median", seed=3, n_boot=400)
    # rliable's aggregate_median, by hand: median over tasks of each task's mean
    assert e.value == pytest.approx(np.median([a.mean(), b.mean(), c.mean()])) == 0.6
    assert np.median(np.concatenate([a, b, c])) == 1.0  # the pooled median it used to be
    assert "median of the 3 per-stratum means" in e.method
    ref = sps.bootstrap((a, b, c), lambda *xs, axis=-1: np.median(
        np.stack([x.mean(axis=axis) for x in xs]), axis=0), n_resamples=400, paired=False,
        vectorized=True, method="percentile", batch=250,
        rng=np.random.default_rng(np.random.SeedSequence(3)))
    assert (e.low, e.high) == tuple(map(float, ref.confidence_interval))
    # two strata: the mean of the two means; one stratum: the runs' own median
    assert cs.stratified_bootstrap([a, c], "median").value == pytest.approx((1 / 3 + 0.6) / 2)
    assert cs.stratified_bootstrap([a], "median").value == 0.0
    # the mean across strata weighs strata equally (rliable's aggregate_mean)
    assert cs.stratified_bootstrap([a, b], "mean").value == pytest.approx((1 / 3 + 1) / 2)


def test_rank_test_is_scipys_mann_whitney_on_one_stratum():
    rng = np.random.default_rng(4)
    x, y = rng.integers(0, 6, 50).astype(float), rng.integers(1, 7, 40).astype(float)
    t = cs.rank_test([x], [y])
    ref = sps.mannwhitneyu(x, y, use_continuity=False, method="asymptotic")
    assert t.value == pytest.approx(ref.statistic / (50 * 40))
    assert t.pvalue == pytest.approx(ref.pvalue, rel=1e-9)
    assert cs.rank_test([x], [y], lower_is_better=True).pvalue == pytest.approx(t.pvalue)
    # every value tied: nothing to detect
    same = cs.rank_test([[2.0, 2.0]], [[2.0, 2.0, 2.0]])
    assert same.pvalue == 1.0 and same.tie_factors == (0.0,)
    assert same.seeds_for_power() is None


def test_power_of_an_across_strata_pair_agrees_with_a_simulation_within_10_percent():
    """Seeds per arm from the stratified, tie-corrected variance, against Monte Carlo.

    Stratum A: both arms draw 0, 1, 2 with probabilities 0.5, 0.3, 0.2 (no effect, ties);
    stratum B: X ~ N(delta, 1), Y ~ N(0, 1). The one-sample formula would ask for about
    4 / (1 + c_A) times as many seeds.
    """
    from scipy.stats import rankdata

    probs = np.array([0.5, 0.3, 0.2])
    c_a = 1.0 - float(np.sum(probs ** 3))
    delta = 0.457
    p = 0.5 + (sps.norm.cdf(delta / np.sqrt(2.0)) - 0.5) / 2.0
    n = cs.seeds_for_power(p, tie_factors=(c_a, 1.0))
    assert 120 < n < 180
    assert cs.seeds_for_power(p) > 2.0 * n  # the one-sample variance: the old overestimate

    rng = np.random.default_rng(np.random.SeedSequence(2027))
    reps = 2000
    xa = rng.choice(3, size=(reps, n), p=probs)
    ya = rng.choice(3, size=(reps, n), p=probs)
    xb, yb = rng.normal(delta, 1.0, (reps, n)), rng.normal(0.0, 1.0, (reps, n))
    # stratum A from counts; stratum B from ranks (no ties); the test of cs.rank_test
    cx = np.stack([(xa == v).sum(axis=1) for v in range(3)], axis=1).astype(float)
    cy = np.stack([(ya == v).sum(axis=1) for v in range(3)], axis=1).astype(float)
    below = np.cumsum(cy, axis=1) - cy
    p_a = (cx * (below + 0.5 * cy)).sum(axis=1) / n ** 2
    ranks = rankdata(np.concatenate([xb, yb], axis=1), axis=1)
    p_b = (ranks[:, :n].sum(axis=1) - n * (n + 1) / 2) / n ** 2
    big = 2 * n
    t = cx + cy
    var_a = (big + 1) * (1 - (t ** 3 - t).sum(axis=1) / (big ** 3 - big)) / (12.0 * n * n)
    var_b = (big + 1) / (12.0 * n * n)
    z = ((p_a + p_b) / 2 - 0.5) / np.sqrt((var_a + var_b) / 4)
    pvalues = 2 * sps.norm.sf(np.abs(z))
    first = cs.rank_test([xa[0], xb[0]], [ya[0], yb[0]])
    assert first.pvalue == pytest.approx(pvalues[0], rel=1e-9)
    power = float(np.mean(pvalues < 0.05))
    # the seeds the simulated power implies (power = Phi(sqrt(n) k - z_alpha))
    za, zb = sps.norm.ppf(0.975), sps.norm.ppf(0.8)
    n_sim = n * ((za + zb) / (za + sps.norm.ppf(power))) ** 2
    assert abs(n_sim / n - 1.0) < 0.10, (n, power, n_sim)


def test_ranking_uses_the_statistic_it_names_and_exact_needs_every_run():
    assert cs.ranking({"Y": 4.1, "X": 5.0}, lower_is_better=False) == ["X", "Y"]
    assert cs.ranking({"Y": 4.1, "X": 5.0, "Z": None}, lower_is_better=True) == ["Y", "X", "Z"]
    assert cs.constant_value([[1.0, 1.0], [1.0]]) == 1.0
    assert cs.constant_value([[1.0, np.nan]]) is None  # a run without a value: not exact
    assert cs.constant_value([[1.0, 2.0]]) is None
    part = cs.stratified_bootstrap([[1.0, 1.0, np.nan]], "median")
    assert (part.low, part.high, part.exact, part.missing) == (1.0, 1.0, False, 1)


def test_resamples_for_a_holm_level_leave_enough_in_each_tail():
    assert cs.resamples_for(0.05) == 2000 // (50 // cs.TAIL_RESAMPLES)
    level = 0.05 / 15
    n = cs.resamples_for(level)
    assert n * level / 2 >= cs.TAIL_RESAMPLES and n == 15_000
    assert cs.resamples_for(0.5) == cs.N_BOOT
    with pytest.raises(ParameterError, match="level"):
        cs.resamples_for(0.0)


def test_zero_width_interval_prints_as_such():
    from cartpos.report.number_format import estimate_text

    constant = cs.stratified_bootstrap([[2.0, 2.0, 2.0]], "median")
    assert estimate_text(constant) == "2"
    assert estimate_text(constant, exact_words=True) == "2 (exact: all 3 runs equal)"
    narrow = cs.Estimate(2.0, 2.0, 2.0, 9, "stratified bootstrap")
    assert estimate_text(narrow) == "2 [2, 2]"


def test_one_median_ci_record_serves_every_table():
    from cartpos.report import claims, findings

    x = [3.0, 1.0, np.nan, 2.0, 7.0]
    d = cs.median_ci(x, seed=5)
    e = cs.percentile_bootstrap(x, seed=5)
    assert d == {"median": e.value, "ci_low": e.low, "ci_high": e.high, "n": 5,
                 "n_defined": 4}
    assert not hasattr(findings, "ci_summary")  # the findings use median_ci itself
    part = claims.Part("x", np.asarray(x), np.array([1.0, 0.0, 1.0, 1.0, 0.0]))
    c = claims._summary(part, seed=5)
    assert list(c) == ["median", "ci_low", "ci_high", "fraction_holding", "n", "n_defined"]
    assert {k: c[k] for k in d} == d and c["fraction_holding"] == 0.6
    s = cs.summarize(x, seed=5)
    assert (s["median"], s["ci_low"], s["n"]) == (d["median"], d["ci_low"], 4)


@pytest.mark.parametrize("confidence", [0.95, 0.9, 0.99, 0.8])
def test_median_order_bounds_are_scipys_ranks(confidence):
    # scipy's quantile_test interval on 0..n-1 is its ranks: ours, for every n up to 150
    for n in [*range(0, 151), 1999, 10_007, 100_000, 1_000_003]:
        x = np.arange(float(n))
        ours = cs.median_order_bounds(n, confidence)
        if n == 0:
            assert ours is None
            continue
        ci = sps.quantile_test(x, q=np.median(x), p=0.5).confidence_interval(confidence)
        theirs = None if np.isnan(ci.low) else (int(ci.low), int(ci.high))
        assert ours == theirs, (n, confidence)


def test_median_order_bounds_refuses_bad_levels():
    with pytest.raises(ParameterError, match=r"strictly between 0 and 1, got 1\.0"):
        cs.median_order_bounds(10, 1.0)
    with pytest.raises(ParameterError, match="n must be >= 0, got -1"):
        cs.median_order_bounds(-1)
    assert cs.median_order_bounds(5) is None and cs.median_order_bounds(6) == (0, 5)
