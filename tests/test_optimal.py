import json
import re

import numpy as np
import pytest

from cartpos.cli.main import main
from cartpos.control.optimal import (
    BASELINES,
    PAPER_DT,
    OptimumResult,
    baseline_rollouts,
    best_total_reward,
    min_time,
    optimum_summary,
    rest,
    rest_time,
    score_sequence,
)
from cartpos.control.optimal import dfs as kernels
from cartpos.control.optimal.verify import band_ok, rest_ok
from cartpos.core.dynamics import INTEGRATORS, CartParams, advance, integrator_code, simulate
from cartpos.errors import CartposError, ConfigError, ParameterError, UnknownNameError
from cartpos.learn.qlearning import train_reference
from cartpos.learn.train_config import TrainConfig, voltage_grid
from cartpos.rewards import REWARDS

P = CartParams()
V = voltage_grid()
ITEMS = ("min_time_0.1", "min_time_1", "min_time_rest", "best_quadratic", "best_tent",
         "best_sparse")


@pytest.fixture(scope="module")
def summaries():
    return {(integ, dt): optimum_summary(P.replace(dt=dt), integ, timings=False)
            for integ in INTEGRATORS for dt in (0.2, 0.1)}


def test_counterexample_of_issue_11():
    # 5, 1, 1, 1, 1, -4 then 0 puts the euler cart exactly at r = 10 with v = 0 after step 6
    seq = [5.0, 1.0, 1.0, 1.0, 1.0, -4.0] + [0.0] * 44
    xs, vs = simulate(seq, P, "euler")
    assert xs[6] == 10.0 and vs[6] == 0.0 and xs[-1] == 10.0 and vs[-1] == 0.0
    res = rest_time(P, "euler")
    assert res.value == 6 and res.proven and res.bound == 6
    assert rest_ok(res.voltages, P, "euler", 6)
    # no rest before step 6: the same search over a horizon of 5 steps finds none
    short = rest_time(P, "euler", steps=5)
    assert short.value is None and short.proven and short.bound is None
    # the same mechanism under semi-implicit (whose old answer, 7, was also wrong)
    assert rest_time(P, "semi-implicit").value == 6


@pytest.mark.slow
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
    assert s["methods"]["best_sparse"] == "state-graph-dp"
    s = optimum_summary(P.replace(dt=0.1), "paper-code", timings=False, continuous=False)
    # dt 0.1: 5 m per step at most, so two steps, and -(5)^2 = -25 for R1
    assert s["min_time_steps"] == {"0.1": 2, "1": 2, "rest": 3}
    assert s["best_total_reward"] == {"quadratic": -25.0, "tent": 245.0, "sparse": 245.0}


@pytest.mark.slow
def test_paper_numbers(summaries):
    s = summaries
    assert s["euler", 0.2]["min_time_steps"] == {"0.1": 5, "1": 4, "rest": 6}
    assert s["semi-implicit", 0.2]["min_time_steps"] == {"0.1": 4, "1": 3, "rest": 6}
    assert s["exact", 0.2]["min_time_steps"] == {"0.1": 5, "1": 4, "rest": None}
    assert s["euler", 0.2]["best_total_reward"]["sparse"] == 230.0
    assert s["exact", 0.2]["best_total_reward"]["sparse"] == 231.0
    assert s["euler", 0.1]["best_total_reward"]["tent"] == pytest.approx(219.2805, abs=1e-4)
    assert "Lindemann" in s["exact", 0.2]["notes"]["min_time_rest"]
    assert s["exact", 0.2]["methods"]["min_time_rest"] == "theorem"
    # dt 0.1: q = 0.9 = 9/10 and every |V| < 10, so the search dies after one step
    assert s["euler", 0.1]["min_time_steps"]["rest"] is None
    for summary in s.values():  # every item of the paper's settings is proven
        assert all(summary["proven"][item] is True for item in ITEMS)
        assert all(summary["continuous"]["proven"].values()) is False


