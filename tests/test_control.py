import json

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from cartpos.cli.main import main
from cartpos.control.controllers import (
    LQRController,
    PController,
    PDController,
    lqr_default,
    pd_default,
)
from cartpos.control.lqr import DEFAULT_R, discrete_model, lqr_design, place_double_pole
from cartpos.core.dynamics import INTEGRATORS, CartParams, step
from cartpos.errors import ParameterError
from cartpos.learn.train_config import voltage_grid
from cartpos.learn.trajectory import rollout

P = CartParams()


def test_discrete_model_by_hand():
    A, B = discrete_model(P, "euler")
    assert np.allclose(A, [[1, 0.2], [0, 0.8]]) and np.allclose(B, [0, 2])
    A, B = discrete_model(P, "semi-implicit")
    assert np.allclose(A, [[1, 0.16], [0, 0.8]]) and np.allclose(B, [0.4, 2])
    A, B = discrete_model(P, "paper-code")
    assert A.tolist() == [[1.0, 0.0], [0.0, 0.0]] and B.tolist() == [2.0, 10.0]


@pytest.mark.parametrize("dt", [0.2, 0.1, 0.05])
def test_zoh_matches_cont2discrete(dt):
    p = P.replace(dt=dt, alpha=-1.7, beta=3.0)
    A, B = discrete_model(p, "exact")
    Ad, Bd, *_ = scipy.signal.cont2discrete(
        (np.array([[0, 1], [0, p.alpha]]), np.array([[0], [p.beta]]), np.eye(2), np.zeros((2, 1))),
        dt, method="zoh")
    assert np.max(np.abs(A - Ad)) < 1e-12 and np.max(np.abs(B - Bd.ravel())) < 1e-12


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_model_predicts_step(integrator):
    A, B = discrete_model(P, integrator)
    s = np.array([1.3, -2.1])
    assert np.allclose(A @ s + B * 3.0, step(tuple(s), 3.0, P, integrator), atol=1e-12)


def test_p_deadbeat_under_paper_code():
    kp = 1.0 / (P.dt * P.beta)  # 0.5 V/m: x_1 = x_0 + dt beta kp (r - x_0) = r
    ro = rollout(PController(kp, P.target), P, "paper-code", 10)
    assert ro.positions[1] == 10.0
    assert np.all(ro.positions[1:] == 10.0)
    assert ro.voltages[0] == 5.0 and np.all(ro.voltages[1:] == 0.0)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_lqr_gain_is_riccati(integrator):
    d = lqr_design(P, integrator, q_x=2.0, q_v=0.3, r=0.5)
    A, B = discrete_model(P, integrator)
    Bm = B.reshape(2, 1)
    Pm = scipy.linalg.solve_discrete_are(A, Bm, np.diag([2.0, 0.3]), np.array([[0.5]]))
    K = np.linalg.inv(np.array([[0.5]]) + Bm.T @ Pm @ Bm) @ Bm.T @ Pm @ A
    assert np.allclose(d.K, K.ravel(), rtol=1e-12, atol=1e-12)
    # independent check: the Riccati recursion converges to the same gain
    X = np.diag([2.0, 0.3])
    for _ in range(5000):
        Kk = np.linalg.solve(0.5 + Bm.T @ X @ Bm, Bm.T @ X @ A)
        X = np.diag([2.0, 0.3]) + A.T @ X @ (A - Bm @ Kk)
    assert np.allclose(d.K, Kk.ravel(), rtol=1e-8)
    assert np.all(np.abs(d.closed_loop_poles) < 1)


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("dt", [0.2, 0.1])
def test_pd_default_is_critically_damped(integrator, dt):
    p = P.replace(dt=dt)
    c = pd_default(p, integrator)
    A, B = discrete_model(p, integrator)
    poles = np.linalg.eigvals(A - np.outer(B, [c.kp, c.kd]))
    want = np.exp(-np.sqrt(p.beta * 0.5) * dt)
    assert np.allclose(poles, want, atol=1e-6)
    ro = rollout(c, p, integrator, 50)
    assert abs(ro.positions[-1] - 10.0) < 0.01 and np.max(np.abs(ro.voltages)) <= 5.0


def test_pd_and_lqr_saturate_and_round():
    c = PDController(1.0, 0.1, 10.0)
    assert c(0.0, 0.0) == 5.0 and c(20.0, 0.0) == -5.0
    assert c(9.0, 1.0) == pytest.approx(0.9)
    r = PDController(1.0, 0.1, 10.0, levels=voltage_grid())
    assert r(9.0, 1.0) == 1.0
    lq = LQRController(2.0, 0.5, 10.0)
    assert lq(0.0, 0.0) == 5.0 and lq(10.0, 2.0) == -1.0
    assert LQRController(2.0, 0.5, 10.0, clip=None)(0.0, 0.0) == 20.0


def test_lqr_default_tuning_reaches_target():
    for integrator in INTEGRATORS:
        c = lqr_default(P, integrator)
        ro = rollout(c, P, integrator, 50)
        assert abs(ro.positions[-1] - 10.0) < 1e-3
    assert lqr_default(P, "exact").k_x == lqr_design(P, "exact", r=DEFAULT_R).K[0]


def test_errors():
    with pytest.raises(ParameterError, match="kp must be"):
        PDController(-1.0, 0.1)
    with pytest.raises(ParameterError, match="kd must be"):
        PDController(1.0, float("nan"))
    with pytest.raises(ParameterError, match="clip must be"):
        LQRController(1.0, 0.1, clip=0.0)
    with pytest.raises(ParameterError, match="r must be"):
        lqr_design(P, "euler", r=0.0)
    with pytest.raises(ParameterError, match="q_v must be"):
        lqr_design(P, "euler", q_v=-1.0)
    with pytest.raises(ParameterError, match="pole must"):
        place_double_pole(P, "euler", 1.5)


def test_cli_control_pd_lqr(capsys):
    assert main(["control", "--controller", "pd", "--integrator", "exact", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["controller"] == "pd" and out["gains"]["clip"] == 5.0
    assert max(abs(v) for v in out["voltages"]) <= 5.0
    assert main(["control", "--controller", "lqr", "--q-x", "3", "--r", "0.1",
                 "--round-to=-5:5:1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["voltages"]) <= set(voltage_grid())
    assert main(["control", "--controller", "pd", "--kp", "0.5", "--kd", "0.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["gains"]["kp"] == 0.5 and out["gains"]["kd"] == 0.2


@pytest.mark.parametrize("argv, msg", [
    (["control", "--controller", "pd", "--kp", "1"], "both --kp and --kd"),
    (["control", "--controller", "lqr", "--r", "-1"], "r must be"),
    (["control", "--controller", "pid"], "unknown controller"),
])
def test_cli_control_errors(argv, msg, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1
