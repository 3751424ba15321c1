import itertools
import json

import numpy as np
import pytest

from cartpos.agents.qlearning import train_reference
from cartpos.cli.main import main
from cartpos.config import TrainConfig, voltage_grid
from cartpos.dynamics import INTEGRATORS, CartParams, simulate
from cartpos.errors import CartposError, ParameterError, UnknownNameError
from cartpos.optimal import (
    BASELINES,
    baseline_rollouts,
    best_reward,
    min_time,
    optimum_summary,
    rest_time,
    score_sequence,
)
from cartpos.optimal import milp as M
from cartpos.optimal.lattice import Lattice
from cartpos.optimal.linear import response
from cartpos.optimal.search import best_sequence
from cartpos.rewards import REWARDS

P = CartParams()
V = voltage_grid()
PAPER = {"quadratic": 0.2, "tent": 0.1, "sparse": 0.2}


@pytest.fixture(scope="module")
def summaries():
    out = {}
    for integ in INTEGRATORS:
        for dt in (0.2, 0.1):
            out[integ, dt] = optimum_summary(P.replace(dt=dt), integ, timings=False)
    return out


def test_paper_code_by_hand():
    # V = 5 moves the cart by dt beta V = 10 m in one step; V = 0 then holds it.
    xs, vs = simulate([5.0, 0.0, 0.0], P, "paper-code")
    assert xs == [0.0, 10.0, 10.0, 10.0] and vs == [0.0, 50.0, 0.0, 0.0]
    s = optimum_summary(P, "paper-code", timings=False)
    # at step 1 the cart is at r but moving at 50 m/s; rest (v = 0) needs the V = 0 step
    assert s["min_time_steps"] == {"0.1": 1, "1": 1, "rest": 2}
    assert s["min_time_voltages"]["rest"][:2] == [5.0, 0.0]
    assert s["best_total_reward"] == {"quadratic": 0.0, "tent": 250.0, "sparse": 250.0}
    assert s["best_reward_voltages"]["sparse"] == [5.0] + [0.0] * 49
    s = optimum_summary(P.replace(dt=0.1), "paper-code", timings=False, continuous=False)
    # dt 0.1: 5 m per step at most, so two steps, and -(5)^2 = -25 for R1
    assert s["min_time_steps"] == {"0.1": 2, "1": 2, "rest": 3}
    assert s["best_total_reward"] == {"quadratic": -25.0, "tent": 245.0, "sparse": 245.0}


def _brute(params, integ, steps):
    best = dict.fromkeys(REWARDS, -np.inf)
    first = {b: None for b in (0.1, 1.0)}
    for seq in itertools.product(V, repeat=steps):
        for rw in REWARDS:
            best[rw] = max(best[rw], score_sequence(seq, params, integ, rw))
        xs = np.array(simulate(seq, params, integ)[0])
        if np.all((xs[1:] >= params.x_min) & (xs[1:] <= params.x_max)):
            for b in first:
                ok = np.flatnonzero(np.abs(xs - params.target) > b)
                k = 0 if ok.size == 0 else int(ok[-1]) + 1
                if k <= steps and (first[b] is None or k < first[b]):
                    first[b] = k
    return best, first


@pytest.mark.parametrize("integ", ["euler", "exact"])
def test_against_brute_force(integ):
    steps = 4
    p = P.replace(target=4.0)
    best, first = _brute(p, integ, steps)
    resp = response(p, integ, steps)
    for rw in REWARDS:
        got = best_reward(p, integ, rw, V, steps)
        assert got["complete"] and got["value"] == pytest.approx(best[rw], abs=1e-9)
    sol = M.sparse_program(resp, V, p, -M.EDGE, False).solve()
    assert score_sequence(sol.voltages, p, integ, "sparse") == best["sparse"]
    sol = M.tent_program(resp, V, p, False).solve()
    assert score_sequence(sol.voltages, p, integ, "tent") == pytest.approx(best["tent"], abs=1e-6)
    for b, k in first.items():
        got = min_time(p, integ, b, V, steps)
        assert got["steps"] == k and (k is None or got["verified"])


@pytest.mark.parametrize("integ", ["euler", "semi-implicit"])
def test_milp_agrees_with_search_full_horizon(integ):
    for dt, rw in ((0.2, "sparse"), (0.1, "tent")):
        p = P.replace(dt=dt)
        resp = response(p, integ, 50)
        prog = M.sparse_program(resp, V, p, -M.EDGE, False) if rw == "sparse" else \
            M.tent_program(resp, V, p, False)
        sol = prog.solve()
        got = best_reward(p, integ, rw)
        assert score_sequence(sol.voltages, p, integ, rw) == pytest.approx(got["value"], abs=1e-6)
        assert sol.bound == pytest.approx(got["value"], abs=1e-6)


def test_lattice_agrees_with_search():
    p = P.replace(dt=0.1)
    volts = voltage_grid(5, 0.5)
    lat = Lattice(p, volts, 50)
    for rw in REWARDS:
        value, seq = lat.best_reward(rw)
        _seq2, cost, _, complete = best_sequence(p, "paper-code", rw, volts, 50)
        assert complete
        assert value == pytest.approx(-cost, abs=1e-9)
        assert score_sequence(seq, p, "paper-code", rw) == pytest.approx(value, abs=1e-9)


def test_paper_numbers(summaries):
    s = summaries
    assert s["euler", 0.2]["min_time_steps"] == {"0.1": 5, "1": 4, "rest": 8}
    assert s["euler", 0.2]["best_total_reward"]["sparse"] == 230.0
    assert s["exact", 0.2]["best_total_reward"]["sparse"] == 231.0
    assert s["exact", 0.2]["min_time_steps"]["rest"] is None
    assert "Lindemann" in s["exact", 0.2]["proofs"]["min_time_rest"]
    assert s["euler", 0.1]["min_time_steps"]["rest"] is None
    assert "denominator" in s["euler", 0.1]["proofs"]["min_time_rest"]