@pytest.mark.slow
def test_every_result_reproduces(summaries):
    for (integ, dt), s in summaries.items():
        p = P.replace(dt=dt)
        for rw in REWARDS:
            seq = s["best_reward_voltages"][rw]
            assert set(seq) <= set(V) and len(seq) == 50
            assert score_sequence(seq, p, integ, rw) == s["best_total_reward"][rw]
            assert s["bounds"][f"best_{rw}"] == s["best_total_reward"][rw]
            assert s["best_reward_positions"][rw] == simulate(seq, p, integ)[0]
            assert s["continuous"]["best_total_reward"][rw] >= s["best_total_reward"][rw] - 1e-9
        for key, band in (("0.1", 0.1), ("1", 1.0)):
            k = s["min_time_steps"][key]
            assert band_ok(s["min_time_voltages"][key], p, integ, k, band)
            assert not band_ok(s["min_time_voltages"][key], p, integ, k - 1, band)
            assert s["bounds"][f"min_time_{key}"] == k
            assert s["continuous"]["min_time_steps"][key] <= k
        k = s["min_time_steps"]["rest"]
        if k is not None:
            assert rest_ok(s["min_time_voltages"]["rest"], p, integ, k)


def _settle(xs, band):
    out = np.flatnonzero(np.abs(np.asarray(xs) - 10.0) > band)
    return 0 if out.size == 0 else int(out[-1]) + 1


@pytest.mark.slow
@pytest.mark.parametrize("integ", INTEGRATORS)
def test_controllers_never_beat_the_optimum(integ, summaries):
    for rw, dt in PAPER_DT.items():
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
                        assert _settle(ro.positions, band) >= s["min_time_steps"][key]


@pytest.mark.slow
@pytest.mark.parametrize("integ", ["paper-code", "euler"])
def test_qlearning_never_beats_the_optimum(integ, summaries):
    for rw, dt in PAPER_DT.items():
        best = summaries[integ, dt]["best_total_reward"][rw]
        for seed in (0, 1):
            cfg = TrainConfig(reward=rw, integrator=integ, dt=dt, samples=20, seed=seed)
            res = train_reference(cfg)
            assert res.greedy.rewards.sum() <= best + 1e-9
            assert res.round_totals.max() <= best + 1e-9


@pytest.mark.slow
def test_paper_settings_score_each_reward_at_the_papers_dt(summaries):
    s = optimum_summary(P, "euler", timings=False, continuous=False, paper_settings=True)
    assert s["settings"]["reward_dt"] == {"quadratic": 0.2, "tent": 0.1, "sparse": 0.2}
    assert s["best_total_reward"]["tent"] == summaries["euler", 0.1]["best_total_reward"]["tent"]
    assert s["best_total_reward"]["sparse"] == 230.0
    assert s["min_time_steps"] == summaries["euler", 0.2]["min_time_steps"]


@pytest.mark.slow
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
    for key in ("0.1", "1"):
        assert s["min_time_steps"][key] >= full["min_time_steps"][key]


def test_kernel_step_is_the_simulators_step():
    rng = np.random.default_rng(5)
    for integ in INTEGRATORS:
        p = CartParams(alpha=-0.37, beta=7.3, dt=0.13)
        for x, v, u in rng.uniform(-20, 20, size=(200, 3)):
            args = (float(x), float(v), float(u), p.dt, p.alpha, p.beta, *p.zoh)
            code = integrator_code(integ)
            assert kernels.step(code, *args) == advance(code, *args)


def test_budget_exhaustion_is_not_proven():
    # a band search with a tiny node budget: achieved (re-simulated), not proven, bounded
    p = P.replace(dt=0.1)  # the minimum is 9; proving that 8 is impossible takes ~3500 nodes
    res = min_time(p, "euler", 0.1, node_limit=100)
    assert not res.proven and res.bound == 8 and res.value >= 9 and "ran out" in res.note
    assert band_ok(res.voltages, p, "euler", res.value, 0.1)
    # exhausting k = 8 and a witness for 9 (here from the MILP) is a proof again
    assert min_time(p, "euler", 0.1, node_limit=5000) == min_time(p, "euler", 0.1)
    got = best_total_reward(P, "euler", "sparse", node_limit=10)
    assert not got.proven and got.value <= 230.0 <= got.bound
    got = best_total_reward(P, "exact", "quadratic", node_limit=10)
    assert not got.proven and got.value <= -132.09341177656 <= got.bound
    assert "not a proof" in got.note


def test_rest_state_limit_is_not_proven(monkeypatch):
    monkeypatch.setattr(rest, "MAX_REST_STATES", 3)
    res = rest_time(P, "euler")
    assert res.value is None and not res.proven and res.bound is not None and res.bound <= 6


def test_result_is_frozen():
    res = rest_time(P, "paper-code")
    assert isinstance(res, OptimumResult) and res.to_dict()["voltages"][:2] == [5.0, 0.0]
    with pytest.raises(AttributeError):
        res.value = 1


