"""best_total_reward for any reward spec, including rewards of the whole transition."""

import itertools
import math

import pytest

from cartpos.control.optimal import best_total_reward, score_sequence
from cartpos.control.optimal.lattice import StateGraph
from cartpos.core.dynamics import CartParams
from cartpos.errors import ParameterError
from cartpos.learn.train_config import voltage_grid
from cartpos.rewards import register_reward

P = CartParams()


def effort(x, v, V, x_next, v_next, r, dt):
    """Closeness to r minus a price on voltage and on speed (a transition reward)."""
    return -(x_next - r) ** 2 - 0.1 * V * V - 0.01 * dt * v_next * v_next


def brute(params, integ, score, volts, steps):
    return max(score_sequence(seq, params, integ, score)
               for seq in itertools.product(volts, repeat=steps))


def test_builtin_specs_and_aliases():
    a = best_total_reward(P, "euler", "R3")
    b = best_total_reward(P, "euler", "sparse", voltages=voltage_grid(), steps=50)
    assert a == b and a.value == 230.0 and a.proven and a.method == "branch-and-bound"


def test_transition_reward_on_the_paper_code_lattice_is_proven():
    got = best_total_reward(P, "paper-code", effort)
    assert got.proven and got.method == "state-graph-dp" and got.bound == got.value
    assert score_sequence(got.voltages, P, "paper-code", effort) == got.value
    # the same graph over 4 steps against every one of the 11^4 sequences
    short = best_total_reward(P, "paper-code", effort, steps=4)
    assert short.value == pytest.approx(brute(P, "paper-code", effort, voltage_grid(), 4),
                                        abs=1e-9)
    graph = StateGraph(P, "paper-code", voltage_grid())
    assert graph.finite and len(graph.states) <= 16 * 12


def test_transition_reward_short_horizon_is_exhaustive():
    volts = (-5.0, -1.0, 0.0, 2.0, 5.0)
    for integ in ("euler", "exact"):
        got = best_total_reward(P, integ, effort, voltages=volts, steps=5)
        assert got.proven and got.method == "exhaustive"
        assert got.value == pytest.approx(brute(P, integ, effort, volts, 5), abs=1e-9)


def test_transition_reward_long_horizon_is_not_claimed():
    got = best_total_reward(P, "euler", effort, steps=30)
    assert not got.proven and got.bound is None and got.method == "beam-search"
    assert len(got.voltages) == 30
    assert score_sequence(got.voltages, P, "euler", effort) == got.value
    # it is still a good sequence: better than standing still
    assert got.value > score_sequence([0.0] * 30, P, "euler", effort)


def test_registered_position_reward():
    register_reward("opt_test_far", lambda x, r: -abs(x - r))
    # scored after each step: at dt 0.1 the first step reaches 5 m at most, then r
    got = best_total_reward(P.replace(dt=0.1), "paper-code", "opt_test_far")
    assert got.proven and got.value == -5.0 and got.voltages[:2] == (5.0, 5.0)


def test_non_finite_reward_is_refused():
    def bad(x, v, V, x_next, v_next, r, dt):
        return math.nan if x_next > 5 else 0.0

    for integ, steps in (("paper-code", 50), ("euler", 3), ("euler", 40)):
        with pytest.raises(ParameterError, match="the reward is nan at x="):
            best_total_reward(P, integ, bad, steps=steps)
