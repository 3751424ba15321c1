"""Potential-based shaping: the invariant, both engines, the record, the errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cartpos.core.dynamics import INTEGRATORS, CartParams, advance, integrator_code
from cartpos.errors import ConfigError, NonFiniteError
from cartpos.learn.engine import train_batch, train_one
from cartpos.learn.qlearning import train_reference
from cartpos.learn.train_config import TrainConfig
from cartpos.rewards import register_reward, transition_reward
from cartpos.rewards.potential import canonical_potential, potential_function, shaped_reward

POTENTIALS = ("-abs(x - r)", "-(x - r)**2 / 10", "exp(-(x - r)**2) + 0.1*tanh(v)")


def effort(x, v, V, x_next, v_next, r, dt):
    """A user reward of the whole transition (registered below)."""
    return -((x_next - r) * (x_next - r)) - 0.1 * (V * V)


register_reward("cp_test_effort", effort)


def _episode(integrator: str, rng, steps: int, cart: CartParams, reward: str, potential: str,
             gamma: float):
    """A random episode: base rewards, shaped rewards as training forms them, Phi(s_0), Phi(s_T)."""
    code = integrator_code(integrator)
    score = transition_reward(reward)
    phi = potential_function(potential)
    x, v = cart.x0, cart.v0
    base, shaped = [], []
    phi0 = phi(x, v, cart.target, cart.dt)
    ps = phi0
    terminated = False
    for _ in range(steps):
        V = float(rng.choice([-5.0, -2.0, 0.0, 1.0, 3.0, 5.0]))
        xn, vn = advance(code, x, v, V, cart.dt, cart.alpha, cart.beta, *cart.zoh)
        rt = score(x, v, V, xn, vn, cart.target, cart.dt)
        terminated = xn < cart.x_min or xn > cart.x_max
        pn = 0.0 if terminated else phi(xn, vn, cart.target, cart.dt)
        base.append(rt)
        shaped.append(shaped_reward(rt, gamma, ps, pn))
        x, v, ps = xn, vn, pn
        if terminated:
            break
    return np.array(base), np.array(shaped), phi0, ps, terminated


def _discounted(rewards: np.ndarray, gamma: float) -> float:
    return float(sum(gamma ** t * r for t, r in enumerate(rewards.tolist())))


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("potential", POTENTIALS)
def test_shaping_invariant_on_random_episodes(integrator, potential):
    rng = np.random.default_rng(np.random.SeedSequence([20, len(potential)]))
    cart = CartParams(dt=0.2)
    seen = {True: 0, False: 0}
    for _ in range(60):
        gamma = float(rng.uniform(0.5, 1.0))
        steps = int(rng.integers(1, 40))
        base, shaped, phi0, phi_t, terminated = _episode(integrator, rng, steps, cart,
                                                         "quadratic", potential, gamma)
        seen[terminated] += 1
        n = base.size
        # truncated: + gamma^T Phi(s_T) - Phi(s_0); terminated: Phi(s_T) = 0, so - Phi(s_0)
        want = _discounted(base, gamma) + (0.0 if terminated else gamma ** n * phi_t) - phi0
        got = _discounted(shaped, gamma)
        assert math.isclose(got, want, rel_tol=1e-12, abs_tol=1e-12), (got, want, terminated)
        if terminated:
            assert phi_t == 0.0
    assert seen[True] > 0 and seen[False] > 0  # both kinds of episode end were met


def test_config_record_is_unchanged_without_a_potential():
    plain = TrainConfig(reward="quadratic")
    assert "potential" not in plain.to_dict()
    assert plain.record_id() == TrainConfig(reward="quadratic", potential="").record_id()
    assert plain.record_id() == TrainConfig(reward="quadratic", potential=None).record_id()
    shaped = TrainConfig(reward="quadratic", potential="-abs(x-r)")
    assert shaped.to_dict()["potential"] == "-abs(x - r)"
    assert shaped.record_id() != plain.record_id()
    assert TrainConfig.from_dict(shaped.to_dict()) == shaped
    assert TrainConfig.from_dict(plain.to_dict()) == plain
    assert TrainConfig(potential="-abs( x-r )").record_id() == \
        TrainConfig(potential="-abs(x - r)").record_id()


@pytest.mark.parametrize("text, match", [
    ("x_next - r", r"bad potential 'x_next - r' at column 1 \('x_next'\): unknown name "
                   r"'x_next' \(a potential is a function of the state\)"),
    ("V", r"unknown name 'V'"),
    ("gauss(x)", r"unknown function 'gauss'"),
    ("x +", r"bad potential 'x \+' at the end"),
    ("not " * 200 + "x", r"bad potential .*nested too deeply"),
    (3.0, r"a potential must be an expression string, got 3.0"),
])
def test_bad_potentials_refused_in_one_line(text, match):
    with pytest.raises(ConfigError, match=match) as exc:
        TrainConfig(potential=text)
    assert "\n" not in str(exc.value)


def test_canonical_potential():
    assert canonical_potential("-(x-r)**2/10") == "-(x - r) ** 2 / 10"
    assert canonical_potential("  ") == ""


def _same_run(a, b) -> None:
    assert np.array_equal(a.q, b.q)
    assert np.array_equal(a.keys, b.keys)
    assert np.array_equal(a.round_totals, b.round_totals)
    assert np.array_equal(a.round_lengths, b.round_lengths)
    assert np.array_equal(a.greedy.positions, b.greedy.positions)
    assert np.array_equal(a.greedy.rewards, b.greedy.rewards)


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("reward", ["tent", "expr:-(x_next - r)**2 - 0.1*V**2",
                                    "cp_test_effort"])
def test_shaped_runs_bit_identical_in_both_engines(integrator, reward):
    for potential, seed in (("-abs(x - r)", 0), ("-(x - r)**2 / 10 + 0.01*v", 5)):
        c = TrainConfig(reward=reward, integrator=integrator, potential=potential, samples=3,
                        rounds=4, steps=25, n_train=250, seed=seed, dt=0.2)
        _same_run(train_reference(c), train_one(c))


def test_shaping_changes_learning_but_not_the_recorded_reward():
    base = TrainConfig(reward="sparse", integrator="paper-code", samples=4, rounds=5, steps=20,
                       n_train=300)
    shaped = base.replace(potential="-abs(x - r)")
    a, b = train_reference(base), train_reference(shaped)
    assert not np.array_equal(a.q, b.q)  # the Q-update saw the shaped reward
    # round totals are base rewards: every round total is a sum of R3 values (0, 1 or 5)
    assert set(np.unique(b.round_totals % 1.0)) == {0.0}
    rescored = [sum(transition_reward("sparse")(0, 0, 0, float(x), 0, 10.0, 0.2)
                    for x in b.positions[k, 1:b.round_lengths[k] + 1]) for k in range(3)]
    assert rescored == b.round_totals[:3].tolist()
    zero = base.replace(potential="0 * x")  # Phi = 0: the unshaped run, exactly
    _same_run(train_reference(zero), a)


def test_batch_mixes_shaped_and_unshaped_runs():
    configs = [TrainConfig(reward=r, potential=p, integrator="euler", samples=2, rounds=3,
                           steps=15, n_train=90, seed=s)
               for s, (r, p) in enumerate([("quadratic", ""), ("quadratic", "-abs(x - r)"),
                                           ("expr:-abs(x_next - r)", "-abs(x - r)"),
                                           ("expr:-abs(x_next - r)", ""),
                                           ("cp_test_effort", "x / 10")])]
    batch = train_batch(configs, return_q=True)
    for i, c in enumerate(configs):
        ref = train_reference(c)
        assert np.array_equal(batch.q_tables[i][0], ref.q), c
        assert np.array_equal(batch.round_totals[i], ref.round_totals), c


@pytest.mark.parametrize("train", [train_reference, train_one])
def test_non_finite_potential_names_the_transition(train):
    c = TrainConfig(reward="quadratic", potential="log(x - 1)", samples=2, rounds=2, steps=10,
                    n_train=50)
    with pytest.raises(NonFiniteError, match=r"^potential 'log\(x - 1\)' is nan at the state "
                                             r"before or after the step x=0 m, v=0 m/s, V=2 V "
                                             r"-> x_next=0 m, v_next=4 m/s \(training seed 0, "
                                             r"sample 1, round 1, step 1\)"):
        train(c)