def test_every_result_reproduces(summaries):
    for (integ, dt), s in summaries.items():
        p = P.replace(dt=dt)
        for rw in REWARDS:
            seq = s["best_reward_voltages"][rw]
            assert set(seq) <= set(V) and len(seq) == 50
            assert score_sequence(seq, p, integ, rw) == s["best_total_reward"][rw]
            assert s["proofs"][f"best_{rw}"] is True
            c = s["continuous"]
            assert c["best_total_reward"][rw] >= s["best_total_reward"][rw] - 1e-9
        for key, band in (("0.1", 0.1), ("1", 1.0)):
            k = s["min_time_steps"][key]
            xs = np.array(s["min_time_positions"][key])
            assert np.all(np.abs(xs[k:] - 10.0) <= band)
            assert s["continuous"]["min_time_steps"][key] <= k
        k = s["min_time_steps"]["rest"]
        if k is not None:
            xs, vs = simulate(s["min_time_voltages"]["rest"], p, integ)
            assert abs(xs[k] - 10) <= 1e-9 and abs(vs[k]) <= 1e-9
            assert abs(xs[-1] - 10) <= 1e-9 and abs(vs[-1]) <= 1e-9


def _settle(xs, band):
    out = np.flatnonzero(np.abs(np.asarray(xs) - 10.0) > band)
    return 0 if out.size == 0 else int(out[-1]) + 1


@pytest.mark.parametrize("integ", INTEGRATORS)
def test_controllers_never_beat_the_optimum(integ, summaries):
    for rw, dt in PAPER.items():
        s = summaries[integ, dt]
        p = P.replace(dt=dt)
        for levels, bound in ((V, s["best_total_reward"][rw]),
                              (None, s["continuous"]["best_total_reward"][rw])):
            ros = baseline_rollouts(p, integ, reward=rw, levels=levels)
            assert tuple(ros) == BASELINES
            for ro in ros.values():
                assert np.max(np.abs(ro.voltages)) <= 5.0
                assert ro.rewards.sum() <= bound + 1e-9
                if levels is not None and not ro.terminated:
                    for key, band in (("0.1", 0.1), ("1", 1.0)):
                        k = s["min_time_steps"][key]
                        assert _settle(ro.positions, band) >= k


@pytest.mark.parametrize("integ", ["paper-code", "euler"])
def test_qlearning_never_beats_the_optimum(integ, summaries):
    for rw, dt in PAPER.items():
        best = summaries[integ, dt]["best_total_reward"][rw]
        for seed in (0, 1):
            cfg = TrainConfig(reward=rw, integrator=integ, dt=dt, samples=20, seed=seed)
            res = train_reference(cfg)
            assert res.greedy.rewards.sum() <= best + 1e-9
            assert res.round_totals.max() <= best + 1e-9


def test_rest_euler_exact_rational():
    r = rest_time(P, "euler")
    assert r["steps"] == 8 and r["verified"] and r["proven"]
    assert rest_time(P.replace(dt=0.1), "semi-implicit")["steps"] is None


def test_deterministic():
    a = optimum_summary(P, "exact", timings=False)
    b = optimum_summary(P, "exact", timings=False)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_other_voltage_sets():
    s = optimum_summary(P, "euler", voltages=(-5.0, 0.0, 2.5, 5.0), continuous=False,
                        timings=False)
    full = optimum_summary(P, "euler", continuous=False, timings=False)
    for rw in REWARDS:
        assert s["best_total_reward"][rw] <= full["best_total_reward"][rw] + 1e-9
        assert set(s["best_reward_voltages"][rw]) <= {-5.0, 0.0, 2.5, 5.0}


def test_cli_optimal_json(capsys):
    assert main(["optimal", "--integrator", "euler", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("min_time_steps", "best_total_reward", "min_time_voltages",
                "best_reward_voltages", "continuous", "timings_s"):
        assert key in out
    assert out["min_time_steps"] == {"0.1": 5, "1": 4, "rest": 8}
    assert set(out["best_total_reward"]) == set(REWARDS)
    assert main(["optimal", "--integrator", "paper-code"]) == 0
    assert "rest 2" in capsys.readouterr().out


@pytest.mark.parametrize("argv, msg", [
    (["optimal", "--integrator", "rk4"], "unknown integrator"),
    (["optimal", "--voltages", "1,x"], "bad voltage set"),
    (["optimal", "--steps", "0"], "--steps must be"),
    (["optimal", "--dt", "3"], "unstable"),
])
def test_cli_optimal_errors(argv, msg, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1


def test_api_errors():
    with pytest.raises(ParameterError, match="band must be"):
        min_time(P, "euler", 0.0)
    with pytest.raises(ParameterError, match="steps must be"):
        best_reward(P, "euler", "sparse", steps=0)
    with pytest.raises(ParameterError, match="voltages must be"):
        best_reward(P, "euler", "sparse", voltages=[float("inf")])
    with pytest.raises(UnknownNameError):
        best_reward(P, "euler", "nonsense")
    with pytest.raises(CartposError):
        optimum_summary(P, "leapfrog")


def test_node_limit_fallbacks():
    got = best_reward(P, "euler", "sparse", node_limit=10)
    assert got["value"] == 230.0 and got["upper_bound"] == pytest.approx(230.0)
    assert got["complete"]
    got = best_reward(P, "exact", "quadratic", node_limit=10)
    assert not got["complete"]
    assert got["value"] <= -132.09341177656 <= got["upper_bound"]
