import numpy as np
import pytest

from cartpos.core.schedules import epsilon_at, epsilon_schedule
from cartpos.errors import ParameterError, UnknownNameError


def test_lin_breakpoints():
    n = 30000
    e = epsilon_schedule("lin", 40000, n_train=n)
    assert e[0] == 1.0
    assert e[9000] == pytest.approx(0.9, abs=1e-12)  # 30%
    assert e[21000] == pytest.approx(0.1, abs=1e-12)  # 70%
    assert e[n] == 0.0 and np.all(e[n:] == 0.0)
    assert np.all(e[:n] > 0.0)
    # slopes: eps0/(3n) in the outer 30%, 2 eps0/n in the middle
    assert e[1] - e[2] == pytest.approx(1 / (3 * n), rel=1e-9)
    assert e[15000] - e[15001] == pytest.approx(2 / n, rel=1e-9)
    assert e[25000] - e[25001] == pytest.approx(1 / (3 * n), rel=1e-9)
    assert np.all(np.diff(e) <= 0)


def test_lin_matches_incremental_definition():
    n, eps0 = 300, 0.8
    e = epsilon_schedule("lin", n + 5, eps0=eps0, n_train=n)
    inc = [eps0]
    for t in range(n + 4):
        if t < 0.3 * n or 0.7 * n <= t < n:
            inc.append(inc[-1] - eps0 / (3 * n))
        elif t < n:
            inc.append(inc[-1] - 2 * eps0 / n)
        else:
            inc.append(0.0)
    np.testing.assert_allclose(e[:n], inc[:n], atol=1e-12)
    assert e[n] == 0.0
    assert epsilon_at(n, eps0, n) == 0.0


def test_linear_and_exponential():
    e = epsilon_schedule("linear", 11, n_train=10)
    np.testing.assert_allclose(e, np.linspace(1, 0, 11), atol=1e-15)
    x = epsilon_schedule("exponential", 201, n_train=100, eps_min=0.01)
    assert x[0] == 1.0 and x[100] == pytest.approx(0.01) and x[200] == pytest.approx(0.01)


def test_schedule_errors():
    with pytest.raises(UnknownNameError, match="unknown schedule 'cosine'"):
        epsilon_schedule("cosine", 10)
    with pytest.raises(ParameterError, match="epsilon0 must lie in"):
        epsilon_schedule("lin", 10, eps0=1.5)
    with pytest.raises(ParameterError, match="n_train must be a positive integer"):
        epsilon_schedule("lin", 10, n_train=0)


@pytest.mark.parametrize("n_steps, n_train, eps0", [(150_000, 30_000, 1.0), (30_001, 30_000, 1.0),
                                                     (10, 30_000, 0.5), (50, 7, 0.3), (0, 5, 1.0)])
def test_lin_is_epsilon_at_at_every_step_and_callers_get_their_own_copy(n_steps, n_train, eps0):
    want = np.array([epsilon_at(k, eps0, n_train) for k in range(n_steps)], dtype=np.float64)
    got = epsilon_schedule("lin", n_steps, eps0=eps0, n_train=n_train)
    assert got.dtype == np.float64 and got.shape == (n_steps,)
    assert got.tobytes() == want.tobytes()
    got[:] = 7.0  # the memo behind it is not the caller's array
    assert epsilon_schedule("lin", n_steps, eps0=eps0, n_train=n_train).tobytes() == want.tobytes()
