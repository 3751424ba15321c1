import numpy as np
import pytest

from cartpos.errors import ParameterError
from cartpos.stats import bootstrap_ci, fraction_holding, iqm, iqr, summarize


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