def test_cli_optimal_json(capsys):
    assert main(["optimal", "--integrator", "euler", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("settings", "min_time_steps", "best_total_reward", "min_time_voltages",
                "best_reward_voltages", "proven", "bounds", "methods", "continuous",
                "timings_s"):
        assert key in out
    assert out["min_time_steps"] == {"0.1": 5, "1": 4, "rest": 6}
    assert all(out["proven"][item] is True for item in ITEMS)
    assert out["settings"]["integrator"] == "euler" and out["settings"]["cart"]["dt"] == 0.2
    assert out["settings"]["reward_dt"]["tent"] == 0.2 and out["settings"]["steps"] == 50


def test_cli_optimal_human(capsys):
    assert main(["optimal", "--integrator", "euler", "--no-timings"]) == 0
    text = capsys.readouterr().out
    assert "task with euler (default), dt 0.2 s, horizon 50 steps (10 s)" in text
    assert "rest exactly at the target (v = 0): 6 steps (1.2 s), proven" in text
    assert "R3 sparse: 230 points, proven" in text
    assert "None" not in text and "{" not in text and "solver results, not proven" in text
    assert main(["optimal", "--integrator", "exact", "--paper-settings", "--no-continuous",
                 "--no-timings"]) == 0
    text = capsys.readouterr().out
    assert "rest exactly at the target (v = 0): impossible within 50 steps, proven" in text
    assert "R2 tent (at dt 0.1 s): 220.883 m, proven" in text
    assert main(["optimal", "--integrator", "euler", "--no-continuous", "--no-timings",
                 "--steps", "8", "--voltages=-5,0,5"]) == 0
    assert "voltages: 3 values: -5, 0, 5 V" in capsys.readouterr().out


@pytest.mark.slow
def test_cli_human_says_what_is_not_proven(monkeypatch):
    from functools import partial

    from cartpos.cli.optimal import human
    from cartpos.control.optimal import bands, summary

    monkeypatch.setattr(summary, "min_time", partial(bands.min_time, node_limit=100))
    monkeypatch.setattr(summary, "best_total_reward",
                        partial(summary.best_total_reward, node_limit=10))
    out = optimum_summary(P.replace(dt=0.1), "euler", continuous=False, timings=False)
    text = "\n".join(human(out))
    assert ("±0.1 m of the target: 9 steps (0.9 s), not proven (depth-first search+milp; "
            "the optimum is at least 8 steps)") in text
    assert re.search(r"R1 quadratic: -[0-9.]+ m², not proven \(branch-and-bound; the optimum "
                     r"is at most -[0-9.]+ m²\)", text)
    assert out["proven"]["min_time_0.1"] is False and out["bounds"]["min_time_0.1"] == 8


@pytest.mark.parametrize("argv, msg", [
    (["optimal", "--integrator", "rk4"], "unknown integrator"),
    (["optimal", "--voltages", "1,x"], "bad voltage set"),
    (["optimal", "--voltages", "3"], "at least two distinct"),
    (["optimal", "--voltages", "1,1"], "at least two distinct"),
    (["optimal", "--target", "25"], "target must lie within the bounds"),
    (["optimal", "--steps", "0"], "--steps must be an integer >= 1"),
    (["optimal", "--dt", "3"], "unstable"),
    (["train", "--target", "-11", "--samples", "1"], "target must lie within the bounds"),
])
def test_cli_optimal_errors(argv, msg, capsys):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert msg in captured.err and captured.err.count("\n") == 1 and captured.out == ""


def test_api_errors():
    with pytest.raises(ParameterError, match="band must be"):
        min_time(P, "euler", 0.0)
    with pytest.raises(ParameterError, match="steps must be"):
        best_total_reward(P, "euler", "sparse", steps=0)
    with pytest.raises(ConfigError, match="at least two distinct finite"):
        best_total_reward(P, "euler", "sparse", voltages=[1.0, float("inf")])
    with pytest.raises(ConfigError, match="voltages must be numbers"):
        rest_time(P, "euler", voltages=["a", "b"])
    with pytest.raises(UnknownNameError):
        best_total_reward(P, "euler", "nonsense")
    with pytest.raises(CartposError):
        optimum_summary(P, "leapfrog")
    with pytest.raises(ParameterError, match="target must lie within the bounds"):
        CartParams(target=20.5)
