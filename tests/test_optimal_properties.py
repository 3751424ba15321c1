"""Property tests: random carts, voltage sets and horizons against the reported optima."""

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cartpos.control.optimal import (
    baseline_rollouts,
    best_total_reward,
    min_time,
    rest_time,
    score_sequence,
)
from cartpos.control.optimal.verify import band_ok, rest_ok
from cartpos.core.dynamics import INTEGRATORS, CartParams, simulate, stability_limit
from cartpos.learn.qlearning import train_reference
from cartpos.learn.train_config import TrainConfig
from cartpos.rewards import REWARDS
from test_optimal_reference import check_against_reference

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])
BANDS = {"0.1": 0.1, "1": 1.0}


@st.composite
def problems(draw, max_leaves=1500):
    """A stable cart, an integrator, a voltage set and a short horizon."""
    integ = draw(st.sampled_from(INTEGRATORS))
    x_min = draw(st.sampled_from([-10.0, -3.0, 0.0]))
    x_max = draw(st.sampled_from([4.0, 8.0, 20.0]))
    p = CartParams(
        alpha=-draw(st.integers(1, 25)) / 10, beta=draw(st.integers(1, 40)) / 2,
        dt=draw(st.sampled_from([0.05, 0.1, 0.2, 0.25, 0.3])),
        target=draw(st.integers(int(x_min * 2), int(x_max * 2))) / 2, x_min=x_min,
        x_max=x_max, x0=draw(st.sampled_from([0.0, 0.5, x_min])),
        v0=draw(st.sampled_from([0.0, 0.0, 1.0, -2.5])))
    assume(stability_limit(integ, p) is None)
    volts = tuple(sorted(draw(st.sets(st.integers(-10, 10), min_size=2, max_size=5))))
    volts = tuple(v / 2 for v in volts)
    steps = draw(st.integers(1, 8))
    assume(len(volts) ** steps <= max_leaves)
    return p, integ, volts, steps


@pytest.mark.slow
@SETTINGS
@given(problems())
def test_optima_match_the_exhaustive_reference(problem):
    check_against_reference(*problem)


@pytest.mark.slow
@SETTINGS
@given(problems(max_leaves=10**12), st.integers(0, 2**32 - 1))
def test_nothing_beats_a_reported_optimum(problem, seed):
    p, integ, volts, steps = problem
    rng = np.random.default_rng(seed)
    seqs = rng.choice(volts, size=(50, steps))
    for rw in REWARDS:
        best = best_total_reward(p, integ, rw, voltages=volts, steps=steps)
        # the reported sequence re-simulates exactly to the reported value
        assert score_sequence(best.voltages, p, integ, rw) == best.value
        assert best.bound is None or best.value <= best.bound
        for seq in seqs:  # no random sequence beats it
            assert score_sequence(seq, p, integ, rw) <= best.value + 1e-9
        for ro in baseline_rollouts(p, integ, steps, reward=rw, levels=volts).values():
            assert ro.rewards.sum() <= best.value + 1e-9
    for band in BANDS.values():
        res = min_time(p, integ, band, volts, steps)
        if res.value is not None:
            assert band_ok(res.voltages, p, integ, res.value, band)
            assert res.bound is None or res.value >= res.bound
        if res.proven:  # no random sequence gets into the band for good any earlier
            earlier = steps if res.value is None else res.value - 1
            for seq in seqs:
                assert earlier < 0 or not band_ok(seq, p, integ, earlier, band)
    res = rest_time(p, integ, volts, steps)
    if res.value is not None:
        assert rest_ok(res.voltages, p, integ, res.value)
        xs, vs = simulate(res.voltages, p, integ)
        assert abs(xs[res.value] - p.target) <= 1e-9 and abs(vs[res.value]) <= 1e-9


@settings(max_examples=10, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(problems(max_leaves=10**12), st.integers(0, 1000), st.sampled_from(REWARDS))
def test_no_trained_agent_beats_a_reported_optimum(problem, seed, reward):
    p, integ, volts, steps = problem
    assume(len(volts) >= 2)
    cfg = TrainConfig(reward=reward, integrator=integ, voltages=volts, steps=steps, samples=3,
                      rounds=4, seed=seed, **p.to_dict())
    res = train_reference(cfg)
    best = best_total_reward(p, integ, reward, voltages=volts, steps=steps)
    assert res.greedy.rewards.sum() <= best.value + 1e-9
    assert res.round_totals.max() <= best.value + 1e-9
