"""cartpos.control.optimal against the independent exhaustive reference in exact arithmetic."""

import pytest

from cartpos.control.optimal import (
    best_total_reward,
    exhaustive_reference,
    min_time,
    rest_time,
    score_sequence,
)
from cartpos.control.optimal.verify import band_ok
from cartpos.core.dynamics import INTEGRATORS, CartParams, simulate
from cartpos.learn.train_config import voltage_grid

BANDS = {"0.1": 0.1, "1": 1.0}

CARTS = {
    "paper": CartParams(),
    "near": CartParams(target=3.0, x_min=-2.0, x_max=6.0),
    "odd": CartParams(alpha=-0.7, beta=3.5, dt=0.3, target=2.5, x_min=-4.0, x_max=7.5),
    "slow": CartParams(alpha=-1.5, beta=12.0, dt=0.05, target=1.2, x0=0.4, v0=-1.5),
}
CASES = [(voltage_grid(), 4), ((-5.0, 0.0, 5.0), 8), ((-3.0, -1.0, 2.0, 4.0), 6)]


def check_against_reference(p, integ, volts, steps):
    """Assert that every optimum lies in the reference's interval; return the reference."""
    ref = exhaustive_reference(p, integ, volts, steps)
    for key, band in BANDS.items():
        res = min_time(p, integ, band, volts, steps)
        lo, hi = ref.min_time[key]
        assert res.proven, (key, res)
        if lo is None:
            assert res.value is None and res.bound is None
            continue
        assert res.value is None or res.value >= lo
        if hi is not None:
            assert res.value is not None and res.value <= hi
        if res.value is not None:
            assert band_ok(res.voltages, p, integ, res.value, band)
    res = rest_time(p, integ, volts, steps)
    assert res.proven
    if ref.arithmetic == "fraction":
        assert res.value == ref.rest
    elif res.value == 0:  # exact: starts at rest at r
        assert ref.rest_gap == 0
    else:  # exact: no reachable state is at rest (60 digits), as the theorem says
        assert res.value is None and ref.rest_gap > 0
    for rw, (lo, hi) in ref.best.items():
        got = best_total_reward(p, integ, rw, voltages=volts, steps=steps)
        assert got.proven and got.bound == got.value
        assert lo - 1e-9 <= got.value <= hi + 1e-9, (rw, lo, got.value, hi)
        assert score_sequence(got.voltages, p, integ, rw) == got.value
    return ref


@pytest.mark.slow
@pytest.mark.parametrize("integ", INTEGRATORS)
@pytest.mark.parametrize("cart", sorted(CARTS))
def test_every_optimum_against_the_exhaustive_reference(integ, cart):
    p = CARTS[cart]
    for volts, steps in CASES:
        check_against_reference(p, integ, volts, steps)


def test_reference_by_hand():
    # paper-code: 10 m in one step, held by V = 0: rest at 2, R3 5 per step, R1 0
    ref = exhaustive_reference(CartParams(), "paper-code", voltage_grid(), 4)
    assert ref.rest == 2 and ref.min_time == {"0.1": (1, 1), "1": (1, 1)}
    assert ref.best == {"quadratic": (0.0, 0.0), "tent": (20.0, 20.0), "sparse": (20.0, 20.0)}
    assert ref.arithmetic == "fraction"
    # euler: x_1 = x_0, so the cart cannot be near r before step 2
    ref = exhaustive_reference(CartParams(), "euler", (-5.0, 5.0), 2)
    assert ref.min_time == {"0.1": (None, None), "1": (None, None)} and ref.rest is None
    assert ref.best["quadratic"][0] == -100.0 - 64.0  # x = 0, then x = 2 at best


@pytest.mark.slow
def test_counterexample_in_exact_arithmetic():
    # with every voltage, no rest within 5 steps; with 5, 1, -4 and 0 allowed, rest at 6
    assert exhaustive_reference(CartParams(), "euler", voltage_grid(), 5).rest is None
    assert exhaustive_reference(CartParams(), "euler", (-4.0, 0.0, 1.0, 5.0), 6).rest == 6
    got = rest_time(CartParams(), "euler", (-4.0, 0.0, 1.0, 5.0), 6)
    assert got.value == 6 and got.proven
    xs, vs = simulate(got.voltages, CartParams(), "euler")
    assert (xs[6], vs[6]) == (10.0, 0.0)


@pytest.mark.parametrize("p", [CartParams(target=9.0), CartParams(target=9.0, x_max=10.0)])
def test_ties_at_thresholds_are_bracketed(p):
    # paper-code moves in steps of 2 m: x = 10 lies exactly on the edge r + 1 of the 1 m band
    # and of R3's outer band (and on the bound x_max = 10), where float64 may fall either
    # side; the reference brackets those answers and the optimum must lie inside
    ref = check_against_reference(p, "paper-code", voltage_grid(), 3)
    assert ref.best["sparse"][0] < ref.best["sparse"][1]
    assert ref.min_time["1"][1] is None and ref.min_time["1"][0] == 1
