"""The ``exact`` integrator's coefficients against 700-digit arithmetic, down to alpha = -1e-300."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest

from cartpos.core.dynamics import ZOH_SERIES_BELOW, CartParams, step, zoh_phi

ALPHAS = [-1e-300, -1e-200, -1e-100, -1e-30, -1e-16, -1e-12, -1e-8, -1e-5, -1e-3, -0.01,
          -0.1, -0.4999, -0.5, -0.5001, -0.9, -1.0, -2.0, -5.0, -10.0, -50.0, -100.0,
          *(-np.logspace(-300, 2, 41)).tolist()]
DTS = [0.2, 0.1, 1e-3, 1.0]


def reference(alpha: float, beta: float, dt: float) -> tuple:
    """``(xv, xV, vv, vV)`` in arbitrary precision: enough digits for e^z - 1 - z at 1e-300."""
    with mpmath.workdps(700):
        a, b, h = mpmath.mpf(alpha), mpmath.mpf(beta), mpmath.mpf(dt)
        e = mpmath.expm1(a * h)
        return e / a, b * (e / a - h) / a, 1 + e, b * e / a


@pytest.mark.parametrize("dt", DTS)
def test_zoh_coefficients_to_a_few_ulps(dt):
    worst = 0.0
    for alpha in ALPHAS:
        got = CartParams(alpha=alpha, beta=10.0, dt=dt).zoh
        for name, g, r in zip(("xv", "xV", "vv", "vV"), got, reference(alpha, 10.0, dt),
                              strict=True):
            rel = float(abs((mpmath.mpf(g) - r) / r))
            assert rel < 1e-14, (alpha, dt, name, g, mpmath.nstr(r, 20))
            worst = max(worst, rel)
    assert worst > 0  # the comparison is not vacuous


def test_one_step_from_rest_is_half_beta_dt_squared_v():
    # x(dt) = beta V dt^2 / 2 as alpha -> 0: 0.4 m for V = 2 V, beta 10, dt 0.2 s
    for alpha in (-1e-12, -1e-300):
        x, v = step((0.0, 0.0), 2.0, CartParams(alpha=alpha), "exact")
        assert x == pytest.approx(0.4, rel=1e-12) and v == pytest.approx(4.0, rel=1e-12)


def test_the_papers_carts_keep_the_closed_form_bits():
    # |alpha dt| >= 0.1 takes the closed form, so the study's numbers do not move
    for alpha, dt in ((-1.0, 0.2), (-1.0, 0.1), (-1.01, 0.2), (-1.01, 0.1)):
        a, b, h = alpha, 10.0, dt
        e = math.expm1(a * h)
        assert abs(a * h) >= ZOH_SERIES_BELOW
        assert CartParams(alpha=a, dt=h).zoh == (e / a, b * (e / a - h) / a, 1.0 + e, b * e / a)


def test_series_meets_the_closed_form_at_the_switch():
    for z in (-ZOH_SERIES_BELOW, ZOH_SERIES_BELOW * 0.999, -0.05):
        phi1, phi2 = zoh_phi(z)
        e = math.expm1(z)
        assert phi1 == pytest.approx(e / z, rel=1e-15)
        assert phi2 == pytest.approx((e - z) / z**2, rel=1e-13)  # the closed form's own error
