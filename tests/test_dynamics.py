import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from cartpos.core.dynamics import (
    INTEGRATORS,
    MOTOR_PRESETS,
    CartParams,
    check_stable,
    motor_to_alpha_beta,
    simulate,
    stability_limit,
    step,
)
from cartpos.errors import ParameterError, UnknownNameError, UnstableStepError


def test_defaults_are_the_papers():
    p = CartParams()
    assert (p.alpha, p.beta, p.target, p.x_min, p.x_max, p.dt) == (-1, 10, 10, -10, 20, 0.2)


@pytest.mark.parametrize("dt", [0.05, 0.1, 0.2, 0.7])
@pytest.mark.parametrize("alpha,beta", [(-1.0, 10.0), (-21.1, 3.0), (-0.3, 0.5)])
def test_exact_matches_scipy_zoh(dt, alpha, beta):
    p = CartParams(alpha=alpha, beta=beta, dt=dt)
    A = np.array([[0.0, 1.0], [0.0, alpha]])
    B = np.array([[0.0], [beta]])
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), dt, method="zoh")
    for x, v, V in [(0.0, 0.0, 5.0), (3.0, -2.0, -1.0), (-7.5, 12.0, 0.5)]:
        got = np.array(step((x, v), V, p, "exact"))
        want = Ad @ np.array([x, v]) + Bd[:, 0] * V
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_euler_by_hand():
    p = CartParams()
    # x' = 0 + 0.2*0, v' = 0 + 0.2*(0 + 10*5) = 10
    assert step((0.0, 0.0), 5.0, p, "euler") == (0.0, 10.0)
    # x' = 1 + 0.2*2 = 1.4, v' = 2 + 0.2*(-2 + 10) = 3.6
    x, v = step((1.0, 2.0), 1.0, p, "euler")
    assert x == pytest.approx(1.4, abs=1e-15) and v == pytest.approx(3.6, abs=1e-15)


def test_semi_implicit_uses_new_velocity():
    p = CartParams()
    x, v = step((0.0, 0.0), 5.0, p, "semi-implicit")
    assert v == 10.0 and x == pytest.approx(2.0, abs=1e-15)


@pytest.mark.parametrize("V", [-5, -3, -1, 0, 1, 2, 5])
def test_paper_code_moves_dt_beta_V_from_rest(V):
    p = CartParams()
    x, v = step((0.0, 0.0), float(V), p, "paper-code")
    assert v == 10.0 * V
    assert x == 0.2 * 10.0 * V


def test_paper_code_velocity_forgets_its_past_with_alpha_minus_one():
    p = CartParams()
    for v0 in (-37.0, 0.0, 50.0):
        _, v = step((3.0, v0), 2.0, p, "paper-code")
        assert v == 20.0


def test_paper_code_r1_cycle_10_8_10():
    p = CartParams(x0=0.0)
    xs, vs = simulate([5, -1, 1, -1, 1], p, "paper-code")
    assert xs == [0.0, 10.0, 8.0, 10.0, 8.0, 10.0]
    assert vs[1] == 50.0


def test_paper_code_r2_cycle_12_13_17_at_dt_01():
    p = CartParams(dt=0.1, x0=12.0)
    xs, _ = simulate([1, 4, -5, 1, 4, -5], p, "paper-code")
    np.testing.assert_allclose(xs, [12, 13, 17, 12, 13, 17, 12], rtol=0, atol=1e-9)


def test_paper_code_first_step_40_m_per_s():
    _, vs = simulate([4], CartParams(), "paper-code")
    assert vs[1] == 40.0
    assert (vs[1] - vs[0]) / 0.2 == pytest.approx(200.0)


def test_euler_does_not_reproduce_the_cycle():
    xs, _ = simulate([5, -1, 1, -1, 1], CartParams(), "euler")
    assert xs[1] == 0.0  # forward Euler: the first step does not move the cart


@pytest.mark.parametrize("kwargs,match", [
    ({"alpha": 0.0}, "alpha must be < 0"),
    ({"alpha": 2.0}, "alpha must be < 0"),
    ({"beta": 0.0}, "beta must be > 0"),
    ({"beta": -1.0}, "beta must be > 0"),
    ({"dt": -0.1}, "dt must be > 0"),
    ({"dt": 0.0}, "dt must be > 0"),
    ({"alpha": float("nan")}, "alpha must be finite"),
    ({"beta": float("inf")}, "beta must be finite"),
    ({"x_min": 20.0, "x_max": -10.0}, "x_min < x_max"),
    ({"x0": 30.0}, "x0 must lie within"),
    ({"target": "ten"}, "target must be a number"),
])
def test_bad_params(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        CartParams(**kwargs)


@pytest.mark.parametrize("integrator", ["euler", "semi-implicit"])
def test_explicit_euler_unstable_step_refused(integrator):
    p = CartParams(dt=2.0)
    with pytest.raises(UnstableStepError, match=r"dt < 2/\|alpha\| = 2 s.*'exact'"):
        check_stable(integrator, p)
    assert stability_limit(integrator, CartParams(dt=1.99)) is None
    check_stable("exact", p)


def test_paper_code_stability_depends_on_alpha_not_dt():
    check_stable("paper-code", CartParams(dt=5.0))
    with pytest.raises(UnstableStepError, match=r"\|alpha\| < 2"):
        check_stable("paper-code", CartParams(alpha=-2.0))


def test_unknown_integrator():
    with pytest.raises(UnknownNameError, match="unknown integrator 'rk4'"):
        step((0, 0), 1.0, CartParams(), "rk4")


def test_from_motor_formula():
    c = MOTOR_PRESETS["quanser-ip02"]
    alpha, beta = motor_to_alpha_beta(**c)
    denom = c["M"] * c["R_m"] * c["r_mp"] ** 2
    assert alpha == pytest.approx(
        -c["eta_g"] * c["K_g"] ** 2 * c["eta_m"] * c["K_t"] * c["K_m"] / denom - c["nu"] / c["M"])
    assert beta == pytest.approx(c["K_g"] * c["K_t"] * c["r_mp"] / denom)
    assert alpha == pytest.approx(-21.09, abs=0.05) and beta == pytest.approx(3.022, abs=0.01)
    p = CartParams.preset("quanser-ip02", dt=0.01)
    assert p.alpha == alpha and p.dt == 0.01
    # the preset is stiff: forward Euler at the paper's dt is refused
    with pytest.raises(UnstableStepError):
        check_stable("euler", CartParams.preset("quanser-ip02"))


def test_from_motor_refuses_bad_constants():
    c = dict(MOTOR_PRESETS["quanser-ip02"], M=0.0)
    with pytest.raises(ParameterError, match="M must be > 0"):
        CartParams.from_motor(**c)
    with pytest.raises(UnknownNameError, match="motor preset"):
        CartParams.preset("nope")


def test_params_frozen_and_replace():
    p = CartParams()
    with pytest.raises(AttributeError):
        p.alpha = -2.0  # type: ignore[misc]
    q = p.replace(alpha=-1.01)
    assert q.alpha == -1.01 and p.alpha == -1.0
    assert CartParams(**q.to_dict()) == q


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_all_integrators_converge_to_terminal_velocity(integrator):
    p = CartParams(dt=0.05)
    _, vs = simulate([1.0] * 400, p, integrator)
    limit = -p.beta / p.alpha if integrator != "paper-code" else p.beta / -p.alpha
    assert math.isclose(vs[-1], limit, rel_tol=1e-6)
